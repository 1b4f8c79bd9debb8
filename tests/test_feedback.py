"""The swing-to-swing feedback around a gait (``jaxbrach.ladder._feedback``)."""

import numpy as np
import pytest

from jaxbrach.ladder import dlqr


def test_dlqr_solves_the_riccati_equation_and_stabilises():
    """A discretised double integrator and an unstable mode: the gain makes every closed-loop
    multiplier |lambda| < 1, its Riccati solution satisfies the equation it was iterated on,
    and a scalar case equals the closed form."""
    dt = 0.1
    A = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.3]])
    B = np.array([[0.5 * dt * dt, 0.0], [dt, 0.0], [0.0, 1.0]])
    Q, R = np.diag([1.0, 0.1, 2.0]), np.diag([0.5, 0.2])
    K, S = dlqr(A, B, Q, R)
    G = R + B.T @ S @ B
    res = Q + A.T @ S @ A - A.T @ S @ B @ np.linalg.solve(G, B.T @ S @ A) - S
    assert np.abs(res).max() < 1e-9 * np.abs(S).max()
    assert np.all(np.abs(np.linalg.eigvals(A - B @ K)) < 1)
    # scalar: s = q + a^2 s - a^2 b^2 s^2 / (r + b^2 s), the positive root
    a, b, q, r = 1.3, 1.0, 2.0, 0.2
    k, s = dlqr([[a]], [[b]], [[q]], [[r]])
    # s (r + b^2 s) = (q + a^2 s)(r + b^2 s) - a^2 b^2 s^2  ->  b^2 s^2 + c1 s - q r = 0
    c2, c1, c0 = b * b, r * (1 - a * a) - q * b * b, -q * r
    s_exact = (-c1 + np.sqrt(c1 * c1 - 4 * c2 * c0)) / (2 * c2)
    assert s[0, 0] == pytest.approx(s_exact, rel=1e-10)
    assert k[0, 0] == pytest.approx(a * b * s_exact / (r + b * b * s_exact), rel=1e-10)


def test_dlqr_says_when_it_cannot_settle():
    """An unstable mode the input cannot reach has no stabilising gain: refused, not a
    silently wrong gain."""
    A, B = np.diag([1.5, 0.5]), np.array([[0.0], [1.0]])
    with pytest.raises(RuntimeError, match="did not settle"):
        dlqr(A, B, np.eye(2), np.eye(1), max_iter=2000)


def test_bisect_basin_brackets_the_edge_and_looks_beyond_its_first_bound():
    """The basin search: the edge of a held region found to within its halvings, from
    below; a region wider than the first bound is followed out (doubling), and one held
    everywhere tried says so (reach = searched bound)."""
    from jaxbrach.ladder import bisect_basin

    tried = []

    def holds(v):
        tried.append(v)
        return v <= 0.3

    reach, lost = bisect_basin(holds, 1.0, iters=6, expand=4)
    assert lost == 1.0 and 0.3 - 1.0 / 2 ** 6 <= reach <= 0.3
    assert len(tried) == 7  # the first bound, then six halvings
    reach, lost = bisect_basin(lambda v: v <= 2.9, 1.0, iters=8, expand=4)
    assert lost == 4.0 and 2.9 - 2.0 / 2 ** 8 <= reach <= 2.9
    assert bisect_basin(lambda v: True, 1.0, iters=8, expand=3) == (4.0, 4.0)
    assert bisect_basin(lambda v: False, 1.0, iters=3, expand=4) == (0.0, 1.0)

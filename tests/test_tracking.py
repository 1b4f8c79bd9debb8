"""The finite-horizon Riccati recursion behind the time-varying LQR along the swing
(``jaxbrach.ladder._tracking.riccati``): its first control equals the minimiser of the
whole quadratic cost found directly (least squares over the control sequence), and over a
long horizon with a constant system its gain is the stationary discrete LQR's. Fast."""

import numpy as np

from jaxbrach.ladder import dlqr
from jaxbrach.ladder._tracking import riccati


def _system(seed, N, m=3, J=2, p=2):
    rng = np.random.default_rng(seed)
    A = np.eye(m) + 0.3 * rng.standard_normal((N, m, m))
    B = rng.standard_normal((N, m, J))
    Q = np.diag(rng.uniform(0.5, 2.0, m))
    R = np.diag(rng.uniform(0.5, 2.0, J))
    h = rng.uniform(0.5, 1.5, N)
    C = rng.standard_normal((p, m))
    S_N = np.eye(m) + 5.0 * C.T @ C
    return A, B, Q, R, h, S_N, -5.0 * C.T


def test_first_control_minimises_the_whole_cost():
    N = 4
    A, B, Q, R, h, S_N, s_N = _system(0, N)
    K, G = riccati(A, B, Q, R, h, S_N, s_N)
    rng = np.random.default_rng(1)
    x0, e = rng.standard_normal(3), rng.standard_normal(2)
    m, J = 3, 2
    # x_k = Phi_k x0 + sum_j Gam_kj u_j: the cost is a quadratic in u = (u_0 .. u_{N-1})
    Phi = [np.eye(m)]
    Gam = [np.zeros((m, N * J))]
    for k in range(N):
        Phi.append(A[k] @ Phi[-1])
        g = A[k] @ Gam[-1]
        g[:, k * J:(k + 1) * J] += B[k]
        Gam.append(g)
    H = np.zeros((N * J, N * J))
    f = np.zeros(N * J)
    for k in range(N):
        H += h[k] * Gam[k].T @ Q @ Gam[k]
        f += h[k] * Gam[k].T @ Q @ Phi[k] @ x0
        H[k * J:(k + 1) * J, k * J:(k + 1) * J] += h[k] * R
    H += Gam[N].T @ S_N @ Gam[N]
    f += Gam[N].T @ S_N @ Phi[N] @ x0 + Gam[N].T @ s_N @ e
    u = np.linalg.solve(H, -f)
    np.testing.assert_allclose(-K[0] @ x0 + G[0] @ e, u[:J], rtol=1e-9, atol=1e-12)
    # and along the optimal path every later control is the recursion's too
    x = x0
    for k in range(N):
        np.testing.assert_allclose(-K[k] @ x + G[k] @ e, u[k * J:(k + 1) * J], rtol=1e-8,
                                   atol=1e-10)
        x = A[k] @ x + B[k] @ u[k * J:(k + 1) * J]


def test_long_horizon_gain_is_the_stationary_lqr():
    A1, B1, Q, R, _, S_N, s_N = _system(2, 1)
    N = 400
    A, B = np.repeat(A1, N, axis=0), np.repeat(B1, N, axis=0)
    h = np.full(N, 0.5)
    K, _ = riccati(A, B, Q, R, h, S_N, s_N)
    K_inf, _ = dlqr(A1[0], B1[0], 0.5 * Q, 0.5 * R)
    np.testing.assert_allclose(K[0], K_inf, rtol=1e-8, atol=1e-10)

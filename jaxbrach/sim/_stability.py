"""Post-hoc check that a fixed-step RK4 run stayed inside RK4's linear stability region.

Classical RK4 (thesis §3.3) applied to ``x' = J x`` multiplies each eigencomponent per step
by ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` with ``z = λ dt``. Along a trajectory the
closed loop ``x = (q, qd) -> (qd, qdd)`` (controller, holding-bar force and joint limits
included) is linearised at the samples, and ``R`` is evaluated on the eigenvalues of each
``2n x 2n`` Jacobian.

Verdict: only modes that are not physically growing count. A mode with ``Re λ > 0`` (a
pendulum above its pivot, the swing's own pumping) has ``|R| > 1`` legitimately, as does
the exact flow ``e^z``; that is no integrator failure. The step is *stable* iff
``|R(λ dt)| <= 1 + AMPLIFICATION_TOL`` for every eigenvalue with
``Re λ <= NEUTRAL_REL |λ|``: the damped modes and, within the eigensolver's rounding, the
undamped ones (``Re λ`` of a pure oscillation comes out as ``±rounding``). Including the
neutral modes is what catches an oscillation beyond the imaginary-axis bound
``|λ dt| = 2√2`` (``|R(iy)| > 1`` there); the relative threshold keeps slightly growing
modes, whose ``|R| ≈ e^{Re z} > 1`` is the physics, out of the verdict. A neutral mode
inside the bound has ``|R(iy)| = 1 - y^6/72 + y^8/576 <= 1`` up to ``O(NEUTRAL_REL |z|)``,
which the tolerance absorbs.

The check is linear and sampled: a stiff mode that is outside the region only between
samples (``stride > 1``), or only through the nonlinearity, is not seen; the half-step
comparison remains the accuracy check.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from ._integrate import vector_field
from ._solvers import RK4_IMAG_BOUND, RK4_REAL_BOUND

#: eigenvalues with Re λ <= NEUTRAL_REL |λ| enter the verdict (damped or undamped)
NEUTRAL_REL = 1e-9
#: |R(λ dt)| allowed above 1 for those
AMPLIFICATION_TOL = 1e-9
#: powers of two tried for ``dt_stable_s``
MAX_HALVINGS = 10

BOUND = (f"|R(λ dt)| <= 1 for Re λ <= {NEUTRAL_REL:g} |λ| (RK4 region: real axis down to "
         f"-{RK4_REAL_BOUND:.3f}, imaginary axis to ±{RK4_IMAG_BOUND:.3f})")


def rk4_amplification(z):
    """RK4's stability polynomial ``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24`` (complex ``z = λ dt``;
    any shape)."""
    z = np.asarray(z)
    return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))


#: relative step of the central differences of :func:`_jacobians`
FD_STEP = 1e-6


@functools.partial(jax.jit, static_argnames=("controller",))
def _jacobians(model, params, hold, limits, t, q, qd, mode, *, controller):
    """``(K, 2n, 2n)`` Jacobians of ``(q, qd) -> (qd, qdd)`` at ``K`` samples (``t`` (K,) s,
    ``q``/``qd`` (K, n), ``mode`` (K,) int32 or None), by central differences with the
    relative step :data:`FD_STEP` (error ~1e-10 relative in float64: the verdict needs
    three digits). Differences, not ``jacfwd``: the program is the vector field's, which
    compiles in a fraction of the time of its forward-mode derivative (the 9-link's
    ``jacfwd`` program took ~9 s to compile, once per controller of every run)."""
    f = vector_field(model, controller, params, hold, limits)
    n = q.shape[-1]
    eye = jnp.eye(2 * n, dtype=q.dtype)

    def one(t, q, qd, mode):
        holding = None if hold is None else t < hold.release
        x = jnp.concatenate([q, qd])
        h = FD_STEP * jnp.maximum(1.0, jnp.abs(x))

        def g(x):
            v, a, _, _ = f(t, x[:n], x[n:], holding, mode)
            return jnp.concatenate([v, a])

        plus = jax.vmap(g)(x + h[:, None] * eye)    # (2n, 2n): row i = f(x + h_i e_i)
        minus = jax.vmap(g)(x - h[:, None] * eye)
        return ((plus - minus) / (2 * h[:, None])).T  # column i = df/dx_i

    return jax.vmap(one)(t, q, qd, mode)


def stability(model, controller, params, traj, dt, *, hold=None, limits=None,
              stride: int = 1, t_end: float | None = None) -> dict:
    """Linear stability of the RK4 steps of ``traj`` (module docstring).

    Parameters
    ----------
    model, controller, params, hold, limits : as given to :func:`jaxbrach.simulate`.
    traj : its :class:`~jaxbrach.sim.Trajectory`; samples at or after ``failed_at`` are
        skipped, a switched controller's mode is taken from ``traj.mode``.
    dt : the RK4 step, s.
    stride : check every ``stride``-th sample (the first always).
    t_end : s, samples after it are not checked (e.g. after the grasp; default: all).

    Returns a JSON-ready dict:

    * ``stable`` (bool): the verdict, ``max_amplification_damped <= 1 + AMPLIFICATION_TOL``;
    * ``max_amplification_damped``: max ``|R(λ dt)|`` over the eigenvalues the verdict uses
      (``Re λ <= NEUTRAL_REL |λ|``), at ``worst_damped_time_s`` (s);
      ``first_unstable_time_s``: the first sample above the bound (None if stable);
    * ``max_amplification``: max ``|R(λ dt)|`` over all eigenvalues (growing modes too),
      at ``worst_time_s``; ``max_abs_lambda_dt``; ``min_real_lambda_dt`` (most negative);
    * ``dt_stable_s``: the largest ``dt / 2^k`` (k <= MAX_HALVINGS) putting every sampled
      eigenvalue of the verdict inside the region, the trajectory held fixed (None: none);
    * ``dt_s``, ``failed_at_s`` (None if the run stayed finite), ``bound`` (the criterion),
      ``samples`` (checked), ``skipped`` (non-finite Jacobians, left out).
    """
    stride = int(stride)
    if stride < 1:
        raise ValueError(f"stride: expected a positive integer, got {stride}")
    dt = float(dt)
    failed_at = float(traj.failed_at)
    t_all = np.asarray(traj.t)
    idx = np.arange(0, t_all.shape[0], stride)
    # every strided sample is linearised (one program per run length, whatever failed_at);
    # those from the blow-up on (the frozen state) are dropped here
    mode = None if traj.mode is None else jnp.asarray(traj.mode)[idx]
    jac = np.asarray(_jacobians(model, params, hold, limits, jnp.asarray(traj.t)[idx],
                                jnp.asarray(traj.q)[idx], jnp.asarray(traj.qd)[idx], mode,
                                controller=controller), dtype=np.float64)
    alive = t_all[idx] < failed_at
    if t_end is not None:
        alive &= t_all[idx] <= t_end + 1e-12
    jac, t = jac[alive], t_all[idx][alive]
    finite = np.all(np.isfinite(jac), axis=(1, 2))
    jac, t = jac[finite], t[finite]
    if jac.shape[0] == 0:
        raise ValueError("stability: no sample with a finite Jacobian to check")
    z = np.linalg.eigvals(jac) * dt                  # (K, 2n) λ dt
    amp = np.abs(rk4_amplification(z))
    counted = z.real <= NEUTRAL_REL * np.abs(z)
    amp_d = np.where(counted, amp, 0.0).max(axis=1)  # (K,)
    bad = np.flatnonzero(amp_d > 1.0 + AMPLIFICATION_TOL)
    dt_stable, zc = None, z[counted]
    for k in range(MAX_HALVINGS + 1):
        if zc.size == 0 or np.abs(rk4_amplification(zc / 2**k)).max() <= 1 + AMPLIFICATION_TOL:
            dt_stable = dt / 2**k
            break
    k_all, k_d = int(np.argmax(amp.max(axis=1))), int(np.argmax(amp_d))
    return {
        "stable": bool(bad.size == 0),
        "dt_s": dt,
        "max_amplification_damped": float(amp_d[k_d]),
        "worst_damped_time_s": float(t[k_d]),
        "first_unstable_time_s": float(t[bad[0]]) if bad.size else None,
        "max_amplification": float(amp.max()),
        "worst_time_s": float(t[k_all]),
        "max_abs_lambda_dt": float(np.abs(z).max()),
        "min_real_lambda_dt": float(z.real.min()),
        "dt_stable_s": dt_stable,
        "failed_at_s": failed_at if math.isfinite(failed_at) else None,
        "bound": BOUND,
        "samples": int(jac.shape[0]),
        "skipped": int((~finite).sum()),
    }


def merge_stability(reports: list[dict]) -> dict:
    """One :func:`stability` report for a run made of consecutive pieces (e.g. the
    intervals of an integrative recipe, each checked with its own control): stable if
    every piece is, the worst amplifications with their times, the earliest instability
    and blow-up, the smallest ``dt_stable_s`` (None if a piece has none), samples summed."""
    if not reports:
        raise ValueError("reports: expected at least one stability report")
    damped = max(reports, key=lambda r: r["max_amplification_damped"])
    worst = max(reports, key=lambda r: r["max_amplification"])

    def first(key):
        vals = [r[key] for r in reports if r[key] is not None]
        return min(vals) if vals else None
    return {
        "stable": all(r["stable"] for r in reports), "dt_s": reports[0]["dt_s"],
        "max_amplification_damped": damped["max_amplification_damped"],
        "worst_damped_time_s": damped["worst_damped_time_s"],
        "first_unstable_time_s": first("first_unstable_time_s"),
        "max_amplification": worst["max_amplification"], "worst_time_s": worst["worst_time_s"],
        "max_abs_lambda_dt": max(r["max_abs_lambda_dt"] for r in reports),
        "min_real_lambda_dt": min(r["min_real_lambda_dt"] for r in reports),
        "dt_stable_s": (None if any(r["dt_stable_s"] is None for r in reports)
                        else min(r["dt_stable_s"] for r in reports)),
        "failed_at_s": first("failed_at_s"), "bound": reports[0]["bound"],
        "samples": sum(r["samples"] for r in reports),
        "skipped": sum(r["skipped"] for r in reports),
        "pieces": len(reports)}


def stability_warning(report: dict, run: str) -> str | None:
    """A one-line warning naming ``run`` if :func:`stability` found the run outside RK4's
    region, else None."""
    if report["stable"]:
        return None
    dt, s = report["dt_s"], report["dt_stable_s"]
    if report["failed_at_s"] is not None:
        advice = f"the state became non-finite at t = {report['failed_at_s']:.3g} s; reduce dt_s"
    elif s is None:
        advice = f"reduce dt_s by more than 2^{MAX_HALVINGS}"
    else:
        k = round(math.log2(dt / s))
        advice = "halve dt_s" if k == 1 else f"divide dt_s by {2**k} (to {s * 1e3:g} ms)"
    return (f"WARNING: {run}: RK4 at dt = {dt * 1e3:g} ms left its stability region "
            f"(|R(λ dt)| up to {report['max_amplification_damped']:.3g} at "
            f"t = {report['worst_damped_time_s']:.3g} s, first at "
            f"{report['first_unstable_time_s']:.3g} s; Re(λ) dt down to "
            f"{report['min_real_lambda_dt']:.3g}, bound -{RK4_REAL_BOUND:.3f}): {advice}")

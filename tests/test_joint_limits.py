"""Joint-range limits (a stiff, damped one-sided spring at each range end, off by default):
no torque and no work inside the range, the work-energy identity with them on, and joints
kept near their ranges where unlimited joints swing far beyond. Float64 (conftest)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.dynamics import JointLimits, limit_torque
from jaxbrach.experiments import load_free_swing

CFG = load_free_swing("configs/experiments/free_swing_three_link.toml")
MODEL = CFG.model
LIMITS = JointLimits(stiffness=jnp.asarray(200.0), damping=jnp.asarray(2.0))


def total_energy(model, traj):
    ke, pe = jax.vmap(lambda q, qd: jb.energy(model, q, qd))(traj.q, traj.qd)
    return np.asarray(ke + pe)


def test_limit_torque_is_zero_inside_and_restoring_outside():
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(MODEL.angle_lower), np.asarray(MODEL.angle_upper)
    q_in = rng.uniform(lo, hi, size=(200, MODEL.n))
    qd = rng.normal(0.0, 20.0, size=(200, MODEL.n))
    tau_in = jax.vmap(lambda q, v: limit_torque(MODEL, LIMITS, q, v))(q_in, qd)
    assert np.all(np.asarray(tau_in) == 0.0)
    # beyond the upper end at rest: pushed back down by k * excess; beyond the lower: up
    ex = 0.05
    tau_hi = np.asarray(limit_torque(MODEL, LIMITS, jnp.asarray(hi + ex), jnp.zeros(MODEL.n)))
    tau_lo = np.asarray(limit_torque(MODEL, LIMITS, jnp.asarray(lo - ex), jnp.zeros(MODEL.n)))
    np.testing.assert_allclose(tau_hi, -200.0 * ex, rtol=1e-12)
    np.testing.assert_allclose(tau_lo, 200.0 * ex, rtol=1e-12)
    # one-sided: coming back fast, the damper never pulls the joint outwards
    back = np.asarray(limit_torque(MODEL, LIMITS, jnp.asarray(hi + ex), -jnp.full(MODEL.n, 50.)))
    assert np.all(back == 0.0)


def test_limits_change_nothing_inside_the_range():
    """The calibrated 3-link free swing stays inside every range for its first 0.9 s (its
    unpowered arm passes its 270 deg end at 0.985 s): with the limits on it is the same
    trajectory, bit for bit, and the limits do no work."""
    rk4 = jb.RK4(CFG.dt)
    off = jb.simulate(MODEL, CFG.q0, solver=rk4, duration=0.9).check()
    on = jb.simulate(MODEL, CFG.q0, solver=rk4, duration=0.9, limits=LIMITS).check()
    q = np.asarray(off.q)
    assert np.all((q > np.asarray(MODEL.angle_lower)) & (q < np.asarray(MODEL.angle_upper)))
    np.testing.assert_array_equal(np.asarray(on.q), q)
    np.testing.assert_array_equal(np.asarray(on.work), np.asarray(off.work))


def _narrow(model):
    """The 3-link model with its trunk joint limited to [-10, 45] deg and its arm to
    [-130, -80] deg (the start, 33 and -106 deg, inside), so that constant torques of
    +30 and -20 N m drive both past their ends."""
    return model.replace(angle_lower=jnp.radians(jnp.array([-180.0, -10.0, -130.0])),
                         angle_upper=jnp.radians(jnp.array([180.0, 45.0, -80.0])))


TAU = jnp.array([0.0, 30.0, -20.0])


def _push(t, q, qd, params):
    return params  # constant torques, N m


def _excursion_deg(model, tr):
    q = np.asarray(tr.q)
    return np.degrees(np.max(np.maximum(q - np.asarray(model.angle_upper), 0)
                             + np.maximum(np.asarray(model.angle_lower) - q, 0), axis=0))


@pytest.mark.slow  # ~9-14 s (two 9-link rollouts at dt and dt/2): the default suite is at its
def test_work_energy_identity_with_limits_on():  # 3-minute limit; CI runs the slow set
    """E(t) - E(0) equals the integrated work of the torques and the limit springs to
    integrator accuracy: the residual is tiny and falls by more than 8x when dt halves
    (the limit torque is continuous in the state, so RK4 keeps close to its order); the
    limits do real work (the run hits them)."""
    m = _narrow(MODEL)
    resid = []
    for dt in (0.0005, 0.00025):
        tr = jb.simulate(m, CFG.q0, solver=jb.RK4(dt), duration=1.0, controller=_push,
                         params=TAU, limits=LIMITS).check()
        e = total_energy(m, tr)
        resid.append(float(np.max(np.abs(e - e[0] - np.asarray(tr.work)))))
    ke = np.asarray(jax.vmap(lambda q, qd: jb.energy(m, q, qd)[0])(tr.q, tr.qd))
    # the limits' own work: total work minus the (trapezoid) work of the applied torques
    p_tau = np.sum(np.asarray(tr.tau) * np.asarray(tr.qd), axis=1)
    w_tau = np.concatenate([[0.0], np.cumsum(0.5 * (p_tau[1:] + p_tau[:-1]) * 0.00025)])
    assert np.max(np.abs(np.asarray(tr.work) - w_tau)) > 1.0  # the springs do work (J)
    assert np.all(_excursion_deg(m, tr)[1:] > 1.0)  # both joints went past their ends
    assert resid[1] < 1e-7 * ke.max(), (resid, ke.max())
    assert resid[0] / resid[1] > 8.0, resid


@pytest.mark.slow  # ~15 s: the default suite keeps to its budget
def test_adaptive_honours_joint_limits():
    """The limit springs act under the adaptive solver (they were silently dropped before):
    the narrowed 3-link pushed past its ends agrees with RK4 at a small step, differs from
    the unlimited adaptive run, and keeps the work-energy identity with the springs' work."""
    m = _narrow(MODEL)
    kw = dict(duration=0.4, controller=_push, params=TAU)
    ad = jb.simulate(m, CFG.q0, solver=jb.Adaptive(1e-10, dt=0.0005), limits=LIMITS,
                     **kw).check()
    rk = jb.simulate(m, CFG.q0, solver=jb.RK4(0.0005), limits=LIMITS, **kw).check()
    free = jb.simulate(m, CFG.q0, solver=jb.Adaptive(1e-10, dt=0.0005), **kw).check()
    assert np.all(_excursion_deg(m, ad)[1:] > 0.5)  # the limits were reached
    # RK4 at 0.5 ms is accurate to ~2e-5 rad across the contacts (the damping's kink)
    np.testing.assert_allclose(np.asarray(ad.q), np.asarray(rk.q), rtol=0, atol=1e-4)
    assert float(np.max(np.abs(np.asarray(ad.q) - np.asarray(free.q)))) > 0.05
    e = total_energy(m, ad)
    ke = np.asarray(jax.vmap(lambda q, qd: jb.energy(m, q, qd)[0])(ad.q, ad.qd))
    assert float(np.max(np.abs(e - e[0] - np.asarray(ad.work)))) < 1e-8 * ke.max()


def test_limits_keep_joints_near_their_range():
    """Constant torques spin the unlimited joints far past their ends (the arm goes round
    and round); with the limits the excursions stay near the static deflection tau / k
    (8.6 and 5.7 deg) plus what gravity and the swing's momentum add."""
    m = _narrow(MODEL)
    kw = dict(solver=jb.RK4(0.0005), duration=1.0, controller=_push, params=TAU)
    e_free = _excursion_deg(m, jb.simulate(m, CFG.q0, **kw).check())
    e_lim = _excursion_deg(m, jb.simulate(m, CFG.q0, limits=LIMITS, **kw).check())
    assert e_free[1] > 60.0 and e_free[2] > 60.0, e_free
    assert e_lim[1] < 20.0 and e_lim[2] < 20.0, e_lim


def test_search_config_joint_limits_are_sized_and_checked(tmp_path):
    """``[joint_limits]`` sizes the springs from the torque limits (k = tau_max /
    deflection) and refuses a spring too stiff for the config's dt, naming the field."""
    from pathlib import Path

    import pytest

    from jaxbrach import ConfigError
    from jaxbrach.search._problem import load_problem

    p = load_problem("configs/search/nine_link_joint_limits.toml", "phc")
    k = np.asarray(p.limits.stiffness)
    tau = np.asarray(p.model.torque_limit)
    act = tau > 0
    np.testing.assert_allclose(k[act], tau[act] / np.radians(10.0), rtol=1e-12)
    assert load_problem("configs/search/nine_link.toml", "phc").limits is None  # off
    src = Path("configs/search/nine_link_joint_limits.toml").read_text()
    base = Path("configs/search").resolve()
    src = src.replace('"../', f'"{base.parent}/')
    stiff = tmp_path / "stiff.toml"
    stiff.write_text(src.replace("deflection_deg = 10.0", "deflection_deg = 0.5"))
    with pytest.raises(ConfigError, match=r"joint_limits.*deflection_deg.*omega dt"):
        load_problem(stiff, "phc")

"""RK4 in lax.scan: energy conservation, fourth order, work-energy, blow-up detection."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.experiments import load_free_swing
from jaxbrach.sim._integrate import simulate_steps

CONFIGS = {name: load_free_swing(f"configs/experiments/free_swing_{name}.toml")
           for name in ("three_link", "nine_link")}
# one model of each check in the default suite, the other with the slow tests (each
# rollout length compiles anew: ~2-4 s a model and length)
SLOW = pytest.mark.slow


def total_energy(model, traj):
    ke, pe = jax.vmap(lambda q, qd: jb.energy(model, q, qd))(traj.q, traj.qd)
    return np.asarray(ke + pe)


@pytest.mark.parametrize("name", [pytest.param("three_link", marks=SLOW), "nine_link"])
def test_free_swing_conserves_energy_at_default_dt(name):
    """Drift over 1.2 s at DEFAULT_DT below 1e-4 of the peak kinetic energy."""
    cfg = CONFIGS[name]
    traj = jb.simulate(cfg.model, cfg.q0, solver=jb.RK4(jb.DEFAULT_DT), duration=1.2).check()
    e = total_energy(cfg.model, traj)
    ke_peak = float(np.max(np.asarray(jax.vmap(lambda q, qd: jb.energy(cfg.model, q, qd)[0])(
        traj.q, traj.qd))))
    assert np.max(np.abs(e - e[0])) < 1e-4 * ke_peak


@pytest.mark.parametrize("name", ["three_link", pytest.param("nine_link", marks=SLOW)])
def test_rk4_is_fourth_order(name):
    """Halving dt divides the final-state error by ~16 (RK4), against a dt/8 reference.

    dt from 1 ms to 0.25 ms, where both calibrated swings are near the asymptotic range
    (measured for the 9-link: 10.3 from 2 to 1 ms, 13.1 from 1 to 0.5 ms, 14.7 from 0.5
    to 0.25 ms — its light, fast-turning shanks need small steps before RK4's order shows)."""
    cfg = CONFIGS[name]
    T = 0.4
    # every run as k calls of the 400-step program (chunks: one compilation, not four)
    ref = jb.simulate(cfg.model, cfg.q0, solver=jb.RK4(0.00025 / 8), duration=T, chunks=32)
    errs = []
    for dt, k in ((0.001, 1), (0.0005, 2), (0.00025, 4)):
        tr = jb.simulate(cfg.model, cfg.q0, solver=jb.RK4(dt), duration=T, chunks=k)
        errs.append(float(jnp.max(jnp.abs(tr.q[-1] - ref.q[-1]))))
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(12.5 < r < 19.5 for r in ratios), (errs, ratios)
    assert ratios[1] > ratios[0] - 1.0  # approaching 16, not drifting away


def test_work_energy_identity_with_torques_and_hold_force():
    """E(T) - E(0) equals the integrated work of joint torques and the palm force."""
    cfg = CONFIGS["nine_link"]
    m = cfg.model
    amp = jnp.linspace(0.5, 2.0, m.n)

    def controller(t, q, qd, params):
        return params * jnp.sin(7.0 * t + jnp.arange(m.n)) - 0.3 * qd

    hold = jb.HoldingBar(bar=cfg.scene.rear_bar, kp=jnp.array([800.0, 800.0]),
                         kd=jnp.array([20.0, 20.0]), release=jnp.asarray(0.3))
    tr = jb.simulate(m, cfg.q0, solver=jb.RK4(0.001),
                     duration=0.8, controller=controller, params=amp,
                     hold=hold).check()
    e = total_energy(m, tr)
    assert abs(float(tr.work[-1])) > 1.0  # the torques and the force really do work
    np.testing.assert_allclose(e - e[0], np.asarray(tr.work), rtol=0, atol=2e-5)


@SLOW  # a 9-link rollout of its own; the work-energy test above runs the hold force
def test_hold_force_keeps_palm_on_the_bar():
    """With the default holding-bar gains and no joint torque (the body sags on its
    joints), the palm stays within the grasp radius of the rear bar for 1 s."""
    import dataclasses

    cfg = dataclasses.replace(CONFIGS["nine_link"], release=10.0)
    tr = jb.simulate(cfg.model, cfg.q0, duration=1.0, hold=cfg.hold()).check()
    d = jnp.linalg.norm(jax.vmap(lambda q: jb.palm(cfg.model, q))(tr.q) - cfg.scene.rear_bar,
                        axis=1)
    assert float(jnp.max(d)) < float(cfg.scene.grasp_radius)


def test_blow_up_is_detected_with_its_time():
    cfg = CONFIGS["nine_link"]

    def wild(t, q, qd, k):  # absurd PD gains make RK4 at this dt unstable
        return -k * q - 0.0 * qd

    model = cfg.model.replace(torque_limit=jnp.full(cfg.model.n, 1e30))
    tr = jb.simulate(model, cfg.q0, duration=1.0, controller=wild, params=1e7)
    t_fail = float(tr.failed_at)
    assert 0 < t_fail < 1.0
    assert bool(jnp.all(jnp.isfinite(tr.q))) and bool(jnp.all(jnp.isfinite(tr.qd)))
    after = np.asarray(tr.t) >= t_fail
    np.testing.assert_array_equal(np.asarray(tr.q)[after], np.asarray(tr.q)[after][:1].repeat(
        after.sum(), 0))  # frozen at the last finite state
    with pytest.raises(jb.SimulationError, match=f"t = {t_fail:.4f} s"):
        tr.check()


def test_nan_torque_is_reported_not_propagated():
    cfg = CONFIGS["three_link"]

    def bad(t, q, qd, p):
        return jnp.where(t > 0.25, jnp.nan, 0.0) * jnp.ones_like(q)

    tr = jb.simulate(cfg.model, cfg.q0, solver=jb.RK4(0.002), duration=0.5, controller=bad)
    # the step starting at 0.25 s has stages after 0.25 s: it fails, reported at its end
    assert abs(float(tr.failed_at) - 0.252) < 1e-9
    assert not bool(tr.ok)


def test_torques_are_masked_and_clipped():
    cfg = CONFIGS["nine_link"]
    m = cfg.model
    tr = jb.simulate(m, cfg.q0, duration=0.01, controller=lambda t, q, qd, p: 1e6 * jnp.ones(m.n))
    np.testing.assert_allclose(tr.tau[0], m.torque_limit * m.actuated_mask)
    assert float(tr.tau[0, 0]) == 0.0  # the holding-hand joint is passive


def test_vmap_matches_loop_and_jit_does_not_retrace(rng):
    cfg = CONFIGS["three_link"]  # the 3-link: the 9-link's two compilations took ~11 s
    n = 200  # 0.5 s; the shipped free swing's number of steps: the loop's rollout is compiled
    q0s = jnp.asarray(cfg.q0) + 0.05 * jnp.asarray(rng.normal(size=(4, cfg.model.n)))
    run = jax.vmap(lambda q0: jb.simulate(cfg.model, q0, n_steps=n).q[-1])
    batched = run(q0s)
    looped = jnp.stack([jb.simulate(cfg.model, q0, n_steps=n).q[-1] for q0 in q0s])
    np.testing.assert_allclose(batched, looped, atol=1e-10)
    before = simulate_steps._cache_size()
    for q0 in q0s[:2]:
        jb.simulate(cfg.model, q0, n_steps=n)
    jb.simulate(cfg.model.replace(mass=cfg.model.mass * 1.1), cfg.q0, n_steps=n)
    assert simulate_steps._cache_size() == before


def test_gradient_through_rollout_matches_finite_differences():
    cfg = CONFIGS["three_link"]

    def final_height(scale):
        tr = jb.simulate(cfg.model.replace(length=cfg.model.length * scale), cfg.q0,
                         duration=0.3)
        return jb.com_height(cfg.model.replace(length=cfg.model.length * scale), tr.q[-1])

    s = jnp.ones(cfg.model.n)
    vg = jax.jit(jax.value_and_grad(final_height))  # one compilation for every evaluation
    g = vg(s)[1]
    eps = 1e-6
    fd = np.array([(vg(s.at[i].add(eps))[0] - vg(s.at[i].add(-eps))[0]) / (2 * eps)
                   for i in range(cfg.model.n)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-8)


def _chunks_match(cfg, m, **kw):
    rk4 = jb.RK4(cfg.dt)
    one = jb.simulate(cfg.model, cfg.q0, cfg.qd0, solver=rk4, n_steps=2 * m, **kw)
    jb.simulate(cfg.model, cfg.q0, cfg.qd0, solver=rk4, n_steps=m, **kw)
    before = simulate_steps._cache_size()
    two = jb.simulate(cfg.model, cfg.q0, cfg.qd0, solver=rk4, n_steps=2 * m, chunks=2, **kw)
    assert simulate_steps._cache_size() == before  # no program of its own
    for k in ("t", "q", "qd", "tau", "work"):
        a, b = np.asarray(getattr(one, k)), np.asarray(getattr(two, k))
        assert a.shape == b.shape, k
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12, err_msg=k)
    assert float(two.failed_at) == float("inf")


def test_chunks_equal_one_call_and_reuse_its_program():
    """``simulate(..., chunks=2)`` (the half-step checks): two calls of the program of half
    the steps give the samples of one call."""
    cfg = CONFIGS["three_link"]
    _chunks_match(cfg, 120)
    with pytest.raises(ValueError, match="chunks: expected a whole divisor"):
        jb.simulate(cfg.model, cfg.q0, n_steps=241, chunks=2)


@SLOW  # ~30 s: two compilations of the 9-link tailored controller's rollout
def test_chunks_equal_one_call_through_the_release_with_a_controller():
    cfg = load_free_swing("configs/experiments/tailored_nine_link_hold_arm.toml")
    controller, params = cfg.controller_params()
    assert 0 < cfg.release < 1000 * cfg.dt  # the palm lets go inside the first chunk
    _chunks_match(cfg, 1000, hold=cfg.hold(), controller=controller, params=params)


@SLOW  # ~11 s: two compilations
def test_chunks_hold_the_state_after_a_blow_up():
    cfg = CONFIGS["three_link"]
    model = cfg.model.replace(torque_limit=jnp.full(cfg.model.n, 1e30))

    def wild(t, q, qd, k):  # absurd PD gains make RK4 at this dt unstable
        return -k * q

    kw = dict(n_steps=200, controller=wild, params=1e8)
    one = jb.simulate(model, cfg.q0, **kw)
    two = jb.simulate(model, cfg.q0, chunks=4, **kw)
    t_fail = float(one.failed_at)
    assert 0 < t_fail < 0.25 and float(two.failed_at) == t_fail  # in the first chunk
    np.testing.assert_allclose(np.asarray(two.q), np.asarray(one.q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(two.t), np.asarray(one.t), rtol=0, atol=1e-12)


@pytest.mark.slow  # ~20 s: four programs of the 9-link; the default suite is near its budget
def test_looped_rk4_step_is_the_unrolled_one():
    """``rk4_step_looped`` (the four stages one loop, the gait's step) is ``rk4_step`` to
    rounding, with torques and the palm held; its tangents too (it is differentiated)."""
    from jaxbrach.sim import rk4_step, rk4_step_looped, vector_field

    cfg = CONFIGS["three_link"]
    m = cfg.model
    hold = jb.HoldingBar(bar=jnp.asarray([1.1, 0.05]), kp=jnp.asarray([3000.0, 3000.0]),
                         kd=jnp.asarray([15.0, 15.0]), release=jnp.asarray(1e9))

    def ctl(t, q, qd, params):
        return params * jnp.sin(3.0 * t + jnp.arange(m.n))

    f = vector_field(m, ctl, jnp.asarray([0.0, 8.0, -5.0]), hold)
    q, qd = jnp.asarray(cfg.q0), jnp.asarray([0.4, -0.7, 1.1])

    def both(x, looped):
        if looped:
            return jnp.concatenate(rk4_step_looped(f, 0.3, x[:3], x[3:], 0.01, True))
        dq, dv, _, _ = rk4_step(f, 0.3, x[:3], x[3:], 0.01, True)
        return jnp.concatenate([x[:3] + dq, x[3:] + dv])

    x = jnp.concatenate([q, qd])
    a, b = both(x, True), both(x, False)
    assert np.abs(np.asarray(a - x)).max() > 1e-3          # the step moves the state
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-14)
    Ja, Jb = (np.asarray(jax.jacfwd(lambda y, lp=lp: both(y, lp))(x)) for lp in (True, False))
    np.testing.assert_allclose(Ja, Jb, rtol=0, atol=1e-12)

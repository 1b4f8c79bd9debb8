"""The post-hoc RK4 stability check (jaxbrach.sim._stability): its polynomial is RK4's, its
Jacobians are the closed loop's, and its verdict agrees with what the simulation does on
both sides of the boundary. Float64 (conftest)."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.experiments import load_free_swing
from jaxbrach.sim._integrate import vector_field
from jaxbrach.sim._solvers import RK4_IMAG_BOUND, RK4_REAL_BOUND
from jaxbrach.sim._stability import (
    _jacobians,
    merge_stability,
    rk4_amplification,
    stability,
    stability_warning,
)
from jaxbrach.sim._switched import rk4_stages

MODEL = jb.load_model("three_link").astype(jnp.float64)
# no saturation: a linear instability grows until the state is non-finite
UNCLIPPED = MODEL.replace(torque_limit=jnp.full(MODEL.n, 1e6))
PD = (jnp.asarray(200.0), jnp.asarray(50.0), jnp.zeros(MODEL.n))  # kp N m/rad, kd N m s/rad
Q_PD = jnp.array([0.3, 0.2, -0.2])


def pd(t, q, qd, p):
    """A stiff PD law to the hanging pose on the actuated joints (the simulator masks)."""
    kp, kd, qref = p
    return -kp * (q - qref) - kd * qd


N_PD = 400  # steps of every PD run: one compiled rollout and one Jacobian program for all


def _jacs(model, controller, params, traj):
    """(T, 2n, 2n) Jacobians at every sample (the program ``stability(stride=1)`` uses)."""
    return np.asarray(_jacobians(model, params, None, None, traj.t, traj.q, traj.qd,
                                 traj.mode, controller=controller))


def _pd_run(model, dt):
    return jb.simulate(model, Q_PD, solver=jb.RK4(dt), n_steps=N_PD, controller=pd, params=PD)


def test_polynomial_is_one_rk4_step_of_the_linear_ode():
    """|R(λ dt)| is one classical RK4 step of y' = λ y from y = 1: written out here, and the
    simulator's own stages (rk4_stages, complex state)."""
    dt = 0.01
    lams = np.array([-100.0, -278.0, -300.0, 282j, -50 + 240j, 30 - 10j, -1e3 + 1e3j])
    for lam in lams:
        def f(y, lam=lam):
            return lam * y
        y = 1.0 + 0j
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        step = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        np.testing.assert_allclose(rk4_amplification(lam * dt), step, rtol=1e-13)

        def g(t, q, qd, lam=lam):
            return lam * q, lam * qd, jnp.zeros((), q.dtype), q
        one = jnp.ones((), jnp.complex128)
        (q1, _, _), _, _ = rk4_stages(g, 0.0, (one, one, 0 * one), dt)
        np.testing.assert_allclose(complex(q1), step, rtol=1e-13)
    # the bounds: |R| = 1 at the real-axis and imaginary-axis ends of the region
    np.testing.assert_allclose(abs(rk4_amplification(-RK4_REAL_BOUND)), 1.0, atol=1e-12)
    np.testing.assert_allclose(abs(rk4_amplification(1j * RK4_IMAG_BOUND)), 1.0, atol=1e-12)
    assert abs(rk4_amplification(-RK4_REAL_BOUND - 0.01)) > 1 > abs(
        rk4_amplification(-RK4_REAL_BOUND + 0.01))


def test_jacobian_is_the_closed_loop_one():
    """The checked Jacobian is d(qd, qdd)/d(q, qd) of the controlled vector field: central
    differences at a moving sample agree."""
    tr = _pd_run(MODEL, 0.002)
    k = 10
    J = _jacs(MODEL, pd, PD, tr)[k]
    f = vector_field(MODEL, pd, PD, None)
    x0 = np.concatenate([np.asarray(tr.q[k]), np.asarray(tr.qd[k])])
    n, h = MODEL.n, 1e-6

    def g(x):
        v, a, _, _ = f(tr.t[k], jnp.asarray(x[:n]), jnp.asarray(x[n:]), None)
        return np.concatenate([np.asarray(v), np.asarray(a)])
    fd = np.stack([(g(x0 + h * e) - g(x0 - h * e)) / (2 * h) for e in np.eye(2 * n)], axis=1)
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-6 * np.abs(J).max())


def test_free_pendulum_modes_are_undamped_and_the_imaginary_bound_is_enforced():
    """At the hanging rest pose the free 3-link's linearisation is three undamped pendulum
    modes ±iω. Those count in the verdict: with the fastest beyond 2√2 / dt, RK4 is
    unstable (a tiny swing grows every step) though no mode is damped; inside, it is not."""
    n = 20
    tr = jb.simulate(MODEL, jnp.zeros(MODEL.n), solver=jb.RK4(0.005), n_steps=n)
    lam = np.linalg.eigvals(_jacs(MODEL, None, None, tr)[0])
    assert np.all(np.abs(lam.real) <= 1e-8 * np.abs(lam))
    omega = np.sort(lam.imag[lam.imag > 0])
    assert omega.size == MODEL.n and omega[0] > 1.0
    dt_edge = RK4_IMAG_BOUND / omega[-1]

    q0 = 1e-6 * jnp.array([1.0, -1.0, 1.0])  # the linear regime
    for dt in (0.9 * dt_edge, 1.07 * dt_edge):
        tr = jb.simulate(MODEL, q0, solver=jb.RK4(dt), n_steps=n)
        rep = stability(MODEL, None, None, tr, dt)
        grown = np.abs(np.asarray(tr.q[-1])).max() / np.abs(np.asarray(q0)).max()
        if dt > dt_edge:
            assert not rep["stable"] and grown > 1e3, (rep, grown)
            assert rep["max_amplification_damped"] > 1.5
            assert rep["first_unstable_time_s"] == 0.0  # at the start, Re λ is rounding
            # purely oscillatory: nowhere near RK4's real-axis end
            assert rep["min_real_lambda_dt"] > -1e-2
            assert rep["dt_stable_s"] == dt / 2
        else:
            assert rep["stable"] and grown < 2.0, (rep, grown)


def test_pd_verdict_agrees_with_the_simulation():
    """A stiff PD (kd = 50 N m s/rad, unsaturated) on the 3-link: its damped mode has
    λ dt on the negative real axis. Across the boundary the verdict is what the run does:
    'stable' runs stay bounded, 'unstable' ones become non-finite, and the boundary dt sits
    where λ dt at the start reaches RK4's real bound."""
    lam = np.linalg.eigvals(_jacs(UNCLIPPED, pd, PD, _pd_run(UNCLIPPED, 0.004))[0])
    dt_edge = RK4_REAL_BOUND / -lam.real.min()
    assert 0.004 < dt_edge < 0.006
    verdicts = {}
    for dt in (0.004, 0.97 * dt_edge, 1.03 * dt_edge, 0.006):
        tr = _pd_run(UNCLIPPED, dt)
        rep = stability(UNCLIPPED, pd, PD, tr, dt)
        json.dumps(rep)  # JSON-ready
        blew_up = np.isfinite(float(tr.failed_at))
        verdicts[dt] = rep["stable"]
        assert rep["stable"] == (not blew_up), (dt, rep, float(tr.failed_at))
        if rep["stable"]:
            assert np.abs(np.asarray(tr.qd)).max() < 2.0
            assert rep["samples"] == N_PD + 1 and rep["first_unstable_time_s"] is None
            assert rep["max_amplification_damped"] <= 1.0
            assert stability_warning(rep, "pd") is None
        else:
            assert rep["samples"] < N_PD + 1  # samples after the blow-up are not checked
            assert rep["max_amplification_damped"] > 1.0
            msg = stability_warning(rep, "pd run")
            assert msg.startswith("WARNING: pd run: RK4 at dt = ") and "non-finite" in msg
    assert [verdicts[k] for k in sorted(verdicts)] == [True, True, False, False]


def test_pd_with_saturation_and_stride():
    """With the model's torque limits the unstable PD chatters at the limits instead of
    blowing up: the check still says unstable, the first unstable sample is the first
    unsaturated one (a saturated joint has no feedback), and the advice is the step that
    puts every sampled eigenvalue inside."""
    dt = 0.006
    tr = _pd_run(MODEL, dt)
    assert np.isinf(float(tr.failed_at))
    rep = stability(MODEL, pd, PD, tr, dt)
    assert not rep["stable"] and rep["dt_stable_s"] == dt / 2
    assert rep["min_real_lambda_dt"] < -RK4_REAL_BOUND
    msg = stability_warning(rep, "pd")
    assert msg.endswith("halve dt_s") and "dt = 6 ms" in msg
    tau = np.abs(np.asarray(tr.tau))[:, 1:]
    limit = np.asarray(MODEL.torque_limit)[1:]
    first_free = np.flatnonzero(np.all(tau < limit - 1e-9, axis=1))[0]
    assert rep["first_unstable_time_s"] == pytest.approx(float(tr.t[first_free]))
    every4 = stability(MODEL, pd, PD, tr, dt, stride=4)
    assert every4["samples"] == N_PD // 4 + 1 and not every4["stable"]
    with pytest.raises(ValueError, match="stride"):
        stability(MODEL, pd, PD, tr, dt, stride=0)


@pytest.mark.slow
def test_nine_link_hold_arm_is_outside_at_2_5_ms_and_inside_at_1_25_ms():
    """The 9-link hold-arm tailored control (a Switched controller, with the holding bar):
    its trunk damping puts Re(λ) dt near -4.5 at dt = 2.5 ms, between release and the
    grasp, outside RK4's region; at 1.25 ms it is inside. The second run reuses the first's
    program (chunks=2) and the same sample times (stride 8 vs 4), so one compile each."""
    cfg = load_free_swing("configs/experiments/tailored_nine_link_hold_arm.toml")
    ctrl, params = cfg.controller_params()
    hold = cfg.hold()
    n = int(round(cfg.duration / 0.0025))
    reps = {}
    for dt, chunks, stride in ((0.0025, 1, 4), (0.00125, 2, 8)):
        tr = jb.simulate(cfg.model, cfg.q0, cfg.qd0, solver=jb.RK4(dt), n_steps=chunks * n,
                         chunks=chunks, controller=ctrl, params=params, hold=hold)
        assert tr.mode is not None and np.isinf(float(tr.failed_at))
        reps[dt] = stability(cfg.model, ctrl, params, tr, dt, hold=hold, stride=stride)
        json.dumps(reps[dt])
    coarse, fine = reps[0.0025], reps[0.00125]
    assert coarse["samples"] == fine["samples"] == n // 4 + 1
    assert not coarse["stable"]
    assert -4.7 < coarse["min_real_lambda_dt"] < -4.2
    assert coarse["max_amplification_damped"] > 5.0
    # the swing after release (SFD, SFU) is far outside; a transient at the start of HLD
    # (the holding bar pulling the palm in) is just outside
    assert 0.55 < coarse["worst_damped_time_s"] < 1.15
    assert coarse["first_unstable_time_s"] < 0.1
    assert coarse["dt_stable_s"] == 0.00125
    msg = stability_warning(coarse, "tailored_nine_link_hold_arm")
    assert "tailored_nine_link_hold_arm" in msg and "dt = 2.5 ms" in msg
    assert msg.endswith("halve dt_s")
    assert fine["stable"] and stability_warning(fine, "x") is None
    assert fine["max_amplification_damped"] <= 1.0 + 1e-9
    np.testing.assert_allclose(fine["min_real_lambda_dt"], coarse["min_real_lambda_dt"] / 2,
                               rtol=0.02)
    # a growing mode (Re λ > 0) is reported but is not the verdict
    assert fine["max_amplification"] > 1.0


@pytest.mark.slow  # ~8 s: the default suite keeps to its budget
def test_switched_mode_is_the_trajectorys():
    """A Switched controller is linearised in the mode the trajectory carries: with the
    mode forced to another phase the Jacobian changes (other gains)."""
    cfg = load_free_swing("configs/experiments/tailored_three_link.toml")
    ctrl, params = cfg.controller_params()
    hold = cfg.hold()
    tr = jb.simulate(cfg.model, cfg.q0, cfg.qd0, solver=jb.RK4(cfg.dt), n_steps=4,
                     controller=ctrl, params=params, hold=hold)
    assert tr.mode is not None
    rep = stability(cfg.model, ctrl, params, tr, cfg.dt, hold=hold)
    assert rep["samples"] == 5 and rep["stable"]
    args = (cfg.model, params, hold, None, tr.t, tr.q, tr.qd)
    own = np.asarray(_jacobians(*args, tr.mode, controller=ctrl))
    other = np.asarray(_jacobians(*args, (tr.mode + 1) % 6, controller=ctrl))
    assert not np.allclose(own, other)


def test_merged_report_takes_the_worst_piece():
    """A run of pieces (integrate's intervals) is stable only if every piece is; the worst
    amplification keeps its time, dt_stable_s is the smallest (None if one has none)."""
    def rep(stable, amp, t, dts, first=None):
        return {"stable": stable, "dt_s": 0.005, "max_amplification_damped": amp,
                "worst_damped_time_s": t, "first_unstable_time_s": first,
                "max_amplification": amp, "worst_time_s": t, "max_abs_lambda_dt": amp,
                "min_real_lambda_dt": -amp, "dt_stable_s": dts, "failed_at_s": None,
                "bound": "b", "samples": 10, "skipped": 0}
    a, b = rep(True, 0.99, 0.1, 0.005), rep(False, 1.7, 0.8, 0.00125, first=0.7)
    m = merge_stability([a, b])
    assert not m["stable"] and m["max_amplification_damped"] == 1.7
    assert m["worst_damped_time_s"] == 0.8 and m["first_unstable_time_s"] == 0.7
    assert m["dt_stable_s"] == 0.00125 and m["samples"] == 20 and m["pieces"] == 2
    assert merge_stability([a, a])["stable"]
    assert merge_stability([a])["first_unstable_time_s"] is None
    assert merge_stability([a, rep(False, 3.0, 0.2, None, 0.2)])["dt_stable_s"] is None
    with pytest.raises(ValueError, match="reports"):
        merge_stability([])

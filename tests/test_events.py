"""Events located between samples, and switches located inside steps (float64).

* A switched controller's mode changes inside an RK4 step are located
  (``sim._switched``): the run keeps RK4's fourth order across them, where the same law
  read from the state at every stage loses it.
* The holding bar's release splits its step: fourth order with a release off the grid.
* The grasp and the closest approach (``sim._events``) agree with a fine-step reference of
  the same run to 1e-5 s and 1e-5 m; the sampled ones do not.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.experiments import load_free_swing
from jaxbrach.experiments._free_swing import experiment_control, experiment_trajectory
from jaxbrach.sim._events import closest_approach, first_crossing, palm_distances

THREE = load_free_swing("configs/experiments/free_swing_three_link.toml")
TAILORED = load_free_swing("configs/experiments/tailored_three_link.toml")
M = THREE.model


def _bang_torque(t, q, qd, p, mode):
    """p N m on the trunk joint; +p/2 on the free arm in mode 0, -p/2 in mode 1."""
    return p * jnp.array([0.0, 1.0, 0.0]) + p * jnp.where(mode == 0, 0.5, -0.5) * jnp.array(
        [0.0, 0.0, 1.0])


def _bang_mode(t, q, qd, p, mode):
    """Mode 1 while the trunk's relative angle is above 0.64 rad (under the torque it rises
    from 0.58 to 0.67 rad and falls back within 0.4 s: two switches)."""
    return jnp.where(q[1] > 0.64, 1, 0).astype(jnp.int32)


BANG = jb.Switched(torque=_bang_torque, next_mode=_bang_mode, name="bang")


def _memoryless(t, q, qd, p):  # the same law read from the state at every RK4 stage
    return _bang_torque(t, q, qd, p, _bang_mode(t, q, qd, p, -1))


def _end_error(controller, ns, T=0.6):
    """End-state errors at ``T / n`` for each ``n`` of ``ns`` against ``T / 4800``: every
    run is chunks of the program of ``ns[0]`` steps (one compilation)."""
    def run(n):
        return jb.simulate(M, THREE.q0, solver=jb.RK4(T / n), n_steps=n, chunks=n // ns[0],
                           controller=controller, params=jnp.asarray(12.0)).check()

    ref = run(4800)
    return [float(np.max(np.abs(np.asarray(run(n).q[-1] - ref.q[-1])))) for n in ns]


def test_switch_is_located_and_rk4_keeps_its_order():
    ns = (150, 300)
    tr = jb.simulate(M, THREE.q0, solver=jb.RK4(0.6 / ns[0]), n_steps=ns[0], controller=BANG,
                     params=jnp.asarray(12.0)).check()
    assert int(np.asarray(tr.switches).sum()) == 2 and int(tr.unlocated) == 0
    k = int(np.argmax(np.asarray(tr.mode) == 1))
    assert np.asarray(tr.q)[k - 1, 1] < 0.64 < np.asarray(tr.q)[k, 1]  # the switch is inside
    located = _end_error(BANG, ns)
    sampled = _end_error(_memoryless, ns)
    assert located[0] / located[1] > 12.0, located  # fourth order (or better): >= 16
    assert max(located) < 1e-5, located
    # the same law with its jump inside a step: errors of 1e-3..1e-1 rad (measured), erratic
    assert min(sampled) > 100 * max(located), (located, sampled)


def test_off_grid_release_keeps_fourth_order():
    """The holding bar's release at 0.1013 s, inside a step of every grid below: the step is
    split there, so the end state converges at fourth order."""
    hold = jb.HoldingBar(bar=THREE.scene.rear_bar, kp=jnp.array([800.0, 800.0]),
                         kd=jnp.array([20.0, 20.0]), release=jnp.asarray(0.1013))
    T = 0.3

    def run(n):  # chunks of one program of 150 steps
        return jb.simulate(M, THREE.q0, solver=jb.RK4(T / n), n_steps=n, chunks=n // 150,
                           hold=hold).check()

    ref = run(4800)
    err = [float(np.max(np.abs(np.asarray(run(n).q[-1] - ref.q[-1])))) for n in (150, 300)]
    assert err[0] / err[1] > 12.0, err


@pytest.mark.slow  # ~15 s: a fine-step reference run; the default suite is near its budget
def test_tailored_grasp_is_located_against_a_fine_step_reference():
    """The 3-link tailored run's grasp: located at its own 2.5 ms step, equal to the same
    run at dt/8 within 1e-5 s (the sampled grasp is on the 2.5 ms grid: off by more)."""
    cfg = TAILORED
    ctl = experiment_control(cfg)
    target, r = np.asarray(cfg.scene.target_bar), float(cfg.scene.grasp_radius)
    ev = first_crossing(cfg.model, experiment_trajectory(cfg), target, r, t_from=cfg.release,
                        **ctl._asdict())
    fine_tr = experiment_trajectory(cfg, refine=8)
    fine = first_crossing(cfg.model, fine_tr, target, r, t_from=cfg.release, **ctl._asdict())
    assert ev is not None and fine is not None
    assert abs(ev[1] - fine[1]) < 1e-5, (ev[1], fine[1])
    d = float(np.linalg.norm(np.asarray(jb.palm(cfg.model, ev[2])) - target))
    assert d == pytest.approx(r, abs=1e-9)  # the state at the event is on the radius
    sampled = float(np.asarray(experiment_trajectory(cfg).t)[ev[0]])
    assert abs(sampled - fine[1]) > 1e-5  # what a sample would have said


def test_a_pass_through_the_disc_between_samples_is_a_grasp():
    """A target placed so that the palm crosses its disc within one 5 ms step, both samples
    outside: the grasp is found there (inside that step, on the radius), at the entry of
    the same step re-run at dt/64 to 1e-6 s."""
    cfg = THREE
    ctl = experiment_control(cfg)
    tr = experiment_trajectory(cfg)
    t, q, qd = np.asarray(tr.t), tr.q, tr.qd
    j = int(np.argmax(np.linalg.norm(np.diff(np.asarray(
        jb.sim.per_sample(jb.palm, M, q)), axis=0), axis=1))) + 1  # the fastest step: j-1 -> j
    fine = jb.simulate(M, q[j - 1], qd[j - 1], solver=jb.RK4(cfg.dt / 64), n_steps=64,
                       controller=ctl.controller, params=ctl.params, hold=ctl.hold,
                       t0=float(t[j - 1]))
    path = jb.sim.per_sample(jb.palm, M, fine.q)
    r = float(cfg.scene.grasp_radius)
    chord = float(np.linalg.norm(path[-1] - path[0]))
    tangent = (path[33] - path[31]) / np.linalg.norm(path[33] - path[31])
    normal = np.array([-tangent[1], tangent[0]])
    target = path[32] + normal * np.sqrt(r ** 2 - (0.3 * chord) ** 2)
    assert palm_distances(M, tr, target).min() > r  # no sample inside
    df = np.linalg.norm(path - target, axis=1) - r
    assert df.min() < 0  # but the palm's path between samples j-1 and j is
    ev = first_crossing(M, tr, target, r, t_from=cfg.release, **ctl._asdict())
    assert ev is not None and ev[0] == j and t[j - 1] < ev[1] < t[j]
    d = float(np.linalg.norm(np.asarray(jb.palm(M, ev[2])) - target))
    assert d == pytest.approx(r, abs=1e-9)
    i = int(np.argmax(df < 0))
    tf = np.asarray(fine.t)
    t_ref = tf[i - 1] + (tf[i] - tf[i - 1]) * df[i - 1] / (df[i - 1] - df[i])
    assert abs(ev[1] - t_ref) < 1e-6, (ev[1], t_ref)


@pytest.mark.parametrize("cfg", [THREE], ids=["free_swing_three_link"])
def test_closest_approach_is_a_true_minimum(cfg):
    """The free swing's miss: the located closest approach agrees with dt/8's within 1e-5 m
    and 1e-5 s, and is below every sample's distance."""
    tr = experiment_trajectory(cfg)
    target = np.asarray(cfg.scene.target_bar)
    t_c, d_c, _ = closest_approach(cfg.model, tr, target)
    t_f, d_f, _ = closest_approach(cfg.model, experiment_trajectory(cfg, refine=8), target)
    assert abs(d_c - d_f) < 1e-5 and abs(t_c - t_f) < 1e-5, (d_c, d_f, t_c, t_f)
    assert d_c <= palm_distances(cfg.model, tr, target).min()


def test_per_sample_is_the_plain_vmap_at_any_length():
    """``sim.per_sample`` (rows padded to a bucket, one program per bucket) gives what a
    plain vmap gives, at lengths below, on and above a bucket's edge."""
    rng = np.random.default_rng(3)
    for T in (1, 7, jb.sim.SAMPLE_BUCKET, jb.sim.SAMPLE_BUCKET + 1):
        q = jnp.asarray(rng.normal(size=(T, M.n)))
        got = jb.sim.per_sample(jb.palm, M, q)
        assert got.shape == (T, 2)
        np.testing.assert_allclose(got, np.asarray(jax.vmap(lambda a: jb.palm(M, a))(q)),
                                   rtol=0, atol=1e-13)

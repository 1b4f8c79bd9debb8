"""The error-controlled integrator (diffrax Dopri8 behind ``simulate(solver=Adaptive(...))``)
and the work-energy residual every run reports (``experiments._accuracy``). float64."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.experiments import load_free_swing
from jaxbrach.experiments._accuracy import (
    ENERGY_TOLERANCE,
    TABLE_HEAD,
    accuracy_warning,
    half_step_cell,
    half_step_check,
    work_energy_residual,
)

NINE = load_free_swing("configs/experiments/free_swing_nine_link.toml")
THREE = load_free_swing("configs/experiments/free_swing_three_link.toml")


def random_poses(model, k, seed):
    """``k`` poses uniform within the joint ranges (the holding link within +-pi)."""
    lo, hi = np.asarray(model.angle_lower), np.asarray(model.angle_upper)
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    return np.random.default_rng(seed).uniform(lo, hi, size=(k, model.n))


def drift(model, traj):
    """max_t |E(t) - E(0) - W(t)| / max_t E_K, computed here from the energies."""
    ke, pe = jax.vmap(lambda q, qd: jb.energy(model, q, qd))(traj.q, traj.qd)
    e = np.asarray(ke + pe)
    return float(np.max(np.abs(e - e[0] - np.asarray(traj.work))) / np.max(np.asarray(ke)))


@pytest.mark.slow  # the adaptive limits and residual checks stay in the default suite
def test_adaptive_free_swing_drift_below_1e9_from_random_poses():
    """The issue's goal: float64 energy drift below 1e-9 of the peak kinetic energy from
    a random pose, where RK4 at the default step drifts above 1e-9 (so the check can
    fail). One 3-link pose here (the 9-link's Dopri8 program alone took ~17 s to
    compile); the slow test below takes six poses of each model over 1.2 s."""
    m = THREE.model
    for q0 in random_poses(m, 1, seed=12):
        tr = jb.simulate(m, q0, duration=0.4, solver=jb.Adaptive(1e-11)).check()
        assert np.asarray(tr.t).shape == (161,)  # the RK4 sample grid
        ad = drift(m, tr)
        rk = drift(m, jb.simulate(m, q0, duration=0.4).check())
        assert ad < 1e-9 < rk, (rk, ad)
        assert rk > 10 * ad, (rk, ad)


@pytest.mark.slow
def test_adaptive_drift_over_a_whole_swing_both_models():
    """The same over 1.2 s (a whole free swing), six poses of each model."""
    for name in ("nine_link", "three_link"):
        m = jb.load_model(name)
        for q0 in random_poses(m, 6, seed=3):
            tr = jb.simulate(m, q0, duration=1.2, solver=jb.Adaptive(1e-11)).check()
            assert drift(m, tr) < 1e-9


@pytest.mark.slow  # moved out of the default suite (< 3 min): ~13 s
def test_adaptive_agrees_with_rk4_at_a_small_step_with_torques_and_hold():
    """With torques and the holding-bar force released mid-run (a discontinuity the
    adaptive solver steps onto exactly, RK4 splits its step there), both integrators reach
    the same state: RK4 at 0.25 ms is accurate to ~1e-8 here. (The 3-link model: its
    programs compile in a fraction of the 9-link's time.)"""
    m = THREE.model
    amp = jnp.asarray([0.0, 6.0, 4.0])

    def controller(t, q, qd, params):
        return params * jnp.sin(7.0 * t + jnp.arange(m.n)) - 0.3 * qd

    hold = jb.HoldingBar(bar=THREE.scene.rear_bar, kp=jnp.array([800.0, 800.0]),
                         kd=jnp.array([20.0, 20.0]), release=jnp.asarray(0.1))
    kw = dict(duration=0.2, controller=controller, params=amp, hold=hold)
    ad = jb.simulate(m, THREE.q0, solver=jb.Adaptive(1e-11, dt=0.00025), **kw).check()
    rk = jb.simulate(m, THREE.q0, solver=jb.RK4(0.00025), **kw).check()
    np.testing.assert_allclose(np.asarray(ad.t), np.asarray(rk.t), rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.asarray(ad.q), np.asarray(rk.q), rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(ad.work), np.asarray(rk.work), rtol=0, atol=1e-5)
    assert float(jnp.max(jnp.abs(ad.work))) > 0.2  # the torques and the force did work
    assert drift(m, ad) < 1e-9


@pytest.mark.slow  # its own compilation (max_steps is static)
def test_adaptive_reports_a_failure_like_rk4():
    """A solve that cannot go on (max_steps too small here) keeps its samples up to the
    failure, freezes the state after it and reports the time, instead of raising."""
    from jaxbrach.sim._adaptive import simulate_adaptive

    m = NINE.model
    q0 = jnp.asarray(NINE.q0)
    tr = simulate_adaptive(m, q0, jnp.zeros_like(q0), jb.Adaptive(1e-11, max_steps=20),
                           n_steps=100)
    assert 0 < float(tr.failed_at) < 0.25 and not bool(tr.ok)
    assert np.all(np.isfinite(np.asarray(tr.q)))
    with pytest.raises(jb.SimulationError, match="non-finite|t ="):
        tr.check()


def test_solver_arguments_are_checked():
    """One solver argument, an object: strings, stray options and options a solver cannot
    honour are refused by name."""
    m = NINE.model
    with pytest.raises(ValueError, match="solver: expected a solver object"):
        jb.simulate(m, NINE.q0, n_steps=5, solver="adaptive")
    with pytest.raises(TypeError, match="rtol"):
        jb.simulate(m, NINE.q0, n_steps=5, rtol=1e-6)
    with pytest.raises(TypeError, match="dt"):
        jb.simulate(m, NINE.q0, n_steps=5, dt=0.001)
    with pytest.raises(ValueError, match="Adaptive.rtol"):
        jb.Adaptive(-1.0)
    with pytest.raises(ValueError, match="Adaptive.method"):
        jb.Adaptive(1e-9, method="euler")
    with pytest.raises(ValueError, match="RK4.dt"):
        jb.RK4(0.0)
    with pytest.raises(ValueError, match="remat: not available with the adaptive"):
        jb.simulate(m, NINE.q0, n_steps=5, solver=jb.Adaptive(1e-9), remat=True)
    with pytest.raises(ValueError, match="chunks: not available with the adaptive"):
        jb.simulate(m, NINE.q0, n_steps=4, solver=jb.Adaptive(1e-9), chunks=2)
    from jaxbrach.control._tailored import tailored_controller
    with pytest.raises(ValueError, match="switched controller"):
        jb.simulate(m, NINE.q0, n_steps=4, solver=jb.Adaptive(1e-9),
                    controller=tailored_controller, params=None)


def test_reported_residual_flags_a_coarse_step():
    """The residual every run reports is the same number as the test's own drift, and
    a whipping random-pose swing at the default step exceeds the tolerance and warns
    (measured 3.7e-2), the shipped free swing does not."""
    m = NINE.model
    q0 = random_poses(m, 1, seed=12)[0]
    coarse = jb.simulate(m, q0, duration=0.4)
    acc = work_energy_residual(m, coarse)
    assert acc["relative_to_peak_kinetic"] == pytest.approx(drift(m, coarse), rel=1e-9)
    assert not acc["within_tolerance"] and acc["tolerance"] == ENERGY_TOLERANCE
    assert "WARNING" in accuracy_warning(acc)
    fine = work_energy_residual(m, jb.simulate(m, NINE.q0, duration=0.4))
    assert fine["within_tolerance"] and accuracy_warning(fine) is None


def test_half_step_check_says_when_the_grasp_flips():
    a = {"grasped": True, "closest_approach_m": 0.01, "peak_kinetic_J": 20.0,
         "com_upswing_max_m": -0.5}
    same = half_step_check(a, {**a, "closest_approach_m": 0.011})
    assert same["grasp_kept"] and same["closest_approach_change_m"] == pytest.approx(0.001)
    flipped = half_step_check(a, {**a, "grasped": False})
    assert not flipped["grasp_kept"]
    assert half_step_cell(same).startswith("grasp kept; Δ 0.001 m, 0 J, 0 m")
    assert half_step_cell(flipped).startswith("**grasp lost**")
    assert "|" not in half_step_cell(flipped) + "".join(TABLE_HEAD)  # markdown table cells


@pytest.mark.slow  # ~15 s: the run directory's plots (the free-swing CLI test is default)
def test_run_directory_stops_at_the_grasp_and_reports_its_accuracy(tmp_path):
    """write_run (every command's run directory): with the target bar where the palm
    passes at 0.6 s, trajectory.npz ends at the grasp and says so, the summary carries
    the integration error and the half-step check, and plots are written."""
    import dataclasses
    import json

    import equinox as eqx

    from jaxbrach.experiments import experiment_trajectory, half_step_trajectory
    from jaxbrach.runs import AFTER_GRASP, write_run

    cfg = load_free_swing("configs/experiments/free_swing_three_link.toml")
    traj = experiment_trajectory(cfg)
    i = 120  # t = 0.6 s at dt 5 ms
    target = jb.palm(cfg.model, traj.q[i])
    cfg = dataclasses.replace(cfg, scene=eqx.tree_at(lambda s: s.target_bar, cfg.scene, target))
    s = write_run(tmp_path, cfg, traj, title="t", half_step=half_step_trajectory(cfg))
    assert s["grasped"] and s["grasp_time_s"] <= 0.6 + 1e-12
    assert s["n_steps"] == 200 and s["after_grasp"] == AFTER_GRASP
    with np.load(tmp_path / "trajectory.npz") as z:
        assert z["t"][-1] == pytest.approx(s["grasp_time_s"]) and z["q"].shape[0] <= i + 1
        assert str(z["after_grasp"]) == AFTER_GRASP

    acc = s["integration"]
    assert acc["within_tolerance"] and 0 < acc["relative_to_peak_kinetic"] < 1e-3
    chk = s["half_step_check"]
    assert chk["dt_s"] == 0.0025 and chk["grasp_kept"]
    assert json.loads((tmp_path / "summary.json").read_text())["integration"] == acc
    assert (tmp_path / "energy_distance.png").stat().st_size > 0


@pytest.mark.slow  # ~20 s: a whole tailored run under the adaptive solver
def test_run_directory_grasp_sample_carries_its_own_energies(tmp_path):
    """A controlled run's grasp is located between samples and its state appended to the
    series: each series gets its own value there (they were once appended in jit's sorted
    key order, so E_k showed E_p and the COM height E_k at the grasp)."""
    from jaxbrach.experiments import experiment_control, experiment_trajectory, load_experiment
    from jaxbrach.runs import write_run

    cfg = load_experiment("configs/experiments/tailored_three_link.toml")
    traj = experiment_trajectory(cfg)
    s = write_run(tmp_path, cfg, traj, title="t", control=experiment_control(cfg))
    assert s["grasped"]
    with np.load(tmp_path / "trajectory.npz") as z:
        assert z["t"][-1] == pytest.approx(s["grasp_time_s"])
        ke, pe = jb.energy(cfg.model, z["q"][-1], z["qd"][-1])
        assert z["kinetic_J"][-1] == pytest.approx(float(ke), rel=1e-12)
        assert z["potential_J"][-1] == pytest.approx(float(pe), rel=1e-12)
        assert z["com_height_m"][-1] == pytest.approx(
            float(jb.com_height(cfg.model, z["q"][-1])), rel=1e-12)
        for key in ("kinetic_J", "potential_J", "com_height_m"):  # continuous into it
            step = np.abs(np.diff(z[key]))
            assert step[-1] <= 2 * step[:-1].max(), key

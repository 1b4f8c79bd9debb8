"""The shipped free swings reproduce the figures of thesis §8.1 (fitted by ``jaxbrach calibrate``).

The thesis numbers are written out here from the thesis text (§8.1, Table 8.1), not taken
from jaxbrach or from the calibration, and compared within the calibration tolerances: 5 % on
energies, 0.02 m on heights and distances, 0.03 s on times. The thesis's potential
energies are COM heights in m above the holding bar (its E_P), its kinetic energies J.
"""

import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.experiments import load_free_swing, swing_features

ROOT = Path(__file__).resolve().parents[1]

THESIS = {
    # 9-link: start -0.49; lowest -0.80 at 0.52 s with the peak 19.60 J; nearest the target
    # 0.26 m at 0.925 s; highest after release -0.63 at 0.995 s; no grasp.
    "nine_link": {"com_start_m": -0.49, "com_min_m": -0.80, "com_min_time_s": 0.52,
                  "peak_kinetic_J": 19.6, "peak_kinetic_time_s": 0.52,
                  "closest_approach_m": 0.26, "closest_approach_time_s": 0.925,
                  "com_upswing_max_m": -0.63, "com_upswing_max_time_s": 0.995},
    # 3-link: start -0.78; highest during the swing -0.89; peak kinetic energy 24.7 J.
    "three_link": {"com_start_m": -0.78, "com_upswing_max_m": -0.89, "peak_kinetic_J": 24.7},
}
MASS_BAND = (5.5, 7.5)  # kg, lar gibbon


def tolerance(key, value):
    if key.endswith("_J"):
        return 0.05 * abs(value)
    if key.endswith("_time_s"):
        return 0.03
    return 0.02


def _run(name, dt_factor=1.0):
    cfg = load_free_swing(ROOT / "configs" / "experiments" / f"free_swing_{name}.toml")
    traj = jb.simulate(cfg.model, cfg.q0, cfg.qd0, solver=jb.RK4(cfg.dt * dt_factor),
                       duration=cfg.duration,
                       hold=cfg.hold()).check()
    feats = {k: float(v) for k, v in
             swing_features(cfg.model, cfg.scene, traj, cfg.release).items()}
    return cfg, feats


_CACHE = {}


def run(name, dt_factor=1.0):
    key = (name, dt_factor)
    if key not in _CACHE:
        _CACHE[key] = _run(name, dt_factor)
    return _CACHE[key]


# The one figure the shipped (anatomically moving) 9-link cannot reach: after a start at
# -0.49 m the thesis's COM only comes back to -0.63 m, i.e. about half of the peak kinetic
# energy is still in the links' relative motion when the COM tops out. A torque-free chain
# without joint stops does that only by spinning its shanks through the thighs (the fit
# without the joint-range guard matches it that way); the shipped swing keeps the joints
# in range and rises back like a pendulum. See results/calibration.md, "Notes".
KNOWN_MISS = {("nine_link", "com_upswing_max_m"):
              "a passive 9-link with joints in range rises back higher than the thesis's "
              "-0.63 m (results/calibration.md, Notes)"}


def _cases(slow=()):
    """Every (model, figure); those of the models in ``slow`` marked slow."""
    out = []
    for name, figs in THESIS.items():
        for key in figs:
            marks = ([pytest.mark.xfail(strict=True, reason=KNOWN_MISS[(name, key)])]
                     if (name, key) in KNOWN_MISS else [])
            if name in slow:
                marks.append(pytest.mark.slow)
            out.append(pytest.param(name, key, marks=marks, id=f"{name}-{key}"))
    return out


CASES = _cases()
# at dt/2 (a rollout and figures of their own per model, 5-8 s) with the slow tests
HALF_STEP_CASES = _cases(slow=tuple(THESIS))


@pytest.mark.parametrize("name,key", CASES)
def test_thesis_figure_reproduced(name, key):
    _, f = run(name)
    want = THESIS[name][key]
    assert abs(f[key] - want) <= tolerance(key, want), (
        f"{name} {key}: jaxbrach {f[key]:.4f}, thesis {want} +- {tolerance(key, want):.3g}")


@pytest.mark.parametrize("name,key", HALF_STEP_CASES)
def test_thesis_figure_holds_at_half_step(name, key):
    """Not an accident of the step: the same figures at dt/2."""
    _, f = run(name, 0.5)
    want = THESIS[name][key]
    assert abs(f[key] - want) <= tolerance(key, want), (name, key, f[key], want)


@pytest.mark.parametrize("name", THESIS)
def test_free_swing_does_not_grasp_and_stays_a_lar_gibbon(name):
    cfg, f = run(name)
    assert f["grasped"] == 0.0 and np.isnan(f["grasp_time_s"])
    assert f["closest_approach_m"] > 2 * float(cfg.scene.grasp_radius)
    assert MASS_BAND[0] < f["total_mass_kg"] < MASS_BAND[1]
    assert np.isinf(f["failed_at_s"])


@pytest.mark.parametrize("name", THESIS)
def test_joints_stay_near_their_anatomical_ranges(name):
    """A plausible gibbon: no joint passes its angle_limits_deg by more than ~30 deg
    (the dynamics do not enforce them; the calibration keeps the swing inside)."""
    cfg, _ = run(name)
    q = np.asarray(jb.simulate(cfg.model, cfg.q0, cfg.qd0, solver=jb.RK4(cfg.dt),
                               duration=cfg.duration).q)[:, 1:]
    lo, hi = np.asarray(cfg.model.angle_lower)[1:], np.asarray(cfg.model.angle_upper)[1:]
    beyond = np.degrees(np.maximum(q - hi, 0.0).max(axis=0) + np.maximum(lo - q, 0.0).max(axis=0))
    assert beyond.max() <= 32.0, dict(zip(cfg.model.names[1:], beyond.round(1)))


@pytest.mark.parametrize("name", THESIS)
def test_starts_on_both_bars_at_rest(name):
    """The palm holds the rear bar at t = 0; all bars at the holding bar's height; at rest."""
    cfg, _ = run(name)
    palm = np.asarray(jb.palm(cfg.model, jnp.asarray(cfg.q0)))
    rear = np.asarray(cfg.scene.rear_bar)
    assert np.linalg.norm(palm - rear) < 1e-6
    assert rear[0] < 0 < float(cfg.scene.target_bar[0])
    assert rear[1] == 0.0 and float(cfg.scene.target_bar[1]) == 0.0
    assert np.all(cfg.qd0 == 0.0) and cfg.release == 0.0


@pytest.mark.slow
def test_calibrate_quick_smoke(tmp_path):
    """``jaxbrach calibrate --quick`` runs end to end and writes loadable files (~2 min)."""
    out = subprocess.run([sys.executable, "-m", "jaxbrach", "calibrate", "--quick",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    for name in THESIS:
        exp = tmp_path / "configs" / "experiments" / f"free_swing_{name}.toml"
        assert "generated by `jaxbrach calibrate`" in exp.read_text().lower()
        load_free_swing(exp)
    md = (tmp_path / "results" / "calibration.md").read_text()
    assert "jaxbrach calibrate --quick --out" in md

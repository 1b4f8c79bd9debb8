"""Sensors, phase detection on constructed states, and the free-swing CLI."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.cli import main
from jaxbrach.model import Scene
from jaxbrach.sim import Phase, holding_arm_angle, swing_phase

THREE = jb.load_model("three_link")


def scene(**kw):
    d = dict(target_bar=jnp.array([0.7, 0.0]), rear_bar=jnp.array([-0.7, 0.0]),
             grasp_radius=jnp.asarray(0.04), alert_radius=jnp.asarray(0.25),
             alert_angle=jnp.asarray(math.radians(45.0)))
    d.update(kw)
    return Scene(**d)


def test_swing_phases_from_com_side_and_velocity():
    cases = {((-0.1, -0.8), (0.5, 0.0)): Phase.SFD, ((-0.1, -0.8), (-0.5, 0.0)): Phase.SBU,
             ((0.1, -0.8), (0.5, 0.0)): Phase.SFU, ((0.1, -0.8), (-0.5, 0.0)): Phase.SBD}
    for (c, v), expected in cases.items():
        assert int(swing_phase(THREE, jnp.array(c), jnp.array(v))) == expected


def test_sensors_on_constructed_pose():
    L = np.asarray(THREE.length)
    q = jnp.radians(jnp.array([20.0, -20.0, 180.0]))  # trunk vertical, arm straight up
    s = jb.read_sensors(THREE, scene(), q, jnp.zeros(3))
    assert abs(float(s["trunk_orientation"])) < 1e-12
    assert abs(float(holding_arm_angle(THREE, q)) - math.radians(20.0)) < 1e-12
    shoulder = L[0] * np.array([math.sin(math.radians(20)), -math.cos(math.radians(20))])
    np.testing.assert_allclose(s["palm"], shoulder + [0.0, L[2]], atol=1e-12)
    np.testing.assert_allclose(s["palm_distance"], np.linalg.norm(shoulder + [0, L[2]] - [0.7, 0]))
    np.testing.assert_allclose(s["com_velocity"], 0.0)


def test_phase_sequence_hld_swing_grp_grasped():
    """A hand-made trajectory: hold, swing forward down then up, enter GRP by the alert
    angle, then reach the target."""
    L = np.asarray(THREE.length)
    t = jnp.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    ra = np.radians([-30.0, -30.0, -10.0, 10.0, 50.0, 50.0])
    # last sample: the arm points from the shoulder exactly at the target bar
    sh = L[0] * np.array([np.sin(ra[-1]), -np.cos(ra[-1])])
    target = sh + L[2] * np.array([np.sin(2.5), -np.cos(2.5)])
    la_last = 2.5 - ra[-1]
    q = jnp.array([[a, -a, 2.0] for a in ra[:-1]] + [[ra[-1], 0.0, la_last]])
    qd = jnp.array([[0.0, 0, 0], [0.0, 0, 0], [2.0, -2.0, 0], [2.0, -2.0, 0], [2.0, -2, 0],
                    [0.0, 0, 0]])
    sc = scene(target_bar=jnp.asarray(target))
    ph = [int(p) for p in jb.phase_sequence(THREE, sc, t, q, qd, release=0.15)]
    assert ph == [Phase.HLD, Phase.HLD, Phase.SFD, Phase.SFU, Phase.GRP, Phase.GRASPED]


@pytest.mark.slow  # moved out of the default suite (< 3 min): ~21 s
def test_free_swing_cli_writes_run_directory(tmp_path, capsys):
    # 200 steps, as the shipped 3-link free swing (1 s at 5 ms): its compiled rollout and
    # figures are reused (each new length compiles the rollout and ~80 small programs)
    cfg = tmp_path / "fs.toml"
    cfg.write_text("""
[experiment]
kind = "free_swing"
model = "three_link"
duration_s = 0.5
dtype = "float64"
[initial]
pose_deg = [-35.0, 35.0, -145.0]
[scene]
target_bar = [0.65, 0.0]
""")
    out = tmp_path / "run"
    assert main(["free-swing", str(cfg), "--out", str(out)]) == 0
    for f in ("trajectory.npz", "summary.json", "config.toml", "model.toml",
              "energy_distance.png", "strobe.png"):
        assert (out / f).stat().st_size > 0, f
    s = json.loads((out / "summary.json").read_text())
    assert s["grasped"] is False and s["units"]["energy"] == "J"
    assert s["com_min_m"] <= s["com_start_m"]
    data = np.load(out / "trajectory.npz")
    n = int(round(0.5 / jb.DEFAULT_DT)) + 1
    assert data["q"].shape == (n, 3) and data["phase"].shape == (n,)
    # its integration error and the half-step check (experiments._accuracy), printed too
    assert 0 < s["integration"]["relative_to_peak_kinetic"] < s["integration"]["tolerance"]
    assert s["half_step_check"]["grasp_kept"] and "warnings" not in s
    assert str(data["after_grasp"]).startswith("cut at the grasp")
    # the resolved config runs again and gives the same figures
    out2 = tmp_path / "run2"
    assert main(["free-swing", str(out / "config.toml"), "--out", str(out2)]) == 0
    s2 = json.loads((out2 / "summary.json").read_text())
    assert abs(s2["peak_kinetic_J"] - s["peak_kinetic_J"]) < 1e-9
    printed = capsys.readouterr().out
    assert "peak kinetic energy [J]" in printed and "integration error" in printed
    assert "at dt/2" in printed


def test_cli_user_error_is_one_line_not_traceback(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[experiment]\nkind = "free_swing"\nmodel = "three_link"\n'
                   'dt_s = "fast"\n[initial]\npose_deg = [0.0, 0.0, 0.0]\n[scene]\n'
                   'target_bar = [0.6, 0.0]\n')
    assert main(["free-swing", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert f"{cfg}: experiment.dt_s: expected a finite number" in err
    assert "Traceback" not in err
    assert main(["free-swing", "no_such_model"]) == 2


def test_float32_experiment_loads_as_float32_without_touching_global_config(tmp_path):
    import jax

    from jaxbrach.experiments import load_experiment

    cfg = tmp_path / "f32.toml"
    cfg.write_text('[experiment]\nkind = "free_swing"\nmodel = "three_link"\ndtype = "float32"\n'
                   '[initial]\npose_deg = [-35.0, 35.0, -145.0]\n'
                   '[scene]\ntarget_bar = [0.6, 0.0]\n')
    c = load_experiment(cfg)
    assert jax.config.jax_enable_x64  # the session's float64 is left alone
    assert c.model.mass.dtype == jnp.float32 and c.scene.target_bar.dtype == jnp.float32
    tr = jb.simulate(c.model, c.q0, duration=0.1)
    assert tr.q.dtype == jnp.float32

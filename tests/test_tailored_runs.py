"""The shipped tailored experiments (thesis §8.2), checked by simulation: each grasps the
target (closest approach below the grasp radius) and raises the highest COM after the
lowest point above the free swing's of the same model (the tailored control pumps energy).

The 9-link run is in the default suite; the 3-link run, the 9-link holding-arm variant and
the `jaxbrach tailored` run directory are slow tests (each compiles its own tailored
rollout, 5-25 s; .ci/run runs them after the default suite).
"""

import json
from pathlib import Path

import pytest

from jaxbrach.cli import main
from jaxbrach.experiments import experiment_trajectory, load_experiment, swing_features

EXP = Path(__file__).resolve().parents[1] / "configs" / "experiments"


def features(name):
    cfg = load_experiment(EXP / f"{name}.toml")
    traj = experiment_trajectory(cfg).check()
    return cfg, {k: float(v) for k, v in
                 swing_features(cfg.model, cfg.scene, traj, cfg.release).items()}


@pytest.mark.parametrize("name,free", [
    # slow: the default suite keeps the located 3-link grasp (tests/test_events.py)
    pytest.param("tailored_three_link", "free_swing_three_link", marks=pytest.mark.slow),
    pytest.param("tailored_nine_link", "free_swing_nine_link", marks=pytest.mark.slow),
    pytest.param("tailored_nine_link_hold_arm", "free_swing_nine_link", marks=pytest.mark.slow),
])
def test_tailored_grasps_and_pumps_energy(name, free):
    cfg, f = features(name)
    _, g = features(free)
    radius = float(cfg.scene.grasp_radius)
    assert f["closest_approach_m"] < radius, f
    assert f["grasped"] == 1.0
    assert abs(f["trunk_at_closest_deg"]) < 15.0  # trunk near vertical at the grasp
    assert f["com_upswing_max_m"] > g["com_upswing_max_m"]
    assert g["grasped"] == 0.0  # and the free swing from the same start does not grasp


def test_cli_tailored_refuses_other_configs(tmp_path, capsys):
    """`jaxbrach tailored` on a free-swing config or an unknown name: one line, exit 2."""
    free = EXP / "free_swing_three_link.toml"
    assert main(["tailored", str(free), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert f"{free}: experiment.kind" in err and err.count("\n") == 1
    assert main(["tailored", "no_such_model", "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "no_such_model" in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


@pytest.mark.slow  # ~10 s: the 3-link tailored rollout and the run directory's plots
def test_cli_tailored_writes_run_directory(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["tailored", "three_link", "--out", str(out)]) == 0
    for f in ("trajectory.npz", "summary.json", "config.toml", "model.toml", "controller.toml",
              "energy_distance.png", "strobe.png"):
        assert (out / f).stat().st_size > 0, f
    s = json.loads((out / "summary.json").read_text())
    # located: a grasp's closest approach is the grasp radius itself
    assert s["grasped"] is True and s["closest_approach_m"] == pytest.approx(0.04, abs=1e-12)
    assert s["events"] == "located"
    assert "grasped: True" in capsys.readouterr().out

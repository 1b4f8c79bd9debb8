"""The shipped tailored experiments (thesis §8.2), checked by simulation: each grasps the
target (closest approach below the grasp radius) and raises the highest COM after the
lowest point above the free swing's of the same model (the tailored control pumps energy).
"""

from pathlib import Path

import pytest

from jaxbrach.experiments import experiment_trajectory, load_experiment, swing_features

EXP = Path(__file__).resolve().parents[1] / "configs" / "experiments"


def features(name):
    cfg = load_experiment(EXP / f"{name}.toml")
    traj = experiment_trajectory(cfg).check()
    return cfg, {k: float(v) for k, v in
                 swing_features(cfg.model, cfg.scene, traj, cfg.release).items()}


@pytest.mark.parametrize("name,free", [
    ("tailored_three_link", "free_swing_three_link"),
    ("tailored_nine_link", "free_swing_nine_link"),
    ("tailored_nine_link_hold_arm", "free_swing_nine_link"),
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

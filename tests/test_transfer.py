"""Control-point transfer (thesis §7.1): the 9-link tailored run's torques, fitted by least
squares onto 12 B-spline control points per joint (the searches' parametrisation) and
played open loop, reproduce the run's outcome: a grasp, with the closest approach within
TOL of the source's (results/transfer.md reports the trajectory error, which is not small:
open-loop replay has no feedback)."""

from pathlib import Path

import numpy as np

import jaxbrach as jb
from jaxbrach.control import fit_control_points, open_loop
from jaxbrach.experiments import experiment_trajectory, load_experiment, swing_features

EXP = Path(__file__).resolve().parents[1] / "configs" / "experiments"
TOL = 0.015  # m


def test_transferred_points_reproduce_the_grasp():
    cfg = load_experiment(EXP / "tailored_nine_link.toml")
    m = cfg.model
    src = experiment_trajectory(cfg).check()
    f = swing_features(m, cfg.scene, src, cfg.release)
    assert bool(f["grasped"])
    t_end = float(f["grasp_time_s"])
    joints = [j for j in range(m.n) if m.actuated[j]]
    cp = fit_control_points(src.t, src.tau[:, joints], 12, (0.0, t_end), joints, m.name)
    k_end = int(round(t_end / cfg.dt))
    rep = jb.simulate(m, cfg.q0, cfg.qd0, dt=cfg.dt, n_steps=k_end, controller=open_loop,
                      params=cp).check()
    fr = swing_features(m, cfg.scene, rep, 0.0)
    assert bool(fr["grasped"])
    assert abs(float(fr["closest_approach_m"]) - float(f["closest_approach_m"])) < TOL
    # the fit itself: a least-squares fit beats the best constant per joint
    tau = np.asarray(src.tau[: k_end + 1])[:, joints]
    fit = np.asarray([np.asarray(jb.control.curve_torque(cp, m.n, t))[joints]
                      for t in np.asarray(src.t[: k_end + 1])])
    assert np.sum((fit - tau) ** 2) < np.sum((tau - tau.mean(0)) ** 2)

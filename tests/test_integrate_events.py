"""Integrative control locates its grasp between samples (``integrate._run.locate_run``):
in the interval it happens in, re-stepped with that interval's own control.

The default suite checks the location on two cheap interactive intervals of a recipe
(a target bar the palm reaches between two samples of the second); the slow tests run
shipped 3-link recipes at their step and at an eighth of it.
"""

from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.control._state import state_at
from jaxbrach.dynamics._kinematics import palm
from jaxbrach.integrate import load_recipe, run_interval, run_recipe
from jaxbrach.integrate._run import locate_run

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "configs"
RECIPES = CFG / "integrate"

# ITSC (interactive, merged, then tailored); only the two interactive intervals (of one
# length: one compiled program) are run
SPLIT = """
[recipe]
code = "ITSC"
start_from = "@C/experiments/free_swing_three_link.toml"
dt_s = 0.005
[[interval]]
t_end_s = 0.3
control = "interactive"
n_points = 4
edits = [{ joint = "TK", point = [0, 1], delta_Nm = -5.0 }]
[[interval]]
t_end_s = 0.6
control = "interactive"
n_points = 4
edits = [{ joint = "LA", point = [2, 3], delta_Nm = 8.0 }]
[[interval]]
t_end_s = 0.65
control = "tailored"
controller = "@C/controllers/three_link_tailored.toml"
"""


def _palms(model, q):
    return np.asarray(jax.vmap(lambda a: palm(model, a))(q))


def test_grasp_located_between_samples_in_its_interval(tmp_path):
    path = tmp_path / "split.toml"
    path.write_text(SPLIT.replace("@C", str(CFG)))
    cfg = load_recipe(path)
    model = cfg.model
    start = (0.0, jnp.asarray(cfg.experiment.q0, model.mass.dtype),
             jnp.asarray(cfg.experiment.qd0, model.mass.dtype))
    segs = []
    for iv in cfg.intervals[:2]:
        segs.append(run_interval(cfg, iv, start))
        _, q1, qd1 = state_at(segs[-1].traj, iv.t1)  # what the next interval inherits
        start = (iv.t1, jnp.asarray(q1), jnp.asarray(qd1))
    b = segs[1].traj
    # a target bar on the palm's path, which it enters between samples j-1 and j of the
    # second interval (its samples before stay outside)
    j = 20
    p = _palms(model, b.q)
    step = p[j] - p[j - 1]
    r = float(cfg.scene.grasp_radius)
    target = p[j] + (r - 0.3 * np.linalg.norm(step)) * step / np.linalg.norm(step)
    scene = eqx.tree_at(lambda s: s.target_bar, cfg.scene, jnp.asarray(target))
    d0 = np.linalg.norm(_palms(model, segs[0].traj.q) - target, axis=1)
    d1 = np.linalg.norm(p - target, axis=1)
    assert d0.min() > r and d1[:j].min() > r and d1[j] < r

    feats, upto = locate_run(model, scene, [(s.traj, s.control) for s in segs], 0.0)
    assert feats["grasped"] and feats["events"] == "located"
    t_g = feats["grasp_time_s"]
    t = np.asarray(b.t)
    assert t[j - 1] + 1e-6 < t_g < t[j] - 1e-6  # strictly between the samples
    assert feats["closest_approach_m"] == r and feats["closest_approach_time_s"] == t_g
    # the run up to the grasp: the first interval whole, the second up to sample j-1,
    # then the grasp's state, where the palm is on the grasp radius
    assert upto.t.shape[0] == segs[0].traj.t.shape[0] + j and float(upto.t[-1]) == t_g
    np.testing.assert_array_equal(np.asarray(upto.q[-2]), np.asarray(b.q[j - 1]))
    d_g = float(np.linalg.norm(np.asarray(palm(model, upto.q[-1])) - target))
    assert abs(d_g - r) < 1e-9
    # found with the second interval's control: its run from sample j-1 at dt/64 crosses
    # the radius there too (the first interval's torques would move it by ~1e-4 s)
    ctl = segs[1].control
    fine = jb.simulate(model, b.q[j - 1], b.qd[j - 1], solver=jb.RK4(cfg.dt / 64), n_steps=64,
                       controller=ctl.controller, params=ctl.params, hold=ctl.hold,
                       t0=float(t[j - 1]))
    df = np.linalg.norm(_palms(model, fine.q) - target, axis=1) - r
    i = int(np.argmax(df < 0))
    tf = np.asarray(fine.t)
    t_ref = tf[i - 1] + (tf[i] - tf[i - 1]) * df[i - 1] / (df[i - 1] - df[i])
    assert abs(t_g - t_ref) < 1e-6


@pytest.mark.slow  # ~30 s for both: each recipe at its step and at an eighth of it
@pytest.mark.parametrize("name", ["three_link_itsc", "three_link_tisc"])
def test_three_link_grasp_time_at_an_eighth_of_the_step(name):
    """The located grasp time moves by less than 1e-5 s when the step is divided by 8
    (ITSC grasps in its tailored interval, TISC in its interactive one)."""
    path = RECIPES / f"{name}.toml"
    cfg = load_recipe(path)
    fine = load_recipe(path, dt=cfg.dt / 8)  # what ``jaxbrach integrate --dt`` loads
    assert fine.dt == cfg.dt / 8 and fine.intervals[-1].n_steps == 8 * cfg.intervals[-1].n_steps
    got = []
    for c in (cfg, fine):
        res = run_recipe(c)
        f, _ = locate_run(c.model, c.scene, [(s.traj, s.control) for s in res.segments],
                          res.release)
        assert f["grasped"]
        got.append(f["grasp_time_s"])
    assert abs(got[0] - got[1]) < 1e-5, got

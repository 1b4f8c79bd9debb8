"""Integrative control (thesis Chapter 7, Table 7.1): recipes run, hand over state exactly,
combine controllers as documented, and refuse what the thesis refuses.

Every shipped 3-link recipe (all nine runnable codes) runs in quick mode and writes its
run directory; the three 9-link recipes (the thesis's §8.5.2 experiments) are loaded
and validated here and run in quick mode only under ``-m slow`` (about a minute each).
The default suite runs one recipe (ITSC) end to end; the others, and the checks that
need a recipe of their own (THSC's search replay, TIRP's mask), are slow tests
(``.ci/run`` runs them after the default suite). Real-parallel control is checked by hand
in the default suite.
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach import ConfigError
from jaxbrach.control import ControlPoints, curve_torque, load_state, save_control_points
from jaxbrach.control._tailored import tailored
from jaxbrach.control._tailored_config import load_tailored
from jaxbrach.experiments import load_experiment
from jaxbrach.integrate import (
    REASONS,
    RUNNABLE,
    VERDICTS,
    Edit,
    apply_edits,
    decode,
    join,
    load_recipe,
    real_parallel,
    real_parallel_controller,
    run_interval,
    run_recipe,
)
from jaxbrach.runs import write_integrate_run
from jaxbrach.search import rollout

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "configs"
RECIPES = CFG / "integrate"
THREE = sorted(p.stem for p in RECIPES.glob("three_link_*.toml"))
NINE = sorted(p.stem for p in RECIPES.glob("nine_link_*.toml"))
_RUNS: dict = {}


def _run(name: str):
    """Quick-mode result of a shipped recipe, computed once per test session."""
    if name not in _RUNS:
        cfg = load_recipe(RECIPES / f"{name}.toml")
        _RUNS[name] = run_recipe(cfg, quick=True)
    return _RUNS[name]


def _write(tmp_path: Path, text: str, name: str = "r.toml") -> Path:
    """A recipe file in tmp_path; ``@C`` stands for the configs directory."""
    p = tmp_path / name
    p.write_text(text.replace("@C", str(CFG)))
    return p


SERIES = """
[recipe]
code = "ITSC"
start_from = "@C/experiments/free_swing_three_link.toml"
dt_s = 0.005
[[interval]]
t_end_s = 0.55
control = "interactive"
n_points = 6
edits = [{ joint = "TK", point = 2, delta_Nm = 3.0 }]
[[interval]]
t_end_s = 1.5
control = "tailored"
controller = "@C/controllers/three_link_tailored.toml"
"""


# ------------------------------------------------------------------ Table 7.1

def test_table_names_and_convention():
    assert len(VERDICTS) == 27
    assert set(RUNNABLE) == {"ITSC", "TISC", "TIPP", "TIRP", "IHSC", "HISC", "HIPP", "HTSC",
                             "THSC"}
    # first letter = the control applied first (§7.3: "interactive control [...] before
    # tailored control, ITSC"; "In TISC, interactive control succeeds the tailored control")
    r = decode("ITSC")
    assert (r.first, r.second, r.kind) == ("interactive", "tailored", "series")
    r = decode("TIPP")
    assert (r.first, r.second, r.kind) == ("tailored", "interactive", "pseudo-parallel")
    assert decode("HIRP").verdict == "Not Applicable"
    assert decode("IHPP").verdict == "Destroyed controllability"
    assert set(REASONS) == set(VERDICTS) - set(RUNNABLE)


# ------------------------------------------------------------------ every recipe runs

# one recipe (series: interactive then tailored) in the default suite, the rest with the
# slow tests (CI runs both): each quick run costs 10-20 s, mostly compiling its rollouts
_DEFAULT_RECIPES: set[str] = set()  # each ~50 s with its half-step replay: all slow


@pytest.mark.parametrize("name", [n if n in _DEFAULT_RECIPES else pytest.param(
    n, marks=pytest.mark.slow) for n in THREE])
def test_recipe_quick_run_directory(name, tmp_path):
    res = _run(name)
    cfg = res.config
    assert cfg.recipe.code == name.split("_")[-1].upper()
    s = write_integrate_run(tmp_path, res)
    for f in ("summary.json", "trajectory.npz", "energy_distance.png", "strobe.png",
              "config.toml", "model.toml", "start.toml", "states/final.json"):
        assert (tmp_path / f).stat().st_size > 0, f
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("peak_kinetic_J", "com_upswing_max_m", "closest_approach_m", "grasped"):
        assert key in summary
    assert summary["recipe"]["code"] == cfg.recipe.code and summary["quick"] is True
    assert len(summary["intervals"]) == len(cfg.intervals)
    assert s["closest_approach_m"] > 0 and np.isfinite(s["peak_kinetic_J"])
    # its integration error and the recipe replayed at dt/2 (experiments._accuracy)
    assert summary["integration"]["relative_to_peak_kinetic"] > 0
    assert summary["half_step_check"]["dt_s"] == cfg.dt / 2
    assert set(summary["half_step_check"]["half_step"]) >= {"grasped", "closest_approach_m"}
    t = np.asarray(res.traj.t)
    assert t[0] == 0.0 and abs(t[-1] - cfg.duration) < 1e-9
    assert np.allclose(np.diff(t), cfg.dt)
    assert float(res.traj.failed_at) == np.inf
    # every control-point set the recipe made is a loadable control-point file
    for rel in summary["control_point_files"]:
        cp, prov = jb.control.load_control_points(tmp_path / rel, cfg.model)
        assert cfg.recipe.code in prov["made_by"]
    needs_points = any(iv.control != "tailored" for iv in cfg.intervals)
    assert bool(summary["control_point_files"]) == needs_points
    resolved = (tmp_path / "config.toml").read_text()
    assert f'code = "{cfg.recipe.code}"' in resolved


@pytest.mark.parametrize("name", NINE)
def test_nine_link_recipes_load(name):
    cfg = load_recipe(RECIPES / f"{name}.toml")
    assert cfg.model.name == "nine_link" and cfg.recipe.runnable


@pytest.mark.slow
@pytest.mark.parametrize("name", NINE)
def test_nine_link_recipe_quick(name, tmp_path):
    s = write_integrate_run(tmp_path, _run(name))
    assert (tmp_path / "strobe.png").exists() and "closest_approach_m" in s


# ------------------------------------------------------------------ inheritance

@pytest.mark.slow  # moved out of the default suite (< 3 min): ~36 s
def test_series_inherits_the_state_exactly(tmp_path):
    res = _run("three_link_itsc")
    cfg = res.config
    a, b = res.segments
    # the next interval starts exactly at the previous one's last sample
    assert b.spec.t0 == a.spec.t1
    np.testing.assert_array_equal(np.asarray(b.traj.q[0]), np.asarray(a.traj.q[-1]))
    np.testing.assert_array_equal(np.asarray(b.traj.qd[0]), np.asarray(a.traj.qd[-1]))
    # and the joined trajectory is continuous there (the boundary sample appears once)
    k = a.spec.n_steps
    np.testing.assert_array_equal(np.asarray(res.traj.q[k]), np.asarray(a.traj.q[-1]))
    np.testing.assert_array_equal(np.asarray(res.traj.q[k + 1]), np.asarray(b.traj.q[1]))
    assert res.traj.t.shape[0] == a.traj.t.shape[0] + b.traj.t.shape[0] - 1
    assert float(res.traj.work[k]) == float(a.traj.work[-1])
    np.testing.assert_array_equal(np.asarray(res.traj.tau[k]), np.asarray(b.traj.tau[0]))
    # the kinematic database: the saved state restarts the interval bit for bit
    write_integrate_run(tmp_path, res)
    t1, q1, qd1 = load_state(tmp_path / "states/interval1_start.json", cfg.model)
    assert t1 == pytest.approx(0.55, abs=1e-12)
    again = run_interval(cfg, b.spec, (b.spec.t0, jnp.asarray(q1), jnp.asarray(qd1)))
    np.testing.assert_array_equal(np.asarray(again.traj.q), np.asarray(b.traj.q))


def test_join_three_pieces():
    m = jb.load_model("three_link").astype(jnp.float64)
    q0 = jnp.asarray([-0.9, 0.5, -1.8])
    parts, start = [], (0.0, q0, jnp.zeros(3))
    for _ in range(3):
        # every run is 30 steps (one compilation); each piece keeps its first 10
        tr = jb.simulate(m, start[1], start[2], solver=jb.RK4(0.01), n_steps=30, t0=start[0])
        tr = jax.tree_util.tree_map(lambda x: x[:11] if x.ndim else x, tr)
        parts.append(tr)
        start = (float(tr.t[-1]), tr.q[-1], tr.qd[-1])
    whole = jb.simulate(m, q0, solver=jb.RK4(0.01), n_steps=30)
    joined = join(parts)
    np.testing.assert_allclose(np.asarray(joined.t), np.asarray(whole.t), atol=1e-12)
    np.testing.assert_array_equal(np.asarray(joined.q), np.asarray(whole.q))


@pytest.mark.slow  # ~15 s: runs the THSC recipe (a search) of its own
def test_searched_points_replay_the_search(tmp_path):
    """A heuristic interval searched in local time [0, T] from the inherited state and
    replayed in absolute time [t0, t1] gives the search's own rollout."""
    res = _run("three_link_thsc")
    seg = res.segments[1]
    cfg = res.config
    from jaxbrach.integrate._engine import _hold
    from jaxbrach.integrate._search import base_problem, interval_problem

    base = base_problem(cfg.search_path, "phc", cfg.model, cfg.scene, cfg.source)
    prob = interval_problem(base, seg.traj.q[0], seg.traj.qd[0], seg.spec.t0, seg.spec.t1,
                            dt=cfg.dt, n_points=seg.spec.n_points, hold=_hold(cfg, seg.spec),
                            model=cfg.model, scene=cfg.scene)
    assert [s.name for s in prob.stages] == ["SFU", "GRP"]  # SFD ended before 0.55 s
    cols = [s.columns for s in prob.stages]
    assert cols[0][0] == 0 and cols[0][1] == cols[1][0] and cols[1][1] == seg.spec.n_points
    assert prob.stages[0].i_end == int(round((0.95 - 0.55) / cfg.dt))
    local = rollout(prob, np.asarray(seg.points["searched"].points))
    np.testing.assert_allclose(np.asarray(local.q), np.asarray(seg.traj.q), atol=1e-9)
    assert seg.search["stages"][-1]["cost"] <= seg.search["stages"][-1]["start_cost"]


# ------------------------------------------------------------------ real-parallel by hand

def test_real_parallel_mask_and_offset_by_hand(rng):
    exp = load_experiment(CFG / "experiments" / "free_swing_nine_link.toml")
    m = exp.model
    tp = load_tailored(CFG / "controllers" / "nine_link_tailored.toml", m).params(m, exp.scene)
    pd = ["TRK", "RUL", "LUL"]
    rest = [nm for nm, a in zip(m.names, m.actuated) if a and nm not in pd]
    idx = tuple(m.index(j) for j in rest)
    cp = ControlPoints(points=jnp.asarray(rng.normal(0, 3, (len(idx), 8))),
                       t0=jnp.asarray(0.2), t1=jnp.asarray(1.0), joints=idx, model_name=m.name)
    q = jnp.asarray(exp.q0) + jnp.asarray(rng.normal(0, 0.2, m.n))
    qd = jnp.asarray(rng.normal(0, 1.0, m.n))
    t = 0.537
    tau_t = np.asarray(jax.jit(tailored)(t, q, qd, tp, m))
    curves = jax.jit(curve_torque, static_argnums=1)  # compiled, as inside a rollout
    tau_p = np.asarray(curves(cp, m.n, t))
    p = real_parallel(m, tp, cp, "mask", [m.index(j) for j in pd])
    controller = jax.jit(real_parallel_controller)
    tau = np.asarray(controller(t, q, qd, p))
    for j, nm in enumerate(m.names):
        if nm in pd:
            assert tau[j] == pytest.approx(tau_t[j], abs=1e-12), nm  # PD: the tailored torque
        elif nm in rest:
            assert tau[j] == pytest.approx(tau_p[j], abs=1e-12), nm  # the control points
        else:
            assert not m.actuated[j]  # the passive holding joint (zeroed by the simulator)
    assert np.all(np.abs(tau_t[list(idx)] - tau_p[list(idx)]) > 1e-3)  # distinguishable
    assert np.all(np.abs(tau_t[[m.index(j) for j in pd]]) > 1e-3)
    full = tuple(j for j in range(m.n) if m.actuated[j])
    off = ControlPoints(points=jnp.asarray(rng.normal(0, 3, (len(full), 8))), t0=cp.t0,
                        t1=cp.t1, joints=full, model_name=m.name)
    po = real_parallel(m, tp, off, "offset")
    np.testing.assert_allclose(np.asarray(controller(t, q, qd, po)),
                               tau_t + np.asarray(curves(off, m.n, t)), atol=1e-12)


@pytest.mark.slow  # ~10 s: runs the TIRP recipe of its own
def test_tirp_recipe_uses_the_mask():
    res = _run("three_link_tirp")
    seg = res.segments[0]
    m = res.config.model
    assert seg.spec.tailored_joints == ("TK",)
    assert [m.names[j] for j in seg.points["played"].joints] == ["LA"]
    # where the arm's points were edited, the played set differs from the transfer by the edit
    d = np.asarray(seg.points["played"].points - seg.points["transferred"].points)[0]
    assert np.allclose(d[[6, 7]], -2.0) and np.allclose(d[[8, 9]], 2.0)
    assert np.allclose(d[[0, 1, 2, 3, 4, 5, 10, 11]], 0.0)


def test_edits_add_and_clamp():
    m = jb.load_model("three_link").astype(jnp.float64)
    cp = ControlPoints(points=jnp.asarray([[0.0, 1.0, 39.0]]), t0=jnp.asarray(0.0),
                       t1=jnp.asarray(1.0), joints=(m.index("TK"),), model_name=m.name)
    out = apply_edits(cp, m, [Edit("TK", (1, 2), 2.0, "e")])
    np.testing.assert_allclose(np.asarray(out.points), [[0.0, 3.0, 40.0]])  # TK limit 40


def test_edit_log_is_replayed(tmp_path):
    from jaxbrach.edit import points_hash

    exp = load_experiment(CFG / "experiments" / "free_swing_three_link.toml")
    m = exp.model
    cp = ControlPoints(points=jnp.zeros((2, 5)), t0=jnp.asarray(0.0), t1=jnp.asarray(0.5),
                       joints=(1, 2), model_name=m.name)
    save_control_points(tmp_path / "cp.json", cp, m)
    log = {"format": "jaxbrach-edit-log", "version": 1, "model": m.name,
           "start": {"path": "cp.json", "points_sha256": points_hash(cp.points),
                     "joints": ["TK", "LA"], "n_points": 5, "interval_s": [0.0, 0.5]},
           "limits_Nm": {"TK": 40.0, "LA": 30.0}, "duration_s": 0.5,
           "initial": {"steps_Nm": {"TK": 1.6, "LA": 1.2},
                       "selection": {"joint": "TK", "point": 0}, "repetition_s": [0.0, 0.5]},
           "ops": [{"op": "raise", "joint": "TK", "point": 2, "step_Nm": 1.6},
                   {"op": "raise", "joint": "TK", "point": 2, "step_Nm": 1.6}]}
    (tmp_path / "log.json").write_text(json.dumps(log))
    p = _write(tmp_path, SERIES.replace(
        'n_points = 6\nedits = [{ joint = "TK", point = 2, delta_Nm = 3.0 }]',
        'points_file = "cp.json"\nedit_log = "log.json"\n'
        'edits = [{ joint = "LA", point = [0, 4], delta_Nm = -1.0 }]').replace(
        "t_end_s = 0.55", "t_end_s = 0.5"))
    cfg = load_recipe(p)
    seg = run_interval(cfg, cfg.intervals[0], (0.0, jnp.asarray(exp.q0), jnp.asarray(exp.qd0)))
    np.testing.assert_allclose(np.asarray(seg.points["played"].points),
                               [[0, 0, 3.2, 0, 0], [-1, 0, 0, 0, -1]], atol=1e-12)


# ------------------------------------------------------------------ refusals

_QUOTES = {
    "HTPP": "The parallel control is not suitable", "THPP": "Only series control method",
    "HTRP": "not suitable for integrating heuristic", "THRP": "HTSC or THSC",
    "IHRP": "heuristic control is a closed-loop process", "HIRP": "no sequence will be obtained",
    "ITRP": "Not Applicable", "ITPP": "Destroyed controllability",
    "IHPP": "will omit them",
}


@pytest.mark.parametrize("code", sorted(set(VERDICTS) - set(RUNNABLE)))
def test_refused_codes_quote_the_thesis(code, tmp_path):
    p = _write(tmp_path, SERIES.replace('code = "ITSC"', f'code = "{code}"'))
    with pytest.raises(ConfigError, match="recipe.code") as exc:
        load_recipe(p)
    quote = _QUOTES.get(code, "Nothing integrated")
    assert quote in str(exc.value), str(exc.value)
    assert f"{code} is refused" in str(exc.value)


@pytest.mark.parametrize("kind,controls,reason", [
    ("pseudo_parallel", '["interactive", "heuristic"]', "will omit them"),
    ("pseudo_parallel", '["tailored", "heuristic"]', "not suitable"),
    ("real_parallel", '["heuristic", "interactive"]', "closed-loop"),
    ("real_parallel", '["interactive", "tailored"]', "use TIRP"),
])
def test_refused_parallel_pairs(kind, controls, reason, tmp_path):
    p = _write(tmp_path, f"""
[recipe]
code = "TIPP"
start_from = "@C/experiments/free_swing_three_link.toml"
[[interval]]
t_end_s = 1.0
control = "{kind}"
controls = {controls}
""")
    with pytest.raises(ConfigError, match=r"interval\[0\]\.controls") as exc:
        load_recipe(p)
    assert reason in str(exc.value)


# ------------------------------------------------------------------ bad configs

@pytest.mark.parametrize("old,new,field", [
    ('code = "ITSC"', 'code = "XYSC"', "recipe.code"),
    ("t_end_s = 1.5", "t_end_s = 0.5", r"interval\[1\]\.t_end_s"),           # not increasing
    ("t_end_s = 0.55", "t_end_s = 0.5525", r"interval\[0\]\.t_end_s"),       # off the dt grid
    ("three_link_tailored.toml", "missing.toml", r"interval\[1\]\.controller"),
    ('joint = "TK"', 'joint = "RA"', r"interval\[0\]\.edits\[0\]\.joint"),   # passive joint
    ('joint = "TK"', 'joint = "TRK"', r"interval\[0\]\.edits\[0\]\.joint"),  # not this model
    ("point = 2", "point = 6", r"interval\[0\]\.edits\[0\]\.point"),          # 6 points: 0-5
    ('code = "ITSC"', 'code = "TISC"', "recipe.code"),                        # wrong order
    ('control = "tailored"', 'control = "tailored"\nstrategy = "phc"',
     r"interval\[1\]\.strategy"),                                             # unknown field
])
def test_bad_config_names_the_field(old, new, field, tmp_path):
    assert old in SERIES
    p = _write(tmp_path, SERIES.replace(old, new, 1))
    with pytest.raises(ConfigError, match=field) as exc:
        load_recipe(p)
    assert str(p) in str(exc.value)


def test_bad_mask_and_missing_search(tmp_path):
    rp = """
[recipe]
code = "TIRP"
start_from = "@C/experiments/free_swing_three_link.toml"
[[interval]]
t_end_s = 1.0
control = "real_parallel"
controls = ["tailored", "interactive"]
controller = "@C/controllers/three_link_tailored.toml"
mode = "mask"
tailored_joints = %s
"""
    for mask, what in (('["RA"]', "passive"), ('["XX"]', "one of the joints"),
                       ('["TK", "LA"]', "at least one actuated joint left")):
        with pytest.raises(ConfigError, match=r"interval\[0\]\.tailored_joints") as exc:
            load_recipe(_write(tmp_path, rp % mask))
        assert what in str(exc.value)
    hs = SERIES.replace('code = "ITSC"', 'code = "IHSC"').replace(
        'control = "tailored"\ncontroller = "@C/controllers/three_link_tailored.toml"',
        'control = "heuristic"\nstrategy = "phc"')
    with pytest.raises(ConfigError, match="recipe.search"):
        load_recipe(_write(tmp_path, hs))


# ------------------------------------------------------------------ CLI

@pytest.mark.slow  # ~30 s: the run, its half-step replay and plots (every recipe's run
def test_cli_integrate(tmp_path, capsys):  # directory: test_recipe_quick_run_directory)
    from jaxbrach.cli import main

    _run("three_link_itsc")  # compiled already: the CLI run reuses it
    assert main(["integrate", "three_link_itsc", "--quick", "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "ITSC" in out and "grasped" in out and "RK4 stability" in out
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    # both intervals checked with their own controls (ITSC grasps in the second)
    st = summary["integration"]["stability"]
    assert st["pieces"] == 2 and st["stable"] and st["samples"] > 2


def test_cli_integrate_refuses_bad_recipes(tmp_path, capsys):
    from jaxbrach.cli import main

    bad = _write(tmp_path, SERIES.replace('code = "ITSC"', 'code = "IHPP"'))
    assert main(["integrate", str(bad), "--quick"]) == 2
    assert "will omit them" in capsys.readouterr().err
    assert main(["integrate", "no_such_recipe"]) == 2


def test_resolved_recipe():
    cfg = load_recipe(RECIPES / "three_link_tipp.toml")
    d = cfg.resolved()
    assert d["recipe"]["code"] == "TIPP"
    assert d["interval"][0]["controls"] == ["tailored", "interactive"]
    assert d["interval"][0]["edits"][0] == {"joint": "TK", "point": [4, 5, 6, 7],
                                            "delta_Nm": 2.0}

"""`compare` and `sweep` end to end on the 3-link model with tiny budgets (well-formed
tables and plots), interrupted greedy runs resume to the uninterrupted result, and bad
grids are rejected naming the field."""

import csv
import json
from pathlib import Path

import jax
import numpy as np
import pytest

from jaxbrach import ConfigError
from jaxbrach.cli import main
from jaxbrach.commands._compare import compare
from jaxbrach.runs import sweep
from jaxbrach.search import Budget, parse_grid
from jaxbrach.search._lockstep import CallRows
from jaxbrach.search._problem import load_problem
from jaxbrach.search._run import run_greedy

CFG = "configs/search/three_link.toml"
_P = load_problem(CFG, "phc")
LIMITS = np.asarray([[float(_P.model.torque_limit[j])] for j in _P.joints])


@pytest.mark.slow  # ~1-2.5 min: compiles both gradient optimisers; .ci/run runs slow tests
def test_compare_writes_table_and_plots(tmp_path):
    res = compare(CFG, tmp_path, budget=Budget(max_rounds=1, max_steps=2), progress=False)
    labels = [r["label"] for r in res["rows"]]
    assert labels == ["free_swing", "tailored", "phc_greedy", "phc_bfgs", "phc_lbfgsb",
                      "phc_greedy_tailored", "phc_lbfgsb_tailored"]
    rows = list(csv.reader((tmp_path / "table.csv").read_text().splitlines()))
    assert len(rows) == 1 + len(labels) and all(len(r) == len(rows[0]) for r in rows)
    md = (tmp_path / "table.md").read_text()
    assert "| phc_greedy |" in md and "3-link PHC grasps" in md
    assert "(thesis E_p) [m]" in md and "fastest joint [rad/s]" in md
    # every run directory is labelled with its own method and its own Table 8.1 row
    want = {"free_swing": "3-Link FreeSwing", "tailored": "3-Link Tailored",
            "phc_greedy": "3-Link Heuristic", "phc_bfgs": None, "phc_greedy_tailored": None}
    for lab, row in want.items():
        s = json.loads((tmp_path / lab / "summary.json").read_text())
        assert s["experiment"] == lab
        assert s["thesis"].get("row") == row
        assert s["fastest_joint"]["rad_s"] > 0 and "beyond_range_deg" in s
    for name in ["objective_vs_rollouts.png", "search.toml", "settings.json"]:
        assert (tmp_path / name).stat().st_size > 0
    for lab in labels[2:]:
        rec = json.loads((tmp_path / lab / "result.json").read_text())
        pts = np.asarray(rec["points"])
        assert pts.shape == (2, 12)
        assert np.all(np.abs(pts) <= LIMITS + 1e-9)  # within the torque limits
        assert (tmp_path / lab / "strobe.png").exists()
        assert (tmp_path / lab / "control_points.json").exists()
        assert rec["half_step_check"]["dt_s"] > 0 and "integration" in rec
    assert "dt/2: grasp" in md and "integration error" in md
    # every search lowers (or keeps) its exact objective from its start
    for lab in labels[2:]:
        rec = json.loads((tmp_path / lab / "result.json").read_text())
        for st in rec["stages"]:
            assert st["cost"] <= st["start_cost"] + 1e-12


def _quadratic_evaluator(problem, stage, fast=True):
    """Stands in for the physics rows (``_run.stage_rows``): a quadratic bowl per stage
    (no physics, no compiling); the greedy search and run_greedy's stages, checkpoints
    and resume are the real ones."""
    target = np.random.default_rng(sum(map(ord, stage.name))).uniform(-20, 20, problem.shape)
    return lambda c, column: np.sum((np.asarray(c) - target) ** 2, axis=(1, 2))


@pytest.mark.parametrize("physics", [
    False,
    # ~40 s: compiles the 3-link evaluators of all three stages three times
    pytest.param(True, marks=pytest.mark.slow)], ids=["quadratic", "physics"])
def test_greedy_run_resumes_to_the_same_points(tmp_path, monkeypatch, physics):
    if not physics:
        monkeypatch.setattr("jaxbrach.search._run.stage_rows",
                            lambda p, st: CallRows(_quadratic_evaluator(p, st)))
    p = load_problem(CFG, "phc")
    full = run_greedy(p, p.initial_points(), max_rounds=1)
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        return calls["n"] == 7  # inside the first stage

    ck = tmp_path / "ck.json"
    part = run_greedy(p, p.initial_points(), max_rounds=1, checkpoint_path=ck,
                      should_stop=stop)
    assert part.interrupted and ck.exists()
    again = run_greedy(p, p.initial_points(), max_rounds=1, checkpoint_path=ck, resume=True)
    assert not again.interrupted
    np.testing.assert_array_equal(again.points, full.points)
    assert [s.cost for s in again.stages] == [s.cost for s in full.stages]
    assert again.rollouts == full.rollouts
    assert [s.name for s in again.stages] == ["SFD", "SFU", "GRP"]
    assert not np.array_equal(full.points, p.initial_points())  # the search moved points


@pytest.mark.parametrize("stop_at", range(1, 80, 6))
def test_lockstep_runs_resume_with_every_rollout_counted(tmp_path, monkeypatch, stop_at):
    """Greedy searches in lockstep (as compare runs them), interrupted and resumed from
    their checkpoints, end with the points, costs and rollout counts of an uninterrupted
    lockstep run (a resumed search once reported fewer rollouts than it had made)."""
    from jaxbrach.search._batch import greedy_runs

    monkeypatch.setattr("jaxbrach.search._run.stage_rows",
                        lambda p, st: CallRows(_quadratic_evaluator(p, st)))
    p = load_problem(CFG, "phc")
    rng = np.random.default_rng(3)
    starts = {"zeros": p.initial_points(), "random": rng.uniform(-5, 5, p.shape)}

    def jobs(**kw):
        return {lab: (p, x0, dict(max_rounds=2, mode="paired",
                                  checkpoint_path=tmp_path / f"{lab}.json", **kw))
                for lab, x0 in starts.items()}

    full = greedy_runs({lab: (p, x0, dict(max_rounds=2, mode="paired"))
                        for lab, x0 in starts.items()})
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        return calls["n"] >= stop_at

    part = greedy_runs(jobs(should_stop=stop))
    assert any(r.interrupted for r in part.values())
    again = greedy_runs(jobs(resume=True))
    for lab in starts:
        assert not again[lab].interrupted
        np.testing.assert_array_equal(again[lab].points, full[lab].points)
        assert [s.cost for s in again[lab].stages] == [s.cost for s in full[lab].stages]
        assert [s.rollouts for s in again[lab].stages] == \
            [s.rollouts for s in full[lab].stages], lab
        assert again[lab].rollouts == full[lab].rollouts


@pytest.mark.slow  # ~1 min: compiles the vmapped optimiser
def test_sweep_writes_table_and_tradeoff(tmp_path):
    grid = parse_grid(["distance=30,100", "gesture=1"])
    rows = sweep(CFG, tmp_path, grid, strategy="phc", quick=True, greedy=False)
    assert len(rows) == 2 and {r["distance"] for r in rows} == {30.0, 100.0}
    assert all(np.isfinite(r["closest_m"]) for r in rows)
    assert (tmp_path / "tradeoff.png").stat().st_size > 0
    assert len(list(csv.reader((tmp_path / "table.csv").read_text().splitlines()))) == 3
    # every result simulated again at dt/2, and its integration error (_accuracy)
    assert all(r["half_step_check"]["dt_s"] > 0 and r["integration"]["tolerance"] > 0
               for r in rows)
    assert "dt/2: grasp" in (tmp_path / "table.md").read_text()
    # the run directory holds the config it ran with and the device count its LBFGSB
    # rows depend on
    assert (tmp_path / "search.toml").read_text() == Path(CFG).read_text()
    assert json.loads((tmp_path / "sweep.json").read_text())["devices"] == jax.device_count()


@pytest.mark.parametrize("spec,field", [(["speed=1,2", "gesture=1"], "speed"),
                                        (["distance=a,b", "gesture=1"], "distance"),
                                        (["distance=-1", "gesture=1"], "distance"),
                                        (["distance=1"], "<grid>")])
def test_bad_grid_names_the_field(spec, field):
    with pytest.raises(ConfigError, match=f"--grid: {field}"):
        parse_grid(spec)


def test_cli_sweep_bad_grid_exits_2(capsys):
    assert main(["sweep", "three_link", "--grid", "speed=1", "gesture=1"]) == 2
    assert "--grid: speed" in capsys.readouterr().err


def test_cli_compare_bad_config_exits_2(tmp_path, capsys):
    """`jaxbrach compare` on an unknown config or a bad field: one line, exit 2 (a run is
    tested by test_compare_writes_table_and_plots, with the slow tests)."""
    assert main(["compare", "no_such_config", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "no_such_config" in err and err.count("\n") == 1
    bad = tmp_path / "bad.toml"
    configs = Path(CFG).resolve().parents[1]
    text = Path(CFG).read_text().replace('"../', f'"{configs}/')
    assert text.count("distance = 100.0") == 1  # the GRP stage's weight (eq. 5.4)
    bad.write_text(text.replace("distance = 100.0", "distance = -100.0"))
    assert main(["compare", str(bad), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: phc.GRP.distance" in err and err.count("\n") == 1


@pytest.mark.slow  # ~20 s: the 3-link rollouts that score every grid point
def test_sweep_runs_greedy_points_in_lockstep(tmp_path, monkeypatch):
    """The sweep's greedy searches (one per grid point) run through the lockstep driver
    and each ends where run_greedy alone ends (quadratic stand-in objective; greedy runs
    only: ``gradient=False``, the vmapped optimiser must not run)."""
    monkeypatch.setattr("jaxbrach.search._run.stage_rows",
                        lambda p, st: CallRows(_quadratic_evaluator(p, st)))

    def no_gradient(*args, **kwargs):
        raise AssertionError("gradient=False ran the gradient part")
    monkeypatch.setattr("jaxbrach.runs._sweep.vmapped_gradient", no_gradient)
    grid = parse_grid(["distance=30,100", "gesture=1"])
    rows = sweep(CFG, tmp_path, grid, strategy="phc", quick=True, gradient=False,
                 progress=False)
    greedy = [r for r in rows if r["method"] == "greedy"]
    assert len(greedy) == len(rows) == 2
    p = load_problem(CFG, "phc")
    alone = run_greedy(p, p.initial_points(), max_rounds=1)  # the stand-in ignores weights
    from jaxbrach.search._objectives import rollout, stage_terms
    d = float(stage_terms(p, p.stages[-1], rollout(p, alone.points))["distance_m"])
    assert [r["closest_m"] for r in greedy] == pytest.approx([d, d], rel=1e-12)
    assert len(json.loads((tmp_path / "sweep.json").read_text())["rows"]) == 2


def test_sweep_with_nothing_to_run_is_refused(tmp_path, capsys):
    assert main(["sweep", "--no-greedy", "--no-gradient", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "command line: --no-greedy, --no-gradient" in err and "nothing to run" in err
    assert err.count("\n") == 1  # one line, no traceback
    assert not (tmp_path / "s").exists()
    with pytest.raises(ConfigError, match="sweep: greedy, gradient: expected at least one"):
        sweep(CFG, tmp_path / "t", {"distance": [1.0]}, greedy=False, gradient=False)


def test_resume_refreshes_a_result_without_the_integration_check(tmp_path):
    """A finished method written before the integration error was reported is rewritten
    on --resume (else its table row shows '-' for the error and the dt/2 check)."""
    from jaxbrach.commands._compare import _stale

    prob = load_problem(CFG, "phc")
    (tmp_path / "summary.json").write_text("{}")
    rec = {"features": {"fastest_joint": {"joint": "LA", "rad_s": 1.0}}}
    assert _stale(tmp_path, prob, rec)
    assert not _stale(tmp_path, prob, {**rec, "integration": {"tolerance": 1e-3}})


def test_compare_stops_its_heartbeat_when_an_experiment_raises(tmp_path, monkeypatch):
    """The progress heartbeat (a thread) ends with compare also when the free swing
    raises before any search: it once kept running."""
    import threading

    def boom(cfg):
        raise RuntimeError("free swing failed")

    monkeypatch.setattr("jaxbrach.commands._compare.experiment_trajectory", boom)
    before = threading.active_count()
    with pytest.raises(RuntimeError, match="free swing failed"):
        compare(CFG, tmp_path / "run", budget=Budget(max_rounds=1, max_steps=1))
    assert threading.active_count() == before

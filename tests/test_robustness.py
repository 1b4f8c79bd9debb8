"""Issue 13: perturbed scenes, the robustness command, compare's rows on the search's
scene, and the grasp-margin term of the searches."""

import csv
import json
import shutil
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach import ConfigError
from jaxbrach.cli import main
from jaxbrach.experiments import load_experiment
from jaxbrach.robustness import (
    Perturbation,
    batch_simulate,
    experiment_run,
    parse_perturbations,
    perturbed_start,
)
from jaxbrach.search._problem import load_problem

ROOT = Path(__file__).resolve().parents[1]
NINE = load_experiment(ROOT / "configs" / "experiments" / "free_swing_nine_link.toml")
THREE = load_experiment(ROOT / "configs" / "experiments" / "free_swing_three_link.toml")


@pytest.mark.parametrize("spec, field", [
    ("target_q=0.1", "target_q"), ("target_x", "'target_x'"), ("target_x=abc", "target_x"),
    ("target_x=0", "target_x"), ("target_x=5", "target_x"), ("pose_XYZ=2", "pose_XYZ"),
    ("rear_x=0.05", "rear_x"), ("dt=-0.001", "dt"), ("mass=500", "mass"),
    ("target_x=0.1,0.1", "target_x")])
def test_bad_perturbation_is_one_line_exit_2(tmp_path, capsys, spec, field):
    out = tmp_path / "run"
    code = main(["robustness", "configs/experiments/free_swing_three_link.toml", "--perturb",
                 spec, "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.count("\n") == 0 and err.startswith(f"jaxbrach: error: --perturb: {field}:")
    assert not out.exists()  # refused before any work


def test_bad_method_is_refused(tmp_path, capsys):
    code = main(["robustness", "configs/experiments/free_swing_three_link.toml", "--perturb",
                 "target_x=0.1", "--methods", "phc_greedy", "--out", str(tmp_path / "r")])
    assert code == 2 and "--methods: phc_greedy: expected one of ['free_swing']" in \
        capsys.readouterr().err


def test_perturbed_starts():
    m, res = NINE.model, NINE.resolved("model.toml")
    from jaxbrach.model._load import model_to_dict

    md = model_to_dict(m)
    exp, _ = perturbed_start(res, md, m, Perturbation("target_x", -0.1))
    assert exp["scene"]["target_bar"][0] == pytest.approx(res["scene"]["target_bar"][0] - 0.1)
    assert res["scene"]["target_bar"][0] == pytest.approx(float(NINE.scene.target_bar[0]))
    # the rear bar moves and the palm follows it (checked with the kinematics)
    exp, _ = perturbed_start(res, md, m, Perturbation("rear_x", 0.05))
    q = jnp.radians(jnp.asarray(exp["initial"]["pose_deg"]))
    want = np.asarray(NINE.scene.rear_bar) + [0.05, 0.0]
    np.testing.assert_allclose(np.asarray(jb.palm(m, q)), want, atol=1e-9)
    assert exp["initial"]["pose_deg"][:3] == pytest.approx(res["initial"]["pose_deg"][:3])
    # a pose change moves one joint; the rear bar is re-placed by the loader
    exp, _ = perturbed_start(res, md, m, Perturbation("pose_TRK", 2.0))
    d = np.asarray(exp["initial"]["pose_deg"]) - np.asarray(res["initial"]["pose_deg"])
    assert d[m.index("TRK")] == pytest.approx(2.0) and np.count_nonzero(np.abs(d) > 1e-12) == 1
    assert "rear_bar" not in exp["scene"]
    _, md2 = perturbed_start(res, md, m, Perturbation("mass", -10.0))
    for a, b in zip(md["links"], md2["links"], strict=True):
        assert b["mass"] == pytest.approx(0.9 * a["mass"])
        assert b["inertia"] == pytest.approx(0.9 * a["inertia"])
    ps = parse_perturbations(["target_x=-0.1,0.05", "pose=1", "dt=0.0025"], m)
    assert [p.label for p in ps] == ["target_x-0.1", "target_x+0.05", "pose+1deg", "dt=0.0025"]


def test_batched_rollouts_equal_single_ones():
    import dataclasses

    moved = dataclasses.replace(THREE, scene=THREE.scene, q0=THREE.q0 + 0.01)
    runs = [experiment_run(THREE), experiment_run(moved)]
    trs = batch_simulate(runs)
    for c, tr in zip((THREE, moved), trs, strict=True):
        one = jb.simulate(c.model, c.q0, c.qd0, solver=jb.RK4(c.dt), duration=c.duration)
        np.testing.assert_allclose(np.asarray(tr.q), np.asarray(one.q), rtol=0, atol=1e-12)
    assert not np.allclose(np.asarray(trs[0].q), np.asarray(trs[1].q))


@pytest.mark.slow  # ~30-90 s: the command end to end on three scenes
def test_robustness_free_swing_end_to_end(tmp_path):
    out = tmp_path / "r"
    code = main(["robustness", "configs/experiments/free_swing_three_link.toml", "--perturb",
                 "target_x=-0.5", "mass=10", "--out", str(out), "--no-progress"])
    assert code == 0
    rows = list(csv.DictReader((out / "table.csv").read_text().splitlines()))
    assert [r["scene"] for r in rows] == ["nominal", "target_x-0.5", "mass+10%"]
    res = json.loads((out / "results.json").read_text())["cells"]["free_swing"]
    # the free swing's passive path does not depend on the bar: its closest approach to the
    # moved bar is a different number; the summary of the shipped free swing is the nominal
    summary = json.loads((ROOT / "results/free_swing/three_link/summary.json").read_text())
    assert res["nominal"]["closest_m"] == pytest.approx(summary["closest_approach_m"], abs=1e-4)
    assert res["target_x-0.5"]["closest_m"] != pytest.approx(res["nominal"]["closest_m"])
    assert not res["nominal"]["grasped"]
    assert (out / "heatmap.png").stat().st_size > 0
    cfg = load_experiment(out / "scenes" / "mass+10%" / "experiment.toml")
    assert float(cfg.model.total_mass) == pytest.approx(1.1 * float(THREE.model.total_mass))
    rates = list(csv.DictReader((out / "rates.csv").read_text().splitlines()))
    assert rates[0]["method"] == "free_swing" and rates[0]["successes"] == "0"
    # a resume that finds every cell done keeps the first session's wall time
    first = json.loads((out / "timing.json").read_text())["whole_run_s"]
    assert main(["robustness", "configs/experiments/free_swing_three_link.toml", "--perturb",
                 "target_x=-0.5", "mass=10", "--out", str(out), "--no-progress",
                 "--resume"]) == 0
    timing = json.loads((out / "timing.json").read_text())
    assert timing["sessions"] == 2 and timing["whole_run_s"] >= first
    # a peak that was not a number is stored as null (io.write_json); the tables re-render
    # from results.json with it as nan (a 9-link LBFGSB cell of results/robustness has one)
    from jaxbrach.commands._robustness import rewrite

    data = json.loads((out / "results.json").read_text())
    data["cells"]["free_swing"]["mass+10%"]["peak_kinetic_J"] = None
    (out / "results.json").write_text(json.dumps(data))
    rewrite(out)
    assert "| nan J, " in (out / "table.md").read_text()


def test_robustness_resume_refuses_a_changed_input_file(tmp_path, capsys):
    """A resume checks the input files' contents as compare does: a changed file is
    refused naming it, ``--force-resume`` accepts it (the old cells are kept)."""
    c = tmp_path / "configs"
    shutil.copytree(ROOT / "configs", c)
    out = tmp_path / "r"
    args = ["robustness", str(c / "experiments" / "free_swing_three_link.toml"), "--perturb",
            "target_x=-0.5", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    inputs = json.loads((out / "settings.json").read_text())["inputs"]
    assert any(f.endswith("models/three_link.toml") for f in inputs), inputs  # its model too
    exp = c / "experiments" / "free_swing_three_link.toml"
    with open(exp, "a") as f:  # the same settings, other contents
        f.write("\n# changed\n")
    capsys.readouterr()
    assert main([*args, "--resume"]) == 2
    err = capsys.readouterr().err
    assert str(exp) in err and "--force-resume" in err and "<contents>" in err
    cells = json.loads((out / "results.json").read_text())["cells"]
    assert main([*args, "--force-resume"]) == 0
    assert json.loads((out / "results.json").read_text())["cells"] == cells


def _moved_configs(tmp_path, dx=-0.1):
    """A copy of configs/ whose 3-link free swing (the search's start) has the target bar
    moved by ``dx`` m."""
    c = tmp_path / "configs"
    shutil.copytree(ROOT / "configs", c)
    f = c / "experiments" / "free_swing_three_link.toml"
    x = float(THREE.scene.target_bar[0])
    new = round(x + dx, 6)
    text = f.read_text().replace(f"target_bar = [{x}, 0.0]", f"target_bar = [{new}, 0.0]")
    assert f"[{new}, 0.0]" in text
    f.write_text(text)
    return c, new


def _stub_batches(monkeypatch, _compare, greedy, gradient):
    """Replace compare's lockstep greedy batch and batched gradient runs by ``greedy`` /
    ``gradient`` (``(prob, x0, **kw) -> RunResult``), one call per run."""
    monkeypatch.setattr(_compare, "greedy_runs", lambda jobs, reporter=None: {
        label: greedy(prob, x0, **kw) for label, (prob, x0, kw) in jobs.items()})
    monkeypatch.setattr(_compare, "gradient_runs", lambda jobs, **kw: {
        label: gradient(prob, x0) for label, (prob, method, x0) in jobs.items()})


def test_compare_wires_every_row_to_the_search_configs_scene(tmp_path, monkeypatch):
    """Unit check (no long rollouts): the scene every row of compare is simulated and
    scored on, with the target bar of the search's start moved."""
    from jaxbrach.commands import _compare
    from jaxbrach.search._run import RunResult, StageResult

    c, x = _moved_configs(tmp_path)
    used = []

    def short(model, q0, qd0, dt):
        return jb.simulate(model, q0, qd0, solver=jb.RK4(dt), n_steps=4)

    def traj(cfg):
        used.append(("simulated " + cfg.kind, cfg.scene))
        return short(cfg.model, cfg.q0, cfg.qd0, cfg.dt)

    def roll(prob, points):
        used.append(("rollout " + prob.strategy, prob.scene))
        return short(prob.model, prob.q0, prob.qd0, prob.dt)

    def transfer(prob, cfg):
        used.append(("transferred " + cfg.kind, cfg.scene))
        return np.ones(prob.shape), {"config": "x"}

    def search(prob, x0, **kw):
        used.append(("searched " + prob.strategy, prob.scene))
        st = StageResult("GRP", (0, prob.n_points), 0.0, 0.0, 1, [(1, 0.0)], 0.0, True)
        return RunResult("greedy", prob.strategy, np.asarray(x0), [st])

    monkeypatch.setattr(_compare, "experiment_trajectory", traj)
    monkeypatch.setattr(_compare, "rollout", roll)
    def written(out, cfg, tr, title, **kw):
        used.append(("written " + cfg.kind, cfg.scene))
        return {}

    monkeypatch.setattr(_compare, "write_run", written)
    monkeypatch.setattr(_compare, "half_step_trajectory", lambda cfg: None)
    monkeypatch.setattr(_compare, "half_step_rollout", lambda prob, points: None)
    monkeypatch.setattr(_compare, "tailored_points", transfer)
    _stub_batches(monkeypatch, _compare, search, search)
    res = _compare.compare(c / "search" / "three_link.toml", tmp_path / "run", progress=False,
                           budget=_compare.Budget(1, 1))
    assert len(res["rows"]) == 7
    kinds = {k for k, _ in used}
    assert {"simulated free_swing", "simulated tailored", "written tailored",
            "transferred tailored", "searched phc", "rollout phc"} <= kinds
    for what, scene in used:
        assert float(scene.target_bar[0]) == pytest.approx(x), what
    assert float(THREE.scene.target_bar[0]) != pytest.approx(x)


def test_interrupted_compare_says_so_once_and_exits_130(tmp_path, monkeypatch, capsys):
    """An interrupted search ends compare with exit 130 and one line naming the unfinished
    methods (it once read "interrupted: interrupted: phc_greedy, ...")."""
    from jaxbrach.cli import main as cli_main
    from jaxbrach.commands import _compare
    from jaxbrach.search._run import RunResult, StageResult

    def short(cfg):
        return jb.simulate(cfg.model, cfg.q0, cfg.qd0, solver=jb.RK4(cfg.dt), n_steps=4)

    def stopped(prob, x0, **kw):
        st = StageResult("SFD", (0, prob.n_points), 0.0, 0.0, 1, [(1, 0.0)], 0.0, False)
        return RunResult("greedy", prob.strategy, np.asarray(x0), [st], interrupted=True)

    monkeypatch.setattr(_compare, "experiment_trajectory", short)
    monkeypatch.setattr(_compare, "write_run", lambda *a, **kw: {})
    monkeypatch.setattr(_compare, "half_step_trajectory", lambda cfg: None)
    monkeypatch.setattr(_compare, "tailored_points",
                        lambda prob, cfg: (np.zeros(prob.shape), {"config": "x"}))
    _stub_batches(monkeypatch, _compare, stopped, stopped)
    capsys.readouterr()
    assert cli_main(["compare", "three_link", "--out", str(tmp_path / "run"),
                     "--no-progress"]) == 130
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("jaxbrach: interrupted: phc_greedy, ") and "--resume" in err
    assert err.count("interrupted") == 1, err


@pytest.mark.slow  # ~1-3 min: compare end to end (searches stubbed) on the moved scene
def test_compare_rows_use_the_search_configs_scene(tmp_path, monkeypatch):
    """Every row of compare (free swing, tailored, every search and the tailored start of
    the *_tailored searches) runs on the moved scene of the search config."""
    from jaxbrach.commands import _compare
    from jaxbrach.search._run import RunResult, StageResult

    c, x = _moved_configs(tmp_path)
    seen = []

    def fake(kind):
        def run(prob, x0, **kw):
            seen.append((kind, float(prob.scene.target_bar[0]), np.asarray(x0)))
            st = StageResult("GRP", (0, prob.n_points), 0.0, 0.0, 1, [(1, 0.0)], 0.0, True)
            return RunResult(kind, prob.strategy, np.asarray(x0), [st])
        return run

    _stub_batches(monkeypatch, _compare, fake("greedy"), fake("gradient"))
    out = tmp_path / "run"
    _compare.compare(c / "search" / "three_link.toml", out, progress=False,
                     budget=_compare.Budget(1, 1))
    assert len(seen) == 5 and all(s[1] == pytest.approx(x) for s in seen)
    for d in ["free_swing", "tailored", "phc_greedy", "phc_bfgs", "phc_lbfgsb",
              "phc_greedy_tailored", "phc_lbfgsb_tailored"]:
        cfg = (out / d / "config.toml").read_text()
        assert f"target_bar = [{x}, 0.0]" in cfg, d
    # the tailored row: the shipped controller on the moved bar, not the shipped scene's run
    tail = json.loads((out / "tailored" / "summary.json").read_text())
    shipped = json.loads((ROOT / "results/tailored/tailored_three_link/summary.json")
                         .read_text())
    # (both grasp: a located grasp's closest approach is the radius; the times differ)
    key = "grasp_time_s" if tail["grasped"] and shipped["grasped"] else "closest_approach_m"
    assert tail[key] != pytest.approx(shipped[key])
    # the tailored start of the *_tailored searches is the transfer of that moved run
    p = load_problem(c / "search" / "three_link.toml", "phc")
    x_moved, _ = _compare.tailored_points(p, _compare.tailored_experiment(p))
    x_ship, _ = _compare.tailored_points(p, ROOT / "configs/experiments/tailored_three_link.toml")
    starts = [s[2] for s in seen if np.any(s[2])]
    assert len(starts) == 2 and all(np.allclose(s, x_moved) for s in starts)
    assert not np.allclose(x_moved, x_ship)


def test_compare_refuses_a_tailored_experiment_on_another_scene(tmp_path):
    from jaxbrach.commands._compare import compare

    c, _ = _moved_configs(tmp_path)
    f = c / "search" / "three_link.toml"
    f.write_text(f.read_text().replace(
        'n_points = 12', 'n_points = 12\ntailored = "../experiments/tailored_three_link.toml"',
        1))
    # the shipped tailored experiment takes its scene from the moved free swing: same scene
    compare_check = load_problem(f, "phc")
    assert compare_check.tailored_path.endswith("tailored_three_link.toml")
    t = c / "experiments" / "tailored_three_link.toml"
    t.write_text(t.read_text().replace('start_from = "free_swing_three_link.toml"',
                                       'start_from = "' + str(ROOT / "configs" / "experiments"
                                                            / "free_swing_three_link.toml")
                                       + '"'))
    with pytest.raises(ConfigError, match=r"search.tailored: expected a tailored experiment "
                       r"on the scene .*scene.target_bar"):
        compare(f, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


@pytest.mark.slow  # moved out of the default suite (< 3 min): ~10 s
def test_margin_term_adds_the_shortfall(tmp_path):
    from jaxbrach.search._objectives import rollout, stage_cost, stage_terms

    f = tmp_path / "three_link.toml"
    text = (ROOT / "configs/search/three_link.toml").read_text().replace(
        "../experiments/", str(ROOT / "configs/experiments") + "/").replace(
        "../controllers/", str(ROOT / "configs/controllers") + "/")
    f.write_text(text)
    plain = load_problem(f, "phc")
    f.write_text(text.replace("n_points = 12", "n_points = 12\ngrasp_margin = 0.75\n"
                              "margin_weight = 500.0", 1))
    strict = load_problem(f, "phc")
    assert strict.grasp_margin == 0.75 and strict.margin_weight == 500.0
    traj = rollout(plain, plain.initial_points())
    for st_plain, st_strict in zip(plain.stages, strict.stages, strict=True):
        a = float(stage_cost(plain, st_plain, traj))
        b = float(stage_cost(strict, st_strict, traj))
        if st_plain.w_distance:
            d = float(stage_terms(plain, st_plain, traj)["distance_m"])
            assert d > 0.03  # the free swing misses: the term is active
            assert b - a == pytest.approx(500.0 * (d - 0.75 * 0.04), rel=1e-9)
        else:
            assert b == a
    f.write_text(text.replace("n_points = 12", "n_points = 12\nmargin_weight = 5.0", 1))
    with pytest.raises(ConfigError, match="search.margin_weight: expected no margin_weight "
                       "without grasp_margin"):
        load_problem(f, "phc")


def test_resume_settings_check_names_what_differs_and_accepts_older_runs():
    from jaxbrach.commands._robustness import check_resume_settings

    now = {"config": "c.toml", "quick": True, "methods": ["a", "b"], "devices": 2}
    check_resume_settings("r.json", {**now, "methods": ["a"]}, now)  # a resume adds methods
    older = {k: v for k, v in now.items() if k != "devices"}  # written before the key
    check_resume_settings("r.json", older, now)
    for changed in ({"devices": 1}, {"quick": False}):
        with pytest.raises(ConfigError, match="r.json: settings: .*device count"):
            check_resume_settings("r.json", {**now, **changed}, now)

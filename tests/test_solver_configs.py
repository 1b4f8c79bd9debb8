"""The ``[solver]`` table and ``--dt`` reach every command (issue "integration you can
trust", part 3): experiments, search configs (compare, sweep, robustness), integrate
recipes and interactive configs take the step from ``[solver]`` (RK4 only, each saying
why) or their short-form ``dt_s``, never both; ``--dt`` replaces it and the run's
resolved config records it. Config loading only: nothing here simulates a run.
"""

import shutil
from pathlib import Path

import pytest

from jaxbrach import ConfigError
from jaxbrach.cli import build_parser, main
from jaxbrach.commands._compare import check_resume
from jaxbrach.edit._run import load_interactive
from jaxbrach.experiments import load_experiment
from jaxbrach.integrate import load_recipe
from jaxbrach.search import tailored_experiment
from jaxbrach.search._problem import load_problem, search_as_run

ROOT = Path(__file__).resolve().parents[1]
RK4_ONLY = '[solver]\nmethod = "tsit5"\n'


@pytest.fixture
def cfg(tmp_path):
    """A copy of the shipped configs (relative references between them still work)."""
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    return tmp_path / "configs"


def spoil(path: Path, *, drop: str | None = None, add: str = "", name: str = "x.toml"
          ) -> Path:
    """A sibling of ``path`` (so its relative references hold) without the line starting
    ``drop`` and with ``add`` appended."""
    lines = [ln for ln in path.read_text().splitlines()
             if drop is None or not ln.startswith(drop)]
    out = path.with_name(name)
    out.write_text("\n".join(lines) + "\n\n" + add)
    return out


def refused(load, field: str, *words: str) -> str:
    with pytest.raises(ConfigError) as exc:
        load()
    assert exc.value.field == field, str(exc.value)
    for w in words:
        assert w in str(exc.value), str(exc.value)
    return str(exc.value)


# ---------------------------------------------------------------- experiments

def test_experiment_solver_table(cfg):
    exp = cfg / "experiments" / "free_swing_three_link.toml"
    p = spoil(exp, drop="dt_s", add='[solver]\nmethod = "rk4"\ndt_s = 0.0025\n')
    c = load_experiment(p)
    assert c.dt == 0.0025 and float(c.solver.dt) == 0.0025
    assert c.resolved()["experiment"]["dt_s"] == 0.0025  # what config.toml records
    assert load_experiment(exp).dt == 0.005  # the short form still works


def test_experiment_refuses_adaptive_and_two_steps(cfg):
    exp = cfg / "experiments" / "free_swing_three_link.toml"
    msg = refused(lambda: load_experiment(spoil(exp, drop="dt_s", add=RK4_ONLY)),
                  "solver.method", '"rk4"', "tsit5")
    assert "between samples" in msg and "switch" in msg  # why, not just no
    refused(lambda: load_experiment(spoil(exp, add="[solver]\ndt_s = 0.0025\n")),
            "experiment.dt_s", "[solver]", "not both")
    refused(lambda: load_experiment(spoil(exp, drop="dt_s", add="[solver]\ndt_s = 1e-7\n")),
            "solver.dt_s", "run-length limit")
    refused(lambda: load_experiment(spoil(exp, drop="dt_s", add="[solver]\ndt_s = 0.0025\n"
                                          "rtol = 1e-6\n")), "solver.rtol")
    tl = cfg / "experiments" / "tailored_three_link.toml"
    refused(lambda: load_experiment(spoil(tl, add='[solver]\nmethod = "dopri8"\n')),
            "solver.method", '"rk4"')


def test_free_swing_cli_names_the_solver_field(cfg, capsys):
    p = spoil(cfg / "experiments" / "free_swing_three_link.toml", drop="dt_s", add=RK4_ONLY)
    assert main(["free-swing", str(p), "--out", str(cfg.parent / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"jaxbrach: error: {p}: solver.method: ")
    assert not (cfg.parent / "o").exists()


# ---------------------------------------------------------------- search configs

def test_search_solver_changes_the_step(cfg):
    path = cfg / "search" / "three_link.toml"
    base = load_problem(path, "phc")
    assert base.dt == 0.005 and not base.step_given
    p = load_problem(spoil(path, add="[solver]\ndt_s = 0.0025\n"), "phc")
    assert p.dt == 0.0025 and p.n_steps == 2 * base.n_steps and p.step_given
    assert p.experiment.dt == 0.0025  # compare's free-swing replay
    assert tailored_experiment(p).dt == 0.0025  # and its tailored replay
    assert [e[2] for e in p.phase_ends] == [2 * e[2] for e in base.phase_ends]
    q = load_problem(path, "phc", dt=0.00125)  # --dt
    assert q.dt == 0.00125 and q.experiment.dt == 0.00125 and q.step_given
    own = load_experiment(cfg / "experiments" / "tailored_three_link.toml").dt
    assert tailored_experiment(base).dt == own  # no [solver]: its own step
    coarse = load_problem(spoil(path, add=f"[solver]\ndt_s = {2 * own}\n"), "phc")
    assert coarse.dt == 2 * own and tailored_experiment(coarse).dt == own  # never coarser


def test_search_solver_refusals(cfg):
    path = cfg / "search" / "three_link.toml"
    msg = refused(lambda: load_problem(spoil(path, add=RK4_ONLY), "phc"), "solver.method",
                  '"rk4"')
    assert "fixed grid" in msg
    refused(lambda: load_problem(spoil(path, add="[solver]\ndt_s = 4e-6\n"), "phc"),
            "solver.dt_s", "200000")
    refused(lambda: load_problem(spoil(path, add="[solver]\ndt_s = 0.3\n"), "phc"),
            "solver.dt_s")
    # the rounding checks use the new step: 30 points fit 241 samples of 5 ms, not 25 of 50
    more = path.with_name("more.toml")
    more.write_text(path.read_text().replace("n_points = 12", "n_points = 30", 1))
    assert load_problem(more, "phc").n_points == 30
    refused(lambda: load_problem(spoil(more, add="[solver]\ndt_s = 0.05\n"), "phc"),
            "search.n_points", "dt = 0.05 s")


def test_dt_reaches_the_search_config_as_run(cfg, tmp_path):
    """compare and sweep write ``search_as_run(path, dt)[0]`` as the run's search.toml;
    a resume compares the config as run with it."""
    path = cfg / "search" / "three_link.toml"
    text, data = search_as_run(path)
    assert text == path.read_text() and "solver" not in data
    text, data = search_as_run(path, 0.0025)
    assert data["solver"] == {"method": "rk4", "dt_s": 0.0025} and "--dt" in text
    copy = path.with_name("as_run.toml")  # beside the original: its references hold
    copy.write_text(text)
    assert load_problem(copy, "phc").dt == 0.0025
    out = tmp_path / "run"
    out.mkdir()
    (out / "search.toml").write_text(text)
    check_resume(out, path, {}, dt=0.0025)  # the same step: resumable
    with pytest.raises(ConfigError) as exc:
        check_resume(out, path, {}, dt=None)  # the run's step is not the config's
    assert exc.value.field == "solver"
    with pytest.raises(ConfigError) as exc:
        check_resume(out, path, {}, dt=0.00125)
    assert exc.value.field == "solver.dt_s"


def test_robustness_scene_copies_carry_the_step(cfg, tmp_path):
    from jaxbrach.commands._robustness import write_scene
    from jaxbrach.robustness._perturb import Perturbation

    path = cfg / "search" / "three_link.toml"
    p0 = load_problem(path, "phc", dt=0.0025)  # --dt 0.0025
    data = search_as_run(path, 0.0025)[1]
    kw = dict(search_path=path, search_data=data, start=p0.experiment,
              tailored=tailored_experiment(p0), gestures_path=p0.controller_path, margin=None)
    for pert, dt in ((None, 0.0025), (Perturbation("dt", 0.004), 0.004)):
        files = write_scene(tmp_path / str(dt), pert, **kw)
        prob = load_problem(files["search"], "phc")
        assert prob.dt == dt and load_experiment(files["experiment"]).dt == dt
        assert tailored_experiment(prob).dt == dt == load_experiment(files["tailored"]).dt


# ---------------------------------------------------------------- integrate, interactive

def test_recipe_solver_table(cfg):
    path = cfg / "integrate" / "three_link_itsc.toml"
    r = load_recipe(spoil(path, drop="dt_s", add="[solver]\ndt_s = 0.0025\n"))
    assert r.dt == 0.0025 and r.intervals[0].n_steps == 220
    assert r.resolved()["recipe"]["dt_s"] == 0.0025
    refused(lambda: load_recipe(spoil(path, add="[solver]\ndt_s = 0.0025\n")),
            "recipe.dt_s", "not both")
    refused(lambda: load_recipe(spoil(path, drop="dt_s", add='[solver]\nmethod = "dopri5"\n')),
            "solver.method", '"rk4"', "switch")
    assert load_recipe(path, dt=0.0025).dt == 0.0025  # --dt
    with pytest.raises(ConfigError) as exc:  # 0.55 s is off a 3 ms grid: the step is wrong
        load_recipe(path, dt=0.003)
    assert (exc.value.source, exc.value.field) == ("command line", "--dt")


def test_interactive_solver_table(cfg):
    path = cfg / "interactive" / "three_link.toml"
    c = load_interactive(spoil(path, drop="dt_s", add="[solver]\ndt_s = 0.005\n"))
    assert c.dt == 0.005 and c.resolved()["interactive"]["dt_s"] == 0.005
    refused(lambda: load_interactive(spoil(path, add="[solver]\ndt_s = 0.005\n")),
            "interactive.dt_s", "not both")
    refused(lambda: load_interactive(spoil(path, drop="dt_s", add=RK4_ONLY)),
            "solver.method", '"rk4"')
    assert load_interactive(path, dt=0.003).dt == 0.003  # --dt: 1.2 s is 400 steps
    with pytest.raises(ConfigError) as exc:
        load_interactive(path, dt=0.007)
    assert (exc.value.source, exc.value.field) == ("command line", "--dt")


# ---------------------------------------------------------------- the command line

@pytest.mark.parametrize("argv", [["compare"], ["sweep"], ["integrate", "x"],
                                  ["interactive", "x"], ["robustness", "x", "--perturb", "dt=1"],
                                  ["free-swing"], ["tailored"], ["brachiate", "x"], ["gait", "x"]])
def test_every_run_command_takes_dt(argv):
    assert build_parser().parse_args(argv + ["--dt", "0.001"]).dt == 0.001


@pytest.mark.parametrize("argv", [["compare", "three_link"], ["sweep", "three_link"],
                                  ["integrate", "three_link_itsc"],
                                  ["interactive", "three_link"],
                                  ["robustness", "three_link", "--perturb", "target_x=0.1"]])
@pytest.mark.parametrize("dt", ["-1", "0.3"])
def test_bad_dt_is_one_line(argv, dt, tmp_path, capsys):
    assert main(argv + ["--dt", dt, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"jaxbrach: error: command line: --dt: expected a step in [1e-5, 0.05] s, "
                   f"got {float(dt)}"]
    assert not (tmp_path / "o").exists()

"""Searches of many scenes in lockstep with the scene as data (issue 13 §2, ``_scenes``):
every scene's search decides what it decides alone and reaches the same points."""

from pathlib import Path

import numpy as np
import pytest

from jaxbrach._toml import read_toml
from jaxbrach.commands._robustness import write_scene
from jaxbrach.robustness import parse_perturbations
from jaxbrach.search import tailored_experiment
from jaxbrach.search._lockstep import run_lockstep
from jaxbrach.search._problem import load_problem
from jaxbrach.search._run import greedy_run_steps, run_greedy
from jaxbrach.search._scenes import ScenePhysicsEngine, SceneRows, scene_key

ROOT = Path(__file__).resolve().parents[1]
SPECS = ["target_x=-0.05", "mass_TK=20"]  # a moved bar; a heavier trunk (the model as data)


def _scenes(tmp_path, strategy: str, tiny: bool) -> dict:
    """The nominal 3-link search and its perturbed scenes (:data:`SPECS`), written as
    ``jaxbrach robustness`` writes them; ``tiny``: a 0.5 s, 6-point search with one FHC
    stage (cheap to compile and run)."""
    src = (ROOT / "configs/search/three_link.toml").read_text()
    here = ROOT / "configs" / "search"
    src = src.replace('start_from = "', f'start_from = "{here}/').replace(
        'controller = "', f'controller = "{here}/')
    if tiny:
        for a, b in (("duration_s = 1.2", "duration_s = 0.5"), ("n_points = 12", "n_points = 6"),
                     ("SFD_end_s = 0.55", "SFD_end_s = 0.2"),
                     ("SFU_end_s = 0.95", "SFU_end_s = 0.35")):
            assert a in src
            src = src.replace(a, b)
        src += "\n[fhc]\ndistance = 100.0\ngesture = 1.0\n"
    cfg = tmp_path / "search.toml"
    cfg.write_text(src)
    p0 = load_problem(cfg, strategy)
    perts = parse_perturbations(SPECS, p0.model)
    out = {"nominal": p0}
    for p in perts:
        paths = write_scene(tmp_path / p.label, p, search_path=cfg,
                            search_data=read_toml(cfg).data, start=p0.experiment,
                            tailored=tailored_experiment(p0), gestures_path=p0.controller_path,
                            margin=None)
        out[p.label] = load_problem(paths["search"], strategy)
    return out


def _same_search(a, b):
    np.testing.assert_array_equal(a.points, b.points)  # bitwise
    assert a.rollouts == b.rollouts
    assert [s.name for s in a.stages] == [s.name for s in b.stages]
    for sa, sb in zip(a.stages, b.stages, strict=True):
        assert [r for r, _ in sa.history] == [r for r, _ in sb.history]
        np.testing.assert_allclose([c for _, c in sa.history], [c for _, c in sb.history],
                                   rtol=1e-12)


@pytest.mark.slow  # two greedy searches
def test_scene_lockstep_equals_each_scene_alone(tmp_path):
    """Three scenes' FHC searches (nominal, target bar 5 cm closer, trunk 20 % heavier) in one
    batched call per round on one compiled program, against each alone on it."""
    probs = _scenes(tmp_path, "fhc", tiny=True)
    assert len({scene_key(p) for p in probs.values()}) == 1
    engine = ScenePhysicsEngine(probs["nominal"], buckets=(8,))

    def rows_of(p, st):
        return SceneRows(p, st, engine=engine)

    def run(label):
        p = probs[label]
        return greedy_run_steps(p, p.initial_points(), max_rounds=1, mode="paired",
                                rows_of=rows_of)

    together = run_lockstep({lab: run(lab) for lab in probs})
    calls = engine.calls
    alone = {lab: run_lockstep({lab: run(lab)})[lab] for lab in probs}
    assert engine.compiled == {8}  # one program for every scene
    assert calls < (engine.calls - calls)  # lockstep: fewer calls than the runs one by one
    for lab in probs:
        _same_search(together[lab], alone[lab])
        assert together[lab].stages[0].history[-1][0] > 10  # it made decisions
    # the scenes are really different data: different costs from the same zero start
    start = {lab: together[lab].stages[0].history[0][1] for lab in probs}
    assert len({round(c, 9) for c in start.values()}) == 3, start


def test_scene_rows_refuse_another_grid(tmp_path):
    probs = _scenes(tmp_path, "fhc", tiny=True)
    other = load_problem(ROOT / "configs/search/three_link.toml", "phc")
    engine = ScenePhysicsEngine(probs["nominal"], buckets=(8,))
    with pytest.raises(ValueError, match="scene_key"):
        SceneRows(other, other.stages[0], engine=engine)


@pytest.mark.slow  # ~1-2 min (134 s under load 11): every scene compiles its own engine alone
def test_scene_lockstep_equals_run_greedy_alone(tmp_path):
    """The shipped 3-link PHC search (one round per stage) on three scenes in lockstep with
    the scene as data, against ``run_greedy`` alone on each scene (its own engine, the scene
    folded into the program)."""
    from jaxbrach.search._batch import greedy_runs

    probs = _scenes(tmp_path, "phc", tiny=False)
    together = greedy_runs({lab: (p, p.initial_points(), dict(max_rounds=1, mode="paired"))
                            for lab, p in probs.items()}, scenes=True)
    for lab, p in probs.items():
        _same_search(together[lab], run_greedy(p, p.initial_points(), max_rounds=1,
                                               mode="paired"))


@pytest.mark.slow  # ~3-10 min (10.5 min under load 10): compiles LBFGSB vmapped and alone
def test_scene_gradient_batch_agrees_with_runs_alone(tmp_path):
    """Every scene's staged LBFGSB run as one vmapped batch ends where each alone ends
    (``run_gradient``, scene folded in), to rounding, with the same evaluation counts."""
    from jaxbrach.search._batch import gradient_runs
    from jaxbrach.search._run import run_gradient

    probs = _scenes(tmp_path, "fhc", tiny=True)
    batch = gradient_runs({lab: (p, "lbfgsb", p.initial_points()) for lab, p in probs.items()},
                          max_steps=3, scenes=True)
    for lab, p in probs.items():
        alone = run_gradient(p, p.initial_points(), method="lbfgsb", max_steps=3)
        np.testing.assert_allclose(batch[lab].points, alone.points, rtol=1e-7, atol=1e-7)
        assert [s.rollouts for s in batch[lab].stages] == [s.rollouts for s in alone.stages]
        np.testing.assert_allclose([s.cost for s in batch[lab].stages],
                                   [s.cost for s in alone.stages], rtol=1e-7)

"""Greedy searches in lockstep decide exactly what they decide alone (issue 11 §3)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from jaxbrach.search._greedy import GreedySettings, greedy_search, greedy_steps
from jaxbrach.search._lockstep import PhysicsEngine, StageRows, run_lockstep, tagged
from jaxbrach.search._problem import load_problem
from jaxbrach.search._run import greedy_run_steps, run_greedy

CFG = "configs/search/three_link.toml"
ROOT = Path(__file__).resolve().parents[1]


def settings(J=3, n=5, **kw):
    base = dict(step=[0.25] * J, lower=[-3.0] * J, upper=[3.0] * J, columns=(0, n),
                max_moves=3, max_rounds=50)
    base.update(kw)
    return GreedySettings(**base)


class Batched:
    """One engine answering every request of a round in one vectorised call, with noise of
    ~1e-14 that depends on the row's position in the whole batch (as padding and batch
    composition may change rounding): the improvement margin must make it irrelevant."""

    def __init__(self):
        self.calls = 0

    def evaluate(self, requests):
        self.calls += 1
        allc = np.concatenate([c for _, c, _ in requests])
        pos = np.arange(len(allc))
        noise = 1e-14 * np.cos(pos * 1.7 + len(allc))
        out, k = [], 0
        for rows, c, _ in requests:
            out.append(rows.f(c) + noise[k:k + len(c)])
            k += len(c)
        return out


@dataclasses.dataclass(eq=False)
class Objective:
    f: object
    engine: object


def quadratic(target):
    return lambda c: np.sum((c - target) ** 2, axis=(1, 2))


def wavy(seed):
    rng = np.random.default_rng(seed)
    a, ph = rng.uniform(0.5, 3.0, (3, 5)), rng.uniform(0, 2 * np.pi, (3, 5))
    return lambda c: np.floor(4 * (np.sum(np.sin(a * c + ph), axis=(1, 2))
                                   + 0.05 * np.sum(c ** 2, axis=(1, 2)))) / 4


@pytest.mark.parametrize("mode", ["batched", "paired", "sequential"])
def test_lockstep_equals_alone_two_objectives(mode):
    rng = np.random.default_rng(3)
    objectives = {"quad": quadratic(rng.uniform(-2, 2, (3, 5))), "wavy0": wavy(0),
                  "wavy1": wavy(1)}
    cols = {"quad": (0, 5), "wavy0": (1, 4), "wavy1": (0, 5)}
    x0 = np.zeros((3, 5))
    engine = Batched()

    def search(name):
        return tagged(Objective(objectives[name], engine),
                      greedy_steps(x0, settings(columns=cols[name]), mode=mode))

    together = run_lockstep({n: search(n) for n in objectives})
    per = {"batched": 6, "paired": 2, "sequential": 1}[mode]  # rows per request
    # one call per round, as many rounds as the longest search has requests
    assert engine.calls == max(st.rollouts // per for st in together.values())
    for name in objectives:
        alone = greedy_search(lambda c, col, f=objectives[name]: f(c), x0,
                              settings(columns=cols[name]), mode=mode)
        st = together[name]
        assert st.done and st.decisions > 5
        np.testing.assert_array_equal(st.points, alone.points)
        assert st.accepted == alone.accepted
        assert (st.rollouts, st.rollouts_needed) == (alone.rollouts, alone.rollouts_needed)
        np.testing.assert_allclose([c for _, c in st.history], [c for _, c in alone.history],
                                   rtol=1e-12)


def test_lockstep_stops_and_reports():
    engine = Batched()
    seen = []
    gens = {n: tagged(Objective(quadratic(np.full((3, 5), k + 1.0)), engine),
                      greedy_steps(np.zeros((3, 5)), settings(max_rounds=1)))
            for k, n in enumerate("ab")}
    out = run_lockstep(gens, progress=seen.append)
    assert set(out) == {"a", "b"} and all(st.done for st in out.values())
    assert seen and seen[0]["live"] == ["a", "b"] and seen[0]["rows"] == 12
    assert [r["round"] for r in seen] == list(range(1, len(seen) + 1))


@pytest.mark.slow  # ~30-60 s: compiles the 3-link physics rows once
def test_physics_lockstep_equals_alone():
    """Three 3-link searches of different objectives (PHC SFD: energy and gesture; PHC GRP
    with two weightings: distance and gesture) from different starts, in one batched
    physics call per round, against each alone (the same engine, one search per call)."""
    p = load_problem(CFG, "phc")
    engine = PhysicsEngine(p, buckets=(32,))
    sfd, grp = p.stage("SFD"), p.stage("GRP")
    grp2 = dataclasses.replace(grp, w_distance=3 * grp.w_distance, w_gesture=0.5)
    rng = np.random.default_rng(0)
    lim = np.asarray([float(p.model.torque_limit[j]) for j in p.joints])[:, None]
    starts = {"sfd": p.initial_points(), "grp": np.clip(rng.normal(0, 2, p.shape), -lim, lim),
              "grp2": p.initial_points()}
    stages = {"sfd": sfd, "grp": grp, "grp2": grp2}

    def search(name):
        st = stages[name]
        kw = p.greedy_kwargs(st)
        kw["max_rounds"] = 1
        return tagged(StageRows(p, st, engine=engine),
                      greedy_steps(starts[name], GreedySettings(**kw)))

    together = run_lockstep({n: search(n) for n in stages})
    calls = engine.calls
    assert calls < sum(st.decisions for st in together.values())
    for name in stages:
        alone = run_lockstep({name: search(name)})[name]
        st = together[name]
        assert st.decisions > 5 and st.accepted
        np.testing.assert_array_equal(st.points, alone.points)
        assert st.accepted == alone.accepted
        assert (st.rollouts, st.rollouts_needed) == (alone.rollouts, alone.rollouts_needed)
        np.testing.assert_allclose([c for _, c in st.history], [c for _, c in alone.history],
                                   rtol=1e-12)
    # a staged run (three stages) in lockstep with another equals run_greedy alone
    runs = run_lockstep({"a": greedy_run_steps(p, p.initial_points(), max_rounds=1,
                                               mode="paired"),
                         "b": greedy_run_steps(p, starts["grp"], max_rounds=1, mode="paired")})
    alone = run_greedy(p, p.initial_points(), max_rounds=1, mode="paired")
    np.testing.assert_array_equal(runs["a"].points, alone.points)
    assert runs["a"].rollouts == alone.rollouts
    assert [s.cost for s in runs["a"].stages] == pytest.approx(
        [s.cost for s in alone.stages], rel=1e-12)
    batched = run_greedy(p, p.initial_points(), max_rounds=1, mode="batched")
    np.testing.assert_array_equal(batched.points, alone.points)  # modes: same decisions
    assert batched.rollouts > alone.rollouts


@pytest.mark.slow  # ~2-4 min: compiles both optimisers alone and vmapped (3-link)
def test_gradient_batch_agrees_with_runs_alone():
    """Staged runs of both methods, with different starts and stage counts (PHC's three,
    a GRP stage alone), as one batch: each run goes through its stages at its own pace (the
    shared evaluation outside the optimisers' steps, ``_gradient._build_split``; LBFGSB's
    line search driven from Python) and ends where it ends alone (``run_gradient``: the
    fused step), to rounding, with the same evaluation counts."""
    import dataclasses

    from jaxbrach.search._batch import gradient_runs
    from jaxbrach.search._run import run_gradient

    p = load_problem(CFG, "phc")
    f = dataclasses.replace(p, stages=p.stages[2:])  # its GRP stage alone
    assert len(p.stages) == 3 and len(f.stages) == 1
    lim = np.asarray([float(p.model.torque_limit[j]) for j in p.joints])[:, None]
    x1 = np.clip(np.random.default_rng(1).normal(0, 1, p.shape), -lim, lim)
    jobs = {"lbfgsb_zeros": (p, "lbfgsb", p.initial_points()),
            "lbfgsb_random": (p, "lbfgsb", x1), "lbfgsb_grp": (f, "lbfgsb", x1),
            "bfgs_zeros": (p, "bfgs", p.initial_points()), "bfgs_grp": (f, "bfgs", x1)}
    batch = gradient_runs(jobs, max_steps=3)
    for label, (prob, method, x0) in jobs.items():
        alone = run_gradient(prob, x0, method=method, max_steps=3)
        assert [s.name for s in batch[label].stages] == [s.name for s in alone.stages]
        np.testing.assert_allclose(batch[label].points, alone.points, rtol=1e-7, atol=1e-7,
                                   err_msg=label)
        assert [s.rollouts for s in batch[label].stages] == [s.rollouts for s in alone.stages]
        np.testing.assert_allclose([s.cost for s in batch[label].stages],
                                   [s.cost for s in alone.stages], rtol=1e-7, err_msg=label)
    # line searches of different lengths: the rows went their own way
    assert ([s.rollouts for s in batch["lbfgsb_zeros"].stages]
            != [s.rollouts for s in batch["lbfgsb_random"].stages])


@pytest.mark.slow  # ~20-40 s: compiles the 3-link physics rows with springs and margin
def test_physics_rows_equal_the_exact_cost_with_margin_and_joint_limits(tmp_path):
    """The lockstep engine's cost of a candidate is the exact stage cost of its rollout
    (``_objectives.stage_cost``) also with a grasp margin and joint-range springs on."""
    import jax.numpy as jnp

    from jaxbrach.search._objectives import rollout, stage_cost

    src = (ROOT / CFG).read_text().replace(
        'start_from = "', f'start_from = "{ROOT / "configs/search"}/').replace(
        'controller = "', f'controller = "{ROOT / "configs/search"}/')
    src = src.replace("[search]\n", "[search]\ngrasp_margin = 0.75\n", 1)
    src += "\n[joint_limits]\ndeflection_deg = 20.0\ndamping_ratio = 0.3\n"
    (tmp_path / "s.toml").write_text(src)
    p = load_problem(tmp_path / "s.toml", "phc")
    assert p.grasp_margin == 0.75 and p.limits is not None and p.margin_weight > 0
    engine = PhysicsEngine(p, buckets=(8,))
    rng = np.random.default_rng(1)
    lim = np.asarray([float(p.model.torque_limit[j]) for j in p.joints])[:, None]
    base = np.clip(rng.normal(0, 3, p.shape), -lim, lim)
    col = 5
    cands = np.repeat(base[None], 4, axis=0)
    cands[:, :, col] += rng.normal(0, 2, (4, p.shape[0]))
    for st in p.stages:
        got = engine.evaluate([(StageRows(p, st, engine=engine), cands, col)])[0]
        want = [float(stage_cost(p, st, rollout(p, jnp.asarray(c)))) for c in cands]
        np.testing.assert_allclose(got, want, rtol=1e-10, err_msg=st.name)

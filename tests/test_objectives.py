"""Heuristic-control objectives (thesis §5.1-5.6): terms by hand, sign convention, staging by
Greville abscissa, fast == plain evaluator, surrogate limit and gradient, config errors.

Evaluators compile per (problem, stage), gradients per function: the default suite checks
one stage of the evaluators; the other stages, the surrogate (it only feeds the gradient
baselines) and the gradients are slow tests (.ci/run runs them after the default suite)."""

import dataclasses
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbrach import ConfigError
from jaxbrach import energy as jb_energy
from jaxbrach.dynamics import palm
from jaxbrach.search import _objectives as ob
from jaxbrach.search._problem import greville_abscissae, load_problem, phase_columns
from jaxbrach.sim import Trajectory

ROOT = Path(__file__).resolve().parents[1]
START3 = ROOT / "configs/experiments/free_swing_three_link.toml"
CTRL3 = ROOT / "configs/controllers/three_link_tailored_v1.toml"  # the thesis angles (eqs 4.2-4.7)

# a short 3-link problem: T = 0.4 s (80 steps of 5 ms), 6 points; xi = [0, h/3, h, 2h, 8h/3, 3h]
# with h = T/3 puts points 0-2 in SFD (< 0.15 s), 3 in SFU (< 0.3 s), 4-5 in GRP
SHORT = f"""
[search]
start_from = "{START3}"
controller = "{CTRL3}"
duration_s = 0.4
n_points = 6
[phases]
SFD_end_s = 0.15
SFU_end_s = 0.30
[surrogate]
temperature_m = 0.005
gesture_eps_rad = 0.01
[greedy]
step_Nm = {{ TK = 1.6, LA = 1.2 }}
max_moves = 5
max_rounds = 20
[phc.SFD]
energy = 1.5
gesture = 2.0
[phc.SFU]
energy = 0.5
gesture = 3.0
[phc.GRP]
distance = 40.0
gesture = 1.5
[fhc]
distance = 50.0
gesture = 0.5
[pfhc.SFD]
distance = 30.0
gesture = 2.5
[pfhc.SFU]
distance = 30.0
gesture = 1.0
[pfhc.GRP]
distance = 30.0
gesture = 1.0
"""


def write(tmp_path, text, name="search.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def short_path(tmp_path_factory):
    return write(tmp_path_factory.mktemp("search"), SHORT)


@pytest.fixture(scope="module")
def problems(short_path):
    return {s: load_problem(short_path, s) for s in ("phc", "fhc", "pfhc")}


# ------------------------------------------------------------------ geometry by hand

def hand_points(model, q):
    """Shoulder, palm and link COMs of the 3-link (RA from the bar; TK and LA at the shoulder)."""
    a, b, c = (float(x) for x in q)
    L, cm = np.asarray(model.length), np.asarray(model.com)

    def u(phi):
        return np.array([math.sin(phi), -math.cos(phi)])
    sh = L[0] * u(a)
    return {"shoulder": sh, "palm": sh + L[2] * u(a + b + c),
            "coms": [cm[0] * u(a), sh + cm[1] * u(a + b), sh + cm[2] * u(a + b + c)]}


def hand_kinetic_rigid(model, q, omega):
    """K of the body turning rigidly about the bar at ``omega``: 1/2 w^2 sum(I + m r^2)."""
    m, inertia = np.asarray(model.mass), np.asarray(model.inertia)
    r = hand_points(model, q)["coms"]
    return 0.5 * omega ** 2 * sum(inertia[i] + m[i] * r[i] @ r[i] for i in range(3))


def hand_potential(model, q):
    m, coms = np.asarray(model.mass), hand_points(model, q)["coms"]
    return float(model.gravity) * sum(m[i] * c[1] for i, c in enumerate(coms))


def hand_gesture(problem, phase, q):
    """Eq. 5.1 over TK and LA with eqs 4.2-4.7's desired angles (no wrap needed here)."""
    a, b, c = (float(x) for x in q)
    if phase == "SFD":                      # TK = LA = 0
        return abs(b) + abs(c)
    if phase == "SFU":                      # TK vertical (-theta_ra), LA at 180 deg
        return abs(-a - b) + abs(math.pi - c)
    pts = hand_points(problem.model, q)     # GRP: TK vertical, LA pointing at the target
    d = np.asarray(problem.scene.target_bar) - pts["shoulder"]
    la = math.atan2(d[0], -d[1]) - (a + b)
    return abs(-a - b) + abs(la - c)


@jax.jit
def _energies(model, q, qd):
    return jax.vmap(lambda a, b: jb_energy(model, a, b))(q, qd)


def constructed_trajectory(problem, omega=1.3, resolved=True):
    """A Trajectory on the problem's grid with q moving linearly and the velocity of a rigid
    turn about the bar (not a solution of the dynamics: the terms only read the samples).
    Its work is the energy change (``resolved``: the work-energy identity holds exactly,
    as the searches' accuracy guard asks) or zero (the guard refuses it)."""
    n = problem.n_steps + 1
    t = np.arange(n) * problem.dt
    s = t / t[-1]
    q = np.stack([-0.9 + 1.6 * s, 0.4 - 0.5 * s, 0.3 + 1.2 * s], axis=1)
    qd = np.tile([omega, 0.0, 0.0], (n, 1))
    z = jnp.zeros((n, 3))
    ke, pe = _energies(problem.model, jnp.asarray(q), jnp.asarray(qd))
    work = (ke + pe) - (ke[0] + pe[0]) if resolved else jnp.zeros(n)
    return Trajectory(t=jnp.asarray(t), q=jnp.asarray(q), qd=jnp.asarray(qd), tau=z,
                      work=work, failed_at=jnp.asarray(jnp.inf))


@pytest.mark.slow  # the default suite's 3-minute budget
def test_unresolved_rollouts_are_refused(problems):
    """A rollout whose work-energy residual exceeds 1e-4 of its peak kinetic energy (the
    same constructed motion with no work recorded) costs inf in every stage, exact and
    smooth; with the identity kept it costs a finite number."""
    pr = problems["fhc"]
    st = pr.stages[0]
    good = constructed_trajectory(pr)
    bad = constructed_trajectory(pr, resolved=False)
    assert np.isfinite(float(ob.stage_cost(pr, st, good)))
    assert float(ob.stage_cost(pr, st, bad)) == math.inf
    r, ke = jax.jit(ob.residual_upto)(pr.model, bad.q, bad.qd, bad.work,
                                      jnp.ones(bad.t.shape, bool))
    assert float(r) > 1e-3 * float(ke) and bool(ob.unresolved(r, ke))
    # the search's bound is a tenth of the reports' 1e-3: a residual between them is refused
    assert bool(ob.unresolved(5e-4 * ke, ke)) and not bool(ob.unresolved(5e-5 * ke, ke))


def test_terms_by_hand(problems):
    pr = problems["phc"]
    model = pr.model
    q = jnp.array([0.35, -0.6, 1.1])
    np.testing.assert_allclose(float(ob.palm_distance(pr, q)), np.linalg.norm(
        hand_points(model, q)["palm"] - np.asarray(pr.scene.target_bar)), rtol=1e-12)
    sfd, sfu = pr.stage("SFD"), pr.stage("SFU")
    qd = jnp.array([2.0, 0.0, 0.0])
    np.testing.assert_allclose(float(ob.energy_term(pr, sfd, q, qd)),
                               hand_kinetic_rigid(model, q, 2.0), rtol=1e-12)
    np.testing.assert_allclose(float(ob.energy_term(pr, sfu, q, qd)), hand_potential(model, q),
                               rtol=1e-12)
    for phase, row in (("SFD", 1), ("SFU", 2), ("GRP", 5)):
        np.testing.assert_allclose(float(ob.gesture(pr, row, q)), hand_gesture(pr, phase, q),
                                   rtol=1e-12)


def test_stage_costs_on_a_constructed_trajectory(problems):
    omega = 1.3
    for strategy, pr in problems.items():
        tr = constructed_trajectory(pr, omega)
        q = np.asarray(tr.q)
        d = np.array([np.linalg.norm(hand_points(pr.model, x)["palm"]
                                     - np.asarray(pr.scene.target_bar)) for x in q])
        i0, i1 = pr.phase_ends[1][2], pr.n_steps          # GRP window: SFU end .. T
        i_d = i0 + int(np.argmin(d[i0:i1 + 1]))
        for st in pr.stages:
            if st.energy_kind == "kinetic":
                E = hand_kinetic_rigid(pr.model, q[st.i_end], omega)
            else:
                E = hand_potential(pr.model, q[st.i_end])
            i_g = i_d if st.name in ("GRP", "ALL") else st.i_end
            G = hand_gesture(pr, st.gesture_phase, q[i_g])
            want = -st.w_energy * E + st.w_gesture * G + st.w_distance * d[i_d]
            got = float(ob.stage_cost(pr, st, tr))
            np.testing.assert_allclose(got, want, rtol=1e-12, err_msg=f"{strategy} {st.name}")
            terms = ob.stage_terms(pr, st, tr)
            np.testing.assert_allclose(float(terms["distance_m"]), d[i_d], rtol=1e-12)
            np.testing.assert_allclose(float(terms["distance_time_s"]), i_d * pr.dt, atol=1e-12)
            assert float(terms["cost"]) == got
            # a blow-up before T costs inf, also one after the stage's own phase end
            for k in (st.i_end, min(st.i_end + 1, pr.n_steps), pr.n_steps):
                failed = dataclasses.replace(tr, failed_at=jnp.asarray(k * pr.dt))
                assert float(ob.stage_cost(pr, st, failed)) == math.inf, (st.name, k)


def test_sign_convention(problems):
    """Greater-is-better terms (energy) enter negatively, lower-is-better ones positively."""
    pr = problems["phc"]
    tr = constructed_trajectory(pr, 1.0)
    sfd, grp = pr.stage("SFD"), pr.stage("GRP")
    assert sfd.w_energy > 0 and grp.w_distance > 0 and sfd.w_gesture > 0
    faster = constructed_trajectory(pr, 2.0)                    # 4x the kinetic energy
    k1 = hand_kinetic_rigid(pr.model, tr.q[sfd.i_end], 1.0)
    drop = float(ob.stage_cost(pr, sfd, tr)) - float(ob.stage_cost(pr, sfd, faster))
    np.testing.assert_allclose(drop, sfd.w_energy * 3 * k1, rtol=1e-12)  # more K: lower cost
    terms = ob.stage_terms(pr, grp, tr)
    np.testing.assert_allclose(float(terms["cost"]), grp.w_distance * float(terms["distance_m"])
                               + grp.w_gesture * float(terms["gesture_rad"]), rtol=1e-12)
    far = dataclasses.replace(pr, scene=dataclasses.replace(
        pr.scene, target_bar=pr.scene.target_bar + jnp.array([0.5, 0.0])))
    assert float(ob.stage_terms(far, grp, tr)["distance_m"]) > float(terms["distance_m"])


def test_columns_by_greville_abscissa(problems):
    # n = 6 on [0, 1]: knots 0,0,0,0,1/3,2/3,1,1,1,1 -> xi_j = mean of knots j+1..j+3
    xi = greville_abscissae(6, 0.0, 1.0)
    np.testing.assert_allclose(xi, [0, 1 / 9, 1 / 3, 2 / 3, 8 / 9, 1], atol=1e-15)
    assert phase_columns(6, 1.0, {"SFD": 0.3, "SFU": 0.7}) == {
        "SFD": (0, 2), "SFU": (2, 4), "GRP": (4, 6)}
    # spans are half open: an abscissa on a phase end belongs to the next phase
    assert phase_columns(6, 1.0, {"SFD": 1 / 3, "SFU": 0.7})["SFU"] == (2, 4)
    assert phase_columns(6, 1.0, {"SFD": 0.34, "SFU": 0.7})["SFD"] == (0, 3)
    # the short problem (module docstring of SHORT)
    pr = problems["pfhc"]
    assert [s.columns for s in pr.stages] == [(0, 3), (3, 4), (4, 6)]
    assert problems["fhc"].stages[0].columns == (0, 6)
    # every stage's rollouts run to T (the accuracy guard covers the whole interval)
    assert [s.i_stop for s in problems["phc"].stages] == [80, 80, 80]
    assert [s.i_stop for s in pr.stages] == [80, 80, 80]
    assert pr.support_start_step(4) == math.floor(0.4 / 3 / pr.dt) - 1


@pytest.mark.parametrize("strategy,name", [
    # all slow (~15 s each: two evaluators compiled); the fast evaluator stays in the
    # default suite through tests/test_search_physics.py's batched-equals-sequential check
    pytest.param("fhc", "ALL", marks=pytest.mark.slow),
    pytest.param("phc", "SFD", marks=pytest.mark.slow),
    pytest.param("pfhc", "SFU", marks=pytest.mark.slow),
])
def test_fast_evaluator_matches_plain(problems, rng, strategy, name):
    pr = problems[strategy]
    st = pr.stage(name)
    fast, plain = ob.make_evaluator(pr, st), ob.make_evaluator(pr, st, fast=False)
    base = rng.normal(0.0, 4.0, pr.shape)
    for col in (0, 3, 5, 2):   # back to an earlier column: the cached prefix is renewed
        cands = np.repeat(base[None], 3, axis=0)
        cands[:, :, col] += rng.normal(0.0, 3.0, (3, 2))
        a, b = fast(cands, col), plain(cands, col)
        assert a.shape == (3,) and np.all(np.isfinite(a))
        np.testing.assert_allclose(a, b, rtol=1e-9, err_msg=f"{name} column {col}")
        base[0, col] += 1.0    # the next call has a different base
    np.testing.assert_allclose(a[0], float(ob.stage_cost(pr, st, ob.rollout(pr, cands[0]))),
                               rtol=1e-9)
    cands = np.repeat(base[None], 3, axis=0)
    cands[2, 1, 4] += 1.0
    cands[0, 1, 4] = np.nan    # a candidate whose torque is not a number blows up
    a, b = fast(cands, 4), plain(cands, 4)
    assert a[0] == b[0] == math.inf and np.isfinite(a[1:]).all()
    np.testing.assert_allclose(a[1:], b[1:], rtol=1e-9)
    with pytest.raises(ValueError, match="candidates: expected shape"):
        fast(np.zeros((3, 2, 5)), 0)


@pytest.mark.slow  # ~15 s: two evaluators compiled
def test_fast_evaluator_splits_an_off_grid_release_like_the_rollout(problems, rng):
    """With a holding bar released inside a step, the fast evaluator's steps split there as
    ``simulate``'s do: its costs equal the plain evaluator's (a rollout) and the rollout's
    own stage cost."""
    import jaxbrach as jb

    pr = problems["fhc"]
    rel = 3.4 * pr.dt  # inside the fourth step
    pr = dataclasses.replace(pr, hold=jb.HoldingBar(
        bar=pr.scene.rear_bar, kp=jnp.array([800.0, 800.0]), kd=jnp.array([15.0, 15.0]),
        release=jnp.asarray(rel)))
    st = pr.stage("ALL")
    fast, plain = ob.make_evaluator(pr, st), ob.make_evaluator(pr, st, fast=False)
    cands = rng.normal(0.0, 4.0, (3, *pr.shape))
    a, b = fast(cands, 0), plain(cands, 0)
    assert np.all(np.isfinite(a))
    np.testing.assert_allclose(a, b, rtol=1e-9)
    np.testing.assert_allclose(a[0], float(ob.stage_cost(pr, st, ob.rollout(pr, cands[0]))),
                               rtol=1e-9)


def test_gradient_baselines_exact_cost_is_the_greedy_ruler(problems, rng):
    """The exact cost the gradient baselines report (``_gradient.staged_costs``, the stage
    as traced numbers, one compiled program for every stage) equals ``stage_cost`` (the
    stage as Python constants) on the same points, for every stage of every strategy."""
    from jaxbrach.search._gradient import _exact_cost, stage_params

    for strategy, pr in problems.items():
        exact = _exact_cost(pr)
        points = rng.normal(0.0, 5.0, pr.shape)
        traj = ob.rollout(pr, points)
        for st in pr.stages:
            a = float(exact(stage_params(st), jnp.asarray(points)))
            b = float(ob.stage_cost(pr, st, traj))
            assert np.isfinite(b), (strategy, st.name)
            np.testing.assert_allclose(a, b, rtol=1e-12, err_msg=f"{strategy} {st.name}")


@pytest.mark.parametrize("name, chunks", [
    pytest.param("SFD", (None,), marks=pytest.mark.slow),  # compiles two evaluators
    pytest.param("SFD", (1, 10_000), marks=pytest.mark.slow),
    pytest.param("GRP", (None,), marks=pytest.mark.slow)])
def test_staged_surrogate_is_surrogate_cost(problems, rng, monkeypatch, name, chunks):
    """The smooth cost the gradient baselines minimise (``_gradient.staged_costs``: the
    stage as traced numbers, the gesture term over the whole trajectory in checkpointed
    chunks of ``GESTURE_CHUNK`` samples, None: as shipped) equals ``surrogate_cost`` (the
    stage as Python constants, one vmap over the window), in value and gradient; SFD's
    gesture is at the closest approach, GRP's at the stage's end."""
    from jaxbrach.backend import gradient_options
    from jaxbrach.search import _gradient
    from jaxbrach.search._gradient import stage_params, staged_costs

    opts = gradient_options()  # as the searches compile them
    pr = problems["pfhc"]
    points = jnp.asarray(rng.normal(0.0, 5.0, pr.shape))
    st = pr.stage(name)
    ref_v, ref_g = jax.jit(jax.value_and_grad(lambda p: ob.surrogate_cost(pr, st, p)),
                           compiler_options=opts)(points)
    assert np.isfinite(ref_v) and np.any(ref_g != 0)
    for chunk in chunks:
        if chunk is not None:
            monkeypatch.setattr(_gradient, "GESTURE_CHUNK", chunk)
        v, g = jax.jit(jax.value_and_grad(
            lambda p: staged_costs(pr, stage_params(st), p)[0]), compiler_options=opts)(points)
        np.testing.assert_allclose(v, ref_v, rtol=1e-12, err_msg=f"{name} {chunk}")
        np.testing.assert_allclose(g, ref_g, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref_g)),
                                   err_msg=f"{name} {chunk}")


@pytest.mark.slow  # the surrogate only feeds the gradient baselines (slow tests too)
def test_surrogate_tends_to_exact(problems, rng):
    points = rng.normal(0.0, 5.0, problems["phc"].shape)
    for pr, name in ((problems["fhc"], "ALL"), (problems["pfhc"], "SFD")):
        st = pr.stage(name)
        exact = float(ob.stage_cost(pr, st, ob.rollout(pr, points)))
        cold = dataclasses.replace(pr, temperature=1e-9, gesture_eps=1e-9)
        np.testing.assert_allclose(float(ob.surrogate_cost(cold, st, points)), exact, rtol=1e-7)
        warm = float(ob.surrogate_cost(pr, st, points))
        assert warm != exact and abs(warm - exact) < 0.05 * abs(exact)


@pytest.mark.slow  # ~10 s: compiles the gradient of a rollout (test_integration checks one)
def test_surrogate_has_a_finite_gradient(problems, rng):
    points = rng.normal(0.0, 5.0, problems["phc"].shape)
    pr = problems["fhc"]   # soft closest approach and soft-argmin-weighted gesture
    g = jax.jit(jax.grad(ob.surrogate_cost, argnums=2), static_argnums=(0, 1))(
        pr, pr.stage("ALL"), points)
    assert g.shape == pr.shape and np.all(np.isfinite(g)) and np.any(g != 0)


def _reach_problems():
    """The 9-link FHC problem at its start (the target out of reach) and with the target
    moved within reach of the arm."""
    pr = load_problem(ROOT / "configs/search/nine_link.toml", "fhc")
    far = pr.q0                                           # the start: the target out of reach
    near = dataclasses.replace(pr, gesture_params=dataclasses.replace(
        pr.gesture_params, target=palm(pr.model, far) + jnp.array([-0.05, 0.03])))
    return far, (pr, near)


def test_nine_link_reach_gesture_exact():
    """The GRP row's two-link reach: the smoothed gesture tends to the exact value, in and
    out of reach."""
    far, problems = _reach_problems()
    for p in problems:
        exact = float(ob.gesture(p, 5, far))
        np.testing.assert_allclose(float(ob.gesture(p, 5, far, 1e-12)), exact, atol=1e-9)


@pytest.mark.slow  # ~5 s: two gradients compiled; they feed the gradient baselines only
def test_nine_link_reach_gesture_gradient_finite():
    """A finite gradient in and out of reach (the clipped inverse kinematics alone gives
    NaN out of reach)."""
    far, problems = _reach_problems()
    for p in problems:
        g = jax.jit(jax.grad(lambda q, p=p: ob.gesture(p, 5, q, 0.01)))(far)
        assert np.all(np.isfinite(g))


def test_shipped_configs_load():
    nine = {s: load_problem(ROOT / "configs/search/nine_link.toml", s)
            for s in ("phc", "fhc", "pfhc")}
    assert [s.columns for s in nine["phc"].stages] == [(0, 6), (6, 9), (9, 12)]
    assert [s.equation for s in nine["pfhc"].stages] == ["5.9", "5.10", "5.11"]
    kw = nine["phc"].greedy_kwargs(nine["phc"].stage("GRP"))
    assert kw["columns"] == (9, 12) and len(kw["step"]) == 8 and kw["upper"][1] == 40.0
    three = load_problem(ROOT / "configs/search/three_link.toml", "phc")
    assert [s.equation for s in three.stages] == ["5.2", "5.3", "5.4"]
    with pytest.raises(ConfigError, match=r"three_link.toml: fhc: expected a \[fhc\] table"):
        load_problem(ROOT / "configs/search/three_link.toml", "fhc")


@pytest.mark.parametrize("old, new, strategy, match", [
    (None, None, "ga", r"strategy: expected one of \['fhc', 'pfhc', 'phc'\], got 'ga'"),
    ("[phc.SFU]\nenergy = 0.5\n", "[phc.SFU]\n", "phc", r"phc\.SFU\.energy: expected the energy "
     r"weight of eq\. 5\.3"),
    ("[fhc]\ndistance = 50.0", "[fhc]\ndistance = -50.0", "fhc",
     r"fhc\.distance: expected a non-negative number"),
    ("SFU_end_s = 0.30", "SFU_end_s = 0.10", "phc", r"phases\.SFU_end_s: expected a time after "
     r"SFD_end_s"),
    ("SFU_end_s = 0.30", "SFU_end_s = 0.50", "phc", r"phases\.SFU_end_s: expected a time before"),
    ("n_points = 6", "n_points = 2", "phc", r"search\.n_points: expected enough control points"),
    ("TK = 1.6, ", "", "pfhc", r"greedy\.step_Nm\.TK: expected a step"),
    ("[pfhc.GRP]\n", "[pfhc.GRP]\nenergy_kind = \"heat\"\n", "pfhc", r"pfhc\.GRP\.energy_kind"),
])
def test_bad_configs_name_the_field(tmp_path, old, new, strategy, match):
    text = SHORT if old is None else SHORT.replace(old, new)
    assert old is None or text != SHORT
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=match) as err:
        load_problem(path, strategy)
    assert str(path) in str(err.value)

"""Ladders: re-rooting, the catch, the hand-over, configs and a short traverse (float64)."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import jaxbrach as jb  # noqa: E402
import jaxbrach.ladder  # noqa: E402
from jaxbrach._errors import ConfigError  # noqa: E402
from jaxbrach.cli import main  # noqa: E402
from jaxbrach.dynamics import link_frames, palm, palm_velocity, point_jacobian  # noqa: E402
from jaxbrach.ladder import (  # noqa: E402
    angular_momentum,
    catch,
    kinetic_energy,
    load_ladder,
    map_state,
    mirror_map,
    permuted,
    reroot,
)

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
MODELS = ["nine_link", "three_link"]
DYNAMIC_FIELDS = ("mass", "length", "com", "inertia", "attach")


@pytest.fixture(scope="module", params=MODELS)
def model(request):
    return jb.load_model(request.param).astype(jnp.float64)


def test_rerooted_tree_is_the_mirrored_model(model):
    rr = reroot(model, model.grasp_link, "distal")
    perm = mirror_map(rr, model)
    mirrored = permuted(rr.model, perm)
    for f in DYNAMIC_FIELDS:
        np.testing.assert_allclose(getattr(mirrored, f), getattr(model, f), rtol=0,
                                   atol=1e-15, err_msg=f)
    assert mirrored.parents == model.parents and mirrored.actuated == model.actuated
    assert (mirrored.grasp_link, mirrored.trunk_link, mirrored.shoulder_link) == (
        model.grasp_link, model.trunk_link, model.shoulder_link)
    # the holding arm is the old grasping arm (LA / LLA+LUA), the new grasping arm the old
    # holding arm, named by the left/right swap
    names = [rr.model.names[p] for p in perm]
    assert names[0] == model.names[model.grasp_link]
    assert names[model.grasp_link] == model.names[0]
    # each physical joint keeps its own torque limit: the new pivot is passive, the joint
    # between the new root and its child is the old grasp link's joint (the elbow/shoulder)
    assert float(rr.model.torque_limit[0]) == 0.0 and not rr.model.actuated[0]
    g = model.grasp_link
    assert float(rr.model.torque_limit[1]) == float(model.torque_limit[g])


def test_reroot_twice_is_the_original(model):
    rr = reroot(model, model.grasp_link, "distal")
    back = reroot(rr.model, rr.model.grasp_link, "distal")
    order = [rr.order[k] for k in back.order]
    assert order == list(range(model.n)) and not any(
        a ^ b for a, b in zip([rr.flipped[k] for k in back.order], back.flipped, strict=True))
    for f in (*DYNAMIC_FIELDS, "torque_limit"):
        np.testing.assert_allclose(getattr(back.model, f), getattr(model, f), atol=1e-15)


def _batch(model, n, seed):
    rng = np.random.default_rng(seed)
    return (jnp.asarray(rng.uniform(-1.5, 1.5, (n, model.n))),
            jnp.asarray(rng.uniform(-4.0, 4.0, (n, model.n))))


def test_transition_agrees_between_roots(model):
    """Link ends, kinetic energy (pivot moving with the palm) and potential energy of the
    same motion described from either root agree to 1e-12."""
    rr = reroot(model, model.grasp_link, "distal")
    flip = np.asarray(rr.flipped)
    order = np.asarray(rr.order)

    @jax.jit
    @jax.vmap
    def both(q, qd):
        anchor, qn, qdn, v = map_state(model, rr, q, qd)
        new = rr.model.replace(anchor=anchor)
        fo, fn = link_frames(model, q), link_frames(new, qn)
        prox = jnp.where(flip[:, None], fo["distal"][order], fo["proximal"][order])
        dist = jnp.where(flip[:, None], fo["proximal"][order], fo["distal"][order])
        ends = jnp.max(jnp.abs(jnp.stack([fn["proximal"] - prox, fn["distal"] - dist])))
        # about the fixed pivot, the angular momentum is the momentum conjugate to q[0]
        p0 = jax.grad(lambda v: kinetic_energy(model, q, v))(qd)[0]
        return (ends, jnp.max(jnp.abs(palm(new, qn) - model.anchor)),
                kinetic_energy(model, q, qd), jb.energy(model, q, qd)[0],
                kinetic_energy(new, qn, qdn, v), jb.energy(new, qn, qdn)[1],
                jb.energy(model, q, qd)[1], angular_momentum(model, q, qd, model.anchor), p0)

    ends, pivot, ke_old, ke_ref, ke_new, pe_new, pe_old, L, p0 = both(*_batch(model, 8, 0))
    np.testing.assert_allclose(L, p0, rtol=1e-12)
    assert float(ends.max()) < 1e-12 and float(pivot.max()) < 1e-12
    np.testing.assert_allclose(ke_old, ke_ref, rtol=1e-12)
    np.testing.assert_allclose(ke_new, ke_old, rtol=0, atol=1e-12 * max(1.0, float(
        ke_old.max())))
    np.testing.assert_allclose(pe_new, pe_old, atol=1e-12)


def test_catch_keeps_angular_momentum_and_removes_energy(model):
    qs, qds = _batch(model, 6, 1)
    for q, qd in zip(qs, qds, strict=True):
        c = catch(model, q, qd)
        assert abs(c.momentum_after - c.momentum_before) < 1e-12 * max(
            1.0, abs(c.momentum_before))
        assert c.energy_lost >= -1e-12
        np.testing.assert_allclose(c.anchor, palm(model, q), atol=1e-14)
        np.testing.assert_allclose(c.palm_velocity, palm_velocity(model, q, qd), atol=1e-12)
        # hanging from the new pivot, the old holding hand starts at the old bar
        nxt = model.replace(anchor=jnp.asarray(c.anchor))
        np.testing.assert_allclose(palm(nxt, jnp.asarray(c.q)), model.anchor, atol=1e-12)


def test_catch_matches_the_constrained_impulse_of_the_floating_tree(model):
    """Independent check: the catch as an impulse on the old tree with its pivot freed
    (floating coordinates x = (pivot position, q)): M_f dx' = J^T lam, J x'+ = 0 solved as
    a KKT system; its link angular velocities equal the catch's."""
    rr = reroot(model, model.grasp_link, "distal")
    perm = mirror_map(rr, model)
    A = jnp.asarray(np.asarray(jb.model.topology(model.parents)[0]))
    newA = jnp.asarray(np.asarray(jb.model.topology(rr.model.parents)[0]))
    back = np.argsort(np.asarray(rr.order))
    inv = np.argsort(np.asarray(perm))

    @jax.jit
    def kkt(q, qd):
        x_dot = jnp.concatenate([jnp.zeros(2), qd])
        Mf = jax.hessian(lambda v: kinetic_energy(model, q, v[2:], v[:2]))(x_dot)
        Jp = jnp.concatenate([jnp.eye(2), point_jacobian(model, q, model.grasp_link,
                                                           model.length[model.grasp_link])],
                             axis=1)
        K = jnp.block([[Mf, -Jp.T], [Jp, jnp.zeros((2, 2))]])
        sol = jnp.linalg.solve(K, jnp.concatenate([Mf @ x_dot, jnp.zeros(2)]))
        return A @ sol[2:2 + model.n]

    qs, qds = _batch(model, 3, 2)
    for q, qd in zip(qs, qds, strict=True):
        c = catch(model, q, qd)
        phid_new = newA @ jnp.asarray(c.qd)[inv]
        np.testing.assert_allclose(phid_new[back], kkt(q, qd), atol=1e-10)


def test_point_mass_catch_is_the_impulse_on_a_mass_held_by_a_rigid_arm(model):
    """The collisional model against its own mechanics solved as a KKT system: a mass M
    at c moving at v, an impulse lam along the arm e (c - bar) that leaves no velocity
    along it, M (v+ - v) = lam e, e . v+ = 0. And the catch's books: the COM and its
    velocity as the mass-weighted link centres (their velocities by jvp)."""
    from jaxbrach.dynamics import point_position
    from jaxbrach.ladder import point_mass_catch

    rng = np.random.default_rng(5)
    for _ in range(5):
        M, c, v, bar = 10 * rng.random() + 1, rng.normal(size=2), rng.normal(size=2), \
            rng.normal(size=2)
        e = (c - bar) / np.linalg.norm(c - bar)
        K = np.block([[M * np.eye(2), -e[:, None]], [e[None, :], np.zeros((1, 1))]])
        vp = np.linalg.solve(K, np.concatenate([M * v, [0.0]]))[:2]
        ke, loss = (float(x) for x in point_mass_catch(M, jnp.asarray(c), jnp.asarray(v),
                                                          jnp.asarray(bar)))
        np.testing.assert_allclose(ke, 0.5 * M * v @ v, rtol=1e-14)
        np.testing.assert_allclose(loss, 0.5 * M * (v @ v - vp @ vp), rtol=1e-12)
    m = np.asarray(model.mass)

    def com(q):
        return sum(m[i] * point_position(model, q, i, model.com[i])
                   for i in range(model.n)) / m.sum()

    for q, qd in zip(*_batch(model, 3, 4), strict=True):
        ct = catch(model, q, qd)
        c, v = jax.jvp(com, (q,), (qd,))
        np.testing.assert_allclose(ct.com, c, atol=1e-13)
        np.testing.assert_allclose(ct.com_velocity, v, atol=1e-12)
        ke, loss = point_mass_catch(m.sum(), c, v, jnp.asarray(ct.anchor))
        np.testing.assert_allclose([ct.point_mass_kinetic, ct.point_mass_loss], [ke, loss],
                                   rtol=1e-12, atol=1e-14)
        assert 0.0 <= ct.point_mass_fraction <= 1.0 and 0.0 <= ct.loss_fraction <= 1.0


# ------------------------------------------------------------ configs

LADDER = """
[ladder]
start = "{start}"
bars = [[0.0, 0.0], [1.167722, 0.0], [2.335444, 0.0]]
[plan]
strategy = "tailored"
controller = "{controller}"
release_s = 0.1
duration_s = 1.8
"""


def _write(tmp_path, text, name="l.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture
def ladder_text():
    return LADDER.format(start=ROOT / "configs/experiments/free_swing_three_link.toml",
                         controller=ROOT / "configs/controllers/three_link_tailored_v1.toml")


@pytest.mark.parametrize("change, field", [
    (("bars = [[0.0, 0.0], [1.167722, 0.0], [2.335444, 0.0]]", "bars = [[0.0, 0.0]]"),
     "ladder.bars"),
    (("[2.335444, 0.0]]", "[2.335444, \"up\"]]"), "ladder.bars[2]"),
    (("[1.167722, 0.0], [2.335444", "[0.01, 0.0], [2.335444"), "ladder.bars[1]"),
    (('strategy = "tailored"', 'strategy = "greedy"'), "plan.strategy"),
    (('strategy = "tailored"', 'strategy = "fhc"'), "plan.search"),
    (("release_s = 0.1", "release_s = -1"), "plan.release_s"),
    (("duration_s = 1.8", "duration_s = 1e9"), "plan.duration_s"),
    (("[plan]", "[plan]\nspeed = 3"), "plan.speed"),
    (("[plan]", "[gait]\nfrom_swing = 3\n[plan]"), "gait.from_swing"),  # 2 swings
    (("[plan]", "[gait]\nsegment_s = 0\n[plan]"), "gait.segment_s"),
    (("[plan]", "[gait]\nnodes = 4\n[plan]"), "gait.nodes"),
])
def test_bad_ladder_configs_name_file_and_field(tmp_path, ladder_text, change, field):
    p = _write(tmp_path, ladder_text.replace(*change))
    with pytest.raises(ConfigError) as e:
        load_ladder(p)
    assert e.value.field == field and str(p) in str(e.value)


def test_bad_swing_tables(tmp_path, ladder_text):
    p = _write(tmp_path, ladder_text + "[[swing]]\nindex = 5\n")
    with pytest.raises(ConfigError, match="swing"):
        load_ladder(p)
    p = _write(tmp_path, ladder_text + '[[swing]]\nindex = 1\ninit = "previous"\n'
               f'strategy = "fhc"\nsearch = "{ROOT}/configs/search/three_link.toml"\n',
               "m.toml")
    with pytest.raises(ConfigError, match="init"):
        load_ladder(p)


def test_brachiate_cli_bad_config_exits_2(tmp_path, capsys, ladder_text):
    p = _write(tmp_path, ladder_text.replace("release_s = 0.1", 'release_s = "soon"'))
    assert main(["brachiate", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "plan.release_s" in err and str(p) in err and "Traceback" not in err


def test_shipped_ladders_load():
    for name in ("nine_link_regular", "nine_link_irregular", "three_link_regular"):
        cfg = load_ladder(jb.ladder.ladder_path(name))
        assert len(cfg.bars) == 10 and cfg.n_swings == 9
    irr = load_ladder(jb.ladder.ladder_path("nine_link_irregular")).bars
    gaps = np.diff(irr[:, 0])
    assert np.all(np.abs(gaps / 1.045512 - 1) <= 0.2) and np.all(np.abs(irr[:, 1]) <= 0.1)


# ------------------------------------------------------------ a short traverse

@pytest.mark.slow  # moved out of the default suite (< 3 min): ~22 s
def test_traverse_checkpoint_and_resume(tmp_path, ladder_text):
    """Two 3-link tailored swings; the traverse stops cleanly, an interrupted run resumes to
    the same end, and the run directory holds what the README promises."""
    from jaxbrach.runs import brachiate

    cfg = load_ladder(_write(tmp_path, ladder_text))
    out = tmp_path / "run"
    tr, s = brachiate(cfg, out, animate=False)
    assert [w.grasped for w in tr.swings] == [True, True] and s["completed"]
    for w in tr.swings:
        assert w.catch.energy_lost >= 0
        assert abs(w.catch.momentum_after - w.catch.momentum_before) < 1e-10
    for f in ("swings.md", "swings.csv", "summary.json", "trajectory.npz", "strobe.png",
              "energy.png", "config.toml", "checkpoint.json"):
        assert (out / f).exists(), f
    # every swing's work-energy residual up to its catch, the worst against the tolerance
    acc = s["integration"]
    assert len(acc["per_swing"]) == 2 and acc["worst_swing"] in (1, 2)
    assert 0 < acc["relative_to_peak_kinetic"] == max(acc["per_swing"])
    assert "integration error" in (out / "swings.md").read_text()
    npz = np.load(out / "trajectory.npz")
    assert npz["segments"].shape[1:] == (3, 2, 2) and len(npz["catch_times_s"]) == 2
    assert np.all(np.diff(npz["t"]) > 0)
    # within a swing the picture moves smoothly; at a catch the body is the same set of
    # segments seen from the new root (links renamed by the mirror map, reversed ones with
    # their ends swapped), so it does not jump
    same = npz["swing"][1:] == npz["swing"][:-1]
    assert np.abs(np.diff(npz["segments"], axis=0))[same].max() < 0.3  # < 60 m/s x dt
    from jaxbrach.ladder._traverse import swing_model, world_segments

    for a, b in zip(tr.swings[:-1], tr.swings[1:], strict=True):
        end = world_segments(swing_model(cfg, a)[0], a.traj)[-1]
        start = world_segments(swing_model(cfg, b)[0], b.traj)[0]
        key = sorted(tuple(np.round(np.sort(s, axis=0).ravel(), 9)) for s in end)
        assert key == sorted(tuple(np.round(np.sort(s, axis=0).ravel(), 9)) for s in start)
    # Ctrl-C during swing 2: swing 1 is kept (checkpoint, table), and --resume ends where
    # the uninterrupted run ended
    import jaxbrach.ladder._traverse as T

    real = T.run_swing

    def interrupted(cfg_, k, *a, **kw):
        if k == 2:
            raise KeyboardInterrupt
        return real(cfg_, k, *a, **kw)

    out2 = tmp_path / "run2"
    T.run_swing = interrupted
    try:
        with pytest.raises(KeyboardInterrupt):
            brachiate(cfg, out2, animate=False)
    finally:
        T.run_swing = real
    assert len(json.loads((out2 / "checkpoint.json").read_text())["swings"]) == 1
    assert "Interrupted after 1 of 2 swings" in (out2 / "swings.md").read_text()
    tr3, _ = brachiate(cfg, out2, resume=True, animate=False)
    np.testing.assert_array_equal(np.asarray(tr3.swings[-1].traj.q),
                                  np.asarray(tr.swings[-1].traj.q))
    # keep only swing 1 in the checkpoint (as after a Ctrl-C), resume: the same end
    ck = json.loads((out / "checkpoint.json").read_text())
    ck["swings"] = ck["swings"][:1]
    (out / "checkpoint.json").write_text(json.dumps(ck))
    tr2, _ = brachiate(cfg, out, resume=True, animate=False)
    assert len(tr2.swings) == 2
    np.testing.assert_array_equal(np.asarray(tr2.swings[-1].traj.q),
                                  np.asarray(tr.swings[-1].traj.q))
    # a new run into a checkpointed directory must say --resume; a changed config refuses
    with pytest.raises(ConfigError, match="--resume"):
        brachiate(cfg, out, animate=False)
    cfg2 = load_ladder(_write(tmp_path, ladder_text.replace("duration_s = 1.8",
                                                            "duration_s = 1.7"), "c2.toml"))
    with pytest.raises(ConfigError, match="digest"):
        brachiate(cfg2, out, resume=True, animate=False)



# ------------------------------------------------------------ what a swing cost

def _trapezoid_positive_power(t, tau, qd):
    """Independent of the library: a plain loop over the sample intervals."""
    total = 0.0
    for i in range(len(t) - 1):
        p0 = max(0.0, float(np.dot(tau[i], qd[i])))
        p1 = max(0.0, float(np.dot(tau[i + 1], qd[i + 1])))
        total += 0.5 * (p0 + p1) * (t[i + 1] - t[i])
    return total


def test_swing_costs_on_a_synthetic_swing(tmp_path, ladder_text):
    """positive_work, hold_drift, the catch's palm speed and the cost of transport of a
    hand-made swing against sums written out here; a missed swing reports None for what
    only a catch has, and the markdown shows a dash there."""
    from jaxbrach.ladder._traverse import SwingResult, hold_drift, positive_work
    from jaxbrach.runs._brachiate import swing_table

    m = jb.load_model("three_link").astype(jnp.float64)
    t = np.concatenate([np.arange(31) * 0.01, [0.3047]])        # a cut last interval
    w = np.array([2.0, 3.0, 5.0])
    q = np.array([-0.9, 0.6, -1.8]) + 0.3 * np.sin(np.outer(t, w))
    qd = 0.3 * w * np.cos(np.outer(t, w))
    tau = np.random.default_rng(7).uniform(-8.0, 8.0, (t.size, 3)) * [0.0, 1.0, 1.0]
    traj = jb.Trajectory(t=jnp.asarray(t), q=jnp.asarray(q), qd=jnp.asarray(qd),
                         tau=jnp.asarray(tau), work=jnp.zeros(t.size),
                         failed_at=jnp.asarray(np.inf))
    work = positive_work(traj)
    assert work > 0
    np.testing.assert_allclose(work, _trapezoid_positive_power(t, tau, qd), rtol=1e-13)
    neg = jb.Trajectory(t=traj.t, q=traj.q, qd=traj.qd, tau=-jnp.abs(traj.tau) * jnp.sign(
        traj.qd), work=traj.work, failed_at=traj.failed_at)
    assert positive_work(neg) == 0.0                            # no power in, no work
    # the holding palm: the grasp link's distal end (link_frames, not palm()), t <= release
    bar = np.asarray(palm(m, jnp.asarray(q[0]))) + [0.01, 0.0]
    hold = jb.HoldingBar(bar=jnp.asarray(bar), kp=jnp.full(2, 3000.0), kd=jnp.full(2, 15.0),
                         release=jnp.asarray(0.1))
    ends = np.stack([np.asarray(link_frames(m, jnp.asarray(x))["distal"][m.grasp_link])
                     for x in q[t <= 0.1 + 1e-12]])
    assert len(ends) == 11
    np.testing.assert_allclose(hold_drift(m, traj, hold),
                               np.linalg.norm(ends - bar, axis=1).max(), rtol=1e-12)
    assert hold_drift(m, traj, None) is None
    # a caught swing's row, and a missed one's
    cfg = load_ladder(_write(tmp_path, ladder_text))
    c = catch(m, traj.q[-1], traj.qd[-1])
    weight = float(jnp.sum(m.mass)) * 9.81
    kw = dict(plan=cfg.plans[0], anchor=np.zeros(2), rear_bar=bar, q0=q[0], qd0=qd[0],
              release=0.1, points=None, traj=traj, closest=0.04, closest_time=0.3047,
              closest_offset=np.zeros(2), peak_kinetic=1.0, fastest_joint=("LA", 1.0),
              rollouts=1, wall_time=0.0, positive_work=work, hold_drift=0.012,
              weight=weight, distance=1.167722)
    hit = SwingResult(index=1, target=np.array([1.167722, 0.0]), grasped=True,
                      grasp_time=0.3047, catch=c, **kw)
    miss = SwingResult(index=2, target=np.array([2.335444, 0.0]), grasped=False,
                       grasp_time=float("nan"), catch=None, why="missed", **kw)
    r = hit.row()
    np.testing.assert_allclose(r["catch_palm_speed_m_s"], np.linalg.norm(
        np.asarray(palm_velocity(m, traj.q[-1], traj.qd[-1]))), rtol=1e-12)
    np.testing.assert_allclose(r["cost_of_transport"], (r["catch_energy_lost_J"] + work) /
                               (weight * 1.167722), rtol=1e-14)
    assert (r["hold_drift_max_m"], r["positive_work_J"], r["bar_distance_m"]) == (
        0.012, work, 1.167722)
    r2 = miss.row()
    assert r2["catch_palm_speed_m_s"] is None and r2["cost_of_transport"] is None
    assert r2["positive_work_J"] == work and r2["hold_drift_max_m"] == 0.012
    table = swing_table([r, r2])
    md = table.markdown_lines()
    heads = [h.strip() for h in md[0].strip("|").split("|")]
    for h in ("palm speed at the catch [m/s]", "hold drift [m]", "positive work [J]",
              "cost of transport"):
        assert h in heads, h
    cells = [dict(zip(heads, (x.strip() for x in line.strip("|").split("|")), strict=True))
             for line in md[2:]]
    assert cells[0]["cost of transport"] == f"{r['cost_of_transport']:.3f}"
    assert cells[1]["palm speed at the catch [m/s]"] == "—" == cells[1]["cost of transport"]
    assert cells[1]["hold drift [m]"] == "0.0120"
    csv = table.to_csv().splitlines()
    keys = csv[0].split(",")
    for k in ("catch_palm_speed_m_s", "hold_drift_max_m", "positive_work_J",
              "bar_distance_m", "cost_of_transport"):
        assert k in keys, k
    assert csv[2].split(",")[keys.index("cost_of_transport")] == ""


@pytest.mark.slow  # ~50 s alone (compiling the tailored swing), seconds after the others
def test_traverse_reports_palm_speed_hold_drift_and_cost_of_transport(tmp_path, ladder_text):
    """A 3-link traverse whose second bar is out of reach (caught, then missed): the
    swings' new columns from the record itself, in swings.md, swings.csv and summary.json.

    The hold drift is bounded by the energy the hand-over can put into the holding spring:
    with ``E = T + V_g + V_s`` (``V_s = 1/2 sum kp_i e_i^2 >= 1/2 kp_min |e|^2`` the spring
    of eq. 4.9), ``dE/dt = tau.qd - sum kd_i v_i^2 <= max(0, tau.qd)``, so over the hold
    ``1/2 kp_min d^2 <= V_s(0) + T(0) + max(V_g(0) - V_g) + W+``."""
    import csv as csvmod

    from jaxbrach.ladder._traverse import swing_model
    from jaxbrach.runs import brachiate

    text = ladder_text.replace("[2.335444, 0.0]]", "[3.0, 0.0]]")
    cfg = load_ladder(_write(tmp_path, text))
    out = tmp_path / "run"
    tr, summary = brachiate(cfg, out, animate=False)
    assert [s.grasped for s in tr.swings] == [True, False]
    weight = float(jnp.sum(cfg.model.mass) * cfg.model.gravity)
    for s in tr.swings:
        model, _ = swing_model(cfg, s)
        t, q, qd = (np.asarray(x) for x in (s.traj.t, s.traj.q, s.traj.qd))
        tau = np.asarray(s.traj.tau)
        work = _trapezoid_positive_power(t, tau, qd)
        assert s.positive_work >= 0
        np.testing.assert_allclose(s.positive_work, work, rtol=1e-12)
        assert s.distance == abs(cfg.bars[s.index][0] - cfg.bars[s.index - 1][0])
        # the hold: the palm holds the rear bar from t = 0 to the release
        held = t <= s.release + 1e-9
        kp = min(s.plan.hold_kp)
        ke, pe = (np.asarray(x) for x in jax.vmap(lambda a, b, m=model: jb.energy(m, a, b))(
            s.traj.q[held], s.traj.qd[held]))
        e0 = np.asarray(palm(model, s.traj.q[0])) - s.rear_bar
        budget = 0.5 * kp * float(e0 @ e0) + ke[0] + (pe[0] - pe.min()) + \
            _trapezoid_positive_power(t[held], tau[held], qd[held])
        assert 0 < s.hold_drift <= np.sqrt(2 * budget / kp)
        if s.grasped:
            speed = np.linalg.norm(np.asarray(palm_velocity(model, s.traj.q[-1],
                                                            s.traj.qd[-1])))
            np.testing.assert_allclose(s.catch_palm_speed, speed, rtol=1e-12)
            np.testing.assert_allclose(s.cost_of_transport, (s.catch.energy_lost + work) /
                                       (weight * s.distance), rtol=1e-12)
        else:
            assert s.catch_palm_speed is None and s.cost_of_transport is None
    # swing 2 starts where swing 1's catch left the old hand: on its bar
    np.testing.assert_allclose(palm(swing_model(cfg, tr.swings[1])[0], tr.swings[1].traj.q[0]),
                               tr.swings[1].rear_bar, atol=1e-12)
    with open(out / "swings.csv") as f:
        rows = list(csvmod.DictReader(f))
    for s, row in zip(tr.swings, rows, strict=True):
        np.testing.assert_allclose(float(row["hold_drift_max_m"]), s.hold_drift, rtol=1e-12)
        np.testing.assert_allclose(float(row["positive_work_J"]), s.positive_work, rtol=1e-12)
    assert float(rows[0]["cost_of_transport"]) == tr.swings[0].cost_of_transport
    assert rows[1]["cost_of_transport"] == "" == rows[1]["catch_palm_speed_m_s"]
    md = [line for line in (out / "swings.md").read_text().splitlines()
          if line.startswith("| ")]
    heads = [h.strip() for h in md[0].strip("|").split("|")]
    for h in ("palm speed at the catch [m/s]", "hold drift [m]", "positive work [J]",
              "cost of transport"):
        assert h in heads, h
    cell = dict(zip(heads, (x.strip() for x in md[1].strip("|").split("|")), strict=True))
    assert cell["palm speed at the catch [m/s]"] == f"{tr.swings[0].catch_palm_speed:.2f}"
    assert cell["hold drift [m]"] == f"{tr.swings[0].hold_drift:.4f}"
    js = json.loads((out / "summary.json").read_text())
    assert js["swings"][1]["cost_of_transport"] is None
    np.testing.assert_allclose(js["cost_of_transport"], tr.swings[0].cost_of_transport)
    np.testing.assert_allclose(js["weight_N"], weight)

@pytest.mark.slow
def test_batched_traverse_matches_the_python_traverse():
    """ladder._batch.traverse_tailored (one traced function, vmappable) gives the swings of
    the Python traverse: the same located grasps, closest approaches and catch losses (the
    same bisection, compiled in another program: equal to rounding)."""
    import dataclasses

    from jaxbrach.control._tailored_config import load_tailored
    from jaxbrach.ladder._batch import traverse_tailored
    from jaxbrach.ladder._traverse import run_traverse

    cfg = load_ladder(jb.ladder.ladder_path("three_link_regular"))
    cfg = dataclasses.replace(cfg, bars=cfg.bars[:4], plans=cfg.plans[:3])
    tr = run_traverse(cfg)
    plan = cfg.plans[0]
    p = load_tailored(plan.controller, cfg.model).params(cfg.model, cfg.scene)
    p = dataclasses.replace(p, release=jnp.asarray(plan.release))
    out = traverse_tailored(cfg.model, p, cfg.bars, cfg.q0, cfg.qd0, cfg.scene.rear_bar,
                            n_steps=int(round(plan.duration / cfg.dt)), dt=cfg.dt,
                            hold_kp=plan.hold_kp, hold_kd=plan.hold_kd,
                            grasp_radius=float(cfg.scene.grasp_radius))
    assert [s.grasped for s in tr.swings] == list(np.asarray(out["caught"]))
    np.testing.assert_allclose(out["grasp_time_s"], [s.grasp_time for s in tr.swings],
                               atol=1e-9)
    np.testing.assert_allclose(out["closest_m"], [s.closest for s in tr.swings], atol=1e-9)
    np.testing.assert_allclose(out["energy_lost_J"], [s.catch.energy_lost for s in tr.swings],
                               atol=1e-8)


# ------------------------------------------------------------ the periodic gait

def _tiny_gait():
    from jaxbrach.ladder._gait import GaitProblem

    m = jb.load_model("three_link").astype(jnp.float64)
    return GaitProblem(model=m, step=np.array([1.167722, 0.0]), joints=(1, 2), n_points=5,
                       seg_hold=2, steps_hold=10, seg_free=3, steps_free=10,
                       hold_kp=(3000.0, 3000.0), hold_kd=(15.0, 15.0), grasp_radius=0.04)


@pytest.mark.slow  # ~1 min under load: two Jacobians compiled
def test_gait_jacobian_by_blocks_is_jacfwds():
    """The Levenberg-Marquardt step's Jacobian assembled segment by segment
    (``_gait.residual_blocked``: each segment differentiated in its own node, the points,
    the times and, while the old hand holds, node 0's angles) equals ``jax.jacfwd`` of the
    plain residual, torque-limited points and the hold part included; its value is the
    residual's."""
    import dataclasses

    from jaxbrach.ladder._gait import residual, residual_blocked

    gp = dataclasses.replace(_tiny_gait(), torque_limit=(40.0, 40.0))
    rng = np.random.default_rng(7)
    points = jnp.asarray(rng.uniform(-20, 20, (2, 5)))
    X = np.concatenate([np.tile([-0.9, 0.6, -1.8], (gp.nodes, 1)),
                        rng.normal(0.0, 1.0, (gp.nodes, 3))], axis=1)
    X[:, :3] += rng.normal(0.0, 0.1, (gp.nodes, 3))
    z = gp.pack(points, jnp.asarray(X), 0.2, 0.8)
    f = jax.jit(jax.jacfwd(lambda y: residual(y, gp)))
    g = jax.jit(jax.jacfwd(lambda y: residual_blocked(y, gp)))
    J = np.asarray(f(z))
    assert np.abs(J).max() > 1.0 and np.count_nonzero(np.abs(J) > 1e-12) > 0.2 * J.size / 3
    np.testing.assert_allclose(np.asarray(g(z)), J, atol=1e-11 * np.abs(J).max(), rtol=0)
    np.testing.assert_array_equal(np.asarray(residual_blocked(z, gp)),
                                  np.asarray(residual(z, gp)))


@pytest.mark.slow
def test_gait_segments_chain_into_the_single_shot():
    """Nodes placed on the single-shot rollout close every segment gap: the multiple-
    shooting residual's continuity part is the single shot's own, to rounding."""
    from jaxbrach.ladder._gait import node_times, residual, swing_path

    gp = _tiny_gait()
    rng = np.random.default_rng(4)
    points = jnp.asarray(rng.uniform(-5, 5, (2, 5)))
    q0 = jnp.asarray([-0.9, 0.6, -1.8])
    qd0 = jnp.asarray([0.3, -0.2, 0.5])
    r, tc = 0.2, 0.8
    t, X = (np.asarray(a) for a in swing_path(gp, points, q0, qd0, r, tc, tc))
    idx = np.concatenate([np.arange(gp.seg_hold) * gp.steps_hold,
                          gp.n_hold + np.arange(gp.seg_free) * gp.steps_free])
    np.testing.assert_allclose(np.asarray(node_times(gp, r, tc)), t[idx], atol=1e-12)
    z = gp.pack(points, X[idx], r, tc)
    R = np.asarray(residual(z, gp))
    assert np.abs(R[2 + 2 * gp.n:]).max() < 1e-9
    # the catch-miss part is the single shot's palm at T_c minus the next bar
    np.testing.assert_allclose(R[:2], np.asarray(palm(gp.model, jnp.asarray(X[-1, :gp.n])))
                               - gp.step, atol=1e-9)


@pytest.mark.slow  # ~2 min: the 3-link traverse to swing 5, the gait solve, jacfwd and FD
def test_gait_three_link_is_periodic_and_its_multipliers_are_derivatives(tmp_path):
    """jaxbrach gait on the shipped 3-link ladder converges (every residual part under
    1e-10, ``"converged": true``) and its first open-loop swing is caught at the bar; the
    return map's Jacobian (by ``jax.jacfwd`` and by the chain rule along the swing) at the
    gait equals central finite differences to 1e-4 (the catch is strictly inside the
    control points' interval, so the map is differentiable there: at its end the clamped
    spline's torque has a kink)."""
    import dataclasses

    from jaxbrach.ladder import find_gait, run_traverse
    from jaxbrach.ladder._config import ladder_path
    from jaxbrach.runs import write_gait

    cfg = load_ladder(ladder_path("three_link_regular"))
    short = dataclasses.replace(cfg, bars=cfg.bars[:6], plans=cfg.plans[:5])
    tr = run_traverse(short)
    assert tr.completed
    res = find_gait(short, tr.swings[-1], n_swings=2)
    g = write_gait(tmp_path, cfg, res, source_swing=5)
    assert res.converged and g["converged"] is True
    assert g["residual"]["state_norm"] < 1e-10 and g["residual"]["catch_miss_m"] < 1e-10
    assert g["open_loop"][0]["caught"] and g["open_loop"][0]["closest_m"] < 1e-8
    gp = res.problem
    points, q0, qd0, r, tc = res.unpacked()
    assert float(tc) + 1e-3 < float(tc) + gp.tail_s  # the catch inside the interval
    x = jnp.concatenate([q0, qd0, jnp.zeros(2, q0.dtype)])
    # the open-loop return map (the swing on its grid, zero gains): jacfwd through it is
    # central differences (find_gait's multipliers are jacfwd's), the chain rule along its
    # step maps (what the tracked map uses) is jacfwd, and the reported multipliers are the
    # differences' eigenvalues
    from jaxbrach.ladder._tracking import (
        design_tracking,
        open_loop_tracking,
        run_tracked,
        swing_reference,
        tracked_jacobian,
        tracked_multipliers,
        tracked_swing_fn,
    )

    zero2 = jnp.zeros(2, x.dtype)
    ol = open_loop_tracking(gp, res.z, swing_reference(gp, res.z))
    so = tracked_swing_fn(gp, res.z, ol)
    f = lambda y: so(y, zero2)[0]  # noqa: E731
    J = np.asarray(jax.jacfwd(f)(x))
    h = 1e-6
    eye = np.eye(x.shape[0])
    fd = np.stack([(np.asarray(f(x + h * e)) - np.asarray(f(x - h * e))) / (2 * h)
                   for e in eye], axis=1)
    np.testing.assert_allclose(J, fd, atol=1e-4, rtol=0)
    out = so(x, zero2)
    np.testing.assert_allclose(tracked_jacobian(gp, res.z, ol, int(out[4]), float(out[2])), J,
                               atol=1e-8, rtol=0)
    lam = np.sort(np.abs(np.linalg.eigvals(fd)))[::-1]
    # the multipliers that matter (|lambda| > 0.01); the cluster near 0 (~1e-6) is
    # defective, so its eigenvalues move as (perturbation)^(1/3): 1e-3 for FD's 1e-9
    big = np.abs(res.multipliers) > 1e-2
    assert big.sum() >= 4
    np.testing.assert_allclose(np.abs(res.multipliers)[big], lam[big], atol=1e-4)
    # the gait keeps its torques inside the limits (its points are limit tanh(u / limit))
    lim = np.asarray([float(gp.model.torque_limit[j]) for j in gp.joints])[:, None]
    assert np.all(np.abs(np.asarray(points)) < lim)
    # feedback: the linearisation in the control points and the bar by jacfwd equals
    # central differences, the LQR pulls every multiplier inside 0.5, and the controlled
    # gait holds undisturbed and with velocity noise
    from jaxbrach.ladder import design_feedback, run_closed_loop
    from jaxbrach.ladder._feedback import _swing

    fb = design_feedback(gp, res.z)
    g = jax.jit(lambda p, e: _swing(x, p.reshape(points.shape), e, r, tc, gp)[0])
    p0, e0 = jnp.ravel(points), jnp.zeros(2, x.dtype)
    for col in (0, 7, 23):
        d = jnp.zeros_like(p0).at[col].set(1e-4)
        fdB = (np.asarray(g(p0 + d, e0)) - np.asarray(g(p0 - d, e0))) / 2e-4
        np.testing.assert_allclose(fb.lin.B[:, col], fdB, atol=1e-5, rtol=1e-4)
    de = jnp.asarray([1e-6, 0.0])
    fdE = (np.asarray(g(p0, de)) - np.asarray(g(p0, -de))) / 2e-6
    np.testing.assert_allclose(fb.lin.E[:, 0], fdE, atol=1e-5, rtol=1e-4)
    assert np.abs(fb.lin.multipliers).max() > 1 and np.abs(fb.closed_loop).max() < 0.5
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(fb.lin.A - fb.lin.B @ fb.K))),
                               np.sort(np.abs(fb.closed_loop)), atol=1e-12)
    assert run_closed_loop(gp, res.z, fb, n_swings=20)["held"]
    noisy = run_closed_loop(gp, res.z, fb, n_swings=20, velocity_noise=0.05, seed=3)
    assert noisy["held"] and noisy["largest_correction_of_limit"] <= 1.0
    # along the swing (time-varying LQR): the tracked return map's Jacobian by jacfwd
    # equals central differences, its multipliers are inside 0.5, and it holds 100 swings
    # with both disturbances of the issue, its applied torques inside the limits
    trk = design_tracking(gp, res.z, ref=ol.ref)
    sw = tracked_swing_fn(gp, res.z, trk)
    ft = lambda y: sw(y, jnp.zeros(2, y.dtype))[0]  # noqa: E731
    Jt = np.asarray(jax.jacfwd(ft)(x))
    fdt = np.stack([(np.asarray(ft(x + h * e)) - np.asarray(ft(x - h * e))) / (2 * h)
                    for e in eye], axis=1)
    np.testing.assert_allclose(Jt, fdt, atol=1e-4, rtol=0)
    # the chain rule along the swing (what the 9-link uses: jacfwd through it does not
    # fit in memory) is the same Jacobian
    out = sw(x, jnp.zeros(2, x.dtype))
    np.testing.assert_allclose(tracked_jacobian(gp, res.z, trk, int(out[4]), float(out[2])), Jt,
                               atol=1e-8, rtol=0)
    assert np.abs(tracked_multipliers(gp, res.z, trk, sw)).max() < 0.5
    both = run_tracked(gp, res.z, trk, n_swings=100, velocity_noise=0.1, bar_error=0.02,
                       swing=sw)
    assert both["held"] and both["caught"] == 100
    assert run_tracked(gp, res.z, trk, n_swings=3, swing=sw)["swings"][0]["closest_m"] < 1e-8
    # gaits over the spacing: the neighbour 5 cm wider, by continuation, is a gait of the
    # wider ladder played in one shot (no shooting nodes), its palm at the farther bar
    from jaxbrach.ladder import gait_family
    from jaxbrach.ladder._family import at_gap
    from jaxbrach.ladder._gait import _single_shot

    base = float(gp.step[0])
    (row,) = gait_family(gp, res.z, [base + 0.05], max_steps=40)
    assert row["converged"] and row["gap_m"] == pytest.approx(base + 0.05)
    shot = _single_shot(at_gap(gp, base + 0.05), np.asarray(row["z"]))
    assert shot["catch_miss_m"] < 1e-8 and shot["state_norm"] < 1e-7
    assert row["energy_lost_J"] > 0 and row["multipliers_abs"][0] == row["largest_multiplier"]
    # economy (issue 28 §3): the gait whose catch removes a tenth less of the kinetic
    # energy, by continuation; its share by the traverse's own catch (jaxbrach.ladder.catch)
    # on its single-shot state, and its reach margin against the located closest approach
    # of the open-loop swing to a bar moved just inside and just beyond it
    import dataclasses

    from jaxbrach.ladder import economy_family, gait_energy
    from jaxbrach.ladder._gait import shot_path

    en = gait_energy(gp, res.z)
    e0 = 1.0 - en["kinetic_after_catch_J"] / en["kinetic_before_catch_J"]
    rows = economy_family(gp, res.z, [e0 - 0.1], max_steps=60)
    low = next(r for r in rows if not r.get("base"))
    assert low["converged"] and low["loss_fraction"] == pytest.approx(e0 - 0.1, abs=1e-9)
    gq = dataclasses.replace(gp, loss_target=e0 - 0.1)
    end = shot_path(gq, np.asarray(low["z"]))[-1]
    c = catch(gp.model, end[:gp.n], end[gp.n:])
    assert c.loss_fraction == pytest.approx(e0 - 0.1, abs=1e-8)
    u = np.asarray(gp.step) / np.linalg.norm(gp.step)
    so = tracked_swing_fn(gq, np.asarray(low["z"]), open_loop_tracking(gq, np.asarray(low["z"])))
    p0, q0_, qd0_, _, _ = gq.unpack(jnp.asarray(low["z"]))
    xs = jnp.concatenate([q0_, qd0_, jnp.zeros(2, q0_.dtype)])
    d = low["reach_margin_m"]
    near, far = (float(so(xs, jnp.asarray((d + s) * u))[1]) for s in (-2e-4, 2e-4))
    assert d > 0.0 and near < gp.grasp_radius
    if low["bounded"]:  # else the margin is the path's end (a lower bound)
        assert far > gp.grasp_radius


@pytest.mark.slow  # ~1 min: the 3-link traverse to swing 5 and one solver step
def test_gait_that_does_not_converge_says_so_and_exits_1(tmp_path, capsys):
    """A gait solve stopped short of the tolerance is reported as no gait: exit 1, the
    last line says so, ``gait.json`` has ``"converged": false`` and no multipliers, and
    ``gait.md``'s first line says NOT CONVERGED."""
    rc = main(["gait", "three_link_regular", "--out", str(tmp_path), "--max-steps", "1"])
    assert rc == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("gait: NOT converged after 1 ")
    g = json.loads((tmp_path / "gait.json").read_text())
    assert g["converged"] is False and "multipliers" not in g and "open_loop" not in g
    md = (tmp_path / "gait.md").read_text().splitlines()
    assert "NOT CONVERGED" in md[0]
    # it names the command that reproduces it, every option spelled
    assert ("`jaxbrach gait three_link_regular --from-swing 5 --swings 20 --max-steps 1 "
            "--points 12 --segment 0.1`" in md[2])
    assert not (tmp_path / "multipliers.png").exists()


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["phc", "lbfgsb"])
def test_searched_swing(tmp_path, ladder_text, strategy):
    """A swing whose control points are searched (greedy PHC / gradient LBFGSB, quick
    budgets, from the tailored transfer) runs, plays its points, and reports its search."""
    from jaxbrach.runs import brachiate

    text = ladder_text.replace('strategy = "tailored"', f'strategy = "{strategy}"\n'
                               f'search = "{ROOT}/configs/search/three_link.toml"\n'
                               'objective = "phc"\ninit = "tailored"')
    text = text.replace("[[1.167722, 0.0], [2.335444, 0.0]]", "[[1.167722, 0.0]]")
    text = text.replace("bars = [[0.0, 0.0], [1.167722, 0.0], [2.335444, 0.0]]",
                        "bars = [[0.0, 0.0], [1.167722, 0.0]]")
    cfg = load_ladder(_write(tmp_path, text))
    tr, s = brachiate(cfg, tmp_path / "run", quick=True, animate=False)
    sw = tr.swings[0]
    assert sw.points is not None and sw.points.shape == (2, 12) and sw.rollouts > 2
    assert [st["stage"] for st in sw.search["stages"]] == ["SFD", "SFU", "GRP"]
    assert (tmp_path / "run" / "points" / "swing_01.json").exists()
    assert np.isfinite(sw.closest) and (sw.grasped or sw.why)


def test_a_changed_ladder_is_refused_on_resume_unless_forced(tmp_path):
    """The resume rules of every run directory: a checkpoint of the config as it was is
    refused naming the digest and --force-resume; ``force`` accepts it (the budget must
    still match)."""
    import json

    from jaxbrach._errors import ConfigError
    from jaxbrach.ladder import CHECKPOINT_FORMAT, load_ladder
    from jaxbrach.runs._brachiate import load_checkpoint

    cfg = load_ladder("three_link_regular")
    ck = tmp_path / "checkpoint.json"
    ck.write_text(json.dumps({"format": CHECKPOINT_FORMAT, "digest": "0" * 64, "quick": False,
                              "config": str(cfg.source), "swings": []}))
    with pytest.raises(ConfigError) as exc:
        load_checkpoint(ck, cfg, False)
    assert exc.value.field == "digest" and "--force-resume" in str(exc.value)
    assert load_checkpoint(ck, cfg, False, force=True) == []
    with pytest.raises(ConfigError) as exc:
        load_checkpoint(ck, cfg, True, force=True)
    assert exc.value.field == "quick"

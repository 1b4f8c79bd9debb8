"""What a traverse measured, for its run directory (``jaxbrach.runs.brachiate``): the
whole traverse on one clock (:func:`traverse_series`), its integration error and RK4
stability over every swing (:func:`traverse_accuracy`) and one row per swing
(:func:`swing_rows`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import com_height, com_state, energy, floating_energy, link_frames, palm
from ..experiments import ENERGY_TOLERANCE, accuracy_warning, work_energy_residual, worst_of
from ..sim import flight_palm, stability_warning
from ._traverse import (
    Traverse,
    swing_model,
    world_segments,
)

# ------------------------------------------------------------ checkpoint


# ------------------------------------------------------------ series and outputs

def traverse_series(tr: Traverse) -> dict[str, np.ndarray]:
    """The whole traverse as arrays on one clock (module docstring, trajectory.npz)."""
    cfg = tr.config
    parts: dict[str, list] = {k: [] for k in ("t", "swing", "q", "qd", "tau", "kinetic_J",
                                                "potential_J", "com_height_m",
                                                "palm_distance_m", "segments")}
    offset, catches, anchors = 0.0, [], []
    for s in tr.swings:
        model, scene = swing_model(cfg, s)
        tj = s.traj
        sl = slice(1, None) if parts["t"] else slice(None)  # a catch sample appears once
        ke, pe = jax.vmap(lambda q, qd, m=model: energy(m, q, qd))(tj.q, tj.qd)
        y = jax.vmap(lambda q, m=model: com_height(m, q))(tj.q)
        p = jax.vmap(lambda q, m=model: palm(m, q))(tj.q)
        d = np.linalg.norm(np.asarray(p) - np.asarray(scene.target_bar), axis=1)
        seg = world_segments(model, tj)
        n = tj.t.shape[0]
        parts["t"].append(offset + np.asarray(tj.t)[sl])
        parts["swing"].append(np.full(n, s.index)[sl])
        for key, v in (("q", tj.q), ("qd", tj.qd), ("tau", tj.tau), ("kinetic_J", ke),
                       ("potential_J", pe), ("com_height_m", y), ("palm_distance_m", d),
                       ("segments", seg)):
            parts[key].append(np.asarray(v)[sl])
        if s.flight is not None:  # a ricochetal swing's flight, after its let-go sample
            for key, v in flight_series(model, s.flight, scene.target_bar).items():
                parts[key].append(np.asarray(v)[1:] + (offset if key == "t" else 0))
            parts["swing"].append(np.full(s.flight.t.shape[0] - 1, s.index))
        anchors.append(s.anchor)
        if s.grasped:
            offset += s.grasp_time
            catches.append(offset)
    out = {k: np.concatenate(v) for k, v in parts.items()}
    out["bars"] = np.asarray(cfg.bars)
    out["anchors"] = np.asarray(anchors)
    out["catch_times_s"] = np.asarray(catches)
    return out


def flight_series(model, fl, target) -> dict[str, np.ndarray]:
    """The flight ``fl`` (``sim.Flight``) as :func:`traverse_series`'s per-sample arrays
    (``t`` on the swing's clock; ``target`` the bar the palm flies to)."""
    def one(b, q, bv, qd):
        ke, pe = floating_energy(model, b, q, bv, qd)
        m = model.replace(anchor=b)
        fr = link_frames(m, q)
        return (ke, pe, com_state(model, b, q, bv, qd)[0][1], flight_palm(model, b, q),
                jnp.stack([fr["proximal"], fr["distal"]], axis=1))

    ke, pe, y, p, seg = jax.vmap(one)(fl.base, fl.q, fl.base_velocity, fl.qd)
    d = np.linalg.norm(np.asarray(p) - np.asarray(target), axis=1)
    return {"t": np.asarray(fl.t), "q": np.asarray(fl.q), "qd": np.asarray(fl.qd),
            "tau": np.asarray(fl.tau), "kinetic_J": np.asarray(ke), "potential_J":
            np.asarray(pe), "com_height_m": np.asarray(y), "palm_distance_m": d,
            "segments": np.asarray(seg)}


def flight_residual(model, fl) -> dict:
    """:func:`~jaxbrach.experiments.work_energy_residual` of a flight: ``max |E(t) - E(0)
    - W(t)|`` with the floating tree's energy, over its peak kinetic energy."""
    ke, pe = jax.vmap(lambda b, q, bv, qd: floating_energy(model, b, q, bv, qd))(
        fl.base, fl.q, fl.base_velocity, fl.qd)
    ke, e = np.asarray(ke), np.asarray(ke + pe)
    res = float(np.max(np.abs(e - e[0] - np.asarray(fl.work))))
    rel = res / float(ke.max()) if ke.max() > 0 else 0.0
    return {"work_energy_residual_J": res, "relative_to_peak_kinetic": rel,
            "tolerance": ENERGY_TOLERANCE, "within_tolerance": bool(rel <= ENERGY_TOLERANCE)}


def swing_accuracy(tr: Traverse, s) -> dict:
    """A swing's work-energy residual up to its catch: on the bar and, for a ricochetal
    swing, in flight (the worse of the two)."""
    model = swing_model(tr.config, s)[0]
    acc = work_energy_residual(model, s.traj)
    if s.flight is None:
        return acc
    fly = flight_residual(model, s.flight)
    worse = (fly["relative_to_peak_kinetic"] or 0) > (acc["relative_to_peak_kinetic"] or 0)
    return fly if worse else acc


def traverse_accuracy(tr: Traverse) -> dict:
    """``{"integration": ..., ["warnings": [...]]}``: every swing's work-energy residual
    up to its catch (its own re-rooted model), the worst of them against the tolerance,
    and the RK4 stability check of every swing (``sim._stability``; the worst swing's
    report, a warning for each swing outside the region)."""
    accs = [swing_accuracy(tr, s) for s in tr.swings]
    rec = {"solver": "rk4", "dt_s": tr.config.dt, **worst_of(accs)}
    name = tr.config.name
    warns = [w for w in [accuracy_warning(rec, f"{name} swing {rec['worst_swing']}")
                         if accs else None] if w]
    stabs = [s for s in tr.swings if s.stability]
    if stabs:
        worst = max(stabs, key=lambda s: s.stability["max_amplification_damped"])
        rec["stability"] = {"worst_swing": worst.index, **worst.stability,
                            "stable_swings": sum(s.stability["stable"] for s in stabs),
                            "checked_swings": len(stabs)}
        warns += [w for s in stabs
                  if (w := stability_warning(s.stability, f"{name} swing {s.index}"))]
    return {"integration": rec, **({"warnings": warns} if warns else {})}


def swing_rows(tr: Traverse) -> list[dict]:
    """One dict per swing (:meth:`SwingResult.row`): its grasp and catch (energy lost J,
    ``catch_palm_speed_m_s``), ``hold_drift_max_m`` (None without a hold),
    ``positive_work_J``, ``bar_distance_m`` and ``cost_of_transport`` (dimensionless);
    what a missed swing has no catch for is None (nan for the older catch fields)."""
    return [s.row() for s in tr.swings]


def traverse_economy(tr: Traverse) -> dict | None:
    """The caught swings together (None before the first catch): ``distance_m`` covered
    (bar to bar), ``time_s`` (their durations up to the catch), ``mean_speed_m_s``,
    ``cost_of_transport`` = (catch losses + positive work) / (m g x distance), and the
    shares of kinetic energy the catches remove (total over total, and per catch) beside
    the point-mass model's (:func:`._reroot.point_mass_catch`)."""
    caught = [s for s in tr.swings if s.catch]
    if not caught:
        return None
    dist = sum(s.distance for s in caught)
    time_s = sum(s.grasp_time for s in caught)
    spent = sum(s.catch.energy_lost + s.positive_work for s in caught)
    frac = [s.catch.loss_fraction for s in caught]
    return {"catches": len(caught), "distance_m": dist, "time_s": time_s,
            "mean_speed_m_s": dist / time_s,
            "cost_of_transport": spent / (caught[0].weight * dist),
            "loss_fraction": sum(s.catch.energy_lost for s in caught)
            / sum(s.catch.kinetic_before for s in caught),
            "loss_fraction_min": min(frac), "loss_fraction_max": max(frac),
            "point_mass_fraction": sum(s.catch.point_mass_loss for s in caught)
            / sum(s.catch.point_mass_kinetic for s in caught)}

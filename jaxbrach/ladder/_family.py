"""Gaits over the spacing: one periodic gait per bar gap, by continuation.

A gait (:mod:`._gait`) is found for one ladder's gap ``d``. Changing ``d`` a little moves
the fixed point a little, so the gait of a neighbouring gap is found by Levenberg-Marquardt
from this one's solution (natural-parameter continuation): the gaps are visited outwards
from ``d``, each branch (wider, narrower) warm-started from the last gait it found. A
target the solver misses is approached again through the midpoint from the last converged
gap (up to ``halvings`` times); past that the branch ends and says where.

Per gait: whether it converged (every residual part below :data:`._gait.TOLERANCE`), the
return map's multipliers (``jax.jacfwd`` through the swing, ``_tracking``), the energy the catch
removes — in a periodic gait also the net work the joints put in every swing — and the
cost of transport ``E_lost / (m g d)``; the bar height difference is kept (the family
moves in the gap).
"""

from __future__ import annotations

import dataclasses
import time

import jax.numpy as jnp
import numpy as np

from .._progress import meter
from ._gait import (
    GaitProblem,
    gait_energy,
    is_converged,
    solve_gait,
    state_residual,
)
from ._tracking import open_loop_gait


def at_gap(gp: GaitProblem, gap: float) -> GaitProblem:
    """The same gait problem with the next bar ``gap`` m ahead (its height kept)."""
    return dataclasses.replace(gp, step=np.array([float(gap), float(gp.step[1])]))


def gait_row(gp: GaitProblem, z, fields: dict, steps: int, wall: float) -> dict:
    """A family's row: ``fields`` (what the family varies), the LM ``steps``, ``wall`` s
    and whether the gait ``z`` of ``gp`` converged; if so its release and catch times, the
    open-loop multipliers, its kinetic energies, the energy the catch removes (J, and as a
    share of the energy before it) and the cost of transport lost / (m g gap)."""
    res = state_residual(jnp.asarray(z), gp)
    ok = is_converged(res)
    row = {**fields, "converged": ok, "steps": steps, "wall_time_s": wall,
           "residual": {k: float(v) for k, v in res.items()}}
    if ok:
        points, q0, qd0, r, tc = gp.unpack(jnp.asarray(z))
        lam, _ = open_loop_gait(gp, z, n_swings=0)
        e = gait_energy(gp, z)
        lost = e["kinetic_before_catch_J"] - e["kinetic_after_catch_J"]
        weight = float(jnp.sum(gp.model.mass) * gp.model.gravity)
        row.update({"release_s": float(r), "catch_time_s": float(tc),
                    "multipliers_abs": np.abs(lam).tolist(),
                    "largest_multiplier": float(np.abs(lam).max()),
                    "energy_lost_J": lost, "loss_fraction": lost / e["kinetic_before_catch_J"],
                    "cost_of_transport": lost / (weight * float(gp.step[0])), **e})
    return row


def continuation(z, base: float, values, solve, *, halvings: int = 2, progress=None,
                 label: str = "gait family") -> list[dict]:
    """Natural-parameter continuation from the solution ``z`` at ``base``: the ``values``
    above it, then those at or below it, each branch outwards and warm-started from its
    last solution; ``solve(value, z0) -> row`` (a dict with ``"converged"``, and ``"z"``
    when it did). A value the solver misses is approached again through the midpoint from
    the last converged one (up to ``halvings`` times; such rows carry ``"via"``); past
    that the branch ends with the row that failed. Rows in the order solved."""
    progress = meter(progress)
    values = sorted({round(float(v), 12) for v in values})
    rows: list[dict] = []
    for branch in ([v for v in values if v > base], [v for v in values if v <= base][::-1]):
        last, last_z = base, np.asarray(z)
        for target in branch:
            todo, tries = [target], 0
            while todo:
                v = todo[-1]
                progress.phase(f"{label}: {v:.4g} from the gait at {last:.4g}")
                row = solve(v, last_z)
                if row["converged"]:
                    todo.pop()
                    if v != target:
                        row["via"] = True
                    rows.append(row)
                    last, last_z = v, np.asarray(row["z"])
                elif tries < halvings:
                    tries += 1
                    todo.append(0.5 * (last + v))
                else:
                    rows.append(row)  # the branch ends here, not converged
                    break
            else:
                continue
            break
    return rows


def gait_family(gp: GaitProblem, z, gaps, *, max_steps: int = 60, halvings: int = 2,
                progress=None) -> list[dict]:
    """Gaits at every gap of ``gaps`` (m) by continuation from the gait ``z`` of ``gp``
    (module docstring, :func:`continuation`); rows sorted by gap, each with ``"z"`` (list)
    when converged, and the gaps a branch was stepped through on its way (``"via"``: a
    midpoint)."""
    progress = meter(progress)

    def solve(g, z0):
        t0 = time.perf_counter()
        gq = at_gap(gp, g)
        zg, steps, _ = solve_gait(gq, z0, max_steps=max_steps, progress=progress)
        row = gait_row(gq, zg, {"gap_m": float(g)}, steps, time.perf_counter() - t0)
        if row["converged"]:
            row["z"] = np.asarray(zg).tolist()
        return row

    rows = continuation(z, float(gp.step[0]), gaps, solve, halvings=halvings,
                        progress=progress, label="gait family: gap [m]")
    return sorted(rows, key=lambda r: r["gap_m"])


__all__ = ["at_gap", "continuation", "gait_family", "gait_row"]

"""Gaits over the spacing: one periodic gait per bar gap, by continuation.

A gait (:mod:`._gait`) is found for one ladder's gap ``d``. Changing ``d`` a little moves
the fixed point a little, so the gait of a neighbouring gap is found by Levenberg-Marquardt
from this one's solution (natural-parameter continuation): the gaps are visited outwards
from ``d``, each branch (wider, narrower) warm-started from the last gait it found. A
target the solver misses is approached again through the midpoint from the last converged
gap (up to ``halvings`` times); past that the branch ends and says where.

Per gait: whether it converged (every residual part below :data:`._gait.TOLERANCE`), the
return map's multipliers (from the swing's step maps, ``_tracking``), the energy the catch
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


def _record(gp: GaitProblem, z, gap: float, steps: int, wall: float) -> dict:
    res = state_residual(jnp.asarray(z), gp)
    ok = is_converged(res)
    row = {"gap_m": float(gap), "converged": ok, "steps": steps, "wall_time_s": wall,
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
                    "energy_lost_J": lost, "cost_of_transport": lost / (weight * gap), **e})
    return row


def gait_family(gp: GaitProblem, z, gaps, *, max_steps: int = 60, halvings: int = 2,
                progress=None) -> list[dict]:
    """Gaits at every gap of ``gaps`` (m) by continuation from the gait ``z`` of ``gp``
    (module docstring); rows sorted by gap, each with ``"z"`` (list) when converged, and
    the gaps a branch was stepped through on its way (``"via"``: a midpoint)."""
    progress = meter(progress)
    base = float(gp.step[0])
    gaps = sorted({round(float(g), 12) for g in gaps})
    rows: list[dict] = []
    for branch in ([g for g in gaps if g > base], [g for g in gaps if g <= base][::-1]):
        last_gap, last_z = base, np.asarray(z)
        for target in branch:
            todo, tries = [target], 0
            while todo:
                g = todo[-1]
                t0 = time.perf_counter()
                progress.phase(f"gait family: gap {g:.4f} m from the gait at {last_gap:.4f} m")
                gq = at_gap(gp, g)
                zg, steps, _ = solve_gait(gq, last_z, max_steps=max_steps, progress=progress)
                row = _record(gq, zg, g, steps, time.perf_counter() - t0)
                if row["converged"]:
                    todo.pop()
                    row["z"] = np.asarray(zg).tolist()
                    if g != target:
                        row["via"] = True
                    rows.append(row)
                    last_gap, last_z = g, np.asarray(zg)
                elif tries < halvings:
                    tries += 1
                    todo.append(0.5 * (last_gap + g))
                else:
                    rows.append(row)  # the branch ends here, not converged
                    break
            else:
                continue
            break
    return sorted(rows, key=lambda r: r["gap_m"])


__all__ = ["at_gap", "gait_family"]

"""Is a result converged in its step? The same run at its step and at half of it.

A result counts as converged when halving the step (an adaptive solver: tightening its
tolerances 100 times) changes none of what is reported beyond :data:`TOLERANCES`:

* no grasp / miss verdict (a ladder: no swing's catch);
* grasp (catch) times by at most 2 ms, closest approaches by at most 2 mm;
* the energy a catch removes by at most 0.1 J, the peak kinetic energy by at most 0.5 %;
* and the run at its own step has a work–energy residual (``_accuracy``) of at most 1e-3
  of its peak kinetic energy.

:func:`measure` reads one trajectory (located grasp and closest approach, peak E_k,
residual; ``ladder.measure_traverse`` every swing of a ladder traverse), :func:`compare`
turns two measures into deltas and a verdict. ``jaxbrach report convergence`` runs every
shipped result through them and writes ``results/convergence.md``.
"""

from __future__ import annotations

import math

import numpy as np

from ._accuracy import work_energy_residual
from ._free_swing import located_features

#: the acceptance bounds of a converged result (module docstring)
TOLERANCES = {"grasp_time_s": 2e-3, "closest_approach_m": 2e-3, "energy_lost_J": 0.1,
              "peak_kinetic_rel": 5e-3, "residual": 1e-3}


def measure(model, scene, traj, release: float, control) -> dict:
    """What a run reports, from one trajectory: ``{"grasped", "grasp_time_s",
    "closest_approach_m", "peak_kinetic_J", "residual"}`` (located events; the residual
    relative to the peak kinetic energy, up to the grasp)."""
    f, _ = located_features(model, scene, traj, release, control)
    t_g = float(f["grasp_time_s"]) if f["grasped"] else None
    acc = work_energy_residual(model, traj, t_g)
    return {"grasped": bool(f["grasped"]), "grasp_time_s": float(f["grasp_time_s"]),
            "closest_approach_m": float(f["closest_approach_m"]),
            "peak_kinetic_J": float(f["peak_kinetic_J"]),
            "residual": float(acc["relative_to_peak_kinetic"])}


def _delta(a, b) -> float:
    a, b = float(a), float(b)
    if math.isnan(a) and math.isnan(b):
        return 0.0
    return abs(a - b)


def compare(a: dict, b: dict, tol: dict | None = None) -> dict:
    """Deltas between a run at its step (``a``) and at half of it (``b``), both from
    :func:`measure` (or one swing of :func:`measure_traverse`), and the verdict:
    ``{"verdict_kept", "d_grasp_time_s", "d_closest_m", "d_energy_lost_J",
    "d_peak_rel", "residual", "fails": [what exceeded its bound], "ok"}``."""
    tol = TOLERANCES if tol is None else tol
    fails = []
    kept = a["grasped"] == b["grasped"]
    if not kept:
        fails.append("verdict")
    both = a["grasped"] and b["grasped"]
    d_t = _delta(a["grasp_time_s"], b["grasp_time_s"]) if both else float("nan")
    d_c = _delta(a["closest_approach_m"], b["closest_approach_m"])
    d_l = (_delta(a["energy_lost_J"], b["energy_lost_J"])
           if both and "energy_lost_J" in a else float("nan"))
    peak = max(abs(a["peak_kinetic_J"]), 1e-300)
    d_p = abs(a["peak_kinetic_J"] - b["peak_kinetic_J"]) / peak
    for name, v, bound in (("grasp time", d_t, tol["grasp_time_s"]),
                           ("closest approach", d_c, tol["closest_approach_m"]),
                           ("energy lost", d_l, tol["energy_lost_J"]),
                           ("peak E_k", d_p, tol["peak_kinetic_rel"])):
        if not (np.isnan(v) or v <= bound):  # nan: not applicable (e.g. no catch)
            fails.append(name)
    if not a["residual"] <= tol["residual"]:  # a nan residual (a blow-up) fails too
        fails.append("residual")
    return {"verdict_kept": kept, "d_grasp_time_s": d_t, "d_closest_m": d_c,
            "d_energy_lost_J": d_l, "d_peak_rel": d_p, "residual": a["residual"],
            "fails": fails, "ok": not fails}

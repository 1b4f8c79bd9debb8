"""What a run's outputs say beside the Table 8.1 figures: thesis Table 8.1 itself (one
source for every command and script), each run's fastest joint and its excursions beyond
the joint ranges, and a plain-words flag for a search that spins the body.

Table 8.1 (thesis p. 176): ``E_k`` is the peak kinetic energy (J) and ``E_p`` the highest
COM height after the lowest point (m, a height, not J: it is what jaxbrach reports as
``com_upswing_max_m``, "highest COM after the lowest point").
"""

from __future__ import annotations

import math

import numpy as np

TOL_S = 1e-9

#: thesis Table 8.1: row name -> (E_k [J], E_p [m], qualitative evaluation)
TABLE_81: dict[str, tuple[float, float, str]] = {
    "3-Link FreeSwing": (24.7, -0.89, "Lack of strength, grasping unsuccessful"),
    "3-Link Tailored": (39.3, -0.81, "Strong momentum, excessive power"),
    "3-Link Heuristic": (27.9, -0.71, "Grasping posture unnatural"),
    "3-Link Interactive": (24.8, -0.79, "Uniform motion, lack of momentum"),
    "3-Link Heur+Inter": (28.0, -0.76, "Grasping posture more natural"),
    "3-Link Tail+Inter": (51.2, -0.78, "Realistic motion achieved"),
    "9-Link FreeSwing": (19.6, -0.63, "No grasping motion, brachiation unsuccessful"),
    "9-Link Tailored Normal": (28.0, -0.47, "Brachiation is successful with a satisfactory "
                               "grasping posture."),
    "9-Link Tailored Hold-Arm-Control": (47.0, -0.45, "Hold-Arm-Control is efficiency, the "
                                         "brachiation is more powerful."),
    "9-Link Heuristic PHC": (70.2, -0.43, "Grasping motion is failure."),
    "9-Link Heuristic FHC": (24.1, -0.51, "Brachiation is achieved however the intermediate "
                             "postures are uncontrollable."),
    "9-Link Heuristic PFHC": (24.8, -0.48, "Brachiation is achieved however the intermediate "
                              "postures are controllable."),
    "9-Link Interactive Normal": (27.7, -0.48, ""),
    "9-Link Interactive Over-Head": (27.2, -0.40, "A normal SFOG brachiation is achieved with "
                                     "a satisfactory grasping gesture. A over-head "
                                     "brachiation is easily obtained by adjusting the "
                                     "relevant control points."),
    "9-Link Heur+Inter": (35.0, -0.46, "The FHC brachiation is modified to more powerful by "
                          "the interactive control."),
    "9-Link Tail+Inter": (30.2, -0.49, "The brachiator's posture of GRP phase is "
                          "interactively adjusted by the interactive control."),
    "9-Link Heur+Tail": (33.3, -0.52, ""),
}

_PREFIX = {"three_link": "3-Link", "nine_link": "9-Link"}


def table81_row(model_name: str, row: str) -> str:
    """The full Table 8.1 row name of ``row`` for a model (``"Heuristic PHC"`` on the
    9-link model -> ``"9-Link Heuristic PHC"``); ``""`` if there is no such row."""
    name = row if row in TABLE_81 else f"{_PREFIX.get(model_name, '')} {row}"
    return name if name in TABLE_81 else ""


def thesis_figures(row: str) -> dict:
    """``{"row", "peak_kinetic_J", "com_upswing_max_m"}`` of a Table 8.1 row, ``{}`` if
    ``row`` is empty or unknown (the keys of the run summaries)."""
    if row not in TABLE_81:
        return {}
    ek, ep, _ = TABLE_81[row]
    return {"row": row, "peak_kinetic_J": ek, "com_upswing_max_m": ep}


def joint_report(model, traj, release: float, t_end: float) -> dict:
    """Between ``release`` and ``t_end`` (s): the fastest joint (rad/s) and the worst
    excursion beyond each joint's angle range (deg; unlimited dynamics do not enforce the
    ranges, :class:`~jaxbrach.dynamics.JointLimits` does)."""
    t = np.asarray(traj.t)
    sel = (t >= release - TOL_S) & (t <= t_end + TOL_S)
    q, qd = np.asarray(traj.q)[sel], np.abs(np.asarray(traj.qd)[sel])
    lo, hi = np.asarray(model.angle_lower), np.asarray(model.angle_upper)
    out = np.degrees(np.maximum(q - hi, 0) + np.maximum(lo - q, 0)).max(axis=0)
    j = int(np.argmax(qd.max(axis=0)))
    return {"fastest_joint": {"joint": model.names[j], "rad_s": float(qd[:, j].max())},
            "beyond_range_deg": {model.names[i]: round(float(out[i]), 2)
                                 for i in range(model.n) if out[i] > 0}}


def format_beyond(beyond: dict, top: int = 3) -> str:
    """``"LLA 40.1, RLL 38.0 (+2 more)"``: the worst ``top`` excursions (deg), or "none"."""
    if not beyond:
        return "none"
    items = sorted(beyond.items(), key=lambda kv: -kv[1])
    text = ", ".join(f"{k} {v:.0f}" for k, v in items[:top])
    return text + (f" (+{len(items) - top} more)" if len(items) > top else "")


SPIN_FACTOR = 3.0  # a peak kinetic energy this many times the free swing's is a spin


def format_energy(joules: float | None) -> str:
    """An energy in J for a table: one decimal, or three significant digits in exponent
    form from 1e6 J on (a diverged rollout's peak, e.g. 2.47e+65); ``nan`` for not a
    number, also given as ``None`` (how ``io.write_json`` stores it)."""
    if joules is None or math.isnan(joules):
        return "nan"
    return f"{joules:.1f}" if abs(joules) < 1e6 else f"{joules:.3g}"


def spin_note(features: dict, free: dict | None) -> str:
    """A plain-words flag for a run that spins the body rather than swinging it: peak
    kinetic energy over ``SPIN_FACTOR`` times the free swing's, or the COM above the
    holding bar (y > 0) after the lowest point; ``""`` otherwise."""
    notes = []
    if free and features["peak_kinetic_J"] > SPIN_FACTOR * free["peak_kinetic_J"]:
        notes.append(f"spins: E_k {features['peak_kinetic_J'] / free['peak_kinetic_J']:.0f}x "
                     "the free swing's")
    hi = features.get("com_upswing_max_m")
    if hi is not None and np.isfinite(hi) and hi > 0:
        notes.append(f"COM {hi:.2f} m above the holding bar")
    return "; ".join(notes)

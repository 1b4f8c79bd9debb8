"""The grasp of a joined integrative-control run (thesis Chapter 7), located between samples.

The grasp and the closest approach are located between samples (``events =
"located"``, :func:`locate_run`): each in the interval it happens in, by re-stepping
that interval's own control (``Segment.control``) from the sample before; the half-step
check locates them the same way in the recipe replayed at ``dt / 2`` (``_halfstep``).
The run directory is ``jaxbrach.runs.write_integrate_run``.
"""

from __future__ import annotations

import numpy as np

from ..dynamics import absolute_angles
from ..experiments import swing_features
from ..sim import (
    Control,
    Trajectory,
    closest_approach,
    cut_at_event,
    first_crossing,
)
from ._engine import join

#: m, how far inside the grasp radius a located grasp's state is taken: the first
#: crossing of ``radius - GRASP_MARGIN_M``, some 2e-13 s after that of the radius, so
#: that every evaluation of the palm distance at it (they differ in the last bits) finds
#: the palm inside, ``write_run``'s reading of the cut run's samples too
GRASP_MARGIN_M = 1e-12


def _bar(scene) -> tuple[np.ndarray, float]:
    return np.asarray(scene.target_bar, float), float(scene.grasp_radius)


def locate_run(model, scene, parts: list[tuple[Trajectory, Control]], release: float
               ) -> tuple[dict, Trajectory]:
    """The run's grasp and closest approach, each located in the interval it happens in.

    ``parts`` are the intervals' ``(trajectory, control)`` in order (consecutive: each
    starts at the previous one's last sample). The grasp is the first interval's first
    entry of the palm into the grasp radius after ``release``, located by
    ``sim._events.first_crossing`` with that interval's control (the entry lies in
    ``(t[k-1], t[k]]`` of that interval's samples, so no search crosses an interval's
    end); a missed run's closest approach is the least of every interval's own
    ``closest_approach`` (a minimum at an interval's end is that sample's: neither
    interval's stepping is taken across it). Returns ``(feats, upto)``: the figures as
    ``experiments._free_swing.located_features`` gives them (``events = "located"``)
    and the joined run up to the sample before the grasp, then the grasp's state
    (``cut_at_event``; the whole run on a miss)."""
    target, radius = _bar(scene)
    trajs = [tr for tr, _ in parts]
    loc = None
    for i, (tr, ctl) in enumerate(parts):
        ev = first_crossing(model, tr, target, radius - GRASP_MARGIN_M, t_from=release,
                            **ctl._asdict())
        if ev is not None:
            upto = join(trajs[:i] + [cut_at_event(model, tr, ev, ctl)])
            loc = {"grasped": True, "grasp_time_s": ev[1], "closest_approach_m": radius,
                   "closest_approach_time_s": ev[1]}
            break
    if loc is None:
        upto = join(trajs)
        t_c, d_c = float("nan"), float("inf")
        for tr, ctl in parts:
            t_i, d_i, _ = closest_approach(model, tr, target, t_from=release,
                                           **ctl._asdict())
            if d_i < d_c:
                t_c, d_c = t_i, d_i
        loc = {"grasped": False, "grasp_time_s": float("nan"),
               "closest_approach_m": d_c if np.isfinite(d_c) else float("nan"),
               "closest_approach_time_s": t_c}
    feats = {k: v.item() for k, v in swing_features(model, scene, upto, release).items()}
    feats.update(loc, events="located")
    if loc["grasped"]:  # the trunk at the grasp's instant
        feats["trunk_at_closest_deg"] = float(np.degrees(
            absolute_angles(model, upto.q[-1])[model.trunk_link]))
    return feats, upto


def grasp_features(model, scene, traj: Trajectory, control: Control, release: float) -> dict:
    """Outcome of one interval's trajectory (:func:`locate_run` on it alone): peak kinetic
    energy, highest COM after the lowest point, closest approach, grasp; up to the
    grasp."""
    f, _ = locate_run(model, scene, [(traj, control)], release)
    com = f["com_upswing_max_m"]
    return {"peak_kinetic_J": f["peak_kinetic_J"],
            "com_upswing_max_m": com if np.isfinite(com) else None,
            "closest_approach_m": f["closest_approach_m"],
            "closest_approach_time_s": f["closest_approach_time_s"],
            "grasped": bool(f["grasped"]),
            "grasp_time_s": f["grasp_time_s"] if f["grasped"] else None}



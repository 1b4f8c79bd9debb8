"""An interactive run's edit log written from its plan, through the editor's API (thesis
§6.3: the animator's key presses, here chosen beforehand).

A plan (JSON) names the interactive config the log is for, the target control points in
whole key presses per joint (``targets_steps``: joint -> one integer per control point,
in units of that joint's step; default step = torque_limit / 25, the editor's ``a``/``z``)
and the order of the work (``stages``: each a list of joints, optionally a range of
``points`` [first, last], and a note); optional ``steps_Nm`` sets the animator's own step
per joint first (``set_step`` ops). For each stage every point of those joints (in the
range) not yet at its target is selected and raised or lowered until it is, then a
backup carries the note: the ops the editor's keys would log
(``EditSession.select/raise_point/lower_point/backup``). Replaying the log from the start
file must give ``targets_steps x step`` (to 1e-9 N m: n presses of a step add up, in
floating point, to within a few ulps of n x step; the log is the authority).

Where the targets came from is the plan's ``found_by``; the log records only the edits.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

#: how far the replayed log may be from the plan's targets (N m)
REPLAY_TOL = 1e-9


@dataclasses.dataclass(frozen=True)
class StagedLog:
    """A staged edit session: ``session.save_log(log_path)`` writes it."""

    session: object
    log_path: Path
    found_by: str
    replay_error: float  # N m, largest |replayed - planned| point

    @property
    def ok(self) -> bool:
        return self.replay_error <= REPLAY_TOL


def stage_edit_log(plan_path: str | Path, say=print) -> StagedLog:
    """The edit session a plan (module docstring) makes, its log replayed and checked
    against the targets; a bad plan raises ``ConfigError`` naming the field."""
    import numpy as np

    from .._toml import existing_file, read_json, read_toml
    from ..control import load_control_points
    from ..edit import EditSession, replay
    from ..experiments import load_experiment, set_precision

    set_precision("float64")
    plan_path = Path(plan_path)
    plan = read_json(plan_path, "edit plan")
    plan.check_keys({"config", "found_by", "targets_steps", "stages", "steps_Nm"})
    cfg_path = (plan_path.parent / plan.string("config")).resolve()
    # the config names the log written here: read without loading (checking) the log
    t = read_toml(cfg_path).table("interactive")
    exp = load_experiment(existing_file(t, "experiment", cfg_path, "experiment config"))
    start_path = existing_file(t, "start_points", cfg_path, "control-point file")
    log_path = (cfg_path.parent / t.string("edit_log")).resolve()
    dt = t.number("dt_s", exp.dt)
    duration = t.number("duration_s", exp.duration)
    start = load_control_points(start_path, exp.model)[0]
    session = EditSession(exp.model, start, q0=exp.q0, qd0=exp.qd0, dt=dt,
                          n_steps=int(round(duration / dt)), hold=exp.hold(), scene=exp.scene,
                          release=exp.release, source=start_path, log=None,
                          log_source=str(log_path))
    names = session.joint_names
    targets = plan.table("targets_steps")
    if set(targets.keys()) - set(names):
        raise targets.error("<keys>", f"joints of the start set {names}",
                            sorted(targets.keys()))
    if "steps_Nm" in plan:  # the animator's own step sizes, set first (set_step ops)
        st_t = plan.table("steps_Nm")
        for j in st_t.keys():
            if j not in names:
                raise st_t.error(j, f"a joint of the start set {names}", j)
            session.set_step(j, st_t.number(j, positive=True))
    steps = session.steps
    want = session.points.copy()
    for j in targets.keys():
        row = targets.data[j]
        if (not isinstance(row, list) or len(row) != want.shape[1]
                or not all(isinstance(k, int) for k in row)):
            raise targets.error(j, f"{want.shape[1]} integers (key presses per point)", row)
        want[names.index(j)] = want[names.index(j)] + np.asarray(row) * steps[j]
    done: set[str] = set()
    for i, st in enumerate(plan.tables("stages")):
        st.check_keys({"joints", "note", "points"})
        joints = st.data.get("joints")
        if not isinstance(joints, list) or not set(joints) <= set(names):
            raise st.error("joints", f"a list of joints of {names}", joints)
        lo, hi = (int(x) for x in st.numbers("points", [0, want.shape[1] - 1], length=2))
        for j in joints:
            r = names.index(j)
            for k in range(lo, hi + 1):
                n = int(round((want[r, k] - session.points[r, k]) / steps[j]))
                if n:
                    session.select(j, k)
                for _ in range(abs(n)):
                    session.raise_point() if n > 0 else session.lower_point()
            done.add(j)
        session.backup(note=st.string("note"))
        say(f"stage {i + 1}: {st.string('note')} ({len(session.ops)} ops so far)")
    left = set(targets.keys()) - done
    if left or not np.allclose(session.points, want, rtol=0, atol=REPLAY_TOL):
        raise plan.error("stages", f"stages that cover every point of targets_steps "
                         f"(joints not covered: {sorted(left)})")
    got = np.asarray(replay(session.log(), start, str(log_path)).points)
    return StagedLog(session, log_path, str(plan.data.get("found_by", "")),
                     float(np.abs(got - want).max()))

"""Write the edit log of an interactive-control run from its plan, through the editor's API.

    python scripts/stage_edit_log.py configs/interactive/<name>.plan.json

A plan (JSON) names the interactive config the log is for, the target control points in
whole key presses per joint (``targets_steps``: joint -> one integer per control point,
in units of that joint's step; default step = torque_limit / 25, the editor's ``a``/``z``)
and the order of the work (``stages``: each a list of joints, optionally a range of
``points`` [first, last], and a note); optional ``steps_Nm`` sets the animator's own step
per joint first (``set_step`` ops). For each stage the script selects every point of
those joints (in the range) that is not yet at its target and presses raise or lower
until it is, then makes a backup carrying the note -- the
ops the editor's keys would log (``EditSession.select/raise_point/lower_point/backup``).
The result is written to the config's ``edit_log`` (atomically) and checked: replaying
it from the start file gives ``targets_steps x step`` (to 1e-9 N m: n presses of a step
add up, in floating point, to within a few ulps of n x step; the log is the authority).

Where the targets came from is the plan's ``found_by`` (copied into nothing: read it
there); the log is only the record of the edits, not of how they were chosen.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plan", type=Path)
    args = ap.parse_args()
    from jaxbrach._errors import ConfigError
    from jaxbrach._toml import read_json, read_toml
    from jaxbrach.edit import replay
    from jaxbrach.edit._run import open_interactive_session, start_points
    from jaxbrach.experiments._free_swing import set_precision

    set_precision("float64")
    try:
        plan = read_json(args.plan, "edit plan")
        plan.check_keys({"config", "found_by", "targets_steps", "stages", "steps_Nm"})
        cfg_path = (args.plan.parent / plan.string("config")).resolve()
        # the config names the log this script writes: load it without the log
        from jaxbrach.edit._run import InteractiveConfig, _file, load_experiment

        t = read_toml(cfg_path).table("interactive")
        exp_path = _file(t, "experiment", cfg_path, "experiment config")
        exp = load_experiment(exp_path)
        log_path = (cfg_path.parent / t.string("edit_log")).resolve()
        cfg = InteractiveConfig(
            name=cfg_path.stem, source=str(cfg_path), experiment=exp, experiment_path=exp_path,
            start_path=_file(t, "start_points", cfg_path, "control-point file"),
            log_path=str(log_path), log={}, dt=t.number("dt_s", exp.dt),
            duration=t.number("duration_s", exp.duration))
        session = open_interactive_session(cfg, continue_log=False)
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
            print(f"stage {i + 1}: {st.string('note')} ({len(session.ops)} ops so far)")
        left = set(targets.keys()) - done
        if left or not np.allclose(session.points, want, rtol=0, atol=1e-9):
            raise plan.error("stages", f"stages that cover every point of targets_steps "
                             f"(joints not covered: {sorted(left)})")
        log = session.log()
        got = np.asarray(replay(log, start_points(cfg), str(log_path)).points)
        if np.abs(got - want).max() > 1e-9:  # repeated presses round differently: ~1e-15
            print(f"replay differs from the plan by {np.abs(got - want).max():g} N m",
                  file=sys.stderr)
            return 1
        session.save_log(log_path)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {log_path.relative_to(ROOT)}: {len(log['ops'])} ops; replay = plan "
          f"(found by: {plan.data['found_by'][:60]}...)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

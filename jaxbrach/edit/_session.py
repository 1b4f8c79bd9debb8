"""Interactive control as an API: an edit session over a control-point set (thesis §6.2).

An :class:`EditSession` holds the control points of an open-loop controller and the
modules of thesis §6.2 around them:

* **DOF and control-point selector** -- ``select(joint, point)``, ``cycle_joint(±1)``,
  ``move_point(±1)``. A joint is named (``"TRK"``) or given as its row in the set
  (``0 .. J-1``, the order of ``cp.joints``).
* **control-point adjuster** -- ``raise_point()`` / ``lower_point()`` add / subtract the
  selected joint's step (N m; default ``torque_limit / 25``, i.e. 4 %; ``set_step``).
  Points are **clamped** to ``±torque_limit``: a raise past the limit leaves the point
  at the limit and ``session.message`` says so (the edit is still logged; replay clamps
  the same way). A starting point already outside the limits is pulled to the limit by
  its first edit.
* **backup-restore** -- ``backup()`` pushes a copy of the points; ``restore(i=-1)``
  returns to backup ``i`` (default the most recent) and keeps it, so a failed attempt
  can be restored again. Backup 0 is the starting set: ``restore()`` before any
  ``backup()`` goes back to the file.
* **repetition control** -- ``set_repetition(t_a, t_b)``: the playback loop (s).
* **speed control** -- ``speed`` (playback rate, x real time) with ``faster``/``slower``
  over :data:`SPEEDS`; a view setting, not logged.
* **torque curve generator** -- the cubic B-spline of :mod:`jaxbrach.control`.

Every edit (select, raise, lower, set_step, backup, restore, set_repetition) is one
operation of the **edit log**; ``replay(log, start_cp)`` applies the operations to the
starting set through the same code as the live session, so the result is bit-identical.
An edit log plus its starting control-point file is a complete record of the work.

Edit log (JSON, ``"format": "jaxbrach-edit-log"``, ``"version": 1``)::

    {
      "format": "jaxbrach-edit-log", "version": 1,
      "model": "nine_link",
      "start": {"path": "cp.json",                 # the starting control-point file
                "points_sha256": "...",            # points_hash() of its points
                "joints": ["RUA", ...], "n_points": 12, "interval_s": [0.0, 1.0]},
      "limits_Nm": {"RUA": 25.0, ...},             # clamp bounds, +-limit per joint
      "duration_s": 1.0,                           # length of the simulated run
      "initial": {"steps_Nm": {"RUA": 1.0, ...},   # steps at the start of the session
                  "selection": {"joint": "RUA", "point": 0},
                  "repetition_s": [0.0, 1.0]},
      "ops": [{"op": "select", "joint": "TRK", "point": 3},
              {"op": "raise", "joint": "TRK", "point": 3, "step_Nm": 1.6},
              {"op": "lower", "joint": "TRK", "point": 3, "step_Nm": 1.6},
              {"op": "set_step", "joint": "TRK", "step_Nm": 0.5},
              {"op": "backup"}, {"op": "restore", "backup": 0},
              {"op": "set_repetition", "t_a": 0.2, "t_b": 0.6}],
      # any op may carry "note": "<free text>" (e.g. what a backup's stage did)
      "output": "cp.edited.json"                   # optional: where the result was saved
    }

A raise/lower names its joint, point and step, so the log reads on its own; ``select``
and ``set_step`` restore the session state when a log is continued.

Re-simulation: the rollout (a fixed ``n_steps`` of RK4 from the experiment's start,
the open-loop controller, plus the series the editor shows) is jitted and compiled
ahead of time on the first ``simulate()``, once per session; later calls reuse it.
"""

from __future__ import annotations

import hashlib
import json
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError
from .._toml import Table, read_json
from ..control import ControlPoints, degree, knots, open_loop, save_control_points
from ..dynamics import link_frames
from ..experiments import energy_series, palm_distance_series
from ..model import Model, Scene
from ..sim import RK4, Trajectory, phase_sequence, simulate

LOG_FORMAT = "jaxbrach-edit-log"
LOG_VERSION = 1
STEPS_PER_LIMIT = 25  # default step = torque_limit / 25 (4 %)
SPEEDS = (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0, 2.0, 4.0)  # playback rates, x real time
OPS = ("select", "raise", "lower", "set_step", "backup", "restore", "set_repetition")
_OP_FIELDS = {"select": {"joint", "point"}, "raise": {"joint", "point", "step_Nm"},
              "lower": {"joint", "point", "step_Nm"}, "set_step": {"joint", "step_Nm"},
              "backup": set(), "restore": {"backup"}, "set_repetition": {"t_a", "t_b"}}
_LIVE = "EditSession"  # error source of a bad argument to a live call


def points_hash(points) -> str:
    """sha256 (hex) of control points: ``"<J>x<n>:"`` then the values as little-endian
    float64 in row order. Identifies the starting set of an edit log."""
    p = np.ascontiguousarray(np.asarray(points, dtype="<f8"))
    if p.ndim != 2:
        raise ValueError(f"points: expected a (J, n) array, got shape {p.shape}")
    return hashlib.sha256(f"{p.shape[0]}x{p.shape[1]}:".encode() + p.tobytes()).hexdigest()


def control_point_times(cp: ControlPoints) -> np.ndarray:
    """(n,) s, the Greville abscissa of each control point: where it pulls the curve."""
    n = cp.n_points
    d = degree(n)
    kv = knots(n, float(cp.t0), float(cp.t1))
    return np.array([kv[k + 1:k + d + 1].mean() for k in range(n)])


def control_point_span(cp: ControlPoints, k: int) -> tuple[float, float]:
    """(s, s): the support of point ``k`` -- the stretch of time its value moves the torque."""
    n = cp.n_points
    d = degree(n)
    kv = knots(n, float(cp.t0), float(cp.t1))
    return float(kv[k]), float(kv[k + d + 1])


class _EditState:
    """The edit state machine, model-free: points, steps, selection, backups, repetition.

    ``apply(op)`` is the one place an operation takes effect, for live edits and replay.
    """

    def __init__(self, header: dict, points: np.ndarray):
        self.header = header
        st = header["start"]
        self.joints: list[str] = list(st["joints"])
        self.n_points = int(st["n_points"])
        self.limits = np.array([float(header["limits_Nm"][j]) for j in self.joints])
        self.duration = float(header["duration_s"])
        ini = header["initial"]
        self.steps = np.array([float(ini["steps_Nm"][j]) for j in self.joints])
        self.row = self.joints.index(ini["selection"]["joint"])
        self.point = int(ini["selection"]["point"])
        self.repetition = tuple(float(x) for x in ini["repetition_s"])
        self.points = np.array(points, dtype=np.float64)
        self.backups = [self.points.copy()]
        self.ops: list[dict] = []
        self.message = ""

    # --- validation helpers (errors name the op's field) ---
    def _joint(self, t: Table) -> int:
        j = t.string("joint")
        if j not in self.joints:
            raise t.error("joint", f"one of the edited joints {self.joints}", j)
        return self.joints.index(j)

    def _point(self, t: Table) -> int:
        k = t.integer("point", lo=0)
        if k >= self.n_points:
            raise t.error("point", f"a control-point index below {self.n_points}", k)
        return k

    def apply(self, op: dict, t: Table) -> None:
        """Validate and perform ``op`` (whose fields ``t`` reads); append it to the log."""
        kind = _op_kind(t)
        if kind == "select":
            self.row, self.point = self._joint(t), self._point(t)
            self.message = f"selected {self.joints[self.row]} point {self.point}"
        elif kind in ("raise", "lower"):
            r, k = self._joint(t), self._point(t)
            step = t.number("step_Nm", positive=True)
            lim = self.limits[r]
            want = self.points[r, k] + (step if kind == "raise" else -step)
            got = min(max(want, -lim), lim)
            self.points[r, k] = got
            self.row, self.point = r, k
            self.message = f"{self.joints[r]} point {k} = {got:+.3f} N m"
            if got != want:
                self.message += f" (clamped at the torque limit {lim:g} N m)"
        elif kind == "set_step":
            r = self._joint(t)
            s = t.number("step_Nm", positive=True)
            if s > self.limits[r]:
                raise t.error("step_Nm", f"a step up to the torque limit {self.limits[r]:g} N m",
                              s)
            self.steps[r] = s
            self.message = f"{self.joints[r]} step = {s:g} N m"
        elif kind == "backup":
            self.backups.append(self.points.copy())
            self.message = f"backup {len(self.backups) - 1} made"
        elif kind == "restore":
            i = t.integer("backup", lo=0)
            if i >= len(self.backups):
                raise t.error("backup", f"a backup index below {len(self.backups)} (backups "
                              "made so far, 0 = the starting set)", i)
            self.points = self.backups[i].copy()
            self.message = f"restored backup {i}" + (" (the starting set)" if i == 0 else "")
        elif kind == "set_repetition":
            a, b = t.number("t_a", nonneg=True), t.number("t_b", positive=True)
            if not (a < b <= self.duration):
                raise t.error("t_b", f"t_a < t_b <= the run's duration {self.duration:g} s "
                              f"(t_a = {a:g})", b)
            self.repetition = (a, b)
            self.message = f"repetition interval [{a:.3f}, {b:.3f}] s"
        self.ops.append(op)


def _op_kind(t: Table) -> str:
    """The op's name, its fields checked (every op may carry a free-text ``note``)."""
    kind = t.string("op", choices=set(OPS))
    t.check_keys({"op", "note"} | _OP_FIELDS[kind])
    if "note" in t:
        t.string("note")
    return kind


def _check_log(data: dict, source: str) -> dict:
    """Validate an edit log's structure (header and every op's fields); returns it."""
    t = Table(data, source, "")
    t.check_keys({"format", "version", "model", "start", "limits_Nm", "duration_s", "initial",
                  "ops", "output"})
    if data.get("format") != LOG_FORMAT:
        raise t.error("format", f'"{LOG_FORMAT}"', data.get("format"))
    if data.get("version") != LOG_VERSION:
        raise t.error("version", str(LOG_VERSION), data.get("version"))
    t.string("model")
    st = t.table("start")
    st.check_keys({"path", "points_sha256", "joints", "n_points", "interval_s"})
    st.string("path")
    h = st.string("points_sha256")
    if len(h) != 64 or any(c not in "0123456789abcdef" for c in h):
        raise st.error("points_sha256", "64 lowercase hex digits (sha256)", h)
    joints = st.data.get("joints")
    if (not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints)
            or len(set(joints)) != len(joints)):
        raise st.error("joints", "a non-empty list of distinct joint names", joints)
    n = st.integer("n_points", lo=2)
    st.numbers("interval_s", length=2)
    duration = t.number("duration_s", positive=True)
    for key, tab in (("limits_Nm", t.table("limits_Nm")),
                     ("steps_Nm", t.table("initial").table("steps_Nm"))):
        if set(tab.keys()) != set(joints):
            raise tab.error("<keys>", f"one entry per joint of start.joints {joints}",
                            sorted(tab.keys()))
        for j in joints:
            tab.number(j, positive=True)
    lims, steps = t.table("limits_Nm"), t.table("initial").table("steps_Nm")
    for j in joints:
        if steps.number(j) > lims.number(j):
            raise steps.error(j, f"a step up to the torque limit {lims.number(j):g} N m",
                              steps.number(j))
    ini = t.table("initial")
    ini.check_keys({"steps_Nm", "selection", "repetition_s"})
    sel = ini.table("selection")
    sel.check_keys({"joint", "point"})
    if sel.string("joint") not in joints:
        raise sel.error("joint", f"one of start.joints {joints}", sel.data["joint"])
    if sel.integer("point", lo=0) >= n:
        raise sel.error("point", f"an index below start.n_points = {n}", sel.data["point"])
    a, b = ini.numbers("repetition_s", length=2)
    if not 0 <= a < b <= duration:
        raise ini.error("repetition_s", f"[t_a, t_b] with 0 <= t_a < t_b <= {duration:g}", [a, b])
    ops = data.get("ops")
    if not isinstance(ops, list) or not all(isinstance(o, dict) for o in ops):
        raise t.error("ops", "a list of operations (JSON objects)", ops)
    if "output" in data:
        t.string("output")
    return data


def _op_tables(data: dict, source: str) -> list[Table]:
    return [Table(op, source, f"ops[{i}]") for i, op in enumerate(data["ops"])]


def _check_start(header: dict, cp: ControlPoints, source: str) -> None:
    st = Table(header["start"], source, "start")
    pts = np.asarray(cp.points, np.float64)
    if pts.shape != (len(header["start"]["joints"]), header["start"]["n_points"]):
        raise st.error("joints", f"a starting set of shape (len(joints), n_points), the "
                       f"given set has {pts.shape}", header["start"]["joints"])
    if cp.model_name and cp.model_name != header["model"]:
        raise ConfigError(source, "model", f"{cp.model_name!r} (the starting set's model)",
                          header["model"])
    h = points_hash(pts)
    if h != header["start"]["points_sha256"]:
        raise st.error("points_sha256", f"{h} (the hash of the given starting points: the log "
                       "was made from other points)", header["start"]["points_sha256"])


def replay_state(log: dict, start_cp: ControlPoints, source: str = "<edit log>") -> _EditState:
    """Validate ``log`` against ``start_cp`` and apply its operations; the final state."""
    _check_log(log, source)
    _check_start(log, start_cp, source)
    state = _EditState(log, np.asarray(start_cp.points, np.float64))
    for op, t in zip(log["ops"], _op_tables(log, source), strict=True):
        state.apply(op, t)
    return state


def replay(log: dict, start_cp: ControlPoints, source: str = "<edit log>") -> ControlPoints:
    """The control points an edit log produces from its starting set (bit-identical to the
    live session's). Raises :class:`ConfigError` naming the field of a bad log or a
    starting set the log was not made from (``start.points_sha256``)."""
    state = replay_state(log, start_cp, source)
    return start_cp.with_points(state.points)


def load_log(path) -> dict:
    """Read and validate an edit log file (structure and op fields; see module docstring)."""
    t = read_json(path, "edit log")
    data = _check_log(t.data, t.source)
    for tab in _op_tables(data, t.source):  # op names and fields, before any replay
        _op_kind(tab)
    return data


def save_log(path, log: dict) -> None:
    """Write an edit log atomically (validated first)."""
    from ..io import atomic_write_text

    _check_log(log, str(path))
    atomic_write_text(path, json.dumps(log, indent=2) + "\n")


def _rollout(model, scene, q0, qd0, hold, release, cp, *, n_steps, dt):
    traj = simulate(model, q0, qd0, solver=RK4(dt),
                    n_steps=n_steps, controller=open_loop, params=cp,
                    hold=hold)
    e = energy_series(model, traj)
    fr = jax.vmap(lambda q: link_frames(model, q))(traj.q)
    series = {"kinetic": e["kinetic"], "potential": e["potential"],
              "com_height": e["com_height"], "proximal": fr["proximal"], "distal": fr["distal"]}
    if scene is not None:
        series["palm_distance"] = palm_distance_series(model, scene, traj)
        series["phase"] = phase_sequence(model, scene, traj.t, traj.q, traj.qd, release)
    return traj, series


_rollout_jit = jax.jit(_rollout, static_argnames=("n_steps", "dt"))


class EditSession:
    """Interactive control of one control-point set (see the module docstring).

    Parameters
    ----------
    model, cp : the model and the starting control points (e.g. from
        :func:`jaxbrach.control.load_control_points`).
    q0, qd0, dt, n_steps, hold, scene, release : the run each edit re-simulates
        (``EditSession.from_experiment`` takes them from an experiment config).
    steps : per-joint step in N m, a mapping name -> step or a sequence in row order
        (default ``torque_limit / 25``).
    source : path of the starting control-point file (recorded in the log).
    log : an edit log made from ``cp`` to continue (its initial state and operations are
        replayed; new edits are appended); ``log_source`` names it in errors.
    """

    def __init__(self, model: Model, cp: ControlPoints, *, q0, qd0=None, dt: float,
                 n_steps: int, hold=None, scene: Scene | None = None, release: float = 0.0,
                 steps=None, source: str = "", log: dict | None = None,
                 log_source: str = "<edit log>"):
        if cp.model_name and cp.model_name != model.name:
            raise ConfigError(source or _LIVE, "model", f"{model.name!r} (the model edited)",
                              cp.model_name)
        if not int(n_steps) >= 1:
            raise ValueError(f"n_steps: expected a positive number of steps, got {n_steps}")
        self.model, self.scene, self.source = model, scene, str(source)
        self.start_cp = cp
        dtype = model.mass.dtype
        self._q0 = jnp.asarray(q0, dtype)
        self._qd0 = jnp.zeros_like(self._q0) if qd0 is None else jnp.asarray(qd0, dtype)
        self.dt, self.n_steps = float(dt), int(n_steps)
        self._hold, self._release = hold, jnp.asarray(release, dtype)
        self.release = float(release)
        self.duration = self.n_steps * self.dt
        names = [model.names[j] for j in cp.joints]
        limits = {n: float(model.torque_limit[j]) for n, j in zip(names, cp.joints, strict=True)}
        if log is not None:
            _check_log(log, log_source)
            if log["limits_Nm"] != limits:
                raise ConfigError(log_source, "limits_Nm", f"the model's torque limits "
                                  f"{limits}", log["limits_Nm"])
            self.state = replay_state(log, cp, log_source)
            self.state.header = {**log, "start": {**log["start"], "path": self.source or
                                                  log["start"]["path"]}}
            self.state.header.pop("ops", None)
            self.state.header.pop("output", None)
        else:
            header = {
                "format": LOG_FORMAT, "version": LOG_VERSION, "model": model.name,
                "start": {"path": self.source, "points_sha256": points_hash(cp.points),
                          "joints": names, "n_points": cp.n_points,
                          "interval_s": [float(cp.t0), float(cp.t1)]},
                "limits_Nm": limits, "duration_s": self.duration,
                "initial": {"steps_Nm": self._initial_steps(names, limits, steps),
                            "selection": {"joint": names[0], "point": 0},
                            "repetition_s": [0.0, self.duration]},
            }
            _check_log({**header, "ops": []}, _LIVE)
            self.state = _EditState(header, np.asarray(cp.points, np.float64))
        self.speed = 1.0
        self._compiled = None
        self._traj: Trajectory | None = None
        self._series: dict | None = None
        self._dirty = True
        self.failed_at = math.inf  # s, when the last run became non-finite

    @classmethod
    def from_experiment(cls, cfg, cp: ControlPoints, **kw) -> EditSession:
        """A session re-simulating experiment ``cfg`` (:func:`jaxbrach.experiments.
        load_experiment`: start, dt, duration, scene, hold) under ``cp``."""
        return cls(cfg.model, cp, q0=cfg.q0, qd0=cfg.qd0, dt=cfg.dt,
                   n_steps=int(round(cfg.duration / cfg.dt)), hold=cfg.hold(), scene=cfg.scene,
                   release=cfg.release, **kw)

    @staticmethod
    def _initial_steps(names, limits, steps) -> dict:
        if steps is None:
            return {n: limits[n] / STEPS_PER_LIMIT for n in names}
        if isinstance(steps, dict):
            unknown = set(steps) - set(names)
            if unknown:
                raise ConfigError(_LIVE, "steps", f"joint names of the set {names}",
                                  sorted(unknown))
            return {n: float(steps.get(n, limits[n] / STEPS_PER_LIMIT)) for n in names}
        steps = list(steps)
        if len(steps) != len(names):
            raise ConfigError(_LIVE, "steps", f"{len(names)} steps (one per joint, N m)", steps)
        return {n: float(s) for n, s in zip(names, steps, strict=True)}

    # --- state ---
    @property
    def joint_names(self) -> list[str]:
        return list(self.state.joints)

    @property
    def points(self) -> np.ndarray:
        """(J, n) N m, a copy of the current control points (float64)."""
        return self.state.points.copy()

    @property
    def control_points(self) -> ControlPoints:
        return self.start_cp.with_points(self.state.points)

    @property
    def selected_joint(self) -> int:
        """Row of the selected joint in the set."""
        return self.state.row

    @property
    def selected_name(self) -> str:
        return self.state.joints[self.state.row]

    @property
    def selected_point(self) -> int:
        return self.state.point

    @property
    def selected_value(self) -> float:
        return float(self.state.points[self.state.row, self.state.point])

    @property
    def limits(self) -> dict[str, float]:
        return dict(zip(self.state.joints, self.state.limits.tolist(), strict=True))

    @property
    def steps(self) -> dict[str, float]:
        return dict(zip(self.state.joints, self.state.steps.tolist(), strict=True))

    @property
    def repetition(self) -> tuple[float, float]:
        return self.state.repetition

    @property
    def n_backups(self) -> int:
        """Backups available to ``restore`` (backup 0 is the starting set)."""
        return len(self.state.backups)

    @property
    def ops(self) -> list[dict]:
        return [dict(o) for o in self.state.ops]

    @property
    def message(self) -> str:
        """What the last edit did (and a warning if the last run blew up)."""
        if self.failed_at != math.inf:
            return (f"{self.state.message} -- WARNING: the state became non-finite at "
                    f"t = {self.failed_at:.3f} s")
        return self.state.message

    @property
    def point_times(self) -> np.ndarray:
        return control_point_times(self.start_cp)

    def selected_span(self) -> tuple[float, float]:
        return control_point_span(self.start_cp, self.state.point)

    # --- edits (each one operation of the log) ---
    def _do(self, op: dict) -> None:
        before = self.state.points.copy()
        self.state.apply(op, Table(op, _LIVE, ""))
        if not np.array_equal(before, self.state.points):
            self._dirty = True

    def _name(self, joint) -> str:
        if isinstance(joint, str):
            return joint
        if isinstance(joint, int | np.integer) and not isinstance(joint, bool) and (
                0 <= int(joint) < len(self.state.joints)):
            return self.state.joints[int(joint)]
        raise ConfigError(_LIVE, "joint", f"a joint name {self.state.joints} or a row index "
                          f"below {len(self.state.joints)}", joint)

    def select(self, joint=None, point: int | None = None) -> None:
        """Select a joint (name or row; default: keep) and a point (default: keep)."""
        name = self.selected_name if joint is None else self._name(joint)
        k = self.state.point if point is None else point
        self._do({"op": "select", "joint": name, "point": k})

    def cycle_joint(self, delta: int = 1) -> None:
        """Next (``+1``) or previous (``-1``) joint, cyclically ("[" and "]")."""
        self.select((self.state.row + delta) % len(self.state.joints))

    def move_point(self, delta: int = 1) -> None:
        """Next / previous control point ("<" and ">"), stopping at the ends."""
        self.select(point=min(max(self.state.point + delta, 0), self.state.n_points - 1))

    def _adjust(self, kind: str) -> float:
        r = self.state.row
        self._do({"op": kind, "joint": self.state.joints[r], "point": self.state.point,
                  "step_Nm": float(self.state.steps[r])})
        return self.selected_value

    def raise_point(self) -> float:
        """Add the joint's step to the selected point (clamped at +limit); its new value."""
        return self._adjust("raise")

    def lower_point(self) -> float:
        """Subtract the joint's step from the selected point (clamped at -limit)."""
        return self._adjust("lower")

    def set_step(self, joint, step_Nm: float) -> None:
        self._do({"op": "set_step", "joint": self._name(joint), "step_Nm": float(step_Nm)})

    def backup(self, note: str | None = None) -> int:
        """Push a copy of the points; returns its index. ``note``: what this stage of the
        work did, kept in the log (e.g. "trunk pumps energy in SFD")."""
        self._do({"op": "backup"} if note is None else {"op": "backup", "note": str(note)})
        return len(self.state.backups) - 1

    def restore(self, index: int = -1) -> None:
        """Return to backup ``index`` (default the most recent; 0 = the starting set)."""
        i = index + len(self.state.backups) if index < 0 else index
        self._do({"op": "restore", "backup": int(i)})

    def set_repetition(self, t_a: float, t_b: float) -> None:
        """The playback loop [t_a, t_b] s (0 <= t_a < t_b <= duration)."""
        self._do({"op": "set_repetition", "t_a": float(t_a), "t_b": float(t_b)})

    # --- playback speed (a view setting, not an edit) ---
    def set_speed(self, speed: float) -> None:
        if not (isinstance(speed, int | float) and speed > 0 and math.isfinite(speed)):
            raise ValueError(f"speed: expected a positive playback rate, got {speed!r}")
        self.speed = float(speed)

    def faster(self) -> float:
        self.speed = next((s for s in SPEEDS if s > self.speed + 1e-12), SPEEDS[-1])
        return self.speed

    def slower(self) -> float:
        self.speed = next((s for s in reversed(SPEEDS) if s < self.speed - 1e-12), SPEEDS[0])
        return self.speed

    # --- simulation ---
    def _args(self):
        return (self.model, self.scene, self._q0, self._qd0, self._hold, self._release,
                self.control_points)

    def compile(self) -> None:
        """Compile the rollout (done by the first ``simulate``; once per session)."""
        if self._compiled is None:
            self._compiled = _rollout_jit.lower(*self._args(), n_steps=self.n_steps,
                                                dt=self.dt).compile()

    def simulate(self) -> Trajectory:
        """Re-simulate the run under the current points (compiled once per session);
        updates ``trajectory`` and ``series`` (numpy) and returns the trajectory."""
        self.compile()
        traj, series = self._compiled(*self._args())
        self._traj = traj
        s = jax.device_get({"t": traj.t, "q": traj.q, "tau": traj.tau, **series})
        s = {k: np.asarray(v) for k, v in s.items()}
        if "palm_distance" in s:
            d = np.where(s["t"] >= self.release, s["palm_distance"], np.inf)
            s["closest_so_far"] = np.minimum.accumulate(d)
        self._series = s
        self._dirty = False
        self.failed_at = float(traj.failed_at)
        return traj

    def run_points(self, points) -> Trajectory:
        """The run under other (J, n) points, N m (e.g. an earlier stage of the work),
        on the same compiled rollout; the session's points and run are unchanged."""
        pts = np.asarray(points, np.float64)
        if pts.shape != self.state.points.shape:
            raise ValueError(f"points: expected shape {self.state.points.shape}, got "
                             f"{pts.shape}")
        self.compile()
        args = list(self._args())
        args[-1] = self.start_cp.with_points(pts)
        return self._compiled(*args)[0]

    @property
    def stale(self) -> bool:
        """True if the points changed since the last ``simulate``."""
        return self._dirty

    @property
    def trajectory(self) -> Trajectory:
        """The run under the current points (re-simulated if stale)."""
        if self._dirty or self._traj is None:
            self.simulate()
        return self._traj

    @property
    def series(self) -> dict[str, np.ndarray]:
        """Numpy series of the current run: t, q, tau, kinetic, potential, com_height,
        proximal/distal (T, n, 2) link ends, and with a scene palm_distance,
        closest_so_far (m, from the release on) and phase (int, :class:`Phase`)."""
        if self._dirty or self._series is None:
            self.simulate()
        return self._series

    # --- the record ---
    def log(self, output: str | None = None) -> dict:
        """The edit log so far (see the module docstring)."""
        out = {**self.state.header, "ops": self.ops}
        if output is not None:
            out["output"] = str(output)
        return out

    def save_log(self, path, output: str | None = None) -> None:
        save_log(path, self.log(output))

    def save(self, cp_path, log_path) -> None:
        """Write the edited control points (a control-point file) and the edit log."""
        if self.source and _same_file(cp_path, self.source):
            raise ConfigError(str(cp_path), "<output>", "a file other than the starting "
                              "control-point file (the edit log refers to it)")
        save_control_points(cp_path, self.control_points, self.model, provenance={
            "made_by": "jaxbrach edit (interactive control, thesis §6)",
            "start": self.source, "edit_log": str(log_path), "n_edits": len(self.state.ops)})
        self.save_log(log_path, output=str(cp_path))


def _same_file(a, b) -> bool:
    from pathlib import Path

    return Path(a).resolve() == Path(b).resolve()


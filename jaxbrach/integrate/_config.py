"""Integrative-control recipes from TOML (configs/integrate/*.toml), thesis Chapter 7.

A recipe names its Table 7.1 code, where the run starts (an experiment file: model,
pose, bars, holding bar) and a list of intervals ``[t_k, t_{k+1}]`` covering the run from
t = 0, each under one control (series) or one parallel pair::

    [recipe]
    code = "TISC"                    # Table 7.1 name; first letter = control applied first
    start_from = "../experiments/free_swing_nine_link.toml"
    search = "../search/nine_link.toml"  # weights and greedy settings (heuristic control)
    dt_s = 0.0025                    # the RK4 step; default: the start's dt
    table81 = "9-Link Tail+Inter"    # optional: the thesis Table 8.1 row it reproduces
    n_points = 12                    # default control points per joint (zero starts, fits)
    [solver]                         # optional, instead of [recipe] dt_s (not both)
    method = "rk4"                   # RK4 only (tailored intervals switch phases, searches
    dt_s = 0.00125                   #   and interval ends use one fixed grid)
    [quick]                          # search budgets of --quick (these are the defaults)
    max_rounds = 1
    max_moves = 1

    [[interval]]                     # tailored: PD control from a controller file
    t_end_s = 0.80
    control = "tailored"
    controller = "../controllers/nine_link_tailored.toml"

    [[interval]]                     # interactive: control points, edited
    t_end_s = 1.30
    control = "interactive"
    points_file = "run/points.json"  # or points = { LUA = [...], ... } (N m), or zeros
    n_points = 8                     # (zeros: the free swing, where §8.4 starts)
    edit_log = "edits.json"          # a jaxbrach.edit log made from these points, replayed
    edits = [{ joint = "LUA", point = 3, delta_Nm = -2.0 }]   # then these, in order

    # control = "heuristic": strategy = "phc" | "fhc" | "pfhc" (stages of the search config
    #   clipped to the interval, see _search), optional n_points, max_rounds, max_moves
    # control = "pseudo_parallel": controls = ["tailored" | "heuristic", "interactive"]
    #   (first, then), controller or strategy for the first, edits for the second
    # control = "real_parallel": controls = ["tailored", "interactive"] (reference,
    #   adjustment), controller, mode = "mask" (tailored_joints under PD, the others play
    #   the points) or "offset" (tailored torque plus the points), the points as for
    #   interactive control or transfer = true (fitted to a tailored run of the interval)

An edit adds ``delta_Nm`` to control point(s) ``point`` (0-based index or list) of
``joint`` (an actuated joint the interval's points drive) and clamps them at the torque
limit, as the editor does (the thesis's keyboard adjustment, §8.4). Paths are relative
to the recipe file. Interval ends must be multiples of ``dt_s`` and increasing. The step
(``[solver]`` or ``dt_s``, else the start's; ``--dt``, ``load_recipe(..., dt=)``, replaces
it) is every interval's, a heuristic interval's search too (its search config's own
``[solver]`` is not used); the resolved recipe records it as ``dt_s``. The code
must match the intervals: series recipes have single-control intervals whose controls
(consecutive repeats merged) are exactly the code's two, in order; parallel recipes have
one interval with the code's pair. Refused names raise :class:`ConfigError` quoting the
thesis's reason (``_table``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .._configs import config_file, resolve_config
from .._toml import MAX_DT, Table, check_run_length, existing_file, read_toml
from ..control import TailoredConfig, load_control_points, load_tailored
from ..experiments import TABLE_81, FreeSwingConfig, load_experiment
from ..model import Model
from ..search import MAX_ITER, STRATEGIES
from ..sim import step_from_table
from ._table import VERDICTS, Recipe, decode, encode, refusal

CONTROLS = ("tailored", "interactive", "heuristic")
INTERVAL_CONTROLS = CONTROLS + ("pseudo_parallel", "real_parallel")
MODES = ("mask", "offset")
TOL_S = 1e-6  # s, how close an interval end must be to the dt grid
#: why a recipe's ``[solver]`` must be RK4
STEP_WHY = ("a recipe's tailored intervals switch phases, which only RK4 locates, and its "
            "interval ends, searches and control-point fits use one fixed grid of samples")

_RECIPE_KEYS = {"code", "name", "description", "start_from", "search", "dt_s", "n_points",
                "table81"}
_POINT_KEYS = {"points_file", "points", "n_points", "edit_log", "edits"}
_KEYS = {
    "tailored": {"controller"},
    "interactive": _POINT_KEYS,
    "heuristic": {"strategy", "n_points", "max_rounds", "max_moves"},
    "pseudo_parallel": {"controls", "controller", "strategy", "n_points", "max_rounds",
                        "max_moves", "edit_log", "edits"},
    "real_parallel": {"controls", "controller", "mode", "tailored_joints", "transfer"}
    | _POINT_KEYS,
}


@dataclass(frozen=True)
class Edit:
    """Add ``delta`` N m to control points ``points`` (indices) of ``joint``."""

    joint: str
    points: tuple[int, ...]
    delta: float
    field: str                       # where it was given, e.g. "interval[1].edits[0]"


@dataclass(frozen=True)
class PointsSpec:
    """Where an interactive control's points come from and how they are edited."""

    file: str | None = None          # control-point file (JSON)
    inline: tuple[tuple[str, tuple[float, ...]], ...] | None = None  # (joint, points N m)
    transfer: bool = False           # real-parallel: fitted to a tailored run of the interval
    n_points: int = 12               # zeros / transfer size
    joints: tuple[str, ...] = ()     # the joints the set drives
    edit_log: str | None = None
    edits: tuple[Edit, ...] = ()


@dataclass(frozen=True)
class IntervalSpec:
    """One validated interval of a recipe."""

    index: int
    t0: float                        # s
    t1: float                        # s
    n_steps: int
    control: str                     # one of INTERVAL_CONTROLS
    controls: tuple[str, str] | None = None  # parallel: (first / reference, second)
    controller_path: str | None = None
    controller: TailoredConfig | None = None
    strategy: str | None = None
    n_points: int = 12               # heuristic search / transfer size
    max_rounds: int | None = None
    max_moves: int | None = None
    points: PointsSpec | None = None
    mode: str | None = None
    tailored_joints: tuple[str, ...] = ()

    @property
    def field(self) -> str:
        return f"interval[{self.index}]"

    @property
    def label(self) -> str:
        if self.controls is not None:
            return f"{self.control} ({self.controls[0]} + {self.controls[1]})"
        return self.control


@dataclass(frozen=True)
class IntegrateConfig:
    """A validated recipe (see the module docstring)."""

    source: str
    name: str
    description: str
    recipe: Recipe
    experiment: FreeSwingConfig
    start_path: str
    search_path: str | None
    dt: float
    n_points: int
    quick_rounds: int
    quick_moves: int
    intervals: tuple[IntervalSpec, ...]
    raw: dict = field(repr=False, default_factory=dict)
    table81: str = ""   # the thesis Table 8.1 row of this experiment ("" none)

    @property
    def model(self) -> Model:
        return self.experiment.model

    @property
    def scene(self):
        return self.experiment.scene

    @property
    def duration(self) -> float:
        return self.intervals[-1].t1

    def resolved(self) -> dict:
        """The recipe as run: defaults filled in, paths absolute."""
        rec = {"code": self.recipe.code, "kind": self.recipe.kind,
               "verdict": self.recipe.verdict, "name": self.name,
               "start_from": self.start_path, "dt_s": self.dt, "n_points": self.n_points}
        if self.description:
            rec["description"] = self.description
        if self.table81:
            rec["table81"] = self.table81
        if self.search_path:
            rec["search"] = self.search_path
        out = {"recipe": rec, "quick": {"max_rounds": self.quick_rounds,
                                        "max_moves": self.quick_moves}, "interval": []}
        for iv in self.intervals:
            d = {"t_start_s": iv.t0, "t_end_s": iv.t1, "control": iv.control}
            if iv.controls:
                d["controls"] = list(iv.controls)
            if iv.controller_path:
                d["controller"] = iv.controller_path
            if iv.strategy:
                d.update(strategy=iv.strategy, n_points=iv.n_points)
                for k in ("max_rounds", "max_moves"):
                    if getattr(iv, k) is not None:
                        d[k] = getattr(iv, k)
            if iv.mode:
                d["mode"] = iv.mode
            if iv.tailored_joints:
                d["tailored_joints"] = list(iv.tailored_joints)
            p = iv.points
            if p is not None:
                if p.file:
                    d["points_file"] = p.file
                if p.inline:
                    d["points"] = {j: list(v) for j, v in p.inline}
                if p.transfer:
                    d["transfer"] = True
                if not p.file and not p.inline:
                    d["n_points"] = p.n_points
                if p.edit_log:
                    d["edit_log"] = p.edit_log
                if p.edits:
                    d["edits"] = [{"joint": e.joint, "point": list(e.points),
                                   "delta_Nm": e.delta} for e in p.edits]
            out["interval"].append(d)
        return out


_file = existing_file


def _code(r: Table) -> Recipe:
    code = r.string("code")
    if code not in VERDICTS:
        raise r.error("code", f"a name of thesis Table 7.1 (runnable: ITSC, TISC, TIPP, "
                      f"TIRP, IHSC, HISC, HIPP, HTSC, THSC; all: {sorted(VERDICTS)})", code)
    rec = decode(code)
    if not rec.runnable:
        raise r.error("code", f"a recipe the thesis applies ({refusal(code)})", code)
    return rec


def _joint(t: Table, key: str, value, allowed: list[str]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise t.error(key, f"one of the joints {allowed}", value)
    return value


def _edits(t: Table, key: str, joints: tuple[str, ...], n_points: int | None) -> tuple:
    v = t.data.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        raise t.error(key, "an array of inline tables {joint, point, delta_Nm}", v)
    out = []
    for i, d in enumerate(v):
        e = Table(d, t.source, f"{t.path(key)}[{i}]")
        e.check_keys({"joint", "point", "delta_Nm"})
        jn = e.data.get("joint")
        if jn not in joints:
            raise e.error("joint", f"a joint driven by this interval's control points, one of "
                          f"{list(joints)}", jn)
        pt = e.data.get("point")
        pts = pt if isinstance(pt, list) else [pt]
        if not pts or not all(isinstance(x, int) and not isinstance(x, bool) for x in pts):
            raise e.error("point", "a control-point index (0-based) or a list of them", pt)
        if n_points is not None and not all(0 <= x < n_points for x in pts):
            raise e.error("point", f"indices in [0, {n_points}) (the set has {n_points} "
                          "points per joint)", pt)
        out.append(Edit(joint=jn, points=tuple(pts), delta=e.number("delta_Nm"),
                        field=e.prefix))
    return tuple(out)


def _points_spec(iv: Table, path: Path, model: Model, joints: tuple[str, ...], t0: float,
                 t1: float, default_n: int, dt: float, *, allow_transfer: bool) -> PointsSpec:
    file = inline = None
    transfer = False
    n = iv.integer("n_points", default_n, lo=2)
    given = [k for k in ("points_file", "points", "transfer") if k in iv]
    if len(given) > 1:
        raise iv.error(given[1], f"one source of control points, not both {given}",
                       "two given")
    if "points_file" in iv:
        file = _file(iv, "points_file", path, "control-point file")
        cp, _ = load_control_points(file, model)
        a, b = float(cp.t0), float(cp.t1)
        if abs(a - t0) > dt / 2 or abs(b - t1) > dt / 2:
            raise iv.error("points_file", f"a control-point file over this interval "
                           f"[{t0}, {t1}] s", f"interval_s [{a}, {b}]")
        extra = [model.names[j] for j in cp.joints if model.names[j] not in joints]
        if extra:
            raise iv.error("points_file", f"points for the joints {list(joints)} only", extra)
        n = cp.n_points
    elif "points" in iv:
        pt = iv.table("points")
        pt.check_keys(set(joints))
        rows = [(jn, pt.numbers(jn)) for jn in joints if jn in pt]
        if not rows or len({len(r) for _, r in rows}) != 1 or len(rows[0][1]) < 2:
            raise iv.error("points", "one list of at least 2 numbers (N m) per joint, all of "
                           "the same length", pt.data)
        inline, n = tuple(rows), len(rows[0][1])
    elif "transfer" in iv:
        if not allow_transfer:
            raise iv.error("transfer", "no transfer here (only a real-parallel interval "
                           "fits its points to a tailored run)", iv.data["transfer"])
        transfer = iv.boolean("transfer")
    log = _file(iv, "edit_log", path, "edit log") if "edit_log" in iv else None
    return PointsSpec(file=file, inline=inline, transfer=transfer, n_points=n, joints=joints,
                      edit_log=log, edits=_edits(iv, "edits", joints, n))


def _controls(iv: Table, kind: str) -> tuple[str, str]:
    v = iv.data.get("controls")
    if not (isinstance(v, list) and len(v) == 2 and all(x in CONTROLS for x in v)):
        raise iv.error("controls", f"two of {list(CONTROLS)} (first / reference, then)", v)
    a, b = v
    code = encode(a, b, kind)
    rec = decode(code)
    if not rec.runnable:
        raise iv.error("controls", f"a pair the thesis applies ({refusal(code)})", v)
    return a, b


def recipe_from_table(t: Table, path: str | Path, *, dt: float | None = None
                      ) -> IntegrateConfig:
    """Validate a parsed recipe (module docstring); ``dt`` (s, a checked ``--dt``)
    replaces its step."""
    path = Path(path)
    t.check_keys({"recipe", "quick", "interval", "solver"})
    r = t.table("recipe")
    r.check_keys(_RECIPE_KEYS)
    rec = _code(r)
    start = _file(r, "start_from", path, "experiment file")
    exp = load_experiment(start)
    model = exp.model
    step = step_from_table(t, r, default_dt=exp.dt, short_hi=MAX_DT, why=STEP_WHY, override=dt)
    dt = step.dt
    n_default = r.integer("n_points", 12, lo=2)
    search = _file(r, "search", path, "search config") if "search" in r else None
    q = t.table("quick", {})
    q.check_keys({"max_rounds", "max_moves"})
    quick_rounds = q.integer("max_rounds", 1, lo=1, hi=MAX_ITER)
    quick_moves = q.integer("max_moves", 1, lo=1, hi=MAX_ITER)
    actuated = [nm for nm, a in zip(model.names, model.actuated, strict=True) if a]

    ivs, t0 = [], 0.0
    for k, iv in enumerate(t.tables("interval")):
        t1 = iv.number("t_end_s", unit="s")
        if not t1 > t0:
            raise iv.error("t_end_s", f"a time after the interval's start {t0} s (interval "
                           "times increasing)", t1)
        check_run_length(iv, "t_end_s", t1, dt, model.n)
        n_steps = int(round((t1 - t0) / dt))
        if abs(n_steps * dt - (t1 - t0)) > TOL_S or n_steps < 2:
            if step.field == "--dt":  # the config's own grid held: the step is what is wrong
                raise step.error(f"a step on whose grid every interval ends, at least 2 "
                                 f"steps apart ({iv.path('t_end_s')} = {t1} s)")
            raise iv.error("t_end_s", f"a time on the dt_s = {dt} s grid, at least 2 steps "
                           f"after {t0} s", t1)
        control = iv.string("control", choices=set(INTERVAL_CONTROLS))
        iv.check_keys({"t_end_s", "control", "description"} | _KEYS[control])
        kw: dict = {}
        if control == "tailored":
            kw["controller_path"] = _file(iv, "controller", path, "tailored-controller file")
        elif control == "interactive":
            kw["points"] = _points_spec(iv, path, model, tuple(actuated), t0, t1, n_default,
                                        dt, allow_transfer=False)
        elif control == "heuristic":
            kw.update(strategy=iv.string("strategy", choices=set(STRATEGIES)),
                      n_points=iv.integer("n_points", n_default, lo=4))
        elif control == "pseudo_parallel":
            first, then = _controls(iv, "pseudo-parallel")
            kw["controls"] = (first, then)
            n = iv.integer("n_points", n_default, lo=4)
            kw["n_points"] = n
            if first == "tailored":
                kw["controller_path"] = _file(iv, "controller", path, "tailored-controller file")
            else:
                kw["strategy"] = iv.string("strategy", choices=set(STRATEGIES))
            for key, need in (("controller", first == "tailored"),
                              ("strategy", first == "heuristic")):
                if key in iv and not need:
                    raise iv.error(key, f"no {key} when the first control is {first}",
                                   iv.data[key])
            log = _file(iv, "edit_log", path, "edit log") if "edit_log" in iv else None
            kw["points"] = PointsSpec(n_points=n, joints=tuple(actuated), edit_log=log,
                                      edits=_edits(iv, "edits", tuple(actuated), n))
        else:  # real_parallel
            kw["controls"] = _controls(iv, "real-parallel")
            kw["controller_path"] = _file(iv, "controller", path, "tailored-controller file")
            mode = iv.string("mode", choices=set(MODES))
            kw["mode"] = mode
            if mode == "mask":
                tj = iv.data.get("tailored_joints")
                if not isinstance(tj, list) or not tj:
                    raise iv.error("tailored_joints", "a non-empty list of the actuated joints "
                                   "under tailored PD control", tj)
                for jn in tj:
                    if jn in model.names and jn not in actuated:
                        raise iv.error("tailored_joints", "actuated joints only (a passive "
                                       f"joint takes no torque; actuated: {actuated})", jn)
                    _joint(iv, "tailored_joints", jn, actuated)
                if len(set(tj)) != len(tj):
                    raise iv.error("tailored_joints", "each joint once", tj)
                rest = tuple(j for j in actuated if j not in tj)
                if not rest:
                    raise iv.error("tailored_joints", "at least one actuated joint left to the "
                                   "control points (all under PD is plain tailored control)", tj)
                kw["tailored_joints"] = tuple(j for j in actuated if j in tj)
                joints = rest
            else:
                if "tailored_joints" in iv:
                    raise iv.error("tailored_joints", 'no tailored_joints for mode = "offset" '
                                   "(every joint gets tailored torque plus the points)",
                                   iv.data["tailored_joints"])
                joints = tuple(actuated)
            if mode == "offset" and iv.data.get("transfer"):
                raise iv.error("transfer", 'no transfer for mode = "offset" (the tailored '
                               "torque is applied already; the points are an offset on it)",
                               True)
            kw["points"] = _points_spec(iv, path, model, joints, t0, t1, n_default, dt,
                                        allow_transfer=True)
        if kw.get("controller_path"):
            kw["controller"] = load_tailored(kw["controller_path"], model)
        if "max_rounds" in iv:
            kw["max_rounds"] = iv.integer("max_rounds", lo=1, hi=MAX_ITER)
        if "max_moves" in iv:
            kw["max_moves"] = iv.integer("max_moves", lo=1, hi=MAX_ITER)
        n_pts = kw["points"].n_points if kw.get("points") else kw.get("n_points", 0)
        if n_pts > n_steps + 1:  # (a tailored interval has no points)
            raise iv.error("n_points", f"at most one control point per sample of the interval "
                           f"({n_steps + 1} samples of dt_s = {dt} s)", n_pts)
        ivs.append(IntervalSpec(index=k, t0=t0, t1=t1, n_steps=n_steps, control=control, **kw))
        t0 = t1
    _check_code(r, rec, ivs)
    if any("heuristic" in (iv.control, *(iv.controls or ())) for iv in ivs) and not search:
        raise r.error("search", "a search config (weights and greedy settings of the "
                      "heuristic control)", "nothing (missing)")
    table81 = r.string("table81", "")
    if table81 and table81 not in TABLE_81:
        raise r.error("table81", f"a row of thesis Table 8.1, one of {sorted(TABLE_81)}",
                      table81)
    return IntegrateConfig(source=t.source, name=r.string("name", path.stem), table81=table81,
                           description=r.string("description", ""), recipe=rec,
                           experiment=exp, start_path=start, search_path=search, dt=dt,
                           n_points=n_default, quick_rounds=quick_rounds,
                           quick_moves=quick_moves, intervals=tuple(ivs), raw=t.data)


def _check_code(r: Table, rec: Recipe, ivs: list[IntervalSpec]) -> None:
    parallel = [iv for iv in ivs if iv.controls is not None]
    if rec.kind == "series":
        if parallel:
            raise r.error("code", f"a parallel code for the {parallel[0].control} interval "
                          f"{parallel[0].field} (a series recipe has single-control "
                          "intervals)", rec.code)
        seq = [iv.control for iv in ivs]
        merged = [c for i, c in enumerate(seq) if i == 0 or c != seq[i - 1]]
        want = [rec.first, rec.second]
        if merged != want:
            got = "".join(c[0].upper() for c in merged)
            raise r.error("code", f"intervals whose controls are {want} in this order "
                          f"(first letter = the earlier interval); the intervals give "
                          f"{merged} ({got}...)", rec.code)
        return
    ctl = "pseudo_parallel" if rec.kind == "pseudo-parallel" else "real_parallel"
    if len(ivs) != 1 or ivs[0].control != ctl:
        raise r.error("code", f"one interval with control = \"{ctl}\" for a {rec.kind} recipe",
                      [iv.control for iv in ivs])
    if ivs[0].controls != (rec.first, rec.second):
        raise r.error("code", f"the interval's controls {list(ivs[0].controls)} in the "
                      f"code's order {[rec.first, rec.second]}", rec.code)


def load_recipe(path: str | Path, *, dt: float | None = None) -> IntegrateConfig:
    """Read and validate an integrative-control recipe (module docstring); ``dt`` (s, a
    checked ``--dt``) replaces its step; ``path`` may be a shipped name
    (``"three_link_itsc"``)."""
    path = config_file(path, "integrate")
    return recipe_from_table(read_toml(path), path, dt=dt)


def recipe_path(ref: str) -> Path:
    """A recipe path, or a shipped name resolved to ``configs/integrate/<name>.toml``."""
    return resolve_config(ref, "integrate", field="<recipe>",
                          expected="a recipe .toml file or a shipped recipe name")

"""Ladder configs (``configs/ladders/*.toml``): bars, the start, and a plan per swing.

Schema (times s, lengths m, angles in DEGREES where the key says ``_deg``)::

    [ladder]
    description = "..."
    bars = [[0.0, 0.0], [1.05, 0.0], ...]  # (x, y) m; bars[0] = the bar the swing starts on
    start = "../experiments/free_swing_nine_link.toml"  # model, pose, rear bar, dt, dtype
    # or, instead of `start`, a pose hanging from bars[0] (no rear hand on a bar):
    # model = "nine_link"; pose_deg = [...]; velocity_deg_s = [...]

    [solver]               # how every swing is integrated (jaxbrach.sim._solvers)
    method = "rk4"         # RK4 only: the tailored phase machine's switches and the
                           # searches' rollouts are located / run with fixed-step RK4
    dt_s = 0.00125         # RK4 step (default: the start experiment's, else DEFAULT_DT)

    [plan]                 # every swing; [[swing]] tables override it for one swing
    strategy = "fhc"       # tailored | adaptive (tailored, re-tuned per swing: _adapt) |
                           # ricochetal (adaptive, then let go and fly: _ricochet) |
                           # phc | fhc | pfhc (greedy, §5.2) | lbfgsb | bfgs
    objective = "fhc"      # the stages a gradient strategy minimises (phc | fhc | pfhc)
    search = "../search/nine_link.toml"   # weights, greedy steps, points, gestures
    controller = "../controllers/nine_link_tailored.toml"  # tailored control / its transfer
    init = "tailored"      # zeros | tailored (its torques fitted, §7.1) | previous (swing k-1)
    duration_s = 1.0       # the swing's control interval [0, T] after the catch
    SFD_end_s = 0.5        # phase ends for the staging (default: the search config's)
    SFU_end_s = 0.8
    release_s = 0.0        # hand-over: the old hand holds its bar this long (HLD)
    hold_kp = [3000.0, 3000.0]   # N/m, holding-bar PD of eq. 4.9 during the hand-over
    hold_kd = [15.0, 15.0]       # N s/m
    max_moves = 5          # greedy K (default: the search config's)
    max_rounds = 20        # greedy rounds per stage (default: the search config's)
    max_steps = 60         # gradient steps per stage
    adapt_batch = 64       # adaptive: candidate swings per round, rounds (and the most
    adapt_rounds = 3       #   while none reaches the margin), the closest approach a
    adapt_max_rounds = 12  #   candidate must reach (× grasp radius), seed
    adapt_margin = 0.5
    adapt_seed = 0
    adapt_lookahead = true # rank a swing by the plan's own next swing too
    let_go_s = [0.6, 1.7]  # ricochetal: bounds of the let-go time (after release_s)
    flight_max_s = 0.7     # ricochetal: the longest flight searched and played

    [quick]                # budgets of --quick (defaults shown)
    max_rounds = 2
    max_steps = 10

    [gait]                 # defaults of `jaxbrach gait` on this ladder (shown)
    from_swing = 5         # the gait starts from this swing of the ladder's own traverse
    segment_s = 0.1        # multiple-shooting segment length, s
    points = 12            # control points per joint

    [[swing]]
    index = 3              # 1-based: swing k goes from bars[k-1] to bars[k]
    strategy = "pfhc"      # any [plan] key

Swing 1 starts from the start's state and release (a free-swing experiment releases at 0);
swing k > 1 starts from the state the catch of swing k-1 handed over (kinematic-data
inheritance, §7.1) with the plan's release.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._configs import config_file, resolve_config
from .._errors import ConfigError
from .._toml import Table, existing_file, read_toml
from ..experiments import load_experiment
from ..model import Model, Scene, load_model, resolve_model_path
from ..search import STRATEGIES
from ..sim import RK4, solver_from_table
from ._adapt import Adapt

GREEDY = ("phc", "fhc", "pfhc")
GRADIENT = ("lbfgsb", "bfgs")
ADAPTIVE = "adaptive"
RICOCHETAL = "ricochetal"
#: strategies whose control is the tailored controller re-tuned per swing (no search config)
TUNED = (ADAPTIVE, RICOCHETAL)
STRATEGY_NAMES = ("tailored", ADAPTIVE, RICOCHETAL, *GREEDY, *GRADIENT)
#: s, defaults of a ricochetal swing's let-go bounds and longest flight
LET_GO_S = (0.6, 1.7)
FLIGHT_MAX_S = 0.7
INITS = ("zeros", "tailored", "previous")
_PLAN_KEYS = {"strategy", "objective", "search", "controller", "init", "duration_s",
              "SFD_end_s", "SFU_end_s", "release_s", "hold_kp", "hold_kd", "max_moves",
              "max_rounds", "max_steps", "description", "adapt_batch", "adapt_rounds",
              "adapt_max_rounds", "adapt_margin", "adapt_seed", "adapt_lookahead",
              "let_go_s", "flight_max_s"}
MAX_BARS = 200
#: defaults of the [gait] table (``jaxbrach gait``'s options)
GAIT_DEFAULTS = {"from_swing": 5, "segment_s": 0.1, "points": 12}


@dataclass(frozen=True)
class SwingPlan:
    """How one swing is controlled (see the module docstring for the fields)."""

    strategy: str
    objective: str
    search: str              # absolute path
    controller: str          # absolute path
    init: str
    duration: float          # s
    sfd_end: float | None    # s
    sfu_end: float | None    # s
    release: float           # s
    hold_kp: tuple[float, float]
    hold_kd: tuple[float, float]
    max_moves: int | None
    max_rounds: int | None
    max_steps: int
    field: str               # where it came from, for messages
    adapt: Adapt = Adapt()   # the per-swing search of strategy "adaptive" (``_adapt``)
    let_go: tuple[float, float] = LET_GO_S  # s, bounds of a ricochetal swing's let-go
    flight_max: float = FLIGHT_MAX_S        # s, its longest flight

    @property
    def ricochetal(self) -> bool:
        return self.strategy == RICOCHETAL

    def budget(self, quick: bool, q: dict) -> dict:
        """Greedy and gradient budgets of this swing (``q``: the [quick] table)."""
        if not quick:
            return {"max_moves": self.max_moves, "max_rounds": self.max_rounds,
                    "max_steps": self.max_steps}
        return {"max_moves": q.get("max_moves", self.max_moves),
                "max_rounds": q["max_rounds"], "max_steps": q["max_steps"]}


@dataclass(frozen=True)
class LadderConfig:
    """A validated ladder config. ``bars`` (B, 2) m; ``q0``/``qd0`` rad, rad/s."""

    source: str
    name: str
    description: str
    model: Model               # anchor at bars[0]
    scene: Scene               # of swing 1 (target bars[1]; rear bar of the start)
    bars: np.ndarray
    q0: np.ndarray
    qd0: np.ndarray
    solver: RK4                # every swing's integrator
    start_release: float       # s, release of swing 1
    start_hold: tuple          # (kp, kd) of swing 1's hold
    start_ref: str             # the start experiment (or "pose")
    plans: tuple[SwingPlan, ...]   # one per swing (len(bars) - 1)
    quick: dict
    raw: dict
    gait: dict = dataclasses.field(default_factory=lambda: dict(GAIT_DEFAULTS))  # [gait]

    @property
    def n_swings(self) -> int:
        return len(self.plans)

    @property
    def dt(self) -> float:
        """s, the RK4 step and sample spacing of every swing."""
        return float(self.solver.dt)

    def with_solver(self, solver: RK4) -> LadderConfig:
        """The same ladder integrated with ``solver`` (e.g. ``self.solver.halved()``)."""
        return dataclasses.replace(self, solver=solver)

    def digest(self) -> str:
        """sha256 of the config's contents, its solver (a command-line step too) and every
        file it names (for --resume)."""
        h = hashlib.sha256(json.dumps(self.raw, sort_keys=True, default=str).encode())
        h.update(json.dumps(self.solver.describe(), sort_keys=True).encode())
        files = {self.start_ref} | {p.search for p in self.plans} | \
            {p.controller for p in self.plans}
        for f in sorted(x for x in files if x):
            if Path(f).is_file():
                h.update(Path(f).read_bytes())
        return h.hexdigest()


def ladder_path(ref: str) -> Path:
    return resolve_config(ref, "ladders", field="<ladder>",
                          expected="a ladder .toml file or a shipped ladder name")


def _plan(t: Table, base: dict, config: Path, field: str) -> SwingPlan:
    t.check_keys(_PLAN_KEYS | ({"index"} if field != "plan" else set()))
    v = dict(base)
    for key in ("search", "controller"):
        if key in t:
            v[key] = existing_file(t, key, config, "search config" if key == "search" else
                                   "tailored-controller file")
    if "strategy" in t:
        v["strategy"] = t.string("strategy", choices=set(STRATEGY_NAMES))
    if "objective" in t:
        v["objective"] = t.string("objective", choices=set(STRATEGIES))
    if "init" in t:
        v["init"] = t.string("init", choices=set(INITS))
    for key, kw in (("duration_s", {"positive": True}), ("SFD_end_s", {"positive": True}),
                    ("SFU_end_s", {"positive": True}), ("release_s", {"nonneg": True})):
        if key in t:
            v[key] = t.number(key, **kw)
            if key == "duration_s" and v[key] > 10.0:
                raise t.error(key, "a swing of at most 10 s", v[key])
            if key == "release_s" and v[key] > 5.0:
                raise t.error(key, "a hand-over hold of at most 5 s", v[key])
    for key in ("hold_kp", "hold_kd"):
        if key in t:
            g = t.numbers(key, length=2)
            if min(g) < 0 or max(g) > 1e6:
                raise t.error(key, "two gains in [0, 1e6]", list(g))
            v[key] = g
    for key, lo, hi in (("adapt_batch", 8, 4096), ("adapt_rounds", 1, 100),
                        ("adapt_max_rounds", 1, 1000),
                        ("adapt_seed", 0, 2**31 - 1)):
        if key in t:
            v[key] = t.integer(key, lo=lo)
            if v[key] > hi:
                raise t.error(key, f"an integer in [{lo}, {hi}]", v[key])
    if v.get("adapt_max_rounds", Adapt.max_rounds) < v.get("adapt_rounds", Adapt.rounds):
        raise t.error("adapt_max_rounds", "at least adapt_rounds "
                      f"({v.get('adapt_rounds', Adapt.rounds)})",
                      v.get("adapt_max_rounds", Adapt.max_rounds))
    if "adapt_lookahead" in t:
        v["adapt_lookahead"] = t.boolean("adapt_lookahead")
    if "adapt_margin" in t:
        v["adapt_margin"] = t.number("adapt_margin", positive=True)
        if v["adapt_margin"] > 1.0:
            raise t.error("adapt_margin", "a fraction of the grasp radius in (0, 1]",
                          v["adapt_margin"])
    for key in ("max_moves", "max_rounds", "max_steps"):
        if key in t:
            v[key] = t.integer(key, lo=1)
            if v[key] > 10_000:
                raise t.error(key, "an integer <= 10000", v[key])
    if not v.get("controller"):
        raise t.error("controller", "a tailored-controller file for the swing (here or in "
                      "[plan])", "nothing (missing)")
    if "let_go_s" in t:
        lo, hi = t.numbers("let_go_s", length=2)
        if not 0 < lo < hi <= v["duration_s"]:
            raise t.error("let_go_s", f"two times 0 < lo < hi <= duration_s = "
                          f"{v['duration_s']} s", [lo, hi])
        v["let_go_s"] = (lo, hi)
    if "flight_max_s" in t:
        v["flight_max_s"] = t.number("flight_max_s", positive=True)
        if v["flight_max_s"] > 3.0:
            raise t.error("flight_max_s", "a flight of at most 3 s", v["flight_max_s"])
    if v["strategy"] == RICOCHETAL:
        lo, hi = v.get("let_go_s", LET_GO_S)
        if hi > v["duration_s"] or lo <= v["release_s"]:
            raise t.error("let_go_s", f"let-go bounds after release_s = {v['release_s']} s "
                          f"and within duration_s = {v['duration_s']} s", [lo, hi])
    if v["strategy"] not in ("tailored", *TUNED) and not v.get("search"):
        raise t.error("search", f"a search config for strategy {v['strategy']!r} (here or in "
                      "[plan])", "nothing (missing)")
    if v["strategy"] in GREEDY:
        v["objective"] = v["strategy"]
    if v["init"] == "previous" and field.endswith("[1]"):
        raise t.error("init", '"zeros" or "tailored" for swing 1 (there is no previous swing)',
                      v["init"])
    sfd, sfu = v.get("SFD_end_s"), v.get("SFU_end_s")
    if sfd is not None and sfu is not None and not sfd < sfu < v["duration_s"]:
        raise t.error("SFU_end_s", f"SFD_end_s < SFU_end_s < duration_s = {v['duration_s']}",
                      [sfd, sfu])
    return SwingPlan(strategy=v["strategy"], objective=v["objective"], search=v.get("search") or "",
                     controller=v["controller"], init=v["init"], duration=v["duration_s"],
                     sfd_end=sfd, sfu_end=sfu, release=v["release_s"],
                     hold_kp=tuple(v["hold_kp"]), hold_kd=tuple(v["hold_kd"]),
                     max_moves=v.get("max_moves"), max_rounds=v.get("max_rounds"),
                     max_steps=v["max_steps"], field=field,
                     adapt=Adapt(batch=v.get("adapt_batch", Adapt.batch),
                                 rounds=v.get("adapt_rounds", Adapt.rounds),
                                 max_rounds=v.get("adapt_max_rounds", Adapt.max_rounds),
                                 margin=v.get("adapt_margin", Adapt.margin),
                                 seed=v.get("adapt_seed", Adapt.seed),
                                 lookahead=v.get("adapt_lookahead", Adapt.lookahead)),
                     let_go=tuple(v.get("let_go_s", LET_GO_S)),
                     flight_max=v.get("flight_max_s", FLIGHT_MAX_S))


def load_ladder(path: str | Path) -> LadderConfig:
    """Read and validate a ladder config (module docstring); ``path`` may be a shipped
    name (``"nine_link_regular"``)."""
    path = config_file(path, "ladders")
    t = read_toml(path)
    t.check_keys({"ladder", "plan", "quick", "swing", "solver", "gait"})
    lt = t.table("ladder")
    if "dt_s" in lt:
        raise lt.error("dt_s", "the step in a [solver] table ([solver] method = \"rk4\", "
                       "dt_s = ...)", lt.data["dt_s"])
    lt.check_keys({"description", "bars", "start", "model", "pose_deg", "velocity_deg_s",
                   "name"})
    raw_bars = lt._get("bars", None)
    if not (isinstance(raw_bars, list) and 2 <= len(raw_bars) <= MAX_BARS):
        raise lt.error("bars", f"a list of 2 to {MAX_BARS} [x, y] pairs (m)", raw_bars)
    bars = []
    for i, b in enumerate(raw_bars):
        ok = isinstance(b, list) and len(b) == 2 and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            and abs(x) < 1e4 for x in b)
        if not ok:
            raise lt.error(f"bars[{i}]", "an [x, y] pair of finite numbers (m, |x| < 1e4)", b)
        bars.append([float(b[0]), float(b[1])])
    bars = np.asarray(bars)
    gaps = np.linalg.norm(np.diff(bars, axis=0), axis=1)
    if np.any(gaps < 0.05):
        i = int(np.argmin(gaps))
        raise lt.error(f"bars[{i + 1}]", "a bar at least 0.05 m from the one before it",
                       bars[i + 1].tolist())
    if "start" in lt:
        for key in ("model", "pose_deg", "velocity_deg_s"):
            if key in lt:
                raise lt.error(key, "no pose fields beside `start` (the experiment gives "
                               "model, pose and dt)", lt.data[key])
        sref = existing_file(lt, "start", path, "experiment file")
        exp = load_experiment(sref)
        model, scene, dt = exp.model, exp.scene, exp.dt
        q0, qd0 = np.asarray(exp.q0), np.asarray(exp.qd0)
        release, hold = exp.release, (exp.hold_kp, exp.hold_kd)
        rear = np.asarray(scene.rear_bar)
        start_ref = sref
    else:
        mref = lt.string("model")
        try:
            mp = resolve_model_path(path.parent / mref if mref.endswith(".toml") else mref)
            model = load_model(mp)
        except ConfigError as exc:
            if exc.field in ("<model>", "<file>"):
                raise lt.error("model", "a shipped model name or a model file", mref) from None
            raise
        model = model.astype(jnp.float64)
        q0 = np.radians(lt.numbers("pose_deg", length=model.n))
        qd0 = np.radians(lt.numbers("velocity_deg_s", (0.0,) * model.n, length=model.n))
        from ..sim import DEFAULT_DT

        dt = DEFAULT_DT
        release, hold = 0.0, ((3000.0, 3000.0), (15.0, 15.0))
        rear = np.full(2, np.nan)
        scene = Scene(target_bar=jnp.zeros(2), rear_bar=jnp.asarray(rear),
                      grasp_radius=jnp.asarray(0.04), alert_radius=jnp.asarray(0.25),
                      alert_angle=jnp.asarray(math.radians(45.0)))
        start_ref = "pose"
    st = t.table("solver", {})
    solver = solver_from_table(st, default_dt=dt)
    if not isinstance(solver, RK4):
        raise st.error("method", '"rk4" (a ladder\'s tailored swings switch phases, which '
                       "only RK4 locates, and its searches roll out with RK4)", solver.method)
    if not 1e-5 <= solver.dt <= 0.05:
        raise st.error("dt_s", "a step in [1e-5, 0.05] s", solver.dt)
    # the start hangs from its anchor; the ladder puts that anchor on bars[0]
    shift = bars[0] - np.asarray(model.anchor)
    dtype = model.mass.dtype
    model = model.replace(anchor=jnp.asarray(bars[0], dtype))
    scene = dataclasses.replace(scene, target_bar=jnp.asarray(bars[1], dtype),
                                rear_bar=jnp.asarray(rear + shift, dtype))

    pt = t.table("plan")
    base = {"strategy": None, "objective": "fhc", "search": None, "controller": None,
            "init": "zeros", "duration_s": 1.0, "release_s": 0.0,
            "hold_kp": (3000.0, 3000.0), "hold_kd": (15.0, 15.0), "max_steps": 60}
    if "strategy" not in pt:
        raise pt.error("strategy", f"one of {list(STRATEGY_NAMES)}", "nothing (missing)")
    plan = _plan(pt, base, path, "plan")
    base = {"strategy": plan.strategy, "objective": plan.objective,
            "search": plan.search or None,
            "controller": plan.controller, "init": plan.init, "duration_s": plan.duration,
            "SFD_end_s": plan.sfd_end, "SFU_end_s": plan.sfu_end, "release_s": plan.release,
            "hold_kp": plan.hold_kp, "hold_kd": plan.hold_kd, "max_moves": plan.max_moves,
            "max_rounds": plan.max_rounds, "max_steps": plan.max_steps,
            "adapt_batch": plan.adapt.batch, "adapt_rounds": plan.adapt.rounds,
            "adapt_max_rounds": plan.adapt.max_rounds,
            "adapt_margin": plan.adapt.margin, "adapt_seed": plan.adapt.seed,
            "adapt_lookahead": plan.adapt.lookahead, "let_go_s": plan.let_go,
            "flight_max_s": plan.flight_max}
    base = {k: v for k, v in base.items() if v is not None}
    n_sw = len(bars) - 1
    plans = [dataclasses.replace(plan, field=f"swing[{k + 1}]") for k in range(n_sw)]
    if "swing" in t:
        seen = set()
        for st in t.tables("swing"):
            k = st.integer("index", lo=1)
            if k > n_sw:
                raise st.error("index", f"a swing number in 1..{n_sw} ({len(bars)} bars)", k)
            if k in seen:
                raise st.error("index", "each swing once", k)
            seen.add(k)
            plans[k - 1] = _plan(st, base, path, f"swing[{k}]")
    for p in plans:
        if p.init == "previous" and p.field == "swing[1]":
            raise pt.error("init", '"zeros" or "tailored" for swing 1 (no previous swing); '
                           "override it in a [[swing]] with index = 1", p.init)
    qt = t.table("quick", {})
    qt.check_keys({"max_rounds", "max_steps", "max_moves"})
    quick = {"max_rounds": qt.integer("max_rounds", 2, lo=1),
             "max_steps": qt.integer("max_steps", 10, lo=1)}
    if "max_moves" in qt:
        quick["max_moves"] = qt.integer("max_moves", lo=1)
    gt = t.table("gait", {})
    gt.check_keys(set(GAIT_DEFAULTS))
    gait = {"from_swing": gt.integer("from_swing", GAIT_DEFAULTS["from_swing"], lo=1,
                                     hi=n_sw if "from_swing" in gt else None),
            "segment_s": gt.number("segment_s", GAIT_DEFAULTS["segment_s"], lo=0.01, hi=1.0,
                                   unit="s"),
            "points": gt.integer("points", GAIT_DEFAULTS["points"], lo=4, hi=100)}
    return LadderConfig(source=str(path), name=lt.string("name", path.stem),
                        description=lt.string("description", ""), model=model, scene=scene,
                        bars=bars, q0=q0, qd0=qd0, solver=solver, start_release=release,
                        start_hold=hold, start_ref=start_ref, plans=tuple(plans), quick=quick,
                        raw=t.data, gait=gait)

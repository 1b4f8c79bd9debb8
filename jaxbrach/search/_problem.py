"""A heuristic-control search problem from TOML (thesis §5.2–5.6, §8.3).

The config names where the swing starts (an experiment file: model, pose, bars, dt,
holding bar; an optional ``[solver]`` table replaces its step), which tailored
controller supplies the desired gestures (its phase rows, Tables 4.2–4.4), the control
interval and its control points, when each phase ends, and the weights of every stage of
every strategy. :func:`load_problem` validates it into a frozen :class:`SearchProblem`
whose :attr:`SearchProblem.stages` are the stages of one strategy.

Config (``configs/search/nine_link.toml``; times in s, torques in N m)::

    [search]
    start_from = "../experiments/free_swing_nine_link.toml"  # model, pose, bars, dt
    controller = "../controllers/nine_link_tailored.toml"    # desired gestures
    duration_s = 1.0       # control interval [0, T]; the rollout ends at T
    n_points = 12          # control points per actuated joint (>= 4 for a cubic)
    tailored = "../experiments/tailored_nine_link.toml"  # optional: compare's tailored row
                           # (its scene and start must be start_from's); default: the
                           # shipped tailored_<model>.toml played from start_from's start
    grasp_margin = 0.75    # optional: the palm must come within this fraction of the
                           # grasp radius (0 < f <= 1); default: no margin term
    margin_weight = 1000.0 # 1/m, weight of the margin term (default 10 x the largest
                           # distance weight of the file, or 1000)

    [solver]               # optional: the RK4 step of the search and of compare's
    method = "rk4"         # replays (default: start_from's dt); RK4 only, the greedy
    dt_s = 0.0025          # search compares rollouts on one fixed grid of samples

    [phases]               # phase end times; GRP ends at duration_s
    SFD_end_s = 0.50
    SFU_end_s = 0.80

    [surrogate]            # smooth objective for gradients (see _objectives)
    temperature_m = 0.005  # softmin temperature of the closest approach
    gesture_eps_rad = 0.01 # |x| -> sqrt(x^2 + eps^2) - eps

    [greedy]               # settings of the heuristic search (§5.2)
    step_Nm = { TRK = 1.6, ... }   # adjustment of one control point, every actuated joint
    max_moves = 5          # K: at most this many steps per point and direction
    max_rounds = 20        # passes over the stage's points

    [joint_limits]         # optional, off when absent (the thesis's joints are unlimited)
    deflection_deg = 10.0  # full torque pushes a joint this far past a range end
    damping_ratio = 0.3    # of each limit spring (dynamics.scaled_joint_limits)

    [phc.SFD]              # one table per stage: weights >= 0 of the terms
    energy = 1.0           # w_E, 1/J
    gesture = 2.0          # w_G, 1/rad
    [phc.SFU] ...          # energy, gesture
    [phc.GRP] ...          # distance (w_D, 1/m), gesture
    [fhc]                  # one stage over all points: distance, gesture
    [pfhc.SFD] / [pfhc.SFU] / [pfhc.GRP]   # distance, gesture

Every stage table must give the weights of its thesis equation (PHC SFD/SFU: energy and
gesture; every other stage: distance and gesture); the other terms may be added and
default to 0. ``energy_kind = "kinetic" | "potential"`` overrides the energy measured
(default kinetic for SFD, potential otherwise). A strategy without a table in the file
cannot be loaded (the 3-link file configures PHC only, as the thesis ran it).

The step. ``[solver] dt_s`` (or ``jaxbrach compare/sweep/robustness --dt``, which
replaces it; ``load_problem(..., dt=)``) is the step of every rollout of the search and
of compare's free-swing replay, and of its tailored replay where it is finer than that
experiment's own (:attr:`SearchProblem.step_given`); every check below uses it. Without
it the search runs at ``start_from``'s step and the tailored replay at its own
experiment's. The search config a run directory holds
(``search.toml``, :func:`search_as_run`) records a ``--dt`` as its ``[solver]`` table.

Staging. Samples of the rollout are ``t_i = i dt``; a phase end time is rounded to the
nearest sample. Control point ``j`` belongs to the phase whose time span contains its
Greville abscissa ``xi_j = (u_{j+1} + ... + u_{j+k}) / k`` (``u`` the clamped knot
vector, ``k`` the degree): the point of the interval the control point "sits over",
where the torque curve follows it most closely. Spans are half open ``[start, end)``
except the last, ``[start, T]``. Each phase must own at least one point, else
``n_points`` is too small, and at most one per rollout sample (the transfer of a
recorded torque fits one point per sample at most). A PHC/PFHC stage adjusts its
phase's columns; FHC adjusts all of them.

Grasp margin. With ``grasp_margin = f`` every stage that measures D (GRP, FHC, PFHC) adds
``w_M max(0, D - f R)`` (R the scene's grasp radius; smooth for gradients:
``tau softplus((D - f R) / tau)``, tau the surrogate temperature), the requirement the
tailored tuner makes of a candidate (``jaxbrach.tune`` ``MARGIN``).

Joint limits: with a ``[joint_limits]`` table every rollout of the search (and its report)
has a stiff, damped one-sided spring at both ends of every joint's range
(``dynamics.JointLimits``, sized by ``dynamics.scaled_joint_limits``); a spring so stiff
that a joint's frequency ``omega`` against it gives ``omega dt > MAX_LIMIT_OMEGA_DT`` at
the start pose is refused (RK4 would not resolve the bounce). ``deflection_deg`` in
(0, 90], ``damping_ratio`` in [0, 2].

Bounds: weights ``0 <= w <= 1e9``; ``temperature_m`` up to 1 m and ``gesture_eps_rad`` up
to 1 rad; ``max_moves`` and ``max_rounds`` up to 1e6; the rollout of ``duration_s`` within
the shared run-length limit (``jaxbrach._toml.check_run_length``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError
from .._toml import MAX_STEPS, Table, check_run_length, existing_file, read_text, read_toml
from ..control import PHASES, ControlPoints, TailoredParams, degree, knots, load_tailored
from ..dynamics import HoldingBar, JointLimits, limit_frequency, scaled_joint_limits
from ..experiments import FreeSwingConfig, load_experiment
from ..model import Model, Scene
from ..sim import RK4, step_from_table

PHASE_NAMES = ("SFD", "SFU", "GRP")
MAX_WEIGHT = 1e9  # larger weights make costs overflow, not searches better
MAX_ITER = 10**6  # max_moves, max_rounds
#: stages of each strategy, in the order the search runs them (§5.3, §5.4.1, §5.5, §5.6)
STRATEGIES = {"phc": ("SFD", "SFU", "GRP"), "fhc": ("ALL",), "pfhc": ("SFD", "SFU", "GRP")}
TERMS = ("energy", "gesture", "distance")
ENERGY_KINDS = ("kinetic", "potential")
#: the stiffest joint-limit bounce's omega dt allowed (accuracy, not stability: RK4 is
#: stable to 2.8, but its phase error per step on an oscillator is (omega dt)^5 / 120,
#: about 2e-4 rad per bounce period at 0.25; the whole-interval residual guard is the
#: real test, this refuses a step that cannot pass it before any search runs)
MAX_LIMIT_OMEGA_DT = 0.25
#: why a search config's ``[solver]`` must be RK4
STEP_WHY = ("the greedy search compares rollouts on one fixed grid of samples, and the "
            "searches, their accuracy guard and compare's tailored replay run fixed-step RK4")
_EQUATIONS = {  # (strategy, stage, three-link?) -> thesis equation
    ("phc", "SFD", True): "5.2", ("phc", "SFU", True): "5.3", ("phc", "GRP", True): "5.4",
    ("phc", "SFD", False): "5.5", ("phc", "SFU", False): "5.6", ("phc", "GRP", False): "5.7",
    ("fhc", "ALL", False): "5.8", ("fhc", "ALL", True): "5.8 (3-link)",
    ("pfhc", "SFD", False): "5.9", ("pfhc", "SFU", False): "5.10", ("pfhc", "GRP", False): "5.11",
    ("pfhc", "SFD", True): "5.9 (3-link)", ("pfhc", "SFU", True): "5.10 (3-link)",
    ("pfhc", "GRP", True): "5.11 (3-link)",
}


@dataclass(frozen=True)
class Stage:
    """One objective-function measurement of a strategy (see ``_objectives``).

    ``cost = -w_energy E + w_gesture G + w_distance D``; sample indices refer to the
    rollout grid ``t_i = i dt``.
    """

    strategy: str                 # "phc" | "fhc" | "pfhc"
    name: str                     # "SFD" | "SFU" | "GRP" | "ALL" (FHC)
    equation: str                 # thesis equation number
    columns: tuple[int, int]      # control-point columns [start, stop) this stage adjusts
    w_energy: float               # 1/J
    w_gesture: float              # 1/rad
    w_distance: float             # 1/m
    energy_kind: str              # "kinetic" | "potential"
    gesture_phase: str            # tailored-controller row of the desired angles
    gesture_at: str               # "phase_end" | "closest_approach"
    t_end: float                  # s, end of the stage's phase (E, and G if at phase end)
    i_end: int                    # its sample
    window: tuple[int, int]       # samples [i0, i1] (inclusive) of the GRP window (D)
    i_stop: int                   # last sample of its rollouts: the end of the control
    #                               interval for every stage, so that the accuracy guard
    #                               (``_objectives.unresolved``) covers what follows E and G

    @property
    def gesture_row(self) -> int:
        return [p.name for p in PHASES].index(self.gesture_phase)

    @property
    def needs_distance(self) -> bool:
        return self.w_distance > 0 or self.gesture_at == "closest_approach"


@dataclass(frozen=True)
class GreedyConfig:
    """Settings of the parallel-prior heuristic search (§5.2) from the ``[greedy]`` table."""

    step: tuple[float, ...]       # (J,) N m, one adjustment of a control point per joint
    max_moves: int                # K, steps per point and direction at most
    max_rounds: int               # passes over the stage's columns at most


@dataclass(frozen=True, eq=False)
class SearchProblem:
    """A validated search config for one strategy (hashable by identity: it can be a
    static argument of ``jax.jit``)."""

    source: str
    strategy: str
    experiment: FreeSwingConfig
    controller_path: str
    model: Model
    scene: Scene
    q0: jnp.ndarray
    qd0: jnp.ndarray
    dt: float
    duration: float               # s, T
    n_steps: int                  # rollout steps over [0, T]
    hold: HoldingBar | None
    gesture_params: TailoredParams
    n_points: int
    joints: tuple[int, ...]       # actuated joints, one row of points each
    phase_ends: tuple[tuple[str, float, int], ...]  # (phase, end time s, end sample)
    stages: tuple[Stage, ...]
    temperature: float            # m
    gesture_eps: float            # rad
    greedy: GreedyConfig
    tailored_path: str = ""       # [search] tailored, "" if not given
    grasp_margin: float = 0.0     # f of the margin term, 0 = none
    margin_weight: float = 0.0    # w_M, 1/m
    step_given: bool = False      # dt from [solver] or --dt (compare's replays run at it)

    @property
    def margin_radius(self):
        """() m, f R: the distance the margin term requires (R if no margin)."""
        f = self.grasp_margin or 1.0
        return f * self.scene.grasp_radius
    limits: JointLimits | None = None  # joint-range springs ([joint_limits]), None: off

    @property
    def solver(self) -> RK4:
        """What every rollout of the search integrates with: RK4 at ``dt``."""
        return RK4(self.dt)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.model.names[j] for j in self.joints)

    @property
    def shape(self) -> tuple[int, int]:
        """(J, n) of a set of control points."""
        return (len(self.joints), self.n_points)

    def stage(self, name: str) -> Stage:
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(f"strategy {self.strategy!r} has no stage {name!r}; stages: "
                       f"{[s.name for s in self.stages]}")

    def initial_points(self) -> np.ndarray:
        """(J, n) zeros: the thesis starts every search from zero torque (§8.3.1)."""
        return np.zeros(self.shape)

    def control_points(self, points) -> ControlPoints:
        """The :class:`ControlPoints` over ``[0, T]`` for ``points`` (J, n) N m (traceable)."""
        dtype = self.model.mass.dtype
        return ControlPoints(points=jnp.asarray(points, dtype), t0=jnp.asarray(0.0, dtype),
                             t1=jnp.asarray(self.duration, dtype), joints=self.joints,
                             model_name=self.model.name)

    def greedy_kwargs(self, stage: Stage) -> dict:
        """Keyword arguments of the greedy search's settings for ``stage``: per-joint
        ``step`` (N m), bounds ``lower``/``upper`` at the torque limits, the stage's
        ``columns``, ``max_moves`` (K) and ``max_rounds``."""
        lim = [float(self.model.torque_limit[j]) for j in self.joints]
        return {"step": self.greedy.step, "lower": tuple(-x for x in lim), "upper": tuple(lim),
                "columns": stage.columns, "max_moves": self.greedy.max_moves,
                "max_rounds": self.greedy.max_rounds}

    def support_start_step(self, column: int) -> int:
        """First RK4 step that control point ``column`` can affect, with one step of margin.

        Its basis function is zero before knot ``u_column``; a step ``[k dt, (k+1) dt]``
        entirely before it (all four RK4 stages) is unchanged by the column.
        """
        u = knots(self.n_points, 0.0, self.duration)[column]
        return max(0, int(math.floor(u / self.dt + 1e-9)) - 1)


def greville_abscissae(n_points: int, t0: float, t1: float) -> np.ndarray:
    """(n,) s, Greville abscissae of the clamped uniform B-spline of ``_bspline``."""
    k = degree(n_points)
    u = knots(n_points, t0, t1)
    return np.array([u[j + 1: j + k + 1].mean() for j in range(n_points)])


def phase_columns(n_points: int, duration: float, ends: dict[str, float]
                  ) -> dict[str, tuple[int, int]]:
    """Columns ``[start, stop)`` of each phase by Greville abscissa (module docstring).

    ``ends`` maps SFD and SFU to their end times (s); GRP ends at ``duration``.
    A phase owning no point gets an empty range (``start == stop``).
    """
    xi = greville_abscissae(n_points, 0.0, duration)
    bounds = [0.0, ends["SFD"], ends["SFU"]]
    out, start = {}, 0
    for p, lo in zip(PHASE_NAMES, bounds, strict=True):
        hi = {"SFD": ends["SFD"], "SFU": ends["SFU"], "GRP": math.inf}[p]
        stop = start
        while stop < n_points and lo <= xi[stop] < hi:
            stop += 1
        out[p] = (start, stop)
        start = stop
    return out


def _stage_table(t: Table, strategy: str, name: str, three: bool) -> dict:
    t.check_keys(set(TERMS) | {"energy_kind", "description"})
    required = ("energy", "gesture") if strategy == "phc" and name in ("SFD", "SFU") \
        else ("distance", "gesture")
    eq = _EQUATIONS[(strategy, name, three)]
    w = {}
    for term in TERMS:
        if term in required and term not in t:
            raise t.error(term, f"the {term} weight of eq. {eq} (a number >= 0)",
                          "nothing (missing)")
        w[term] = t.number(term, 0.0, nonneg=True, hi=MAX_WEIGHT)
    if not any(w.values()):
        raise t.error("gesture", "at least one positive weight", 0.0)
    kind = t.string("energy_kind", "kinetic" if name == "SFD" else "potential",
                    choices=set(ENERGY_KINDS))
    return {"weights": w, "energy_kind": kind, "equation": eq}


def problem_from_table(t: Table, path: str | Path, strategy: str, *, dt: float | None = None
                       ) -> SearchProblem:
    """Validate a parsed search config (see module docstring) for ``strategy``; ``dt``
    (s, a checked ``--dt``) replaces its step."""
    path = Path(path)
    src = t.source
    t.check_keys({"search", "phases", "surrogate", "greedy", "joint_limits", "solver",
                  *STRATEGIES})
    if strategy not in STRATEGIES:
        raise ConfigError(src, "strategy", f"one of {sorted(STRATEGIES)}", strategy)
    configured = [s for s in STRATEGIES if s in t]
    if strategy not in t:
        raise t.error(strategy, f"a [{strategy}] table of stage weights (this file configures "
                      f"{configured or 'no strategy'})", "nothing (missing)")
    s = t.table("search")
    s.check_keys({"start_from", "controller", "duration_s", "n_points", "description",
                  "tailored", "grasp_margin", "margin_weight"})
    exp = load_experiment(existing_file(s, "start_from", path, "experiment file"))
    model, scene = exp.model, exp.scene
    cpath = existing_file(s, "controller", path, "tailored-controller file")
    gesture_params = load_tailored(cpath, model).params(model, scene)
    given = step_from_table(t, None, default_dt=exp.dt, why=STEP_WHY, override=dt)
    dt = given.dt
    if given.given and dt != exp.dt:  # the free-swing replay (and start) at the same step
        if exp.duration / dt > MAX_STEPS:
            raise given.error(f"a step giving at most {MAX_STEPS} steps over start_from's "
                             f"{exp.duration} s")
        exp = dataclasses.replace(exp, dt=dt)
    duration = s.number("duration_s", positive=True, unit="s")
    n_steps = check_run_length(s, "duration_s", duration, dt, model.n)
    if n_steps < 3:
        raise s.error("duration_s", f"at least 3 steps of dt = {dt} s", duration)
    n_points = s.integer("n_points", lo=2)
    if n_points > n_steps + 1:
        raise s.error("n_points", f"at most one control point per rollout sample "
                      f"({n_steps + 1} samples of dt = {dt} s over duration_s)", n_points)

    ph = t.table("phases")
    ph.check_keys({"SFD_end_s", "SFU_end_s", "description"})
    e_sfd = ph.number("SFD_end_s", positive=True)
    e_sfu = ph.number("SFU_end_s", positive=True)
    if not e_sfd < e_sfu:
        raise ph.error("SFU_end_s", f"a time after SFD_end_s = {e_sfd} s (phase end times "
                       "increasing)", e_sfu)
    if not e_sfu < duration:
        raise ph.error("SFU_end_s", f"a time before search.duration_s = {duration} s (GRP ends "
                       "there; phase end times increasing)", e_sfu)
    i_sfd, i_sfu = int(round(e_sfd / dt)), int(round(e_sfu / dt))
    if not 0 < i_sfd < i_sfu < n_steps:
        raise ph.error("SFU_end_s", f"phase ends at least one step (dt = {dt} s) apart",
                       [e_sfd, e_sfu, duration])
    ends = {"SFD": e_sfd, "SFU": e_sfu}
    cols = phase_columns(n_points, duration, ends)
    empty = [p for p, (a, b) in cols.items() if a == b]
    if empty:
        xi = np.round(greville_abscissae(n_points, 0.0, duration), 4).tolist()
        raise s.error("n_points", f"enough control points that every phase owns one by its "
                      f"Greville abscissa (phase(s) {empty} own none; abscissae {xi} s)",
                      n_points)

    sg = t.table("surrogate", {})
    sg.check_keys({"temperature_m", "gesture_eps_rad", "description"})
    temperature = sg.number("temperature_m", 0.005, positive=True, hi=1.0, unit="m")
    eps = sg.number("gesture_eps_rad", 0.01, positive=True, hi=1.0, unit="rad")

    joints = tuple(i for i, a in enumerate(model.actuated) if a)
    g = t.table("greedy")
    g.check_keys({"step_Nm", "max_moves", "max_rounds", "description"})
    st = g.table("step_Nm")
    names = [model.names[j] for j in joints]
    st.check_keys(set(names))
    limits = np.asarray(model.torque_limit)
    step = []
    for j, nm in zip(joints, names, strict=True):
        if nm not in st:
            raise st.error(nm, f"a step (N m) for actuated joint {nm}", "nothing (missing)")
        v = st.number(nm, positive=True)
        if v > limits[j]:
            raise st.error(nm, f"a step no larger than the torque limit {limits[j]} N m", v)
        step.append(v)
    greedy = GreedyConfig(step=tuple(step), max_moves=g.integer("max_moves", lo=1, hi=MAX_ITER),
                          max_rounds=g.integer("max_rounds", lo=1, hi=MAX_ITER))

    three = model.n == 3
    strat = t.table(strategy)
    grp_window = (i_sfu, n_steps)
    phase_end = {"SFD": (e_sfd, i_sfd), "SFU": (e_sfu, i_sfu), "GRP": (duration, n_steps),
                 "ALL": (duration, n_steps)}
    stages = []
    if strategy == "fhc":
        specs = [("ALL", strat)]
    else:
        strat.check_keys(set(STRATEGIES[strategy]) | {"description"})
        specs = []
        for name in STRATEGIES[strategy]:
            if name not in strat:
                raise strat.error(name, f"the weights of stage {name}", "nothing (missing)")
            specs.append((name, strat.table(name)))
    for name, tab in specs:
        spec = _stage_table(tab, strategy, name, three)
        w = spec["weights"]
        t_end, i_end = phase_end[name]
        at = "closest_approach" if name in ("GRP", "ALL") else "phase_end"
        stages.append(Stage(
            strategy=strategy, name=name, equation=spec["equation"],
            columns=(0, n_points) if name == "ALL" else cols[name],
            w_energy=w["energy"], w_gesture=w["gesture"], w_distance=w["distance"],
            energy_kind=spec["energy_kind"], gesture_phase="GRP" if name == "ALL" else name,
            gesture_at=at, t_end=t_end, i_end=i_end, window=grp_window, i_stop=n_steps))

    tailored = (str(existing_file(s, "tailored", path, "tailored experiment file"))
                if "tailored" in s else "")
    margin = s.number("grasp_margin", 0.0, positive=True, hi=1.0) if "grasp_margin" in s \
        else 0.0
    w_top = max([st.w_distance for st in stages] + [0.0])
    if "margin_weight" in s and not margin:
        raise s.error("margin_weight", "no margin_weight without grasp_margin (the weight of "
                      "the grasp-margin term)", s.data["margin_weight"])
    w_margin = s.number("margin_weight", 10 * w_top if w_top else 1000.0, nonneg=True,
                        hi=MAX_WEIGHT) if margin else 0.0

    dtype = model.mass.dtype
    limits = _joint_limits(t, model, exp.q0, dt)
    return SearchProblem(
        source=src, strategy=strategy, experiment=exp, controller_path=str(cpath), model=model,
        scene=scene, q0=jnp.asarray(exp.q0, dtype), qd0=jnp.asarray(exp.qd0, dtype), dt=dt,
        duration=duration, n_steps=n_steps, hold=exp.hold(), gesture_params=gesture_params,
        n_points=n_points, joints=joints,
        phase_ends=(("SFD", e_sfd, i_sfd), ("SFU", e_sfu, i_sfu), ("GRP", duration, n_steps)),
        stages=tuple(stages), temperature=temperature, gesture_eps=eps, greedy=greedy,
        tailored_path=tailored, grasp_margin=margin, margin_weight=w_margin, limits=limits,
        step_given=given.given)


def _joint_limits(t: Table, model: Model, q0, dt: float) -> JointLimits | None:
    """The ``[joint_limits]`` table (module docstring) as :class:`JointLimits`, or None."""
    if "joint_limits" not in t:
        return None
    jl = t.table("joint_limits")
    jl.check_keys({"deflection_deg", "damping_ratio", "description"})
    defl = jl.number("deflection_deg", positive=True, hi=90.0, unit="deg")
    zeta = jl.number("damping_ratio", 0.3, nonneg=True, hi=2.0)
    q0 = jnp.asarray(q0, model.mass.dtype)
    limits = scaled_joint_limits(model, q0, math.radians(defl), zeta)
    w = np.asarray(limit_frequency(model, limits, q0)) * dt
    j = int(np.argmax(w))
    if w[j] > MAX_LIMIT_OMEGA_DT:
        raise jl.error("deflection_deg", f"a softer spring: joint {model.names[j]} would "
                       f"bounce at omega dt = {w[j]:.2f} > {MAX_LIMIT_OMEGA_DT} (dt = {dt} s)",
                       defl)
    return limits


def load_problem(path: str | Path, strategy: str, *, dt: float | None = None
                 ) -> SearchProblem:
    """Read and validate a search config (module docstring) for ``strategy``
    (``"phc"``, ``"fhc"`` or ``"pfhc"``); ``path`` a file or a shipped name
    (``configs/search/``); ``dt`` (s, a checked ``--dt``) replaces its step."""
    from .._configs import config_file

    path = config_file(path, "search")
    return problem_from_table(read_toml(path), path, strategy, dt=dt)


def with_step(data: dict, dt: float) -> dict:
    """A parsed search config ``data`` with its step replaced by ``dt`` s: its
    ``[solver]`` table ``method = "rk4"``, ``dt_s = dt``."""
    return {**data, "solver": {"method": "rk4", "dt_s": float(dt)}}


def search_as_run(path: str | Path, dt: float | None = None) -> tuple[str, dict]:
    """``(text, data)`` of the search config ``path`` as a run with step ``dt`` (``--dt``;
    None: the config's own) runs it: the file itself, or its tables with the step as
    ``[solver]`` (:func:`with_step`). A run directory's ``search.toml``; ``data`` is what
    a resume compares it with."""
    from ..io import to_toml

    text = read_text(path)
    if dt is None:
        return text, read_toml(path).data
    data = with_step(read_toml(path).data, dt)
    return to_toml(data, header=f"{Path(path).name} with the command line's --dt {dt:g} s "
                   "(as [solver])"), data

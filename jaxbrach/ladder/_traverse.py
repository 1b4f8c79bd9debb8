"""Brachiation along a ladder: swing after swing, each caught and handed over.

Swing ``k`` (1-based) hangs from the pivot the catch of swing ``k - 1`` made (bars[0] for
swing 1) and aims at ``bars[k]``; its rear bar is the previous pivot, held by the old hand
with the holding-bar force (eqs 4.8-4.9) until the plan's release (the hand-over, HLD).
Its control is searched from its own start state (kinematic-data inheritance, §7.1) with
its plan's strategy on the same model, controller and search config as the thesis's
single swing — the catch's mirror map (``_reroot``) makes the re-rooted body the shipped
model again — and played from the start:

* ``tailored`` — the tailored PD control of Chapter 4 (its phase machine reads the state);
* ``phc`` / ``fhc`` / ``pfhc`` — the §5.2 greedy search on that objective's stages;
* ``lbfgsb`` / ``bfgs`` — the gradient baseline on the plan's ``objective``.

The swing ends at the instant its palm enters the grasp radius of its target bar (after
the release), located between samples with the run's own stepping
(:func:`~jaxbrach.sim._events.first_crossing`): :func:`~jaxbrach.ladder.catch` stops the
palm there and hands the state at that instant to the next swing. A swing that never
gets there ends the traverse; the result says which swing, why, and where its palm came
closest (a located minimum, :func:`~jaxbrach.sim._events.closest_approach`).

Beside its grasp, a swing reports what it cost: the palm's speed at the catch (just
before the impulse), the holding hand's largest drift from the rear bar during the
hand-over (:func:`hold_drift`), the positive actuator work (:func:`positive_work`) and the
cost of transport ``(energy lost at the catch + positive work) / (m g d)``, ``d`` the
horizontal distance from the bar it hung from to the bar it caught.

Every finished swing is written to the checkpoint (``checkpoint.json``) at once, so an
interrupted traverse keeps it and ``resume`` continues with the next swing (each swing is
deterministic, so a resumed traverse ends where an uninterrupted one ends).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError
from .._progress import meter
from ..control import (
    ControlPoints,
    fit_control_points,
    load_tailored,
    open_loop,
    tailored_controller,
)
from ..dynamics import HoldingBar, energy, link_frames, palm
from ..search import SearchProblem, load_problem
from ..sim import (
    Control,
    Flight,
    Trajectory,
    closest_approach,
    cut_at_event,
    first_crossing,
    per_sample,
    simulate,
    stability,
)
from ._adapt import adapt_swing, adapted
from ._config import GRADIENT, GREEDY, TUNED, LadderConfig, SwingPlan
from ._reroot import Catch, catch
from ._ricochet import play_ricochet, search_ricochet

CHECKPOINT_FORMAT = "jaxbrach-traverse"


@dataclass
class SwingResult:
    """One swing: where it started, what controlled it, how it ended."""

    index: int                    # 1-based
    plan: SwingPlan
    anchor: np.ndarray            # (2,) m, the pivot it hangs from
    rear_bar: np.ndarray          # (2,) m, the bar the old hand holds until release
    target: np.ndarray            # (2,) m
    q0: np.ndarray
    qd0: np.ndarray
    release: float                # s
    points: np.ndarray | None     # (J, n) N m played open loop, None for tailored
    traj: Trajectory              # up to and including the catch sample (or the whole run)
    grasped: bool
    grasp_time: float             # s (nan if missed)
    closest: float                # m, closest approach to the target
    closest_time: float           # s
    closest_offset: np.ndarray    # (2,) m, palm minus target at the closest approach
    peak_kinetic: float           # J, up to the catch
    fastest_joint: tuple[str, float]  # (name, rad/s) up to the catch
    catch: Catch | None
    rollouts: int
    wall_time: float              # s
    search: dict = field(default_factory=dict)
    why: str = ""
    stability: dict = field(default_factory=dict)  # sim._stability.stability up to the catch
    positive_work: float = 0.0    # J, positive actuator work up to the catch (positive_work)
    hold_drift: float | None = None  # m, the holding palm's largest drift (hold_drift)
    weight: float = float("nan")  # N, m g of the whole body
    distance: float = float("nan")  # m, |x| from the bar it hung from to its target bar
    adapt: np.ndarray | None = None  # (P,) θ of an adaptive or ricochetal swing, else None
    flight: Flight | None = None  # a ricochetal swing's flight, up to the catch
    let_go: float = float("nan")  # s, when the pivot hand let go (ricochetal)
    let_go_speed: float = float("nan")  # m/s, the COM's speed then
    flight_length: float = float("nan")  # m, the COM's forward travel in flight

    @property
    def kind(self) -> str:
        """``"ricochetal"`` (it let go of its pivot and flew) or ``"continuous"``."""
        return "ricochetal" if self.plan.ricochetal else "continuous"

    @property
    def flight_time(self) -> float:
        """s, from the let-go to the catch (nan: no flight, or no catch)."""
        return self.grasp_time - self.let_go if self.plan.ricochetal else float("nan")

    @property
    def catch_palm_speed(self) -> float | None:
        """m/s, the palm's speed at the catch, just before the impulse (None if missed)."""
        return self.catch.palm_speed if self.catch else None

    @property
    def cost_of_transport(self) -> float | None:
        """``(catch energy lost + positive work) / (m g d)``, dimensionless (None if
        missed)."""
        if self.catch is None:
            return None
        return (self.catch.energy_lost + self.positive_work) / (self.weight * self.distance)

    def row(self) -> dict:
        c = self.catch
        return {"swing": self.index, "from_bar": self.index - 1, "to_bar": self.index,
                "strategy": self.plan.strategy, "init": self.plan.init
                if self.plan.strategy not in ("tailored", *TUNED) else "-",
                "kind": self.kind, "let_go_s": self.let_go, "flight_s": self.flight_time,
                "flight_length_m": self.flight_length,
                "let_go_speed_m_s": self.let_go_speed,
                "closest_m": self.closest, "closest_time_s": self.closest_time,
                "grasped": self.grasped, "grasp_time_s": self.grasp_time,
                "peak_kinetic_J": self.peak_kinetic,
                "catch_kinetic_before_J": c.kinetic_before if c else float("nan"),
                "catch_energy_lost_J": c.energy_lost if c else float("nan"),
                "catch_loss_fraction": c.loss_fraction if c else None,
                "point_mass_kinetic_J": c.point_mass_kinetic if c else None,
                "point_mass_loss_J": c.point_mass_loss if c else None,
                "point_mass_fraction": c.point_mass_fraction if c else None,
                "catch_momentum_error": (c.momentum_after - c.momentum_before) if c
                else float("nan"),
                "catch_offset_m": float(np.linalg.norm(c.anchor - self.target)) if c
                else float("nan"),
                "catch_palm_speed_m_s": self.catch_palm_speed,
                "hold_drift_max_m": self.hold_drift,
                "positive_work_J": self.positive_work, "bar_distance_m": self.distance,
                "cost_of_transport": self.cost_of_transport,
                "fastest_joint": self.fastest_joint[0],
                "fastest_joint_rad_s": self.fastest_joint[1],
                "rk4_stable": self.stability.get("stable"),
                "rk4_max_amplification": self.stability.get("max_amplification_damped"),
                "rollouts": self.rollouts, "wall_time_s": self.wall_time, "why": self.why}


@dataclass
class Traverse:
    config: LadderConfig
    swings: list[SwingResult]
    quick: bool
    wall_time: float = 0.0

    @property
    def completed(self) -> bool:
        return len(self.swings) == self.config.n_swings and all(s.grasped for s in self.swings)

    @property
    def failure(self) -> SwingResult | None:
        return next((s for s in self.swings if not s.grasped), None)


# ------------------------------------------------------------ one swing

def swing_scene(cfg: LadderConfig, k: int, anchor, rear):
    """(model, scene) of swing ``k`` hanging from ``anchor`` with the rear hand at ``rear``."""
    dtype = cfg.model.mass.dtype
    model = cfg.model.replace(anchor=jnp.asarray(anchor, dtype))
    scene = dataclasses.replace(cfg.scene, target_bar=jnp.asarray(cfg.bars[k], dtype),
                                rear_bar=jnp.asarray(rear, dtype))
    return model, scene


def _hold(plan: SwingPlan, scene, release: float) -> HoldingBar | None:
    if release <= 0:
        return None
    if not np.all(np.isfinite(np.asarray(scene.rear_bar))):
        raise ConfigError(plan.field, "release_s", "0 for a start whose rear hand holds no "
                          "bar (a pose start)", release)
    dtype = scene.target_bar.dtype
    return HoldingBar(bar=scene.rear_bar, kp=jnp.asarray(plan.hold_kp, dtype),
                      kd=jnp.asarray(plan.hold_kd, dtype), release=jnp.asarray(release, dtype))


_PROBLEMS: dict = {}


def _base_problem(plan: SwingPlan, model) -> SearchProblem:
    key = (plan.search, plan.objective)
    if key not in _PROBLEMS:
        p = load_problem(plan.search, plan.objective)
        if p.model.name != model.name:
            raise ConfigError(plan.field, "search", f"a search config for model "
                              f"{model.name!r}", f"{plan.search} (model {p.model.name!r})")
        _PROBLEMS[key] = p
    return _PROBLEMS[key]


def swing_problem(plan: SwingPlan, model, scene, q0, qd0, hold, dt: float,
                  max_moves: int | None) -> SearchProblem:
    """The plan's search problem re-targeted at this swing's start, scene and timing."""
    from ..integrate import interval_problem

    base = _base_problem(plan, model)
    ends = dict((n, t) for n, t, _ in base.phase_ends)
    sfd = plan.sfd_end if plan.sfd_end is not None else ends["SFD"]
    sfu = plan.sfu_end if plan.sfu_end is not None else ends["SFU"]
    T = plan.duration
    if not sfd < sfu < T:
        raise ConfigError(plan.field, "SFU_end_s", f"phase ends SFD < SFU < duration_s = {T} "
                          "(the search config's ends apply where the plan sets none)",
                          [sfd, sfu])
    base = dataclasses.replace(base, phase_ends=(("SFD", sfd, 0), ("SFU", sfu, 0),
                                                 ("GRP", T, 0)))
    gest = load_tailored(base.controller_path, model).params(model, scene)
    prob = interval_problem(base, q0, qd0, 0.0, T, dt=dt, n_points=base.n_points, hold=hold,
                            model=model, scene=scene, max_moves=max_moves,
                            source=plan.field, field=plan.field)
    return dataclasses.replace(prob, gesture_params=gest)


def positive_work(traj: Trajectory) -> float:
    """J, the positive actuator work ``∫ max(0, τ·q̇) dt`` over the samples of ``traj``
    (trapezoid on the recorded torques and velocities): the total joint power, counted
    only while the actuators put energy in."""
    t = np.asarray(traj.t, float)
    p = np.maximum(0.0, np.sum(np.asarray(traj.tau, float) * np.asarray(traj.qd, float),
                               axis=1))
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))


def kinetic(model, q, qd):
    """J, the kinetic energy of ``model`` at ``(q, qd)`` (:func:`per_sample`'s key)."""
    return energy(model, q, qd)[0]


def hold_drift(model, traj: Trajectory, hold: HoldingBar | None) -> float | None:
    """m, the largest distance of the holding palm from its bar over the samples at
    ``t <= hold.release`` (the hand-over: the holding-bar force of eqs 4.8-4.9 is a PD
    spring, so the hand it holds moves off the bar); None for a swing without a hold. In a
    swing's model that hand is the grasping palm: after the release it swings to the
    target."""
    if hold is None:
        return None
    held = np.asarray(traj.t) <= float(hold.release) + 1e-9
    p = per_sample(palm, model, traj.q)[held]
    return float(np.max(np.linalg.norm(p - np.asarray(hold.bar, float), axis=1)))


def _tailored_params(plan: SwingPlan, model, scene, release: float):
    p = load_tailored(plan.controller, model).params(model, scene)
    return model, dataclasses.replace(p, release=jnp.asarray(release, p.release.dtype))


def _greedy(prob: SearchProblem, x0, budget: dict, progress, label: str):
    from ..integrate import run_search

    def prog(stage, state, d):
        progress.status(f"{label} stage {stage} round {d['round']}: objective {state.cost:.5g}, "
                        f"{state.rollouts} rollouts")

    x, info = run_search(prob, x0, max_rounds=budget.get("max_rounds"), progress=prog)
    return x, info["rollouts"], info["stages"]


def _gradient(prob: SearchProblem, method: str, x0, budget: dict, progress, label: str):
    from ..search import gradient_search

    x = np.asarray(x0, float)
    info, evals = [], 0
    for stage in prob.stages:
        def prog(d, _s=stage.name):
            progress.status(f"{label} stage {_s} step {d['iteration']}: objective "
                            f"{d['cost']:.5g}, {d['evaluations']} evaluations")

        r = gradient_search(prob, stage, x, method=method, max_steps=budget["max_steps"],
                            progress=prog)
        x = r.points
        evals += r.evaluations
        info.append({"stage": stage.name, "start_cost": r.start_cost, "cost": r.cost,
                     "evaluations": r.evaluations, "converged": r.converged})
    return x, evals, info


def _diagnose(model, scene, traj, closest) -> str:
    if float(traj.failed_at) != float("inf"):
        return f"the state became non-finite at {float(traj.failed_at):.3f} s"
    t_c, d_c, q_c = closest
    off = np.asarray(palm(model, q_c)) - np.asarray(scene.target_bar)
    side = []
    side.append(f"{abs(off[0]):.3f} m {'short of' if off[0] < 0 else 'beyond'} the bar")
    side.append(f"{abs(off[1]):.3f} m {'below' if off[1] < 0 else 'above'} it")
    qd = np.abs(np.asarray(traj.qd))
    fast = np.unravel_index(int(np.argmax(qd)), qd.shape)
    return (f"the palm came closest at {t_c:.3f} s, {d_c:.3f} m from bar (grasp radius "
            f"{float(scene.grasp_radius):.3f} m): {', '.join(side)}; fastest joint "
            f"{model.names[fast[1]]} {qd[fast]:.1f} rad/s")


def run_swing(cfg: LadderConfig, k: int, start: tuple, previous: np.ndarray | None, *,
              quick: bool = False, progress=None, stability_check: bool = True) -> SwingResult:
    """Swing ``k`` from ``start = (anchor, rear, q0, qd0)`` (module docstring)."""
    progress = meter(progress)
    plan = cfg.plans[k - 1]
    anchor, rear, q0, qd0 = start
    model, scene = swing_scene(cfg, k, anchor, rear)
    dtype = model.mass.dtype
    q0j, qd0j = jnp.asarray(q0, dtype), jnp.asarray(qd0, dtype)
    release = hand_over(plan, k, rear)
    hold = _hold(plan, scene, release)
    budget = plan.budget(quick, cfg.quick)
    label = f"swing {k}/{cfg.n_swings} ({plan.strategy})"
    t0 = time.perf_counter()
    T, dt = plan.duration, cfg.dt
    n_steps = int(round(T / dt))
    points, rollouts, info = None, 1, []
    if plan.strategy in TUNED:
        model_, _, _, _, _, (_, p), hold_, n_ = swing_control(cfg, k, start, None)
        def prog(r, closest, ok):
            progress.status(f"{label} round {r}: {plan.adapt.batch} candidate swings, "
                            f"closest {closest:.4f} m{'' if ok else ', none in the margin'}")

        if plan.ricochetal:
            theta, found = search_ricochet(
                model_, p, hold_, start, cfg.bars[k], n_bar=_n_bar(cfg, plan),
                n_fly=_n_fly(cfg, plan),
                dt=dt, radius=float(scene.grasp_radius), spec=plan.adapt,
                let_go=plan.let_go, index=k, progress=prog)
            res = finish_swing(cfg, k, start, None, rollouts=found["rollouts"] + 1,
                               search={"ricochet": found}, adapt=theta,
                               stability_check=stability_check)
            res.wall_time = time.perf_counter() - t0
            return res
        theta, found = adapt_swing(model_, p, hold_, start, cfg.bars[k], n_steps=n_,
                                   dt=dt, radius=float(scene.grasp_radius), spec=plan.adapt,
                                   index=k, progress=prog, after=cfg.bars[k + 1]
                                   if k + 1 < len(cfg.bars) else None)
        res = finish_swing(cfg, k, start, None, rollouts=found["rollouts"] + 1,
                           search={"adapt": found}, adapt=theta,
                           stability_check=stability_check)
        res.wall_time = time.perf_counter() - t0
        return res
    if plan.strategy != "tailored":
        prob = swing_problem(plan, model, scene, q0j, qd0j, hold, dt, budget["max_moves"])
        if plan.init == "zeros":
            x0 = prob.initial_points()
        elif plan.init == "previous" and previous is not None:
            x0 = np.asarray(previous, float)
        else:  # tailored, or "previous" after a tailored swing: its transfer
            ref = simulate(model, q0j, qd0j, solver=cfg.solver, n_steps=n_steps,
                           controller=tailored_controller,
                           params=_tailored_params(plan, model, scene, release), hold=hold)
            cp = fit_control_points(ref.t, np.asarray(ref.tau)[:, list(prob.joints)],
                                    prob.n_points, (0.0, T), prob.joints, model.name)
            x0 = np.asarray(cp.points, float)
            rollouts += 1
        lim = np.asarray([float(model.torque_limit[j]) for j in prob.joints])
        x0 = np.clip(x0, -lim[:, None], lim[:, None])
        if plan.strategy in GREEDY:
            points, r, info = _greedy(prob, x0, budget, progress, label)
        else:
            assert plan.strategy in GRADIENT
            points, r, info = _gradient(prob, plan.strategy, x0, budget, progress, label)
        rollouts += r
    res = finish_swing(cfg, k, start, points, rollouts=rollouts, search={"stages": info},
                       stability_check=stability_check)
    res.wall_time = time.perf_counter() - t0
    return res


def swing_control(cfg: LadderConfig, k: int, start: tuple, points, adapt=None):
    """Everything that plays swing ``k`` from ``start``: ``(model, scene, q0, qd0,
    controller, params, hold, n_steps)``; ``points`` (J, n) N m open loop, or None for the
    plan's tailored control, with θ ``adapt`` (``_adapt.adapted``) applied if given."""
    plan = cfg.plans[k - 1]
    anchor, rear, q0, qd0 = start
    model, scene = swing_scene(cfg, k, anchor, rear)
    dtype = model.mass.dtype
    q0j, qd0j = jnp.asarray(q0, dtype), jnp.asarray(qd0, dtype)
    release = hand_over(plan, k, rear)
    hold = _hold(plan, scene, release)
    n_steps = int(round(plan.duration / cfg.dt))
    if points is None:
        controller = tailored_controller
        params = _tailored_params(plan, model, scene, release)
        if adapt is not None:
            p, hold = adapted(model, params[1], hold, adapt)
            params = (model, p)
    else:
        joints = tuple(j for j in range(model.n) if model.actuated[j])
        controller = open_loop
        params = ControlPoints(points=jnp.asarray(points, dtype), t0=jnp.asarray(0.0, dtype),
                               t1=jnp.asarray(plan.duration, dtype), joints=joints,
                               model_name=model.name)
    return model, scene, q0j, qd0j, controller, params, hold, n_steps


def play_swing(cfg: LadderConfig, k: int, start: tuple, points, adapt=None) -> Trajectory:
    """The rollout of swing ``k`` from ``start`` under its control: ``points`` (J, n) N m
    played open loop, or its plan's tailored control when ``points`` is None (θ ``adapt``
    applied if given)."""
    return _rollout(cfg, swing_control(cfg, k, start, points, adapt))


def _rollout(cfg: LadderConfig, control: tuple) -> Trajectory:
    """The rollout of one swing's :func:`swing_control` tuple."""
    model, _, q0j, qd0j, controller, params, hold, n_steps = control
    return simulate(model, q0j, qd0j, solver=cfg.solver, n_steps=n_steps,
                    controller=controller, params=params, hold=hold)


def finish_swing(cfg: LadderConfig, k: int, start: tuple, points, *, rollouts: int = 1,
                 wall_time: float = 0.0, search: dict | None = None,
                 adapt=None, stability_check: bool = True) -> SwingResult:
    """Play swing ``k``'s control (as :func:`play_swing`; θ ``adapt`` of an adaptive
    swing), locate its grasp, catch the bar; its RK4 stability report unless
    ``stability_check`` is False."""
    plan = cfg.plans[k - 1]
    if plan.ricochetal:
        return _finish_ricochet(cfg, k, start, adapt, rollouts=rollouts,
                                wall_time=wall_time, search=search,
                                stability_check=stability_check)
    anchor, rear, q0, qd0 = start
    control = swing_control(cfg, k, start, points, adapt)
    model, scene, _, _, controller, params, hold, _ = control
    release = hand_over(plan, k, rear) if hold is None else float(hold.release)
    traj = _rollout(cfg, control)
    target, radius = np.asarray(cfg.bars[k], float), float(scene.grasp_radius)
    ctl = Control(controller, params, hold)
    event = first_crossing(model, traj, target, radius, t_from=release, **ctl._asdict())
    grasped = event is not None
    stab = stability(model, controller, params, traj, cfg.dt, hold=hold,
                     t_end=event[1] if grasped else None) if stability_check else {}
    if grasped:
        traj = cut_at_event(model, traj, event, ctl)
    closest = closest_approach(model, traj, target, t_from=release, **ctl._asdict())
    ke = per_sample(kinetic, model, traj.q, traj.qd)
    qd_abs = np.abs(np.asarray(traj.qd))
    fi = np.unravel_index(int(np.argmax(qd_abs)), qd_abs.shape)
    c = catch(model, traj.q[-1], traj.qd[-1]) if grasped else None
    res = SwingResult(
        index=k, plan=plan, anchor=np.asarray(anchor, float), rear_bar=np.asarray(rear, float),
        target=target, q0=np.asarray(q0, float),
        qd0=np.asarray(qd0, float), release=release,
        points=None if points is None else np.asarray(points, float), traj=traj,
        grasped=grasped, grasp_time=float(event[1]) if grasped else float("nan"),
        closest=closest[1], closest_time=closest[0],
        closest_offset=np.asarray(palm(model, closest[2])) - target,
        peak_kinetic=float(ke.max()), fastest_joint=(model.names[fi[1]], float(qd_abs[fi])),
        catch=c, rollouts=rollouts, wall_time=wall_time, search=search or {},
        stability=stab, positive_work=positive_work(traj),
        hold_drift=hold_drift(model, traj, hold),
        weight=float(jnp.sum(model.mass) * model.gravity),
        distance=float(abs(cfg.bars[k][0] - cfg.bars[k - 1][0])),
        adapt=None if adapt is None else np.asarray(adapt, float))
    if not grasped:
        res.why = _diagnose(model, scene, traj, closest)
    return res


def _n_fly(cfg: LadderConfig, plan: SwingPlan) -> int:
    return int(round(plan.flight_max / cfg.dt))


def _n_bar(cfg: LadderConfig, plan: SwingPlan) -> int:
    """RK4 steps of a ricochetal swing's bar part: to its latest let-go."""
    return int(round(plan.let_go[1] / cfg.dt))


def _finish_ricochet(cfg: LadderConfig, k: int, start: tuple, theta, *, rollouts: int,
                     wall_time: float, search: dict | None, stability_check: bool
                     ) -> SwingResult:
    """Play ricochetal swing ``k``'s θ (``_ricochet.play_ricochet``: the bar part to the
    let-go, the flight, the catch located and applied) and report it as a swing: the
    trajectory is the bar part, ``flight`` the flight up to the catch."""
    from ..dynamics import floating_energy
    from ..sim import flight_palm

    plan = cfg.plans[k - 1]
    anchor, rear, q0, qd0 = start
    model, scene, _, _, _, (_, p), hold, _ = swing_control(cfg, k, start, None)
    target, radius = np.asarray(cfg.bars[k], float), float(scene.grasp_radius)
    if theta is None:
        raise ValueError(f"swing {k}: a ricochetal swing needs its searched theta")
    theta = np.asarray(theta, float)
    out = play_ricochet(model, p, hold, start, target, theta, n_bar=_n_bar(cfg, plan),
                        n_fly=_n_fly(cfg, plan), dt=cfg.dt, radius=radius)
    traj, fl, entry = out["bar"], out["flight"], out["entry"]
    grasped = entry is not None
    dtype = model.mass.dtype
    keep = int(np.searchsorted(np.asarray(fl.t), entry["t"], side="left")) if grasped else 0
    if keep:  # the flight's samples before the catch, then the caught instant
        cut = {f: np.asarray(getattr(fl, f))[:keep] for f in
               ("t", "base", "base_velocity", "q", "qd", "tau", "work")}
        last = {"t": entry["t"], "base": entry["base"], "base_velocity": entry["base_velocity"],
                "q": entry["q"], "qd": entry["qd"], "tau": cut["tau"][-1],
                "work": entry["work"]}
        fl = Flight(**{f: jnp.asarray(np.concatenate([cut[f], np.asarray(last[f], dtype)[None]]))
                       for f in cut}, failed_at=fl.failed_at)
    elif grasped:  # caught at the let-go itself: a flight of one sample
        fl = jax.tree_util.tree_map(lambda a: a[:1] if getattr(a, "ndim", 0) else a, fl)
    pal = np.asarray(jax.vmap(lambda b, q: flight_palm(model, b, q))(fl.base, fl.q))
    d = np.linalg.norm(pal - target, axis=1)
    i = int(np.argmin(d))
    ke_bar = per_sample(kinetic, model, traj.q, traj.qd)
    ke_fly = np.asarray(jax.vmap(lambda b, q, bv, qd: floating_energy(model, b, q, bv, qd)[0])(
        fl.base, fl.q, fl.base_velocity, fl.qd))
    qd_abs = np.abs(np.concatenate([np.asarray(traj.qd), np.asarray(fl.qd)]))
    fi = np.unravel_index(int(np.argmax(qd_abs)), qd_abs.shape)
    hold_a = out["hold"]
    stab = stability(model, tailored_controller, out["params"], traj, cfg.dt, hold=hold_a) \
        if stability_check else {}
    work_fly = np.asarray(fl.work)
    pw = positive_work(traj) + float(np.sum(np.maximum(np.diff(work_fly), 0.0)))
    res = SwingResult(
        index=k, plan=plan, anchor=np.asarray(anchor, float), rear_bar=np.asarray(rear, float),
        target=target, q0=np.asarray(q0, float), qd0=np.asarray(qd0, float),
        release=float(hold_a.release) if hold_a is not None else hand_over(plan, k, rear),
        points=None, traj=traj, grasped=grasped,
        grasp_time=float(entry["t"]) if grasped else float("nan"),
        closest=radius if grasped else float(d[i]),
        closest_time=float(entry["t"]) if grasped else float(fl.t[i]),
        closest_offset=pal[-1] - target if grasped else pal[i] - target,
        peak_kinetic=float(max(ke_bar.max(), ke_fly.max())),
        fastest_joint=(model.names[fi[1]], float(qd_abs[fi])), catch=out["catch"],
        rollouts=rollouts, wall_time=wall_time, search=search or {}, stability=stab,
        positive_work=pw, hold_drift=hold_drift(model, traj, hold_a),
        weight=float(jnp.sum(model.mass) * model.gravity),
        distance=float(abs(cfg.bars[k][0] - cfg.bars[k - 1][0])), adapt=theta, flight=fl,
        let_go=out["t_let_go"], let_go_speed=out["let_go_speed_m_s"],
        flight_length=out["flight_length_m"])
    if not grasped:
        res.why = (f"the flight never brought the palm within {radius} m of bar {k} (closest "
                   f"{d[i]:.4f} m at {float(fl.t[i]):.3f} s; let go at {out['t_let_go']:.3f} s)")
    return res


def next_start(res: SwingResult) -> tuple:
    """``(anchor, rear, q0, qd0)`` of the swing after a caught one: the catch's state, the
    old pivot as the rear bar -- none (nan) after a ricochetal swing, whose old hand let go
    of that bar before its flight."""
    c = res.catch
    rear = np.full(2, np.nan) if res.plan.ricochetal else res.anchor
    return c.anchor, rear, c.q, c.qd


def hand_over(plan: SwingPlan, k: int, rear) -> float:
    """s, swing ``k``'s hand-over (the plan's ``release_s``): none (0) when its rear hand
    holds no bar because the swing before let go of it and flew."""
    if k > 1 and not np.all(np.isfinite(np.asarray(rear, float))):
        return 0.0
    return plan.release


def first_start(cfg: LadderConfig) -> tuple:
    return (np.asarray(cfg.model.anchor, float), np.asarray(cfg.scene.rear_bar, float),
            np.asarray(cfg.q0, float), np.asarray(cfg.qd0, float))


# ------------------------------------------------------------ world frames

def world_segments(model, traj: Trajectory) -> np.ndarray:
    """(T, n, 2, 2) m, every link's [proximal, distal] in the world at every sample."""
    fr = jax.vmap(lambda q: link_frames(model, q))(traj.q)
    return np.stack([np.asarray(fr["proximal"]), np.asarray(fr["distal"])], axis=2)


def swing_model(cfg: LadderConfig, res: SwingResult):
    return swing_scene(cfg, res.index, res.anchor, res.rear_bar)


# ------------------------------------------------------------ the traverse

def run_traverse(cfg: LadderConfig, *, quick: bool = False, checkpoint: Path | None = None,
                 done: list[SwingResult] | None = None, progress=None,
                 on_swing=None, stability_check: bool = True) -> Traverse:
    """Every swing of ``cfg`` in order, stopping at the first miss (module docstring).

    ``done`` are swings finished earlier (a resumed run); ``on_swing(traverse)`` is called
    after every swing (e.g. to checkpoint). ``stability_check=False`` leaves out every
    swing's RK4 stability report (``SwingResult.stability`` empty): for a traverse whose
    swings are only a starting point (``jaxbrach gait``), never reported.
    """
    progress = meter(progress)
    t0 = time.perf_counter()
    swings = list(done or [])
    tr = Traverse(cfg, swings, quick)
    if swings and not swings[-1].grasped:
        return tr
    start = next_start(swings[-1]) if swings else first_start(cfg)
    previous = swings[-1].points if swings else None
    for k in range(len(swings) + 1, cfg.n_swings + 1):
        plan = cfg.plans[k - 1]
        how = plan.strategy if plan.strategy in ("tailored", *TUNED) else \
            f"{plan.strategy}, init {plan.init}"
        progress.phase(f"swing {k}/{cfg.n_swings}: bar {k - 1} -> bar {k} ({how})")
        res = run_swing(cfg, k, start, previous, quick=quick, progress=progress,
                        stability_check=stability_check)
        swings.append(res)
        tr.wall_time = time.perf_counter() - t0
        if on_swing is not None:
            on_swing(tr)
        if res.grasped:
            progress.phase(f"swing {k}: caught bar {k} at {res.grasp_time:.3f} s "
                           f"(closest {res.closest:.4f} m, {res.catch.energy_lost:.2f} J lost "
                           f"at the catch), {res.wall_time:.1f} s")
        else:
            progress.phase(f"swing {k}: missed bar {k}: {res.why}")
        if not res.grasped:
            break
        start = next_start(res)
        previous = res.points
    tr.wall_time = time.perf_counter() - t0
    return tr


def measure_traverse(tr) -> list[dict]:
    """``experiments._convergence.measure``'s figures for every swing of a ladder traverse
    ``tr`` (:class:`Traverse`), with the energy each catch removes (``energy_lost_J``, nan
    for a miss)."""
    from ..experiments import work_energy_residual

    out = []
    for s in tr.swings:
        model, _ = swing_model(tr.config, s)
        acc = work_energy_residual(model, s.traj)
        out.append({"swing": s.index, "grasped": bool(s.grasped),
                    "grasp_time_s": float(s.grasp_time), "closest_approach_m": float(s.closest),
                    "peak_kinetic_J": float(s.peak_kinetic),
                    "energy_lost_J": float(s.catch.energy_lost) if s.catch else float("nan"),
                    "residual": float(acc["relative_to_peak_kinetic"])})
    return out

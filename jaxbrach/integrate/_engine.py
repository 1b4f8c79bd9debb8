"""The integrative-control engine (thesis Chapter 7): run a recipe interval by interval.

Every interval ``[t_k, t_{k+1}]`` starts from the state the previous one ended in
(kinematic-data inheritance, §7.1: ``state_at`` of its last sample, exact) and is
simulated in the recipe's absolute time (``simulate(..., t0=t_k)``), so tailored control
sees the true time and control points live on ``[t_k, t_{k+1}]``:

* ``tailored`` — the controller file's PD control (its phase machine reads the state);
* ``interactive`` — control points (file, inline or zeros) plus edits, played open loop;
* ``heuristic`` — the §5.2 greedy search on the interval from the inherited state
  (``_search``), then its points played;
* ``pseudo_parallel`` — the first control runs on the interval (tailored: its applied
  torque is fitted onto control points, ``fit_control_points``, the control-point
  transfer of §7.1; heuristic: its searched points), then the second edits them and the
  interval is replayed from the same start with the edited points;
* ``real_parallel`` — ``_controllers.real_parallel_controller``: tailored PD and control
  points at once (mask or offset).

The intervals' trajectories are joined into one :class:`Trajectory` (a boundary sample
appears once, the later interval's torque there; work accumulated across intervals).
Each :class:`Segment` keeps the :class:`~jaxbrach.sim.Control` its trajectory was
simulated with (controller, params, holding bar; in absolute time), so an event found
in an interval is located again with that interval's own stepping (``_run``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError, SimulationError
from .._progress import meter
from ..control import (
    ControlPoints,
    fit_control_points,
    load_control_points,
    open_loop,
    state_at,
    tailored_controller,
)
from ..dynamics import HoldingBar
from ..sim import RK4, Control, Trajectory, simulate
from ._config import IntegrateConfig, IntervalSpec, PointsSpec
from ._controllers import apply_edits, expand, real_parallel, real_parallel_controller
from ._search import absolute_points, base_problem, interval_problem, run_search


@dataclass
class Segment:
    """What one interval did."""

    spec: IntervalSpec
    start: tuple[float, np.ndarray, np.ndarray]   # inherited (t, q, qd)
    traj: Trajectory
    control: Control   # what traj was simulated with, from start[0] (simulate's t0)
    points: dict[str, ControlPoints] = field(default_factory=dict)  # sets made, by role
    reference: Trajectory | None = None   # pseudo-/real-parallel: the first control alone
    reference_control: Control | None = None   # and what it was simulated with
    search: dict | None = None


@dataclass
class IntegrateResult:
    config: IntegrateConfig
    segments: list[Segment]
    traj: Trajectory
    release: float
    quick: bool


def _hold(cfg: IntegrateConfig, iv: IntervalSpec, shift: float = 0.0) -> HoldingBar | None:
    """Holding bar while the palm still holds in this interval (the tailored controller's
    HLD gains and release if it has one, else the start experiment's)."""
    c = iv.controller
    if c is not None and c.release > iv.t0:
        kp, kd, rel = c.hold_kp, c.hold_kd, c.release
    elif cfg.experiment.release > iv.t0:
        e = cfg.experiment
        kp, kd, rel = e.hold_kp, e.hold_kd, e.release
    else:
        return None
    dtype = cfg.model.mass.dtype
    return HoldingBar(bar=jnp.asarray(cfg.scene.rear_bar, dtype), kp=jnp.asarray(kp, dtype),
                      kd=jnp.asarray(kd, dtype), release=jnp.asarray(rel - shift, dtype))


def _control(cfg, iv, controller, params) -> Control:
    """What interval ``iv`` plays: ``controller`` and ``params``, with the holding bar while
    the palm still holds in it (no joint-range limits: recipes have none)."""
    return Control(controller, params, _hold(cfg, iv))


def _sim(cfg, iv, start, ctl: Control, refine: int = 1) -> Trajectory:
    """``ctl`` played on ``iv`` from ``start = (t0, q0, qd0)`` at ``cfg.dt / refine``
    (``refine`` chunks of one compiled program: ``simulate(..., chunks=)``)."""
    t0, q0, qd0 = start
    return simulate(cfg.model, q0, qd0, solver=RK4(cfg.dt / refine),
                    n_steps=refine * iv.n_steps, chunks=refine,
                    controller=ctl.controller, params=ctl.params, hold=ctl.hold,
                    limits=ctl.limits, t0=t0)


def _tailored(cfg, iv) -> Control:
    return _control(cfg, iv, tailored_controller,
                    (cfg.model, iv.controller.params(cfg.model, cfg.scene)))


def _actuated(cfg) -> list[int]:
    return [j for j in range(cfg.model.n) if cfg.model.actuated[j]]


def _transfer(cfg, iv, traj: Trajectory, joints, n_points) -> ControlPoints:
    """Control-point transfer (§7.1): least-squares fit of the applied torque."""
    return fit_control_points(traj.t, np.asarray(traj.tau)[:, joints], n_points,
                              (iv.t0, iv.t1), joints, cfg.model.name)


def _zeros(cfg, joints, n, t0, t1) -> ControlPoints:
    dtype = cfg.model.mass.dtype
    return ControlPoints(points=jnp.zeros((len(joints), n), dtype), t0=jnp.asarray(t0, dtype),
                         t1=jnp.asarray(t1, dtype), joints=tuple(joints),
                         model_name=cfg.model.name)


def _replay_log(cfg, iv, spec: PointsSpec, cp: ControlPoints) -> ControlPoints:
    """Replay an edit log (``jaxbrach.edit.replay(log, start_cp)``) on its starting set."""
    try:
        from ..edit import load_log, replay
    except ImportError:  # pragma: no cover - jaxbrach.edit is part of the package now
        raise ConfigError(cfg.source, f"{iv.field}.edit_log", "jaxbrach.edit installed to "
                          "replay an edit log (or give the edits inline: edits = [{joint, "
                          "point, delta_Nm}, ...])", spec.edit_log) from None
    return replay(load_log(spec.edit_log), cp, spec.edit_log)


def _interactive(cfg, iv, spec: PointsSpec, base: ControlPoints | None) -> ControlPoints:
    """The interactive control's points: ``base`` (or the spec's source), then the edit
    log replayed on it, then the inline edits."""
    model = cfg.model
    joints = [model.index(j) for j in spec.joints]
    if base is None:
        if spec.file:
            base, _ = load_control_points(spec.file, model)
            base = dataclasses.replace(base, t0=jnp.asarray(iv.t0, base.t0.dtype),
                                       t1=jnp.asarray(iv.t1, base.t1.dtype))
        elif spec.inline:
            rows = dict(spec.inline)
            n = len(next(iter(rows.values())))
            pts = [rows.get(model.names[j], [0.0] * n) for j in joints]
            base = _zeros(cfg, joints, n, iv.t0, iv.t1).with_points(pts)
        else:
            base = _zeros(cfg, joints, spec.n_points, iv.t0, iv.t1)
    if spec.edit_log:  # the log was made from this very set (its hash is checked)
        base = _replay_log(cfg, iv, spec, base)
    return apply_edits(expand(base, model, spec.joints), model, spec.edits)


def _search(cfg, iv, start, quick: bool) -> tuple[ControlPoints, dict]:
    t0, q0, qd0 = start
    base = base_problem(cfg.search_path, iv.strategy, cfg.model, cfg.scene, cfg.source)
    moves = cfg.quick_moves if quick else iv.max_moves
    rounds = cfg.quick_rounds if quick else iv.max_rounds
    prob = interval_problem(base, q0, qd0, iv.t0, iv.t1, dt=cfg.dt, n_points=iv.n_points,
                            hold=_hold(cfg, iv, shift=iv.t0), model=cfg.model,
                            scene=cfg.scene, max_moves=moves, source=cfg.source,
                            field=iv.field)
    pts, info = run_search(prob, max_rounds=rounds)
    info["quick"] = quick
    return absolute_points(prob, pts, iv.t0, iv.t1), info


def run_interval(cfg: IntegrateConfig, iv: IntervalSpec, start, *, quick: bool = False
                 ) -> Segment:
    """Run one interval from the inherited ``start = (t, q, qd)``."""
    def played(ctl, **kw):
        return Segment(iv, start, _sim(cfg, iv, start, ctl), ctl, **kw)

    if iv.control == "tailored":
        return played(_tailored(cfg, iv))
    if iv.control == "interactive":
        cp = _interactive(cfg, iv, iv.points, None)
        return played(_control(cfg, iv, open_loop, cp), points={"played": cp})
    if iv.control == "heuristic":
        cp, info = _search(cfg, iv, start, quick)
        return played(_control(cfg, iv, open_loop, cp), points={"searched": cp}, search=info)
    if iv.control == "pseudo_parallel":
        first = iv.controls[0]
        info = None
        if first == "tailored":
            ref_ctl = _tailored(cfg, iv)
            ref = _sim(cfg, iv, start, ref_ctl)
            cp0 = _transfer(cfg, iv, ref, _actuated(cfg), iv.n_points)
            role = "transferred"
        else:
            cp0, info = _search(cfg, iv, start, quick)
            ref_ctl = _control(cfg, iv, open_loop, cp0)
            ref = _sim(cfg, iv, start, ref_ctl)
            role = "searched"
        cp = _interactive(cfg, iv, iv.points, cp0)
        return played(_control(cfg, iv, open_loop, cp), points={role: cp0, "played": cp},
                      reference=ref, reference_control=ref_ctl, search=info)
    # real_parallel
    model = cfg.model
    spec = iv.points
    tp = iv.controller.params(model, cfg.scene)
    ref_ctl = _control(cfg, iv, tailored_controller, (model, tp))
    ref = _sim(cfg, iv, start, ref_ctl)
    sets = {}
    base = None
    if spec.transfer:
        base = _transfer(cfg, iv, ref, [model.index(j) for j in spec.joints], spec.n_points)
        sets["transferred"] = base
    cp = _interactive(cfg, iv, spec, base)
    sets["played"] = cp
    params = real_parallel(model, tp, cp, iv.mode, [model.index(j) for j in iv.tailored_joints])
    return played(_control(cfg, iv, real_parallel_controller, params), points=sets,
                  reference=ref, reference_control=ref_ctl)


def join(trajs: list[Trajectory]) -> Trajectory:
    """One trajectory from consecutive ones, each starting at the previous one's last
    sample: that sample appears once, with the later interval's torque."""
    first = trajs[0]
    ts, qs, qds, taus, ws = [first.t], [first.q], [first.qd], [first.tau], [first.work]
    for tr in trajs[1:]:
        taus[-1] = taus[-1][:-1]
        ts.append(tr.t[1:])
        qs.append(tr.q[1:])
        qds.append(tr.qd[1:])
        taus.append(tr.tau)
        ws.append(tr.work[1:] + ws[-1][-1])
    return Trajectory(t=jnp.concatenate(ts), q=jnp.concatenate(qs), qd=jnp.concatenate(qds),
                      tau=jnp.concatenate(taus), work=jnp.concatenate(ws),
                      failed_at=jnp.min(jnp.stack([tr.failed_at for tr in trajs])))


def run_recipe(cfg: IntegrateConfig, *, quick: bool = False, progress=None) -> IntegrateResult:
    """Run every interval of ``cfg`` in order (module docstring)."""
    progress = meter(progress)
    dtype = cfg.model.mass.dtype
    start = (0.0, np.asarray(cfg.experiment.q0, float), np.asarray(cfg.experiment.qd0, float))
    segments = []
    for iv in cfg.intervals:
        progress.phase(f"{iv.field} [{iv.t0:g}, {iv.t1:g}] s: {iv.label}")
        q0 = jnp.asarray(start[1], dtype)
        qd0 = jnp.asarray(start[2], dtype)
        seg = run_interval(cfg, iv, (iv.t0, q0, qd0), quick=quick)
        segments.append(seg)
        fa = float(seg.traj.failed_at)
        if fa != float("inf"):
            raise SimulationError(f"{cfg.source}: {iv.field} ({iv.label}) blew up at "
                                  f"t = {fa:.4f} s; try a smaller dt_s, gains or edits")
        start = state_at(seg.traj, iv.t1)  # kinematic-data inheritance: the last sample
    first = cfg.intervals[0]
    hold = _hold(cfg, first)
    release = float(hold.release) if hold is not None else 0.0
    return IntegrateResult(cfg, segments, join([s.traj for s in segments]), release, quick)

"""Objective functions of heuristic control (thesis §5.1, §5.3–5.6) as costs to minimise.

Terms (§5.1), measured on a rollout of the control points:

* energy ``E(t)`` (J): the kinetic energy ``K`` or the potential energy
  ``P = M g y_COM`` with world y = 0 as zero (the holding bar of the shipped models;
  negative while hanging). The thesis's
  "E_p" figures (Figs 8.12–8.22, e.g. -0.71) are COM heights in m, ``P / (M g)``; the
  weight of a potential term is per J here.
* gesture ``G(t) = sum_i |Theta_D,i - theta_i(t)|`` (rad, eq. 5.1) over the *actuated*
  joints, with the desired angles of the stage's phase row of the tailored controller
  (Tables 4.2–4.4); geometric ones (trunk vertical, point at the target, two-link reach)
  are recomputed from the state at the measuring time. The passive holding joint is left
  out: it has no desired angle (the tables list only driven links, §4.3: "the output of
  the control of J_h is zero"), and its angle *is* the swing, which the objective must
  not pull back.
* collision ``D(t)`` (m): palm-to-target distance, the collision sensor ``C_la``.
* grasp margin (optional, ``[search] grasp_margin = f``): ``w_M max(0, D - f R)`` on every
  stage with a distance weight, so a search is paid for bringing the palm within ``f`` of
  the grasp radius ``R`` and not just inside it (``_problem``).

One sign convention. The thesis mixes "greater is better" objectives
``M = K_e E - K_g G`` (eqs 5.2, 5.3, 5.5, 5.6) and "lower is better" ones
``M = K_d D + K_g G`` (eqs 5.4, 5.7–5.11). Every stage here is a cost to minimise::

    cost = -w_E E + w_G G + w_D D,     w_E, w_G, w_D >= 0 (config)

* 5.2 (3-link PHC SFD)  M = P_E E_K - P_A G  ->  cost = -w_E K + w_G G = -M
* 5.3 (3-link PHC SFU)  M = P_P E_P - P_A G  ->  cost = -w_E P + w_G G = -M
* 5.4 (3-link PHC GRP)  M = P_C C_la - P_A G, "lower is better" -> cost = w_D D + w_G G.
  The printed minus before ``P_A G`` would reward a bad posture in a quantity to be
  minimised; the text says the term *penalises* the posture error, so it enters with +.
* 5.5 / 5.6 (9-link PHC SFD / SFU)  M = E K_e - G K_g  ->  cost = -w_E E + w_G G = -M
  (E = K in SFD, E = P in SFU)
* 5.7 (9-link PHC GRP), 5.8 (FHC), 5.9–5.11 (PFHC SFD/SFU/GRP)
  M = D K_d + G K_g  ->  cost = w_D D + w_G G = M

When the terms are measured (see ``_problem`` for the phases and columns). A stage is
measured at the end of its phase: E, and G for SFD/SFU stages, at the phase end sample.
D is the closest approach over the GRP window ``[SFU end, T]``: the thesis's runs end at
the grasp, so its "end of the control interval" is the moment the palm comes closest to
the bar; without a grasp that moment is the minimum over time. GRP and FHC stages take G
at that same moment (the grasping posture). PFHC SFD/SFU stages take G at their own phase
end and D, the final closest approach, from a rollout to T.

Exact and smooth. :func:`stage_cost` is the exact objective (what gets reported): the
minimum over the samples (no sub-step refinement) and ``|x|``. :func:`surrogate_cost` is
smooth for gradients: the minimum becomes a soft-argmin average over the window,
``D_s = sum_i w_i d_i`` with ``w = softmax(-d / temperature)`` (temperature in m), G at
the closest approach becomes ``sum_i w_i G_i``, and ``|x|`` becomes
``sqrt(x^2 + eps^2) - eps``. Both tend to the exact values as temperature, eps -> 0
(``D_s >= D``, error O(temperature)). The reach-target desired angles are evaluated so
that their gradient stays finite when the target is out of the arm's reach (the clipped
inverse kinematics has an infinite derivative there).

A rollout whose state becomes non-finite, or any joint speed exceeds
:data:`BLOWUP_SPEED` (rad/s), before the end of the control interval costs ``+inf``; so
does one the integrator did not resolve: a work–energy residual ``max |E(t) - E(0) -
W(t)|`` over those samples above :data:`RESIDUAL_BOUND` of their peak kinetic energy,
a tenth of the reports' tolerance (``experiments._accuracy.ENERGY_TOLERANCE``): an
optimiser drives its result to the edge of whatever it is allowed, and results at the
reports' own bound were not converged in their closest approach (``scripts/convergence.py``
measures that). A search otherwise finds motions
whose cost the step's error makes (a whip that gains energy from the integrator), which
are artefacts of ``dt``, not swings. Every stage rolls out to the end of the interval
(``Stage.i_stop``), also SFD and SFU whose terms are measured earlier: a stage that
checked only up to its own phase end accepted motions whose continuation no later stage
could resolve (PHC's SFD maximising kinetic energy with a whip).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..backend import release_memory, shard_batch
from ..control import desired_angles, open_loop
from ..dynamics import energy, link_frames, palm
from ..sim import RK4, Control, Trajectory, held_rk4_step, simulate, vector_field
from ._problem import SearchProblem, Stage

BLOWUP_SPEED = 1.0e3  # rad/s; far above any swing (tens of rad/s), well before overflow
RESIDUAL_BOUND = 1e-4  # work-energy residual / peak E_k beyond which a rollout is refused
_KE_FLOOR = 1e-9  # J: the residual bound of a rollout that barely moves


def unresolved(resid_max, ke_max) -> Array:
    """() bool: the rollout's work-energy residual (J, the max over its samples) is above
    :data:`RESIDUAL_BOUND` of its peak kinetic energy (J) (module docstring)."""
    return ~(resid_max <= RESIDUAL_BOUND * jnp.maximum(ke_max, _KE_FLOOR))


def residual_upto(model, q, qd, work, upto) -> tuple[Array, Array]:
    """``(max |E - E(0) - W|, max E_k)`` (J) over the samples where ``upto`` (T,) holds;
    ``q``, ``qd`` (T, n), ``work`` (T,). Non-finite samples give nan (refused)."""
    ke, pe = jax.vmap(lambda a, b: energy(model, a, b))(q, qd)
    e = ke + pe
    r = jnp.abs(e - e[0] - work)
    return (jnp.max(jnp.where(upto, r, 0.0)), jnp.max(jnp.where(upto, ke, 0.0)))


# ---------------------------------------------------------------- terms

def energy_term(problem: SearchProblem, stage: Stage, q: Array, qd: Array) -> Array:
    """() J, the stage's energy: kinetic, or potential ``M g y_COM`` (world y = 0)."""
    ke, pe = energy(problem.model, q, qd)
    return ke if stage.energy_kind == "kinetic" else pe


def palm_distance(problem: SearchProblem, q: Array) -> Array:
    """() m, collision term D: palm to target bar."""
    return jnp.linalg.norm(palm(problem.model, q) - problem.scene.target_bar)


def _row_only(p, row: int, rules_row: tuple[str, ...] | None = None, angle=None):
    """Tailored params whose rows other than ``row`` are fixed angles (not computed)."""
    n = len(p.rules[row])
    rules = tuple((rules_row or p.rules[row]) if r == row else ("fixed",) * n
                  for r in range(len(p.rules)))
    return dataclasses.replace(p, rules=rules, angle=p.angle if angle is None else angle)


def _nearest_turn(target: Array, current: Array) -> Array:
    return current + jnp.remainder(target - current + jnp.pi, 2 * jnp.pi) - jnp.pi


def desired_row(problem: SearchProblem, row: int, q: Array) -> Array:
    """(n,) rad, desired angles of tailored row ``row`` at state ``q`` (exact)."""
    p = _row_only(problem.gesture_params, row)
    return desired_angles(problem.model, p, q)[row]


def _desired_row_safe(problem: SearchProblem, row: int, q: Array) -> Array:
    """:func:`desired_row` with a finite gradient where ``reach_target`` is out of reach.

    Out of reach the inverse kinematics straightens the arm at the target (the upper
    link points at it, the elbow is straight); that branch is evaluated without the
    clipped ``arccos``, and the in-reach branch gets a stand-in target in reach.
    """
    model, p = problem.model, problem.gesture_params
    rules = p.rules[row]
    if "reach_target" not in rules:
        return desired_row(problem, row, q)
    g = model.grasp_link
    u = model.parents[g]
    if u < 0:
        return desired_row(problem, row, q)
    base = link_frames(model, q)["proximal"][u]
    l1, l2 = model.length[u], model.length[g]
    to_target = p.target - base
    r = jnp.linalg.norm(to_target)
    out = r >= l1 + l2
    stand_in = jax.lax.stop_gradient(base + to_target * (0.5 * (l1 + l2) / r))
    p_in = dataclasses.replace(_row_only(p, row), target=jnp.where(out, stand_in, p.target))
    inside = desired_angles(model, p_in, q)[row]
    rules_out = tuple("point_at_target" if j == u else "fixed" if j == g else rl
                      for j, rl in enumerate(rules))
    p_out = _row_only(p, row, rules_out, p.angle.at[row, g].set(0.0))
    straight = desired_angles(model, p_out, q)[row]
    straight = straight.at[g].set(_nearest_turn(jnp.zeros((), q.dtype), q[g]))
    return jnp.where(out, straight, inside)


def gesture(problem: SearchProblem, row: int, q: Array, eps: float | None = None) -> Array:
    """() rad, G of eq. 5.1 over the actuated joints for tailored row ``row``.

    ``eps`` given: the smooth version ``sum sqrt(e^2 + eps^2) - eps`` (gradient-safe
    desired angles)."""
    act = jnp.asarray(problem.joints)
    if eps is None:
        err = (desired_row(problem, row, q) - q)[act]
        return jnp.sum(jnp.abs(err))
    err = (_desired_row_safe(problem, row, q) - q)[act]
    return jnp.sum(jnp.sqrt(err * err + eps * eps) - eps)


def margin_term(problem: SearchProblem, D, smooth: bool = False) -> Array:
    """() m, the grasp-margin shortfall ``max(0, D - f R)`` (``_problem``: grasp margin);
    ``smooth``: ``tau softplus((D - f R) / tau)``, tau the surrogate temperature."""
    excess = D - problem.margin_radius
    if smooth:
        return problem.temperature * jax.nn.softplus(excess / problem.temperature)
    return jnp.maximum(excess, 0.0)


def _combine(problem: SearchProblem, stage: Stage, E, G, D, smooth: bool = False) -> Array:
    cost = jnp.zeros((), problem.model.mass.dtype)
    if problem.grasp_margin and stage.w_distance and problem.margin_weight:
        cost = cost + problem.margin_weight * margin_term(problem, D, smooth)
    if stage.w_energy:
        cost = cost - stage.w_energy * E
    if stage.w_gesture:
        cost = cost + stage.w_gesture * G
    if stage.w_distance:
        cost = cost + stage.w_distance * D
    return cost


def _exact_from(problem: SearchProblem, stage: Stage, q_end, qd_end, d_min, q_closest, bad
                ) -> Array:
    """The exact cost from the measured quantities (shared by every evaluator)."""
    E = energy_term(problem, stage, q_end, qd_end)
    q_g = q_closest if stage.gesture_at == "closest_approach" else q_end
    G = gesture(problem, stage.gesture_row, q_g)
    cost = _combine(problem, stage, E, G, d_min)
    return jnp.where(bad | ~jnp.isfinite(cost), jnp.inf, cost)


def _check_traj(problem: SearchProblem, stage: Stage, traj: Trajectory) -> None:
    if traj.q.shape[-2] < stage.i_stop + 1:
        raise ValueError(f"traj: expected at least {stage.i_stop + 1} samples (stage "
                         f"{stage.name} needs t = {stage.i_stop * problem.dt:.4f} s), got "
                         f"{traj.q.shape[-2]}")


def _bad_until(problem: SearchProblem, stage: Stage, traj: Trajectory) -> Array:
    n = stage.i_stop + 1
    q, qd = traj.q[:n], traj.qd[:n]
    finite = jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(qd))
    fast = jnp.any(jnp.abs(qd) > BLOWUP_SPEED)
    failed = traj.failed_at <= (stage.i_stop + 0.5) * problem.dt
    r, ke = residual_upto(problem.model, q, qd, traj.work[:n], jnp.ones(n, bool))
    return failed | fast | ~finite | jax.lax.stop_gradient(unresolved(r, ke))


def _window(stage: Stage) -> slice:
    return slice(stage.window[0], stage.window[1] + 1)


def stage_terms(problem: SearchProblem, stage: Stage, traj: Trajectory) -> dict[str, Array]:
    """The exact terms of ``stage`` on ``traj`` for reporting: ``energy_J``, ``gesture_rad``,
    ``distance_m`` (closest approach over the GRP window), their times (s), ``cost``."""
    _check_traj(problem, stage, traj)
    w = _window(stage)
    d = jax.vmap(lambda q: palm_distance(problem, q))(traj.q[w])
    j = jnp.argmin(d)
    i_d = stage.window[0] + j
    q_end, qd_end = traj.q[stage.i_end], traj.qd[stage.i_end]
    i_g = i_d if stage.gesture_at == "closest_approach" else stage.i_end
    bad = _bad_until(problem, stage, traj)
    return {"energy_J": energy_term(problem, stage, q_end, qd_end),
            "energy_time_s": traj.t[stage.i_end],
            "gesture_rad": gesture(problem, stage.gesture_row, traj.q[i_g]),
            "gesture_time_s": traj.t[i_g],
            "distance_m": d[j], "distance_time_s": traj.t[i_d],
            "cost": _exact_from(problem, stage, q_end, qd_end, d[j], traj.q[i_d], bad)}


def stage_cost(problem: SearchProblem, stage: Stage, traj: Trajectory) -> Array:
    """() the exact cost of ``stage`` on ``traj`` (module docstring); ``inf`` if the
    rollout blew up before the stage's last sample. ``traj`` must start at t = 0 on the
    problem's grid and reach ``stage.i_stop``."""
    _check_traj(problem, stage, traj)
    q_end, qd_end = traj.q[stage.i_end], traj.qd[stage.i_end]
    if stage.needs_distance:
        w = _window(stage)
        d = jax.vmap(lambda q: palm_distance(problem, q))(traj.q[w])
        j = jnp.argmin(d)
        d_min, q_closest = d[j], traj.q[w][j]
    else:
        d_min, q_closest = jnp.zeros((), q_end.dtype), q_end
    return _exact_from(problem, stage, q_end, qd_end, d_min, q_closest,
                       _bad_until(problem, stage, traj))


# ---------------------------------------------------------------- rollouts

def rollout_control(problem: SearchProblem, points) -> Control:
    """What :func:`rollout` simulates ``points`` with (to locate its events)."""
    return Control(open_loop, problem.control_points(points), problem.hold, problem.limits)


def rollout(problem: SearchProblem, points, n_steps: int | None = None, *,
            remat: bool = False) -> Trajectory:
    """Play ``points`` (J, n) N m open loop from the problem's start over ``[0, T]``
    (or ``n_steps`` steps): the trajectory for reporting. ``remat``: rematerialise the
    steps under a gradient (``simulate``), as every objective differentiated here does."""
    return simulate(problem.model, problem.q0, problem.qd0, solver=RK4(problem.dt),
                    n_steps=problem.n_steps if n_steps is None else n_steps,
                    controller=open_loop, params=problem.control_points(points),
                    hold=problem.hold, remat=remat, limits=problem.limits)


def surrogate_cost(problem: SearchProblem, stage: Stage, points) -> Array:
    """() smooth cost of ``points`` (J, n) for gradients (module docstring).

    Pure and jit-able (``problem`` and ``stage`` may be static arguments, or closed
    over); differentiable w.r.t. ``points`` through a full scan rollout to the stage's
    last sample. ``inf`` where the rollout blew up; the gradient there is NaN, not zero
    (the blown-up rollout's NaNs reach it through the ``where``; measured on 1 of 1024
    random 9-link FHC candidates: all 96 entries NaN).
    """
    traj = rollout(problem, points, stage.i_stop, remat=True)
    q_end, qd_end = traj.q[stage.i_end], traj.qd[stage.i_end]
    E = energy_term(problem, stage, q_end, qd_end)
    row, eps = stage.gesture_row, problem.gesture_eps
    D = jnp.zeros((), q_end.dtype)
    if stage.needs_distance:
        qs = traj.q[_window(stage)]
        d = jax.vmap(lambda q: palm_distance(problem, q))(qs)
        w = jax.nn.softmax(-(d - jax.lax.stop_gradient(jnp.min(d))) / problem.temperature)
        D = w @ d
    if stage.gesture_at == "closest_approach":
        G = w @ jax.vmap(lambda q: gesture(problem, row, q, eps))(qs)
    else:
        G = gesture(problem, row, q_end, eps)
    cost = _combine(problem, stage, E, G, D, smooth=True)
    bad = _bad_until(problem, stage, traj)
    return jnp.where(bad | ~jnp.isfinite(cost), jnp.inf, cost)


# ---------------------------------------------------------------- evaluators

Evaluator = Callable[[np.ndarray, int], np.ndarray]


def _as_candidates(problem: SearchProblem, candidates, column) -> tuple[np.ndarray, int]:
    c = np.asarray(candidates, dtype=float)
    J, n = problem.shape
    if c.ndim != 3 or c.shape[1:] != (J, n):
        raise ValueError(f"candidates: expected shape (B, {J}, {n}) (B sets of points, one "
                         f"row per joint {problem.joint_names}), got {c.shape}")
    if not 0 <= int(column) < n:
        raise ValueError(f"column: expected a control-point index in [0, {n}), got {column}")
    return c, int(column)


def make_evaluator(problem: SearchProblem, stage: Stage, *, fast: bool = True) -> Evaluator:
    """``evaluate(candidates (B, J, n), column) -> (B,)`` exact costs of ``stage``.

    All candidates must differ from each other only in control-point column ``column``
    (the greedy protocol: one point adjusted by several steps). Non-finite or blown-up
    rollouts cost ``+inf``. The batch is vmapped under one jit, compiled once per batch
    size B (keep B constant in a search), and split over the devices
    (``backend.shard_batch``).

    ``fast=False`` rolls every candidate out from t = 0 and applies :func:`stage_cost`.
    ``fast=True`` uses that the column's B-spline basis is zero before its first knot:
    the rollout up to the step before that knot is the same for every candidate and is
    taken from a cached base rollout (keyed on the points before the column; recomputed
    when they change). Each candidate then integrates only from there to the stage's last
    sample in a ``fori_loop`` with a traced start (one compilation for every column),
    keeping the measurements (state at the phase end, running closest approach and the
    state there, blow-up flag) in the loop carry instead of a trajectory. (A fixed-length
    ``scan`` over every step with ``lax.cond`` skipping those before the start was measured
    10-50 % slower on CPU.) Both agree to rounding (tests/test_objectives.py); the gain is
    the skipped prefix, none for the first ``degree + 1`` columns, whose support starts at
    t = 0.
    """
    if stage.i_stop > problem.n_steps:
        raise ValueError(f"stage: {stage.name} needs {stage.i_stop} steps, the problem has "
                         f"{problem.n_steps}")
    release_memory()  # the previous stage's compilation garbage, before this one compiles
    if not fast:
        plain = shard_batch(jax.vmap(lambda p: stage_cost(problem, stage,
                                                          rollout(problem, p, stage.i_stop))))

        def evaluate_plain(candidates, column: int) -> np.ndarray:
            c, _ = _as_candidates(problem, candidates, column)
            return np.asarray(plain(jnp.asarray(c, problem.model.mass.dtype)))
        return evaluate_plain

    base_fn = jax.jit(lambda p: rollout(problem, p, stage.i_stop))
    batch_fn = shard_batch(_fast_costs(problem, stage), (None, None, None, None, None, 0))
    cache: dict = {}

    def evaluate(candidates, column: int) -> np.ndarray:
        c, col = _as_candidates(problem, candidates, column)
        s = min(problem.support_start_step(col), stage.i_stop)
        ref = c[0].copy()
        ref[:, col] = 0.0  # the prefix does not depend on the column (and 0 * nan is nan)
        hit = cache.get("points")
        if hit is None or not np.array_equal(hit[:, :col], ref[:, :col]):
            tr = base_fn(jnp.asarray(ref, problem.model.mass.dtype))
            cache.update(points=ref.copy(), q=tr.q, qd=tr.qd, failed_at=tr.failed_at,
                         work=tr.work)
        out = batch_fn(cache["q"], cache["qd"], cache["failed_at"], cache["work"],
                       jnp.asarray(s, jnp.int32), jnp.asarray(c, problem.model.mass.dtype))
        return np.asarray(out)
    return evaluate


def measured_step(problem: SearchProblem, f, dt, i_end, window, need_d: bool = True):
    """The ``fori_loop`` body of an exact-cost rollout: one RK4 step of ``f`` (the step
    holding the release split there, as ``simulate`` steps) on the carry
    ``(q, qd, q_end, qd_end, d_min, q_closest, bad, (w, e0, resid_max, ke_max))``, keeping
    the state at step ``i_end``, the closest approach (and its pose) within the steps
    ``window = (i0, i1)`` when ``need_d``, whether the rollout blew up, and the work done,
    the start's energy and the running maxima of the work-energy residual and the kinetic
    energy (for :func:`measured_bad`). ``i_end``/``window`` may be traced."""
    hold, dtype = problem.hold, jnp.asarray(dt).dtype
    model = problem.model

    def body(k, carry):
        q, qd, q_e, qd_e, dmin, qbest, bad, (w, e0, rmax, kmax) = carry
        t = k.astype(dtype) * dt
        dq, dv, dw, _ = held_rk4_step(f, t, q, qd, dt, None if hold is None else hold.release)
        q1, qd1, w1 = q + dq, qd + dv, w + dw
        ke1, pe1 = energy(model, q1, qd1)
        rmax = jnp.maximum(rmax, jnp.abs(ke1 + pe1 - e0 - w1))
        kmax = jnp.maximum(kmax, ke1)
        i = k + 1
        at_end = i == i_end
        q_e = jnp.where(at_end, q1, q_e)
        qd_e = jnp.where(at_end, qd1, qd_e)
        if need_d:
            d = palm_distance(problem, q1)
            better = (i >= window[0]) & (i <= window[1]) & (d < dmin)
            dmin = jnp.where(better, d, dmin)
            qbest = jnp.where(better, q1, qbest)
        blown = ~(jnp.all(jnp.isfinite(q1)) & jnp.all(jnp.isfinite(qd1))) | jnp.any(
            jnp.abs(qd1) > BLOWUP_SPEED)
        return q1, qd1, q_e, qd_e, dmin, qbest, bad | blown, (w1, e0, rmax, kmax)
    return body


def measured_prefix_accuracy(model, base_q, base_qd, base_work, s):
    """The accuracy part of a :func:`measured_step` carry on the base samples 0..``s``:
    ``(w_s, e0, resid_max, ke_max)``."""
    idx = jnp.arange(base_q.shape[0])
    r, kmax = residual_upto(model, base_q, base_qd, base_work, idx <= s)
    ke0, pe0 = energy(model, base_q[0], base_qd[0])
    return base_work[s], ke0 + pe0, r, kmax


def measured_bad(carry) -> Array:
    """() bool: a finished :func:`measured_step` carry blew up or was not resolved."""
    bad, (_, _, rmax, kmax) = carry[6], carry[7]
    return bad | unresolved(rmax, kmax)


def _fast_costs(problem: SearchProblem, stage: Stage):
    """The batched fast evaluation ``(base q, base qd, base failed_at, s, candidates) -> (B,)``
    (see :func:`make_evaluator`)."""
    model, hold, i_stop = problem.model, problem.hold, stage.i_stop
    i_end, (i0, i1) = stage.i_end, stage.window
    need_d = stage.needs_distance

    def costs(base_q, base_qd, base_failed_at, base_work, s, candidates):
        dtype = base_q.dtype
        dt = jnp.asarray(problem.dt, dtype)
        idx = jnp.arange(base_q.shape[0])
        before = idx <= s
        # measurements on the shared prefix (samples 0..s, identical for every candidate)
        bad0 = (base_failed_at <= (s + 0.5) * dt) | jnp.any(
            before[:, None] & (jnp.abs(base_qd) > BLOWUP_SPEED))
        if need_d:
            d0 = jax.vmap(lambda q: palm_distance(problem, q))(base_q)
            d0 = jnp.where(before & (idx >= i0) & (idx <= i1), d0, jnp.inf)
            j0 = jnp.argmin(d0)
            dmin0, qbest0 = d0[j0], base_q[j0]
        else:
            dmin0, qbest0 = jnp.asarray(jnp.inf, dtype), base_q[0]
        init = (base_q[s], base_qd[s], base_q[i_end], base_qd[i_end], dmin0, qbest0, bad0,
                measured_prefix_accuracy(model, base_q, base_qd, base_work, s))

        def one(points):
            f = vector_field(model, open_loop, problem.control_points(points), hold,
                              problem.limits)

            body = measured_step(problem, f, dt, i_end, (i0, i1), need_d)

            out = jax.lax.fori_loop(s, i_stop, body, init)
            _, _, q_e, qd_e, dmin, qbest, _, _ = out
            bad = measured_bad(out)
            if not need_d:
                dmin = jnp.zeros((), dtype)
            return _exact_from(problem, stage, q_e, qd_e, dmin, qbest, bad)

        return jax.vmap(one)(candidates)
    return costs


__all__ = ["BLOWUP_SPEED", "desired_row", "energy_term", "gesture", "make_evaluator",
           "margin_term",
           "palm_distance", "rollout", "stage_cost", "stage_terms", "surrogate_cost"]

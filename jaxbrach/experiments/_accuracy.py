"""How accurate a run's integration is: one measure for every command, and a half-step check.

**Work–energy residual.** Eq. 3.1 conserves ``E = E_K + E_P`` up to the work ``W`` done by
the joint torques and the holding-bar force, which the integrator accumulates alongside
the state (``Trajectory.work``). The residual

    r = max_t |E(t) − E(0) − W(t)| / max_t E_K(t)

over the samples a run reports (from the start up to the grasp, or the whole run if
there is none) is the integration error relative to the swing's peak kinetic energy. It
falls as dt⁴ with RK4 (``tests/test_integration.py``); it is an exact zero of the ODE, so
it measures the integrator, not the physics. A run whose residual exceeds
:data:`ENERGY_TOLERANCE` gets a warning in its printed and written summary: its step is
too coarse for the speeds it reached (rerun with a smaller ``dt_s``, or check it with
``simulate(..., solver=Adaptive(rtol))``).

:data:`ENERGY_TOLERANCE` = 1e-3 (0.1 % of the peak kinetic energy): an error that moves
the reported energies by less than their printed precision. Measured: the calibrated
free swings stay far below it (9-link 1.1e-5, 3-link 1.5e-8, both at 5 ms), as does the
3-link tailored run (7.9e-5 at 2.5 ms; its grasp at dt/2 moves by 1.25 ms); a 9-link free
swing from a random pose whose legs whip past 100 rad/s exceeds it at the default step
(up to ~1e-1: it loses a tenth of its peak kinetic energy); so does the shipped 9-link
tailored run (1.2e-2 at 2.5 ms: its state-dependent phase switches make the torque
discontinuous within RK4 steps), whose grasp moves from 1.075 s to 0.869 s at dt/2.

**Half-step check.** :func:`half_step_check` compares a run's reported figures (grasp,
closest approach, peak E_K, highest COM after the lowest point) with the same controls
simulated again at half the step: a result that survives it is not an artefact of ``dt``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import energy
from ..model import Model
from ..sim import Trajectory

ENERGY_TOLERANCE = 1e-3  # work-energy residual / peak kinetic energy (module docstring)


@jax.jit
def _residual_series(model: Model, traj: Trajectory):
    ke, pe = jax.vmap(lambda q, qd: energy(model, q, qd))(traj.q, traj.qd)
    e = ke + pe
    return ke, jnp.abs(e - e[0] - traj.work)


def work_energy_residual(model: Model, traj: Trajectory, t_end: float | None = None) -> dict:
    """The run's integration error (module docstring) over ``t <= t_end`` (s; default the
    whole run): ``{"work_energy_residual_J", "relative_to_peak_kinetic",
    "tolerance", "within_tolerance"}`` (plain Python numbers, JSON-ready)."""
    ke, r = (np.asarray(x, float) for x in _residual_series(model, traj))
    t = np.asarray(traj.t)
    keep = np.isfinite(r) & np.isfinite(ke)
    if t_end is not None and math.isfinite(t_end):
        keep &= t <= t_end + 1e-12
    if not keep.any():
        return {"work_energy_residual_J": None, "relative_to_peak_kinetic": None,
                "tolerance": ENERGY_TOLERANCE, "within_tolerance": False}
    res, peak = float(r[keep].max()), float(ke[keep].max())
    rel = res / peak if peak > 0 else (0.0 if res == 0 else math.inf)
    return {"work_energy_residual_J": res, "relative_to_peak_kinetic": rel,
            "tolerance": ENERGY_TOLERANCE, "within_tolerance": bool(rel <= ENERGY_TOLERANCE)}


def accuracy_warning(acc: dict, what: str = "this run") -> str | None:
    """A one-line warning when ``acc`` (:func:`work_energy_residual`) exceeds the
    tolerance, else None."""
    rel = acc.get("relative_to_peak_kinetic")
    if acc.get("within_tolerance"):
        return None
    shown = "non-finite" if rel is None else f"{rel:.2e}"
    return (f"WARNING: {what}: work-energy residual {shown} of the peak kinetic energy "
            f"exceeds the tolerance {acc['tolerance']:.0e}; the step is too coarse for its "
            "speeds (use a smaller dt_s, or check with simulate(..., solver=Adaptive(rtol)))")


def accuracy_line(acc: dict) -> str:
    """``integration error 3.1e-06 of peak E_K (tolerance 1e-03)`` for printed summaries."""
    rel = acc.get("relative_to_peak_kinetic")
    shown = "non-finite" if rel is None else f"{rel:.2e}"
    return f"integration error {shown} of peak E_K (tolerance {acc['tolerance']:.0e})"


FIGURES = ("closest_approach_m", "peak_kinetic_J", "com_upswing_max_m")


def half_step_check(features: dict, half: dict) -> dict:
    """Compare a run's features with the same run at half the step (both dicts of
    :func:`~jaxbrach.experiments._metrics.swing_features` values as plain numbers):
    ``{"grasp_kept", "closest_approach_change_m", "peak_kinetic_change_J",
    "com_upswing_max_change_m", "grasp_time_change_s", "half_step": {...}}`` (the grasp
    time's change is None unless both grasp)."""
    out: dict = {"grasp_kept": bool(features["grasped"]) == bool(half["grasped"])}
    for k, name in (("closest_approach_m", "closest_approach_change_m"),
                    ("peak_kinetic_J", "peak_kinetic_change_J"),
                    ("com_upswing_max_m", "com_upswing_max_change_m")):
        a, b = features.get(k), half.get(k)
        out[name] = (abs(float(a) - float(b)) if a is not None and b is not None else None)
    t_a, t_b = features.get("grasp_time_s"), half.get("grasp_time_s")
    both = bool(features["grasped"]) and bool(half["grasped"]) and None not in (t_a, t_b)
    out["grasp_time_change_s"] = abs(float(t_a) - float(t_b)) if both else None
    out["half_step"] = {k: half.get(k) for k in FIGURES + ("grasped", "grasp_time_s")}
    return out


def half_step_cell(check: dict | None) -> str:
    """A table cell: ``grasp kept; Δ 2.1e-05 m, 0.0031 J, 1.2e-04 m, 3e-06 s`` — whether
    the grasp (or the miss) survives dt/2, and how far the closest approach, the peak E_K,
    the highest COM after the lowest point and the grasp time move (``**grasp lost**`` /
    ``**grasp gained**`` when it flips)."""
    if not check:
        return "-"
    was = check["half_step"].get("grasped")
    kept = ("grasp kept" if was else "miss kept") if check["grasp_kept"] else (
        "**grasp gained**" if was else "**grasp lost**")
    parts = [f"{v:.2g} {unit}" for v, unit in (
        (check.get("closest_approach_change_m"), "m"), (check.get("peak_kinetic_change_J"), "J"),
        (check.get("com_upswing_max_change_m"), "m"), (check.get("grasp_time_change_s"), "s"))
        if v is not None]
    return f"{kept}; Δ {', '.join(parts)}" if parts else kept


def summary_lines(summary: dict) -> list[str]:
    """The printed lines of a run's ``integration``, ``half_step_check`` and
    ``warnings`` (as ``write_run`` puts them in ``summary.json``), indented two spaces."""
    out = []
    acc = summary.get("integration")
    if acc:
        out.append(f"  {accuracy_line(acc)}, {acc.get('solver', 'rk4')} dt "
                   f"{acc.get('dt_s')} s")
        st = acc.get("stability")
        if st:
            out.append(f"  RK4 stability: |R(λ dt)| up to {st['max_amplification_damped']:.6g} "
                       f"on the damped modes, Re(λ) dt down to {st['min_real_lambda_dt']:.3g} "
                       f"({'inside' if st['stable'] else 'OUTSIDE'} the region)")
    chk = summary.get("half_step_check")
    if chk:
        out.append(f"  at dt/2 ({chk['dt_s']} s): {half_step_cell(chk)} (closest "
                   "approach, peak E_K, highest COM after the lowest point, grasp time)")
    out += [f"  {w}" for w in summary.get("warnings", [])]
    return out


def half_step_rollout(problem, points) -> Trajectory:
    """A search problem's open-loop rollout of ``points`` (J, n) N m over the same
    ``[0, T]`` at half the problem's step (``search._objectives.rollout`` at dt / 2)."""
    from ..control import open_loop
    from ..sim import RK4, simulate

    return simulate(problem.model, problem.q0, problem.qd0, solver=RK4(problem.dt / 2),
                    n_steps=2 * problem.n_steps, chunks=2, controller=open_loop,
                    params=problem.control_points(points), hold=problem.hold,
                    limits=problem.limits)


def table_cells(rec: dict) -> list[str]:
    """The two table cells of a result record holding ``integration`` and
    ``half_step_check`` (as ``write_run`` makes them): the integration error relative to
    peak E_K (``**...**`` beyond the tolerance) and the half-step verdict."""
    acc = rec.get("integration")
    if not acc:
        return ["-", half_step_cell(rec.get("half_step_check"))]
    rel = acc.get("relative_to_peak_kinetic")
    cell = "non-finite" if rel is None else f"{rel:.1e}"
    if not acc.get("within_tolerance"):
        cell = f"**{cell}**"
    return [cell, half_step_cell(rec.get("half_step_check"))]


TABLE_HEAD = ["integration error (of peak E_k)",
              "dt/2: grasp; Δ closest, peak E_k, highest COM after the lowest point, "
              "grasp time"]
TABLE_NOTE = ("Integration error: the work-energy residual max_t |E(t) - E(0) - W(t)| up "
              f"to the grasp over the peak kinetic energy, in bold beyond {ENERGY_TOLERANCE:g} "
              "(jaxbrach.experiments._accuracy); dt/2: the same controls simulated again at "
              "half the step — whether the grasp (or the miss) is kept, and how far (Δ, "
              "absolute) the closest approach, the peak kinetic energy, the highest COM "
              "after the lowest point and the grasp time move.")


def run_accuracy(problem, points, traj: Trajectory) -> dict:
    """``{"integration", "half_step_check"}`` of a search problem's rollout ``traj`` of
    ``points`` (J, n): the residual up to the grasp and the half-step check (it simulates
    the points again at dt / 2)."""
    from ..control import open_loop
    from ..sim import Control
    from ._free_swing import located_features

    ctl = Control(open_loop, problem.control_points(points), problem.hold, problem.limits)

    def feats(tr):
        f, _ = located_features(problem.model, problem.scene, tr, 0.0, ctl)
        return {k: (v if k == "events" else bool(v) if k == "grasped" else float(v))
                for k, v in f.items()}

    f = feats(traj)
    t_g = f["grasp_time_s"] if f["grasped"] else None
    return {"integration": {"solver": "rk4", "dt_s": float(problem.dt),
                            **work_energy_residual(problem.model, traj, t_g)},
            "half_step_check": {"dt_s": float(problem.dt) / 2, **half_step_check(
                f, feats(half_step_rollout(problem, points)))}}


def worst_of(records: list[dict], label: str = "swing") -> dict:
    """Several runs' residuals (:func:`work_energy_residual`, e.g. a traverse's swings,
    numbered from 1) in one record: the worst relative residual and which run it was."""
    rels = [r.get("relative_to_peak_kinetic") for r in records]
    finite = [(v, k) for k, v in enumerate(rels, 1) if v is not None]
    worst, at = max(finite) if finite else (None, None)
    return {"relative_to_peak_kinetic": worst, f"worst_{label}": at,
            "tolerance": ENERGY_TOLERANCE,
            "within_tolerance": bool(records) and all(r.get("within_tolerance")
                                                      for r in records),
            f"per_{label}": rels}

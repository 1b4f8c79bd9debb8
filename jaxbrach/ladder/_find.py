"""``find_gait``: a periodic gait near a caught swing, and what is measured of it.

The solve is :func:`._gait.solve_gait` (Levenberg-Marquardt on the multiple-shooting
residual). Of a converged gait (every residual part below :data:`._gait.TOLERANCE`) the
swing is then played on its own RK4 grid from its fixed point and linearised along it
(:func:`._tracking.swing_reference`): the open-loop return map's multipliers come from
those step maps by the chain rule and its open-loop run from the same swing
(:func:`._tracking.open_loop_gait`), and the half-step check plays the swing in one shot at
half the step (:func:`._gait.half_step_check`). The reference is kept with the result, so
feedback designed around the gait reuses it.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .._progress import meter
from ..backend import drop_compiled_programs, release_memory
from ._gait import (
    GAIT_DT_S,
    TOLERANCE,
    GaitProblem,
    gait_from_swing,
    half_step_check,
    is_converged,
    solve_gait,
    state_residual,
)
from ._tracking import Reference, open_loop_gait, swing_reference


@dataclass
class GaitResult:
    """A gait solve. Multipliers, open loop, the half-step check and the swing's
    :class:`._tracking.Reference` only of a converged one (``converged``: every residual
    part below :data:`TOLERANCE`); otherwise empty."""

    z: np.ndarray
    problem: GaitProblem
    residual_start: dict
    residual: dict
    steps: int
    wall_time_s: float
    multipliers: np.ndarray
    open_loop: list[dict]
    history: list[float]
    n_swings: int = 20        # open-loop swings asked for (the run stops at the first miss)
    converged: bool = False
    half_step: dict | None = None
    reference: Reference | None = None

    @property
    def stable(self) -> bool:
        return self.converged and bool(np.all(np.abs(self.multipliers) < 1.0))

    def unpacked(self):
        return self.problem.unpack(jnp.asarray(self.z))


def find_gait(cfg, res, *, max_steps: int = 200, n_swings: int = 20, progress=None,
              n_points: int | None = None, segment_s: float = 0.1,
              dt: float | None = None, drop_programs: bool = False) -> GaitResult:
    """Find a periodic gait near the caught swing ``res`` of a traverse of ``cfg``
    (:func:`._gait.gait_from_swing`; ``dt`` s its RK4 step, default :data:`GAIT_DT_S`)
    and, if found, measure it (module docstring). ``drop_programs``: drop every compiled
    program of the process after the solve (``backend.drop_compiled_programs``), for a
    process that runs one gait and wants its peak memory low."""
    progress = meter(progress)
    t0 = time.perf_counter()
    gp, z0 = gait_from_swing(cfg, res, n_points=n_points, segment_s=segment_s,
                             dt=dt or GAIT_DT_S)
    r0 = state_residual(z0, gp)
    z, steps, hist = solve_gait(gp, z0, max_steps=max_steps, progress=progress)
    r1 = state_residual(jnp.asarray(z), gp)
    ok = is_converged(r1)
    lam, ol, half, ref = np.zeros(0, complex), [], None, None
    if ok and drop_programs:
        # the solver's programs are not used again: dropped before the measurements
        # compile, the run's peak is one phase's and not the sum of the phases
        drop_compiled_programs()
    if ok:
        # the half-step check compiles and runs beside the rest (its own programs)
        with ThreadPoolExecutor(1) as pool:
            checked = pool.submit(half_step_check, gp, z)
            progress.phase("gait: the swing's step maps (jacfwd of one RK4 step)")
            ref = swing_reference(gp, z)
            release_memory()  # the step maps' compilation garbage
            progress.phase(f"gait: multipliers and open loop over {n_swings} swings")
            lam, ol = open_loop_gait(gp, z, n_swings=n_swings, ref=ref)
            release_memory()
            progress.phase("gait: the swing in one shot at half the step")
            half = checked.result()
    return GaitResult(z=np.asarray(z), problem=gp, residual_start=r0, residual=r1,
                      steps=steps, wall_time_s=time.perf_counter() - t0, multipliers=lam,
                      open_loop=ol, history=hist, n_swings=n_swings, converged=ok,
                      half_step=half, reference=ref)


__all__ = ["TOLERANCE", "GaitResult", "find_gait"]

"""``find_gait``: a periodic gait near a caught swing, and what is measured of it.

The solve is :func:`._gait.solve_gait` (Levenberg-Marquardt on the multiple-shooting
residual). Of a converged gait (every residual part below :data:`._gait.TOLERANCE`) the
swing is then played open loop on its own RK4 grid from its fixed point: the return map's
multipliers are the eigenvalues of ``jax.jacfwd`` through that swing, and its open-loop run
is the same compiled program's value, swing after swing (:func:`._tracking.open_loop_gait`);
the half-step check plays the swing in one shot at half the step
(:func:`._gait.half_step_check`).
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
from ._tracking import open_loop_gait


@dataclass
class GaitResult:
    """A gait solve. Multipliers, open loop and the half-step check only of a converged
    one (``converged``: every residual part below :data:`TOLERANCE`); otherwise empty."""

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
    program of the process before the solve and after it (``backend.drop_compiled_programs``),
    for a process that runs one gait and wants its peak memory low."""
    progress = meter(progress)
    t0 = time.perf_counter()
    gp, z0 = gait_from_swing(cfg, res, n_points=n_points, segment_s=segment_s,
                             dt=dt or GAIT_DT_S)
    if drop_programs:
        # what ran before (the traverse, the swing replayed) is not used again: its
        # programs go before the solve's compile, and the solver's after the solve, so
        # the run's peak is one phase's and not the sum of the phases
        drop_compiled_programs()
    r0 = state_residual(z0, gp)
    z, steps, hist = solve_gait(gp, z0, max_steps=max_steps, progress=progress)
    r1 = state_residual(jnp.asarray(z), gp)
    ok = is_converged(r1)
    lam, ol, half = np.zeros(0, complex), [], None
    if ok and drop_programs:
        drop_compiled_programs()
    if ok:
        # the half-step check compiles and runs beside the rest (its own programs)
        with ThreadPoolExecutor(1) as pool:
            checked = pool.submit(half_step_check, gp, z)
            progress.phase(f"gait: multipliers (jacfwd through the swing) and open loop "
                           f"over {n_swings} swings")
            lam, ol = open_loop_gait(gp, z, n_swings=n_swings)
            release_memory()  # the compilation's garbage
            progress.phase("gait: the swing in one shot at half the step")
            half = checked.result()
    return GaitResult(z=np.asarray(z), problem=gp, residual_start=r0, residual=r1,
                      steps=steps, wall_time_s=time.perf_counter() - t0, multipliers=lam,
                      open_loop=ol, history=hist, n_swings=n_swings, converged=ok,
                      half_step=half)


__all__ = ["TOLERANCE", "GaitResult", "find_gait"]

"""An integrative-control result played again at a fraction of its step (the half-step
check of ``experiments._accuracy``): every interval's control as it was played (its
segment's :class:`~jaxbrach.sim.Control`: the tailored PD, the played or searched
control points, the real-parallel mix, with its holding bar) from the state the previous
replayed interval ended in, nothing searched again."""

from __future__ import annotations

from ..sim import Control, Trajectory
from ._engine import IntegrateResult, _sim


def replay(result: IntegrateResult, refine: int = 2) -> list[tuple[Trajectory, Control]]:
    """Every interval of ``result`` played again at ``dt / refine`` (module docstring):
    ``(trajectory, control)`` per interval, in order."""
    cfg = result.config
    q, qd = result.segments[0].start[1], result.segments[0].start[2]
    parts = []
    for seg in result.segments:
        tr = _sim(cfg, seg.spec, (seg.spec.t0, q, qd), seg.control, refine=refine)
        parts.append((tr, seg.control))
        q, qd = tr.q[-1], tr.qd[-1]
    return parts


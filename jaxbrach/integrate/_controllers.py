"""Real-parallel control (thesis §7.3, TIRP) and interactive edits of control points.

Real-parallel control runs tailored PD control and control points on the same interval
at the same time, at every RK4 stage::

    tau = mask * tailored(t, q, qd) + weight * open_loop(t)

* ``mode = "mask"``: ``mask`` is 1 on the joints under tailored PD and 0 elsewhere,
  ``weight = 1 - mask``: "when applying interactive control to adjust the control points
  of one DOF, others DOFs can apply tailored control simultaneously";
* ``mode = "offset"``: ``mask = weight = 1``: the tailored torque is the real-time
  reference and the edited points are an offset on it ("the results of tailored control
  provide a reference to the following interactive control [...] in real-time").

Passive joints and torque limits are handled by the simulator (zeroed, clipped).

An interactive *edit* is the thesis's keyboard step (§6.1, §8.4): add ``delta`` N m to
one control point (or several) of one joint; "when increasing the torque, the motion
tendency of the related link of that DOF will swing forward; otherwise backward". Edited
points are clamped at the torque limit like the editor's (``jaxbrach.edit``).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ..control import ControlPoints, TailoredParams, curve_torque, tailored, tailored_phase
from ..model import Model
from ..sim import Switched


class RealParallel(eqx.Module):
    """Parameters of :func:`real_parallel_controller` (see the module docstring)."""

    model: Model
    tailored: TailoredParams
    points: ControlPoints
    mask: Array      # (n,) 1 where the tailored torque applies
    weight: Array    # (n,) weight of the control-point torque


def real_parallel(model: Model, tp: TailoredParams, cp: ControlPoints, mode: str,
                  tailored_joints=()) -> RealParallel:
    """Parameters for ``mode`` ``"mask"`` (``tailored_joints``: indices under PD) or
    ``"offset"``."""
    dtype = model.mass.dtype
    if mode == "offset":
        mask = jnp.ones(model.n, dtype)
        weight = mask
    elif mode == "mask":
        mask = jnp.zeros(model.n, dtype).at[jnp.asarray(tailored_joints, int)].set(1.0)
        weight = 1.0 - mask
    else:
        raise ValueError(f'mode: expected "mask" or "offset", got {mode!r}')
    return RealParallel(model=model, tailored=tp, points=cp, mask=mask, weight=weight)


def _torque(t, q: Array, qd: Array, p: RealParallel, mode) -> Array:
    tau_t = tailored(t, q, qd, p.tailored, p.model, mode)
    tau_p = curve_torque(p.points, q.shape[0], t).astype(q.dtype)
    return p.mask * tau_t + p.weight * tau_p


def _next_mode(t, q, qd, p: RealParallel, mode):
    return tailored_phase(p.model, p.tailored, t, q, qd, mode)


#: Controller for :func:`jaxbrach.simulate`: ``mask * tailored + weight * points``; switched,
#: its mode the tailored control's phase.
real_parallel_controller = Switched(torque=_torque, next_mode=_next_mode,
                                    name="real-parallel")


def apply_edits(cp: ControlPoints, model: Model, edits) -> ControlPoints:
    """``cp`` with each edit's ``delta`` added to its joint's points (edits: objects with
    ``joint`` (name), ``points`` (indices) and ``delta`` (N m)), in order. An edited point
    is clamped to ``±torque_limit`` after each edit, as the editor (``jaxbrach.edit``)
    clamps its raise/lower steps; points no edit touches are left as they are."""
    pts = cp.points
    for e in edits:
        j = model.index(e.joint)
        row = cp.joints.index(j)
        idx = jnp.asarray(e.points, int)
        lim = model.torque_limit[j]
        pts = pts.at[row, idx].set(jnp.clip(pts[row, idx] + e.delta, -lim, lim))
    return cp.with_points(pts)


def expand(cp: ControlPoints, model: Model, joints) -> ControlPoints:
    """``cp`` with one row per joint of ``joints`` (names), in that order; missing rows are
    zero (a joint the file does not drive)."""
    idx = tuple(model.index(j) for j in joints)
    rows = [cp.points[cp.joints.index(j)] if j in cp.joints else jnp.zeros(cp.n_points,
                                                                            cp.points.dtype)
            for j in idx]
    return ControlPoints(points=jnp.stack(rows), t0=cp.t0, t1=cp.t1, joints=idx,
                         model_name=cp.model_name)

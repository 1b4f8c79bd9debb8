"""The holding-bar control: a PD force holding the grasping palm on a bar (eqs 4.8–4.9)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ..model import Model
from ._dynamics import external_force, mass_matrix
from ._kinematics import palm, palm_velocity


class HoldingBar(eqx.Module):
    """PD spring between the grasping palm and a bar, active while ``t < release``.

    ``F = kp (B - P) + kd (0 - P')`` with gains per axis (eq. 4.9, ``F_z = 0`` in 2-D).
    """

    bar: Array      # (2,) m, the bar the palm holds (the rear bar)
    kp: Array       # (2,) N/m
    kd: Array       # (2,) N s/m
    release: Array  # () s, time the palm lets go


def holding_force(model: Model, hold: HoldingBar, q: Array, qd: Array) -> Array:
    """(2,) N, the palm force of eq. 4.9."""
    return hold.kp * (hold.bar - palm(model, q)) - hold.kd * palm_velocity(model, q, qd)


def holding_generalised_force(model: Model, hold: HoldingBar, holding, q: Array, qd: Array
                              ) -> tuple[Array, Array]:
    """(n,) ``J^T F`` while ``holding`` (a bool), zero otherwise, and the force's power (W)."""
    f = jnp.asarray(holding, q.dtype) * holding_force(model, hold, q, qd)
    power = f @ palm_velocity(model, q, qd)
    return external_force(model, q, model.grasp_link, model.length[model.grasp_link], f), power


class JointLimits(eqx.Module):
    """Joint-range limits as a stiff, damped one-sided spring at each end of every joint's
    range ``[model.angle_lower, model.angle_upper]`` (an extension: the thesis's joints are
    unlimited, §3.2; off unless passed to :func:`jaxbrach.simulate`).

    Beyond an end by ``p > 0`` rad, moving outwards at ``p'`` rad/s, the joint feels
    ``k p + c min(p / depth, 1) p'`` N m back towards the range, clipped at zero so that it
    only ever pushes (never pulls the joint outwards while it comes back fast). The
    damping fades in over the first ``depth`` rad: the torque is then continuous in the
    state, which keeps RK4 near its fourth order across a contact (a damper switched on
    at ``p = 0`` costs it two orders). Inside the range the torque is exactly zero, so it
    does no work there.
    """

    stiffness: Array  # () or (n,) N m/rad
    damping: Array    # () or (n,) N m s/rad
    depth: Array = eqx.field(default_factory=lambda: jnp.asarray(DAMPING_DEPTH))  # () rad


DAMPING_DEPTH = 0.01  # rad (0.57 deg): penetration over which the limit damping fades in


def limit_torque(model: Model, limits: JointLimits, q: Array, qd: Array) -> Array:
    """(n,) N m, the generalised force of :class:`JointLimits` (one component per joint:
    ``q`` are relative joint angles, so a joint torque is its own generalised force)."""
    k, c, depth = limits.stiffness, limits.damping, limits.depth
    over = jnp.maximum(q - model.angle_upper, 0.0)   # > 0 beyond the upper end
    under = jnp.maximum(model.angle_lower - q, 0.0)  # > 0 beyond the lower end
    push_down = jnp.maximum(k * over + c * jnp.minimum(over / depth, 1.0) * qd, 0.0)
    push_up = jnp.maximum(k * under - c * jnp.minimum(under / depth, 1.0) * qd, 0.0)
    return push_up - push_down


def limit_generalised_force(model: Model, limits: JointLimits, q: Array, qd: Array
                            ) -> tuple[Array, Array]:
    """(n,) the limit torques of :func:`limit_torque` and their power (W)."""
    tau = limit_torque(model, limits, q, qd)
    return tau, tau @ qd


def scaled_joint_limits(model: Model, q0: Array, deflection: float, damping_ratio: float
                        ) -> JointLimits:
    """:class:`JointLimits` sized per joint from the model: stiffness
    ``k_i = tau_max,i / deflection`` (N m/rad; ``deflection`` rad is how far the joint's
    full torque pushes it past an end; a passive joint takes the model's largest torque
    limit) and damping ``c_i = 2 zeta sqrt(k_i I_i)`` (``zeta = damping_ratio``) with
    ``I_i = 1 / (M(q0)^-1)_ii`` kg m^2, the joint's effective inertia at the pose ``q0``.
    """
    tau = jnp.where(model.torque_limit > 0, model.torque_limit, jnp.max(model.torque_limit))
    k = tau / deflection
    inertia = 1.0 / jnp.diag(jnp.linalg.inv(mass_matrix(model, jnp.asarray(q0))))
    return JointLimits(stiffness=k, damping=2.0 * damping_ratio * jnp.sqrt(k * inertia))


def limit_frequency(model: Model, limits: JointLimits, q0: Array) -> Array:
    """(n,) rad/s, each joint's natural frequency against its limit spring at ``q0``,
    ``sqrt(k_i (M^-1)_ii)``: RK4 is stable for ``omega dt`` up to 2.8 but accurate only
    well below 1 (``search._problem.MAX_LIMIT_OMEGA_DT``)."""
    minv = jnp.diag(jnp.linalg.inv(mass_matrix(model, jnp.asarray(q0))))
    return jnp.sqrt(limits.stiffness * minv)

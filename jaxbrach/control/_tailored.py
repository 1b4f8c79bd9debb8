"""Tailored phase-based PD control (thesis Chapter 4) for any link tree.

Three layers (§4.3): *phase control* picks the phase from the state, *state control*
gives each joint's desired angle and velocity for that phase, *PD control* turns them
into torques, ``tau_i = Kp_i (theta_D_i - theta_i) + Kd_i (thetadot_D_i - thetadot_i)``
(eqs 4.1, 4.10). The 3-link laws of eqs 4.2–4.7 and the 9-link tables 4.2–4.5 are both
instances: the model-specific parts live in configs/controllers/*.toml, not in code.

Phase control (§4.2.1, §4.3.1): HLD while ``t < release`` (both hands hold: the
holding-bar PD force of eqs 4.8–4.9 is applied by the simulator's ``hold``, posture
control by the HLD row); then GRP while the palm is inside the alert radius of the target
or the holding-arm angle is past the alert angle; otherwise SFD/SFU/SBD/SBU from the COM's
side of the bar and its horizontal velocity (Fig. 4.2). The phase is the mode of a
:class:`~jaxbrach.sim.Switched` controller: the simulator holds it inside a step and
locates each switch (``sim._switched``). The direction of the swing has hysteresis: a
forward phase (SFD, SFU) turns backward when the COM's x-velocity falls below
``-hysteresis`` m/s, a backward one turns forward above ``+hysteresis``. Without it, near
the turning point the torque of each phase drives the velocity back across zero and the
machine chatters (6 switches in 26 ms measured on the 9-link hold-arm swing), so the
motion would depend on where steps fall; with it, each phase keeps its meaning and runs
for a finite time.

The alert angle (alpha_grp of §4.2.1, Theta_GRP of §4.3.1: "a certain pre-specified
threshold") is the scene's (``alert_rule = "scene"``), or computed from the target bar
(``alert_rule = "reach"``): the angle about the holding bar at which the target first comes
within the straight grasping arm's reach, less ``alert_lead``. Measured on the 3-link
(issue 13): an arm that swings fast in SFU needs ~0.1 s to be stopped on the bar's direction,
so a nearer bar needs GRP to start earlier and a farther one a longer pumping swing; one
fixed angle cannot give both over ±0.10 m of bar placement, an angle that follows the bar can.

Desired angles are a number (a relative joint angle) or a geometric rule computed from
the state (§4.2.4, §4.3.2):

* ``trunk_vertical`` — the link hangs straight down (perpendicular to the ground);
  for the 3-link trunk this is ``-theta_ra`` (eqs 4.5, 4.7);
* ``point_at_target`` — the link points from its proximal joint at the target bar: the
  grasp angle alpha of the triangle shoulder–palm–target (Fig. 4.6, eq. 4.6);
* ``reach_target`` — on the grasping link and its parent: two-link inverse kinematics
  putting the palm on the target bar (elbow bend sign from the config), or the straight
  arm pointing at it when it is out of reach.

Geometric targets are unwrapped to the nearest turn of the current angle; fixed angles
are used as given (so an arm can be sent "the long way", forward over the head).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ..dynamics import absolute_angles, center_of_mass, center_of_mass_velocity, link_frames, palm
from ..model import Model
from ..sim import Phase, Switched, holding_arm_angle, swing_phase

PHASES = (Phase.HLD, Phase.SFD, Phase.SFU, Phase.SBD, Phase.SBU, Phase.GRP)
RULES = ("fixed", "trunk_vertical", "point_at_target", "reach_target")
ALERT_RULES = ("scene", "reach")


class TailoredParams(eqx.Module):
    """Gains and targets, one row per phase in the order of :data:`PHASES`.

    Array shapes: ``(6, n)``; angles rad, velocities rad/s, ``kp`` N m/rad, ``kd`` N m s/rad.
    """

    kp: Array
    kd: Array
    angle: Array          # fixed desired angles (ignored where a rule applies)
    velocity: Array       # desired angular velocities
    target: Array         # (2,) m, the target bar
    release: Array        # () s, end of HLD
    alert_radius: Array   # () m, R_grp / D_GRP
    alert_angle: Array    # () rad, alpha_grp / Theta_GRP (holding-arm angle)
    alert_lead: Array     # () rad, with alert_rule "reach": GRP this far before the reach angle
    hysteresis: Array     # () m/s, dead band of the swing direction (module docstring)
    rules: tuple[tuple[str, ...], ...] = eqx.field(static=True)  # (6, n) rule names
    elbow: int = eqx.field(static=True, default=-1)  # sign of the bend for reach_target
    alert_rule: str = eqx.field(static=True, default="scene")  # one of ALERT_RULES


def _wrap_near(target: Array, current: Array) -> Array:
    return current + jnp.remainder(target - current + jnp.pi, 2 * jnp.pi) - jnp.pi


def grasp_arm_chain(model: Model) -> list[int]:
    """Links of the grasping arm, from the grasp link up to the one on the trunk."""
    chain = [model.grasp_link]
    while model.parents[chain[-1]] not in (-1, model.trunk_link):
        chain.append(model.parents[chain[-1]])
    return chain


def reach_angle(model: Model, target: Array, q: Array) -> tuple[Array, Array]:
    """() rad each: the angle about the holding bar (from the downward vertical,
    anticlockwise) of the grasping arm's root joint now, and the angle at which that joint,
    at its present distance r from the bar, first has the target within the straight arm's
    reach l (law of cosines in the triangle bar-root-target: cos(target angle - angle) =
    (r^2 + D^2 - l^2) / (2 r D), D the bar-target distance). A target beyond r + l gives the
    target's own angle; one that is always in reach gives that angle less pi."""
    chain = grasp_arm_chain(model)
    root = link_frames(model, q)["proximal"][chain[-1]] - model.anchor
    r = jnp.linalg.norm(root)
    reach = jnp.sum(model.length[jnp.asarray(chain)])
    d = target - model.anchor
    dist = jnp.linalg.norm(d)
    c = (r * r + dist * dist - reach * reach) / (2 * r * dist)
    inside = jnp.abs(c) < 1.0  # the double where keeps arccos's slope at +-1 out of grads
    half = jnp.where(inside, jnp.arccos(jnp.where(inside, c, 0.0)),
                     jnp.where(c >= 1.0, 0.0, jnp.pi))
    return jnp.arctan2(root[0], -root[1]), jnp.arctan2(d[0], -d[1]) - half


def tailored_phase(model: Model, p: TailoredParams, t, q: Array, qd: Array,
                   prev=-1) -> Array:
    """() int32 row of :data:`PHASES` for this state, given the phase ``prev`` it was in
    (``-1``: none, the direction read without hysteresis; module docstring)."""
    d = jnp.linalg.norm(palm(model, q) - p.target)
    if p.alert_rule == "reach":
        now, at = reach_angle(model, p.target, q)
        passed = now >= at - p.alert_lead
    else:
        passed = holding_arm_angle(model, q) >= p.alert_angle
    alert = (d < p.alert_radius) | passed
    com, v = center_of_mass(model, q), center_of_mass_velocity(model, q, qd)
    prev = jnp.asarray(prev, jnp.int32)
    was_fwd = (prev == Phase.SFD) | (prev == Phase.SFU)
    was_back = (prev == Phase.SBD) | (prev == Phase.SBU)
    forward = jnp.where(was_fwd, v[0] > -p.hysteresis,
                        jnp.where(was_back, v[0] > p.hysteresis, v[0] >= 0))
    swing = swing_phase(model, com, v, forward)
    row = jnp.where(alert, PHASES.index(Phase.GRP), swing)  # SFD..SBU are rows 1..4
    return jnp.where(t < p.release, PHASES.index(Phase.HLD), row).astype(jnp.int32)


def _geometric_angles(model: Model, p: TailoredParams, q: Array) -> dict[str, Array]:
    """(n,) desired relative angles for each rule, computed once per evaluation."""
    phi = absolute_angles(model, q)
    par = jnp.asarray([max(k, 0) for k in model.parents])
    has_parent = jnp.asarray([k >= 0 for k in model.parents])
    phi_parent = jnp.where(has_parent, phi[par], 0.0)
    prox = link_frames(model, q)["proximal"]
    d = p.target - prox                                   # (n, 2) joint -> target
    heading = jnp.arctan2(d[:, 0], -d[:, 1])              # absolute angle pointing at target
    out = {"trunk_vertical": -phi_parent, "point_at_target": heading - phi_parent}
    # two-link IK for the grasping link g and its parent u
    g = model.grasp_link
    u = model.parents[g]
    reach = jnp.zeros_like(q)
    if u >= 0:
        l1, l2 = model.length[u], model.length[g]
        r = jnp.linalg.norm(d[u])
        c2 = jnp.clip((r * r - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0)
        # out of reach (|c2| = 1) the arm is straight or folded; the double where keeps
        # arccos's infinite slope there out of the gradient (no NaN in grad)
        inside = jnp.abs(c2) < 1.0 - 1e-12
        bend = p.elbow * jnp.where(inside, jnp.arccos(jnp.where(inside, c2, 0.0)),
                                   jnp.where(c2 > 0, 0.0, jnp.pi))  # relative angle g to u
        offset = jnp.arctan2(l2 * jnp.sin(bend), l1 + l2 * jnp.cos(bend))
        upper_abs = heading[u] - offset
        reach = reach.at[u].set(upper_abs - phi_parent[u]).at[g].set(bend)
    out["reach_target"] = reach
    return out


def desired_angles(model: Model, p: TailoredParams, q: Array) -> Array:
    """(6, n) rad, the desired angle of every joint in every phase."""
    geo = _geometric_angles(model, p, q)
    rows = []
    for ph, rules in enumerate(p.rules):
        row = p.angle[ph]
        for j, rule in enumerate(rules):
            if rule != "fixed":
                row = row.at[j].set(_wrap_near(geo[rule][j], q[j]))
        rows.append(row)
    return jnp.stack(rows)


def tailored(t, q: Array, qd: Array, p: TailoredParams, model: Model, phase=None) -> Array:
    """(n,) N m, the tailored PD torque (eq. 4.10) of ``phase`` (a row of :data:`PHASES`;
    None: the phase read from the state without hysteresis)."""
    ph = tailored_phase(model, p, t, q, qd) if phase is None else phase
    theta_d = desired_angles(model, p, q)[ph]
    return p.kp[ph] * (theta_d - q) + p.kd[ph] * (p.velocity[ph] - qd)


def _torque(t, q, qd, params, mode):
    model, p = params
    return tailored(t, q, qd, p, model, mode)


def _next_mode(t, q, qd, params, mode):
    model, p = params
    return tailored_phase(model, p, t, q, qd, mode)


#: The tailored controller for :func:`jaxbrach.simulate` with ``params = (model,
#: TailoredParams)``: a switched controller whose mode is the phase row.
tailored_controller = Switched(torque=_torque, next_mode=_next_mode, name="tailored")

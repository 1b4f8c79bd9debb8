"""Export a :class:`~jaxbrach.Model` as MuJoCo MJCF XML (thesis §3.2 model, §3.3 dynamics).

The exported file is an *independent implementation* of the same equations of
motion (thesis eq. 3.1, integrated by fixed-step RK4 as in §3.3): MuJoCo builds
``M``, ``V`` and ``G`` by its own recursive algorithms, so agreement with
:mod:`jaxbrach.dynamics` is a cross-check of both (tests/test_mujoco.py).

Mapping (SI units throughout: m, kg, kg m^2, s, rad, N m):

* jaxbrach's plane (x forward, y up) is MuJoCo's x–z plane: MuJoCo ``x = x``,
  ``z = y``, ``y = 0``. Gravity is ``0 0 -g``.
* Every link is a body named after the link, with one hinge joint (same name) at
  the body origin, its proximal joint. At ``q = 0`` every link points straight
  down (``-z``), so a child body sits at ``(0, 0, -attach * parent_length)`` in
  its parent's frame, and the COM at ``(0, 0, -com)``.
* The hinge axis is ``0 -1 0``: a positive rotation about ``-y`` is anticlockwise
  when seen with x to the right and z up (the viewer looks along ``+y``). It
  turns ``-z`` into ``(sin q, 0, -cos q)``, i.e. jaxbrach's
  ``u(phi) = (sin phi, -cos phi)``; hence MuJoCo's ``qpos`` *is* jaxbrach's ``q``
  (relative angles, the root measured from the downward vertical) and ``qvel``
  is ``qd``, in the order given by :func:`joint_order` (the identity for the
  shipped models, whose links are listed parents first, depth first).
* Inertia is explicit (``<inertial>``, ``inertiafromgeom="false"``): the planar
  inertia about the COM is on the hinge axis (body y). Body x gets the same value
  and body z (along the link) a small positive one, which is a thin rod and
  satisfies MuJoCo's triangle inequality. The off-axis values cannot affect the
  planar motion: every hinge axis is the body's principal y axis, so the angular
  velocity ``w`` stays along y, ``I w`` is parallel to ``w`` (no gyroscopic
  torque ``w x I w``), and the joint-space mass matrix ``J^T I J`` only reads
  ``I_yy``.
* No contacts (``contype = conaffinity = 0`` and the contact flag disabled), no
  joint limits, zero damping, armature, friction loss and stiffness
  (thesis §3.2: resistance neglected), integrator ``RK4``, timestep ``dt``.
* One ``motor`` per actuated joint (actuator named after the link), ``gear = 1``,
  ``ctrlrange = ±torque_limit`` (N m), so ``ctrl`` is the joint torque ``tau`` of
  eq. 3.1, saturated like :func:`jaxbrach.sim.applied_torque`.
* Capsule geoms from the proximal joint to the distal end are for viewing only
  (they carry no mass and never collide).

Numbers are written with ``repr(float(x))``, the shortest string that reads back
as the same IEEE double, so a float64 model is exported exactly.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from .model import Model

_OFF_AXIS_FRACTION = 1e-3  # body-z inertia as a fraction of the planar one (thin rod)


def _num(x) -> str:
    return repr(float(x) + 0.0)  # + 0.0 turns -0.0 into 0.0


def _vec(*xs) -> str:
    return " ".join(_num(x) for x in xs)


def _children(model: Model) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(model.n)]
    for i, p in enumerate(model.parents):
        if p >= 0:
            kids[p].append(i)
    return kids


def joint_order(model: Model) -> tuple[int, ...]:
    """Link indices in MuJoCo's ``qpos`` order: ``qpos = q[list(joint_order(model))]``.

    MuJoCo numbers joints depth first in document order; the export visits
    children in increasing link index, so this is ``(0, 1, ..., n-1)`` whenever
    the model lists every link after its parent in depth-first order (both
    shipped models do).
    """
    kids = _children(model)
    root = model.parents.index(-1)
    order: list[int] = []
    stack = [root]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(kids[i]))
    return tuple(order)


def _capsule_radius(model: Model, i: int) -> float:
    # visual only: a uniform solid cylinder of the link's mass and inertia would have
    # r^2 = (12 I / m - L^2) / 3; fall back to a slim rod if that is not positive.
    m, L, inertia = (float(np.asarray(a[i])) for a in (model.mass, model.length, model.inertia))
    r2 = (12.0 * inertia / m - L * L) / 3.0
    r = np.sqrt(r2) if r2 > 0 else 0.04 * L
    return round(float(min(max(r, 0.01 * L), 0.25 * L)), 4)


def export_mjcf(model: Model, dt: float | None = None, *, floating: bool = False) -> str:
    """MJCF XML text of ``model`` for MuJoCo (see the module docstring for the mapping).

    Parameters
    ----------
    model : the link tree (thesis §3.2: 3-link Tables 3.1–3.3, 9-link Tables 3.4–3.6).
    dt : s, the RK4 timestep (thesis §3.3); default :data:`jaxbrach.DEFAULT_DT`.
    floating : the tree in flight (issue 28): the root body gets two slide joints, along
        x and z, before its hinge, so ``qpos`` is ``(x - anchor_x, y - anchor_y, q)``
        (the root joint's displacement from ``model.anchor``, then the angles) and the
        motion is that of :func:`jaxbrach.dynamics.floating_forward_dynamics`.

    Returns
    -------
    str : a complete ``<mujoco>`` document. Load it with
    ``mujoco.MjModel.from_xml_string``; ``qpos``/``qvel`` are ``q``/``qd`` (rad,
    rad/s) in :func:`joint_order`, ``ctrl`` the actuated joints' torques (N m) in
    the same order restricted to actuated links, ``ctrlrange`` the torque limits.
    """
    if dt is None:
        from .sim import DEFAULT_DT

        dt = DEFAULT_DT
    dt = float(dt)
    if not dt > 0:
        raise ValueError(f"dt: expected a positive timestep in s, got {dt}")
    f = {k: np.asarray(getattr(model, k), dtype=np.float64) for k in
         ("mass", "length", "com", "inertia", "attach", "torque_limit")}
    anchor = np.asarray(model.anchor, dtype=np.float64)
    g = float(np.asarray(model.gravity, dtype=np.float64))
    kids = _children(model)
    root = model.parents.index(-1)

    out: list[str] = []
    w = out.append
    w(f"<mujoco model={quoteattr(model.name)}>")
    w("  <!-- exported by jaxbrach.mjcf.export_mjcf: planar link tree in the x-z plane, "
      "hinges about -y so qpos equals jaxbrach's q (thesis 3.2, eq. 3.1, RK4 of 3.3); "
      "SI units -->")
    w('  <compiler angle="radian" inertiafromgeom="false" autolimits="false"/>')
    w(f'  <option timestep="{_num(dt)}" gravity="0 0 {_num(-g)}" integrator="RK4">')
    w('    <flag contact="disable"/>')
    w("  </option>")
    w("  <default>")
    w('    <joint type="hinge" axis="0 -1 0" limited="false" damping="0" armature="0" '
      'frictionloss="0" stiffness="0"/>')
    w('    <geom type="capsule" contype="0" conaffinity="0" rgba="0.55 0.45 0.35 1"/>')
    w("  </default>")
    w("  <worldbody>")
    w(f'    <geom name="bar" type="cylinder" size="0.01" '
      f'fromto="{_vec(anchor[0], -0.15, anchor[1], anchor[0], 0.15, anchor[1])}" '
      'rgba="0.3 0.3 0.3 1"/>')

    def body(i: int, pos: tuple[float, float, float], indent: int) -> None:
        pad = " " * indent
        nm = quoteattr(model.names[i])
        L, c, inertia = f["length"][i], f["com"][i], f["inertia"][i]
        w(f"{pad}<body name={nm} pos=\"{_vec(*pos)}\">")
        if floating and i == root:
            w(f'{pad}  <joint name="base_x" type="slide" axis="1 0 0"/>')
            w(f'{pad}  <joint name="base_y" type="slide" axis="0 0 1"/>')
        w(f"{pad}  <joint name={nm}/>")
        w(f'{pad}  <inertial pos="{_vec(0.0, 0.0, -c)}" mass="{_num(f["mass"][i])}" '
          f'diaginertia="{_vec(inertia, inertia, _OFF_AXIS_FRACTION * inertia)}"/>')
        w(f'{pad}  <geom name={nm} fromto="{_vec(0.0, 0.0, 0.0, 0.0, 0.0, -L)}" '
          f'size="{_num(_capsule_radius(model, i))}"/>')
        for k in kids[i]:
            body(k, (0.0, 0.0, -f["attach"][k] * L), indent + 2)
        w(f"{pad}</body>")

    body(root, (anchor[0], 0.0, anchor[1]), 4)
    w("  </worldbody>")
    act = [i for i in joint_order(model) if model.actuated[i]]
    if act:
        w("  <actuator>")
        for i in act:
            lim = f["torque_limit"][i]
            nm = quoteattr(model.names[i])
            w(f'    <motor name={nm} joint={nm} gear="1" ctrllimited="true" '
              f'ctrlrange="{_vec(-lim, lim)}"/>')
        w("  </actuator>")
    w("</mujoco>")
    return "\n".join(out) + "\n"


__all__ = ["export_mjcf", "joint_order"]

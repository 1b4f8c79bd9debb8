"""The grasp as a hand-over between roots: re-rooting, the catch impulse, the mirror map.

A brachiator hangs from one bar by a passive pivot (the root of its link tree, thesis
§3.2). When the swinging palm catches the next bar (thesis §3.1, Fig. 3.2: GRP ->
grasped) the body is held at the new bar instead, so the equations of motion of the next
swing are those of the *same links rooted at the palm*:

* :func:`reroot` builds that tree for any planar link tree: the links on the path from the
  old root to the new root are reversed where the path enters them at their distal end
  (their attach and COM fractions flip, their joint becomes the joint of the link before
  them on the path); every other link keeps its orientation and its joint. Each link's
  physical joint keeps its torque and angle limits (angle limits re-expressed in the new
  relative angles).
* :func:`catch` maps a state of the old tree onto the new one and applies the inelastic
  catch: an impulse ``lambda`` at the palm, ``M_f dqd = J^T lambda`` with ``J qd+ = 0``,
  where ``M_f`` is the mass matrix of the *floating* tree (palm position plus the
  angles). The old holding hand's hold becomes the finite holding-bar force of eqs
  4.8-4.9 at the same instant, so it takes no impulse: the impulse acts at the palm only
  and conserves the angular momentum about the palm (the new pivot, placed where the palm
  touched the bar) and the momentum conjugate to every angle of the new tree. In those
  coordinates the catch is one solve: ``qd+ = M'(q)^-1 p`` with ``p = dT_f/dqd`` the
  conjugate momenta before the catch (``T_f`` the floating tree's kinetic energy with the
  palm's velocity). The energy removed, ``T- - T+``, is ``>= 0``.
* :func:`mirror_map` matches the re-rooted tree to a shipped model by swapping left and
  right in the link names (RLA <-> LLA, RUA <-> LUA, RA <-> LA, ...): for both shipped
  models the re-rooted tree *is* the shipped model with its arms exchanged, so one model,
  one tailored controller and one search config serve every swing of a ladder.

Angles in rad, lengths m, velocities rad/s and m/s. Absolute angles of reversed links
differ by pi: a link at absolute angle ``phi`` reversed points along ``phi + pi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..backend import program, value_key
from ..dynamics import (
    absolute_angles,
    ancestor_matrix,
    angular_momentum,
    cholesky_solve,
    com_state,
    kinetic_energy,
    mass_matrix,
    parent_difference,
    point_position,
    point_velocity,
)
from ..model import Model


@dataclass(frozen=True)
class Rerooted:
    """A tree re-rooted at one end of one of its links.

    ``model`` is the new tree (anchor at the origin until a state places it); new link
    ``i`` is old link ``order[i]``, reversed when ``flipped[i]``.
    """

    model: Model
    order: tuple[int, ...]
    flipped: tuple[bool, ...]


def _adjacent(parents) -> list[list[int]]:
    nb = [[] for _ in parents]
    for i, p in enumerate(parents):
        if p >= 0:
            nb[i].append(p)
            nb[p].append(i)
    return [sorted(x) for x in nb]


def _path_to_root(parents, link: int) -> list[int]:
    path = [link]
    while parents[path[-1]] >= 0:
        path.append(parents[path[-1]])
    return path  # link ... old root


def reroot(model: Model, link: int | str, end: str = "distal") -> Rerooted:
    """The tree ``model`` rooted at the ``end`` ("distal" or "proximal") of ``link``.

    Links must be entered at an end: a path link whose path child attaches strictly
    between its ends cannot be reversed into a proximal joint, and raises ``ValueError``.
    """
    if isinstance(link, str):
        link = model.index(link)
    if end not in ("distal", "proximal"):
        raise ValueError(f"end: expected 'distal' or 'proximal', got {end!r}")
    return _reroot(model, int(link), end)


def _reroot(model: Model, link: int, end: str) -> Rerooted:
    par = model.parents
    n = model.n
    attach = np.asarray(model.attach, float)
    path = _path_to_root(par, link)             # new root ... old root
    on_path = set(path)
    # flip: the new tree enters the link at its old distal end
    flip = {k: False for k in range(n)}
    flip[link] = end == "distal"
    for i in range(1, len(path)):
        k, entered_from = path[i], path[i - 1]  # path[i-1] was k's child
        a = attach[entered_from]
        if a not in (0.0, 1.0):
            raise ValueError(f"reroot: link {model.names[entered_from]!r} attaches to "
                             f"{model.names[k]!r} at fraction {a}; a re-rooted path must "
                             "enter every link at one of its ends")
        flip[k] = bool(a == 1.0)
    new_parent = {link: -1}
    for i in range(1, len(path)):
        new_parent[path[i]] = path[i - 1]
    for k in range(n):
        if k not in on_path:
            new_parent[k] = par[k]
    # depth-first order from the new root, neighbours in old index order
    nb = _adjacent(par)
    order, stack = [], [link]
    while stack:
        k = stack.pop()
        order.append(k)
        kids = [c for c in nb[k] if new_parent.get(c) == k]
        stack.extend(reversed(kids))
    pos = {k: i for i, k in enumerate(order)}

    L = np.asarray(model.length, float)   # concrete values (also under a jit trace)
    com = np.asarray(model.com, float)
    mass = np.asarray(model.mass, float)
    inertia = np.asarray(model.inertia, float)
    tl = np.asarray(model.torque_limit, float)
    lo = np.asarray(model.angle_lower, float)
    hi = np.asarray(model.angle_upper, float)
    new = {f: np.zeros(n) for f in ("length", "com", "attach", "torque_limit", "lower",
                                     "upper", "mass", "inertia")}
    actuated = [False] * n
    parents = [-1] * n
    for k in order:
        i = pos[k]
        p = new_parent[k]
        new["length"][i] = L[k]
        new["mass"][i] = mass[k]
        new["inertia"][i] = inertia[k]
        new["com"][i] = L[k] - com[k] if flip[k] else com[k]
        if p < 0:  # the new pivot: passive, a full turn either way
            new["lower"][i], new["upper"][i] = -math.pi, math.pi
            continue
        parents[i] = pos[p]
        if k in on_path:
            # k hangs from its old child p at p's old proximal end; its joint is p's old one
            new["attach"][i] = 1.0 if flip[p] else 0.0
            j = p
            shift = math.pi * (int(flip[k]) - int(flip[p]))
            new["lower"][i], new["upper"][i] = -hi[j] + shift, -lo[j] + shift
        else:
            new["attach"][i] = 1.0 - attach[k] if flip[p] else attach[k]
            j = k
            shift = -math.pi * int(flip[p])
            new["lower"][i], new["upper"][i] = lo[j] + shift, hi[j] + shift
        new["torque_limit"][i] = tl[j]
        actuated[i] = model.actuated[j]
    trunk = model.trunk_link
    shoulder = new_parent[trunk] if trunk in on_path and new_parent[trunk] >= 0 else \
        model.shoulder_link
    dtype = model.mass.dtype
    arr = {k: jnp.asarray(v, dtype) for k, v in new.items()}
    m = Model(mass=arr["mass"], length=arr["length"], com=arr["com"], inertia=arr["inertia"],
              attach=arr["attach"], torque_limit=arr["torque_limit"], angle_lower=arr["lower"],
              angle_upper=arr["upper"], anchor=jnp.zeros(2, dtype), gravity=model.gravity,
              name=f"{model.name}@{model.names[link]}.{end}",
              names=tuple(model.names[k] for k in order), parents=tuple(parents),
              actuated=tuple(actuated), grasp_link=pos[path[-1]], trunk_link=pos[trunk],
              shoulder_link=pos[shoulder])
    return Rerooted(model=m, order=tuple(order), flipped=tuple(flip[k] for k in order))


def mirror_name(name: str, names) -> str:
    """``name`` with a leading R/L swapped when that twin exists in ``names``."""
    if name[:1] in ("R", "L"):
        twin = {"R": "L", "L": "R"}[name[0]] + name[1:]
        if twin in names:
            return twin
    return name


def mirror_map(rr: Rerooted, target: Model) -> tuple[int, ...]:
    """``perm`` with ``target`` link ``i`` = re-rooted link ``perm[i]`` under the left/right
    swap of names; raises ``ValueError`` if the trees differ in topology."""
    names = rr.model.names
    mirrored = [mirror_name(nm, names) for nm in names]
    try:
        perm = tuple(mirrored.index(nm) for nm in target.names)
    except ValueError:
        raise ValueError(f"mirror_map: the re-rooted links {mirrored} (mirrored) are not "
                         f"the links {list(target.names)} of {target.name!r}") from None
    inv = {p: i for i, p in enumerate(perm)}
    parents = tuple(-1 if rr.model.parents[perm[i]] < 0 else inv[rr.model.parents[perm[i]]]
                    for i in range(target.n))
    if parents != target.parents:
        raise ValueError(f"mirror_map: re-rooted parents {parents} differ from "
                         f"{target.name!r}'s {target.parents}")
    return perm


def permuted(model: Model, perm, names=None, **static) -> Model:
    """``model`` with its links reordered: new link ``i`` = old link ``perm[i]``."""
    p = np.asarray(perm)
    inv = {int(k): i for i, k in enumerate(perm)}
    fields = ("mass", "length", "com", "inertia", "attach", "torque_limit", "angle_lower",
              "angle_upper")
    kw = {f: getattr(model, f)[p] for f in fields}
    return Model(**kw, anchor=model.anchor, gravity=model.gravity, name=static.get(
        "name", model.name), names=tuple(names or (model.names[k] for k in perm)),
        parents=tuple(-1 if model.parents[k] < 0 else inv[model.parents[k]] for k in perm),
        actuated=tuple(model.actuated[k] for k in perm), grasp_link=inv[model.grasp_link],
        trunk_link=inv[model.trunk_link], shoulder_link=inv[model.shoulder_link])


# ------------------------------------------------------------ states and the catch

def map_state(model: Model, rr: Rerooted, q: Array, qd: Array, base_velocity=None):
    """The state ``(q, qd)`` of ``model`` in the re-rooted tree ``rr``, before any catch:
    ``(anchor (2,), q' (n,), qd' (n,), anchor_velocity (2,))`` — the new pivot's position
    and velocity are those of the point the tree is re-rooted at. ``base_velocity`` (2,)
    m/s: the old root joint's (a floating tree in flight; None: pinned)."""
    phi = absolute_angles(model, q)
    phid = jnp.asarray(ancestor_matrix(model), q.dtype) @ qd
    order = np.asarray(rr.order)
    flip = jnp.asarray(rr.flipped, q.dtype)
    new = rr.model
    phi_n = phi[order] + jnp.pi * flip
    phid_n = phid[order]
    root_old = rr.order[0]
    s = model.length[root_old] if rr.flipped[0] else 0.0
    anchor = point_position(model, q, root_old, s)
    v = point_velocity(model, q, qd, root_old, s)
    if base_velocity is not None:
        v = v + base_velocity
    return anchor, parent_difference(new, phi_n), parent_difference(new, phid_n), v


def catch_velocity(new: Model, q: Array, qd: Array, anchor_velocity: Array) -> Array:
    """(n,) rad/s, the velocities after the inelastic catch that stops the pivot (module
    docstring): ``M'(q)^-1 dT_f/dqd``, ``T_f`` the floating tree's kinetic energy."""
    p = jax.grad(kinetic_energy, argnums=2)(new, q, qd, anchor_velocity)
    return cholesky_solve(mass_matrix(new, q), p)


def wrap_into(q: Array, lower: Array, upper: Array) -> Array:
    """``q`` shifted by whole turns into ``[c - pi, c + pi)``, ``c`` the range's middle."""
    c = 0.5 * (lower + upper)
    return c + jnp.remainder(q - c + jnp.pi, 2 * jnp.pi) - jnp.pi


@dataclass(frozen=True)
class Catch:
    """The outcome of :func:`catch`: the state of the next swing and the catch's books."""

    anchor: np.ndarray        # (2,) m, the new pivot (where the palm caught the bar)
    q: np.ndarray             # (n,) rad, in the target model's coordinates
    qd: np.ndarray            # (n,) rad/s, after the catch
    qd_before: np.ndarray     # (n,) rad/s, the same motion before the catch (pivot moving)
    palm_velocity: np.ndarray  # (2,) m/s, the palm's velocity the catch removed
    kinetic_before: float     # J
    kinetic_after: float      # J
    energy_lost: float        # J, >= 0
    momentum_before: float    # kg m^2/s, angular momentum about the new pivot
    momentum_after: float
    com: np.ndarray = None    # (2,) m, the centre of mass at the catch
    com_velocity: np.ndarray = None  # (2,) m/s, its velocity just before the impulse
    point_mass_kinetic: float = float("nan")  # J, (1/2) M |v_com|^2
    point_mass_loss: float = float("nan")     # J, what the collisional model loses

    @property
    def palm_speed(self) -> float:
        """m/s, the palm's speed just before the impulse (``|palm_velocity|``)."""
        return float(np.linalg.norm(self.palm_velocity))

    @property
    def loss_fraction(self) -> float:
        """The share of the kinetic energy before the catch that it removes."""
        return self.energy_lost / self.kinetic_before if self.kinetic_before > 0 else 0.0

    @property
    def point_mass_fraction(self) -> float:
        """The collisional model's share (:func:`point_mass_catch`)."""
        k = self.point_mass_kinetic
        return self.point_mass_loss / k if k > 0 else 0.0


def point_mass_catch(mass, com, com_velocity, handhold):
    """The collisional model of a catch (Usherwood and Bertram 2003): the whole body a
    point mass ``mass`` kg at ``com`` (2,) m moving at ``com_velocity`` (2,) m/s, caught
    by a massless rigid arm from ``handhold`` (2,) m. The catch keeps the velocity across
    the new arm and removes its component along it, so it loses
    ``(1/2) M (v . e)^2`` with ``e`` the arm's direction; a collision-free path meets the
    handhold moving across the arm. ``(kinetic energy before J, loss J)``."""
    arm = com - handhold
    e = arm / jnp.linalg.norm(arm)
    return 0.5 * mass * com_velocity @ com_velocity, 0.5 * mass * (com_velocity @ e) ** 2


def _catch_core(model: Model, rr: Rerooted, perm, target: Model, q, qd, base_velocity=None):
    anchor, qn, qdn, v = map_state(model, rr, q, qd, base_velocity)
    new = rr.model.replace(anchor=anchor)
    qd_after = catch_velocity(new, qn, qdn, v)
    qn = wrap_into(qn[perm], target.angle_lower, target.angle_upper)
    return anchor, qn, qd_after[perm], qdn[perm], v


def catch_state(model: Model, q, qd, target: Model | None = None, base_velocity=None):
    """Traceable core of :func:`catch`: ``(anchor, q+, qd+, qd-, v_palm)`` in ``target``'s
    link order (``target`` defaults to ``model``: the mirror of a symmetric tree). The
    model must be concrete (e.g. closed over), ``q``, ``qd`` and ``base_velocity`` (the
    root joint's, (2,) m/s, of a tree in flight; None: pinned) may be traced."""
    target = model if target is None else target
    rr = reroot(model, model.grasp_link, "distal")
    perm = np.asarray(mirror_map(rr, target))
    return _catch_core(model, rr, perm, target, q, qd, base_velocity)


def _model_key(m: Model) -> tuple:
    """A model's structure and the values the compiled catch holds (not its anchor)."""
    return (m.name, m.names, m.parents, m.actuated, m.grasp_link, value_key(
        *(getattr(m, f) for f in ("mass", "length", "com", "inertia", "attach",
                                  "torque_limit", "angle_lower", "angle_upper", "gravity"))))


def _jitted_catch(model: Model, target: Model):
    """``(anchor, q, qd, base_velocity) -> (catch_state, kinetic before/after, momenta)``
    compiled once per model (the pivot's position and velocity are arguments, so every
    swing of a ladder, and every catch from flight, shares it)."""
    def build():
        rr = reroot(model, model.grasp_link, "distal")
        perm = np.asarray(mirror_map(rr, target))

        def f(anchor, q, qd, vb):
            m = model.replace(anchor=anchor)
            a, qn, qd_after, qd_before, v = _catch_core(m, rr, perm, target, q, qd, vb)
            nxt = target.replace(anchor=a)
            c, vc = com_state(m, m.anchor, q, vb, qd)
            pm = point_mass_catch(jnp.sum(m.mass), c, vc, a)
            books = jnp.stack([kinetic_energy(m, q, qd, vb),
                               kinetic_energy(nxt, qn, qd_after),
                               angular_momentum(m, q, qd, a, vb),
                               angular_momentum(nxt, qn, qd_after, a), *pm])
            return a, qn, qd_after, qd_before, v, books, c, vc
        return jax.jit(f)

    return program(("catch", _model_key(model), _model_key(target)), build)


def catch(model: Model, q, qd, target: Model | None = None, base_velocity=None) -> Catch:
    """Catch the bar with the palm at state ``(q, qd)`` of ``model`` and hand over: the
    next swing's state in ``target`` (default ``model`` itself, its arms exchanged by the
    mirror map), with the energy and angular-momentum books of the catch. From flight
    (issue 28) ``model.anchor`` is the root joint's position and ``base_velocity`` (2,)
    m/s its velocity; the impulse is the same, at the palm only."""
    target = model if target is None else target
    dtype = model.mass.dtype
    q, qd = jnp.asarray(q, dtype), jnp.asarray(qd, dtype)
    vb = jnp.zeros(2, dtype) if base_velocity is None else jnp.asarray(base_velocity, dtype)
    anchor, qn, qd_after, qd_before, v, books, c, vc = _jitted_catch(model, target)(
        model.anchor, q, qd, vb)
    ke_before, ke_after, l_before, l_after, pm_ke, pm_loss = (float(x)
                                                              for x in np.asarray(books))
    return Catch(anchor=np.asarray(anchor), q=np.asarray(qn), qd=np.asarray(qd_after),
                 qd_before=np.asarray(qd_before), palm_velocity=np.asarray(v),
                 kinetic_before=ke_before, kinetic_after=ke_after,
                 energy_lost=ke_before - ke_after, momentum_before=l_before,
                 momentum_after=l_after, com=np.asarray(c), com_velocity=np.asarray(vc),
                 point_mass_kinetic=pm_ke, point_mass_loss=pm_loss)

"""Control-point sets: the open-loop controller, the control-point file and transfer.

A :class:`ControlPoints` holds ``n`` cubic B-spline control points (N m) for each of a
set of actuated joints over one control interval (thesis §5.1, §6.2). It is the
hand-over format between controllers, searches, the CLI and the editor (thesis §7.1
"control-point transfer").

File format (JSON, ``"format": "jaxbrach-control-points"``, ``"version": 1``)::

    {
      "format": "jaxbrach-control-points", "version": 1,
      "model": "nine_link",                    # model name the joints belong to
      "interval_s": [0.0, 1.0],                # control interval [t0, t1], s
      "joints": ["RUA", "TRK", ...],           # actuated joints, one row of points each
      "units": {"points": "N m", "interval_s": "s"},
      "points": [[...], [...], ...],           # len(joints) rows of n numbers, N m
      "provenance": {"made_by": "...", "config": "...", "created": "...", ...}
    }

Torques reach the dynamics through the simulator, which zeroes passive joints and
saturates at ``±torque_limit`` with ``jnp.clip`` (gradient zero while saturated).
"""

from __future__ import annotations

import datetime as _dt
import json

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._errors import ConfigError
from .._toml import finite, read_json
from ..model import Model
from ._bspline import basis, basis_matrix, degree

FORMAT = "jaxbrach-control-points"
VERSION = 1


class ControlPoints(eqx.Module):
    """B-spline control points for some joints of a model over ``[t0, t1]``."""

    points: Array                 # (J, n) N m
    t0: Array                     # () s
    t1: Array                     # () s
    joints: tuple[int, ...] = eqx.field(static=True)  # model joint index of each row
    model_name: str = eqx.field(static=True, default="")

    @property
    def n_points(self) -> int:
        return self.points.shape[-1]

    def with_points(self, points) -> ControlPoints:
        return eqx.tree_at(lambda c: c.points, self, jnp.asarray(points, self.points.dtype))


def make_control_points(model: Model, joints, n_points: int, interval, value=0.0
                        ) -> ControlPoints:
    """A constant set (all points ``value`` N m) for the named (or indexed) joints."""
    idx = _joint_indices(model, joints, "joints", "<arguments>")
    degree(n_points)
    t0, t1 = (float(x) for x in interval)
    if not t1 > t0:
        raise ValueError(f"interval: expected t0 < t1 in s, got {interval}")
    dtype = model.mass.dtype
    return ControlPoints(points=jnp.full((len(idx), n_points), value, dtype),
                         t0=jnp.asarray(t0, dtype), t1=jnp.asarray(t1, dtype),
                         joints=tuple(idx), model_name=model.name)


def curve_torque(cp: ControlPoints, n_joints: int, t) -> Array:
    """(n_joints,) N m: the curves at ``t`` scattered into the model's joint vector."""
    vals = cp.points @ basis(t, cp.n_points, cp.t0, cp.t1)
    return jnp.zeros(n_joints, vals.dtype).at[jnp.asarray(cp.joints)].set(vals)


def open_loop(t, q, qd, cp: ControlPoints) -> Array:
    """Controller playing ``cp`` open loop: ``simulate(..., controller=open_loop, params=cp)``."""
    return curve_torque(cp, q.shape[0], t).astype(q.dtype)


def fit_control_points(times, torques, n_points: int, interval, joints,
                       model_name: str = "") -> ControlPoints:
    """Least-squares B-spline fit of recorded torques (thesis §7.1 control-point transfer).

    ``times`` (T,) s and ``torques`` (T, J) N m of the joints ``joints`` (indices) are
    fitted over ``interval`` (samples outside it are ignored): minimises
    ``sum_t |B(t) P^T - tau(t)|^2`` per joint.
    """
    t = np.asarray(times, float)
    tau = np.asarray(torques, float)
    t0, t1 = (float(x) for x in interval)
    inside = (t >= t0) & (t <= t1)
    if inside.sum() < n_points:
        raise ValueError(f"fit: {inside.sum()} samples inside {interval} s, need at least "
                         f"{n_points}")
    B = np.asarray(basis_matrix(t[inside], n_points, t0, t1))
    P, *_ = np.linalg.lstsq(B, tau[inside], rcond=None)
    dtype = jnp.asarray(np.asarray(times)).dtype
    return ControlPoints(points=jnp.asarray(P.T, dtype), t0=jnp.asarray(t0, dtype),
                         t1=jnp.asarray(t1, dtype), joints=tuple(int(j) for j in joints),
                         model_name=model_name)


def _joint_indices(model: Model, joints, field: str, source: str) -> list[int]:
    idx = []
    for j in joints:
        if isinstance(j, str):
            if j not in model.names:
                raise ConfigError(source, field, f"joint names of model {model.name!r}, one of "
                                  f"{list(model.names)}", j)
            j = model.names.index(j)
        if not 0 <= int(j) < model.n:
            raise ConfigError(source, field, f"joint indices below {model.n}", j)
        if not model.actuated[int(j)]:
            raise ConfigError(source, field, "actuated joints only (a passive joint takes no "
                              "torque)", model.names[int(j)])
        idx.append(int(j))
    if len(set(idx)) != len(idx):
        raise ConfigError(source, field, "each joint once", [model.names[i] for i in idx])
    return idx


def control_points_to_dict(cp: ControlPoints, model: Model, provenance: dict | None = None
                           ) -> dict:
    prov = {"created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    prov.update(provenance or {})
    return {"format": FORMAT, "version": VERSION, "model": model.name,
            "interval_s": [float(cp.t0), float(cp.t1)],
            "joints": [model.names[j] for j in cp.joints],
            "units": {"points": "N m", "interval_s": "s"},
            "points": np.asarray(cp.points, float).tolist(), "provenance": prov}


def save_control_points(path, cp: ControlPoints, model: Model, provenance: dict | None = None
                        ) -> None:
    """Write ``cp`` atomically as a control-point file (format in the module docstring)."""
    from ..io import atomic_write_text

    atomic_write_text(path, json.dumps(control_points_to_dict(cp, model, provenance),
                                       indent=2) + "\n")


def load_control_points(path, model: Model) -> tuple[ControlPoints, dict]:
    """Read and validate a control-point file for ``model``; returns (set, provenance)."""
    t = read_json(path, "control-point file")
    data, src = t.data, t.source
    if data.get("format") != FORMAT:
        raise t.error("format", f'"{FORMAT}"', data.get("format"))
    if data.get("version") != VERSION:
        raise t.error("version", str(VERSION), data.get("version"))
    if data.get("model") != model.name:
        raise t.error("model", f"{model.name!r} (the model it is played on)", data.get("model"))
    iv = t.numbers("interval_s", length=2)
    if not iv[1] > iv[0]:
        raise t.error("interval_s", "[t0, t1] in s with t0 < t1", list(iv))
    joints = data.get("joints")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
        raise ConfigError(src, "joints", "a non-empty list of joint names (strings)", joints)
    idx = _joint_indices(model, joints, "joints", src)
    pts = data.get("points")
    ok = (isinstance(pts, list) and len(pts) == len(joints) and all(
        isinstance(r, list) and len(r) == len(pts[0]) and all(finite(x) is not None for x in r)
        for r in pts))
    if not ok:
        raise ConfigError(src, "points", f"{len(joints)} rows (one per joint) of the same "
                          "number of finite numbers (N m)", pts)
    try:
        degree(len(pts[0]))
    except ValueError:
        raise ConfigError(src, "points", "at least 2 control points per joint",
                          len(pts[0])) from None
    prov = data.get("provenance", {})
    if not isinstance(prov, dict):
        raise t.error("provenance", "a JSON object (where the points came from)", prov)
    dtype = model.mass.dtype
    pts = [[finite(x) for x in r] for r in pts]
    cp = ControlPoints(points=jnp.asarray(pts, dtype), t0=jnp.asarray(iv[0], dtype),
                       t1=jnp.asarray(iv[1], dtype), joints=tuple(idx), model_name=model.name)
    return cp, dict(prov)

"""Perturbed scenes for ``jaxbrach robustness``: parse ``--perturb`` specs and write each
perturbed start as a copy of the experiment (and model) config.

A spec is ``name=v1,v2,...``; every value is one perturbed scene (one at a time, the
others nominal). Names and units:

* ``target_x``, ``target_y`` — move the target bar, m;
* ``rear_x``, ``rear_y`` — move the rear bar, m; the starting palm follows it: the
  grasping arm (the grasp link and its parent) is re-solved by two-link inverse
  kinematics with the same elbow bend (a model whose grasping arm is one link, the
  3-link, cannot follow and is refused);
* ``pose`` (every joint) or ``pose_<JOINT>`` — add degrees to the starting angle (the
  rear bar moves to the new starting palm: the start is on both bars);
* ``mass`` (every segment) or ``mass_<LINK>`` — scale the segment's mass by ``1 + v/100``
  (percent); its inertia scales alike (same shape, denser);
* ``dt`` — the time step, s (replaces every run's step: the experiment copies'
  ``dt_s`` and a search copy's ``[solver]``; searches keep their control interval and
  phase times).

A perturbed scene is a directory with ``experiment.toml`` (the resolved start config)
and, for a mass change, ``model.toml``; the search config copy points at them, so every
run is reproducible from its files.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError
from ..dynamics import absolute_angles, link_frames, palm

#: spec name -> (unit, bound on |value|)
FIELDS = {"target_x": ("m", 1.0), "target_y": ("m", 1.0), "rear_x": ("m", 0.5),
          "rear_y": ("m", 0.5), "pose": ("deg", 45.0), "mass": ("%", 90.0),
          "dt": ("s", 0.02)}
SOURCE = "--perturb"


@dataclass(frozen=True)
class Perturbation:
    """One perturbed scene: ``field`` (a :data:`FIELDS` name, ``pose_<J>`` or
    ``mass_<L>``) changed by ``value`` (its unit: m, deg, %, or s for ``dt``)."""

    field: str
    value: float

    @property
    def kind(self) -> str:
        return self.field.split("_")[0] if self.field.startswith(("pose", "mass")) \
            else self.field

    @property
    def unit(self) -> str:
        return FIELDS[self.kind][0]

    @property
    def label(self) -> str:
        """Short, file-name safe: ``target_x+0.05``, ``mass_TRK-10%``, ``dt=0.0025``."""
        if self.field == "dt":
            return f"dt={self.value:g}"
        unit = {"m": "", "deg": "deg", "%": "%"}[self.unit]
        return f"{self.field}{self.value:+g}{unit}"


def parse_perturbations(specs: list[str], model) -> list[Perturbation]:
    """Perturbations of ``specs`` (module docstring) for ``model``; a bad spec raises
    :class:`ConfigError` naming it and what was expected (one line)."""
    out: list[Perturbation] = []
    names = list(model.names)
    for spec in specs:
        m = re.fullmatch(r"\s*([A-Za-z_]+)\s*=\s*(.+)", spec)
        if not m:
            raise ConfigError(SOURCE, repr(spec), "name=v1,v2,... with name one of "
                              f"{sorted(FIELDS)} or pose_<joint>, mass_<link>")
        name, values = m[1], m[2]
        kind = name
        if name.startswith(("pose_", "mass_")):
            kind, joint = name.split("_", 1)
            if joint not in names:
                raise ConfigError(SOURCE, name, f"a joint of model {model.name} after "
                                  f"{kind}_ (one of {names})", joint)
        if kind not in FIELDS:
            raise ConfigError(SOURCE, name, f"one of {sorted(FIELDS)} or pose_<joint>, "
                              "mass_<link>", name)
        if kind.startswith("rear") and model.parents[model.grasp_link] < 0:
            raise ConfigError(SOURCE, name, "a model whose grasping arm has two links (the "
                              "palm follows the rear bar by inverse kinematics); move the "
                              "start with pose_<joint> instead", model.name)
        unit, bound = FIELDS[kind]
        vals = []
        for text in values.split(","):
            try:
                v = float(text)
            except ValueError:
                raise ConfigError(SOURCE, name, f"comma-separated numbers ({unit})",
                                  text) from None
            lo = 1e-5 if kind == "dt" else -bound
            if not (math.isfinite(v) and lo <= v <= bound) or (kind != "dt" and v == 0):
                what = (f"a time step in [{lo}, {bound}] s" if kind == "dt" else
                        f"a non-zero change within +-{bound} {unit}")
                raise ConfigError(SOURCE, name, what, text)
            vals.append(v)
        for v in vals:
            p = Perturbation(name, v)
            if p in out:
                raise ConfigError(SOURCE, name, "each value once", v)
            out.append(p)
    if not out:
        raise ConfigError(SOURCE, "<specs>", "at least one perturbation, e.g. "
                          "target_x=-0.1,0.1")
    return out


def _reach(model, q: np.ndarray, point: np.ndarray) -> np.ndarray:
    """``q`` with the grasping arm (grasp link g, its parent u) re-solved so the palm is
    at ``point`` (m), keeping the elbow's bend sign; raises ``ValueError`` out of reach."""
    g = model.grasp_link
    u = model.parents[g]
    fr = link_frames(model, jnp.asarray(q))
    base = np.asarray(fr["proximal"][u])
    l1, l2 = float(model.length[u]), float(model.length[g])
    d = point - base
    r = float(np.linalg.norm(d))
    c2 = (r * r - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if not -1.0 < c2 < 1.0:
        raise ValueError(f"the rear bar at {np.round(point, 4).tolist()} m is out of the "
                         f"grasping arm's reach ({l1 + l2:.3f} m from the shoulder)")
    sign = 1.0 if q[g] >= 0 else -1.0
    bend = sign * math.acos(c2)
    heading = math.atan2(d[0], -d[1])
    upper_abs = heading - math.atan2(l2 * math.sin(bend), l1 + l2 * math.cos(bend))
    pu = model.parents[u]
    parent_abs = float(absolute_angles(model, jnp.asarray(q))[pu]) if pu >= 0 else 0.0
    out = q.copy()
    out[u] = upper_abs - parent_abs
    out[g] = bend
    got = np.asarray(palm(model, jnp.asarray(out)))
    if np.linalg.norm(got - point) > 1e-6:
        raise ValueError("inverse kinematics of the grasping arm missed the rear bar by "
                         f"{np.linalg.norm(got - point):.2e} m")
    return out


def perturbed_start(resolved: dict, model_dict: dict, model, p: Perturbation | None
                    ) -> tuple[dict, dict | None]:
    """``(experiment dict, model dict or None)``: the resolved experiment config
    (``FreeSwingConfig.resolved()``) with ``p`` applied; a model dict when masses change.
    ``None`` for ``p``: the nominal start."""
    import copy

    exp = copy.deepcopy(resolved)
    if p is None:
        return exp, None
    sc, ini = exp["scene"], exp["initial"]
    kind, v = p.kind, p.value
    q = np.radians(np.asarray(ini["pose_deg"], float))
    if kind in ("target_x", "target_y"):
        sc["target_bar"][0 if kind == "target_x" else 1] += v
    elif kind in ("rear_x", "rear_y"):
        rear = np.asarray(sc["rear_bar"], float)
        rear[0 if kind == "rear_x" else 1] += v
        try:
            q = _reach(model, q, rear)
        except ValueError as exc:
            raise ConfigError(SOURCE, p.field, f"a rear bar the palm can reach ({exc})",
                              v) from None
        sc["rear_bar"] = rear.tolist()
        ini["pose_deg"] = np.degrees(q).tolist()
    elif kind == "pose":
        idx = range(model.n) if p.field == "pose" else [model.index(p.field[5:])]
        for j in idx:
            q[j] += math.radians(v)
        ini["pose_deg"] = np.degrees(q).tolist()
        sc.pop("rear_bar", None)  # placed at the new starting palm by the loader
    elif kind == "mass":
        md = copy.deepcopy(model_dict)
        for link in md["links"]:
            if p.field == "mass" or link["name"] == p.field[5:]:
                link["mass"] *= 1 + v / 100
                link["inertia"] *= 1 + v / 100
        return exp, md
    elif kind == "dt":
        exp["experiment"]["dt_s"] = v
    return exp, None

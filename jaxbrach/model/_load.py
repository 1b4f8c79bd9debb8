"""Load and validate a link-tree model from TOML (configs/models/*.toml).

Format (SI units; angles in degrees)::

    name = "three_link"
    gravity = 9.81               # m/s^2, default 9.81
    anchor = [0.0, 0.0]          # m, the holding bar (root pivot), default the origin
    [sensors]                    # link names: grasping palm, trunk, holding arm
    grasp_link = "LA"
    trunk_link = "TK"
    shoulder_link = "RA"
    [[links]]                    # one per link; exactly one without 'parent' (the root)
    name = "TK"
    parent = "RA"                # omitted on the root link
    attach = 1.0                 # fraction along the parent (not on the root)
    length = 0.92                # m
    mass = 6.43                  # kg
    com = 0.5                    # fraction of the length from the proximal joint
    radius = 0.08                # m, uniform solid cylinder; or inertia = ... kg m^2
    actuated = true
    torque_limit = 40.0          # N m, actuated joints (0 or absent on passive ones)
    angle_limits_deg = [-150.0, 150.0]   # reported, not enforced; default +-360

Every number must be finite and within the physically plausible bounds of
:data:`BOUNDS` (a wrong value is a typo, not a creature): gravity 0-100 m/s^2,
anchor within 1000 m of the origin, link length 1 mm-100 m, mass 0.1 g-10 t, inertia
1e-10-1e4 kg m^2, radius up to 10 m, torque limit up to 1e5 N m, at most
:data:`MAX_LINKS` links.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._configs import resolve_config
from .._toml import Table, read_toml
from ._model import Model, to_device

_TOP_KEYS = {"name", "description", "gravity", "anchor", "sensors", "links"}
_LINK_KEYS = {"name", "parent", "attach", "length", "mass", "com", "inertia", "radius",
              "actuated", "angle_limits_deg", "torque_limit"}
_SENSOR_KEYS = {"grasp_link", "trunk_link", "shoulder_link"}

#: (lower, upper) bounds of the model's numbers; lower None: any positive value
BOUNDS = {"gravity": (None, 100.0, "m/s^2"), "anchor": (-1e3, 1e3, "m"),
          "length": (1e-3, 100.0, "m"), "mass": (1e-4, 1e4, "kg"),
          "inertia": (1e-10, 1e4, "kg m^2"), "radius": (None, 10.0, "m"),
          "torque_limit": (None, 1e5, "N m")}
MAX_LINKS = 32  # the dynamics are unrolled per link: compile time grows with n^3


def _bounded(t: Table, key: str, default=None) -> float:
    lo, hi, unit = BOUNDS[key]
    kw = {} if default is None else {"default": default}
    return t.number(key, **kw, positive=lo is None, lo=lo, hi=hi, unit=unit)


def resolve_model_path(name_or_path: str | Path) -> Path:
    """A shipped model name (``"nine_link"``) or a path to a TOML file."""
    if Path(name_or_path).exists():
        return Path(name_or_path)
    return resolve_config(name_or_path, "models", field="<model>",
                          expected="a model file or a shipped model name")


def load_model(name_or_path: str | Path) -> Model:
    """Load a model by shipped name (``"three_link"``, ``"nine_link"``) or TOML path.

    Raises :class:`~jaxbrach.ConfigError` (a ``ValueError``) naming the file and
    field on any malformed entry.
    """
    path = resolve_model_path(name_or_path)
    return model_from_table(read_toml(path))


def model_from_table(t: Table) -> Model:
    """Validate a parsed model table and build the :class:`Model` pytree."""
    t.check_keys(_TOP_KEYS)
    name = t.string("name")
    gravity = _bounded(t, "gravity", 9.81)
    lo, hi, unit = BOUNDS["anchor"]
    anchor = t.numbers("anchor", (0.0, 0.0), length=2, lo=lo, hi=hi, unit=unit)
    links = t.tables("links")
    if len(links) > MAX_LINKS:
        raise t.error("links", f"at most {MAX_LINKS} links", f"{len(links)} links")

    names: list[str] = []
    for lk in links:
        lk.check_keys(_LINK_KEYS)
        nm = lk.string("name")
        if not nm:
            raise lk.error("name", "a non-empty string", nm)
        if nm in names:
            raise lk.error("name", "a name not used by another link", nm)
        names.append(nm)

    parents: list[int] = []
    for lk in links:
        if "parent" not in lk:
            parents.append(-1)
            continue
        pn = lk.string("parent")
        if pn not in names:
            raise lk.error("parent", f"the name of another link, one of {names}", pn)
        if pn == lk.data["name"]:
            raise lk.error("parent", "a different link (a link cannot be its own parent)", pn)
        parents.append(names.index(pn))
    roots = [i for i, p in enumerate(parents) if p < 0]
    if len(roots) != 1:
        raise t.error("links", "exactly one root link (one link without 'parent')",
                      f"{len(roots)} roots: {[names[i] for i in roots]}")
    for i in range(len(links)):
        seen, k = set(), i
        while k >= 0:
            if k in seen:
                raise links[i].error("parent", "a tree without cycles",
                                     f"cycle through {[names[j] for j in sorted(seen)]}")
            seen.add(k)
            k = parents[k]

    cols: dict[str, list[float]] = {
        k: [] for k in ("mass", "length", "com", "inertia", "attach", "tau", "lo", "hi")}
    actuated: list[bool] = []
    for i, lk in enumerate(links):
        length = _bounded(lk, "length")
        mass = _bounded(lk, "mass")
        com = lk.number("com", lo=0.0, hi=1.0)
        if ("inertia" in lk) == ("radius" in lk):
            raise lk.error("inertia", "exactly one of 'inertia' (kg m^2 about the COM) or "
                           "'radius' (m, uniform solid cylinder)", "both" if "inertia" in lk
                           else "neither")
        if "inertia" in lk:
            inertia = _bounded(lk, "inertia")
        else:
            r = _bounded(lk, "radius")
            inertia = mass * (3 * r * r + length * length) / 12.0
        if parents[i] < 0:
            if "attach" in lk:
                raise lk.error("attach", "no 'attach' on the root link (it hangs from the anchor)",
                               lk.data["attach"])
            attach = 0.0
        else:
            attach = lk.number("attach", lo=0.0, hi=1.0)
        act = lk.boolean("actuated")
        if act:
            tau = _bounded(lk, "torque_limit")
        elif "torque_limit" in lk and lk.number("torque_limit", nonneg=True) != 0.0:
            raise lk.error("torque_limit", "0 or no 'torque_limit' on a passive joint",
                           lk.data["torque_limit"])
        else:
            tau = 0.0
        lo, hi = lk.numbers("angle_limits_deg", (-360.0, 360.0), length=2)
        if not lo < hi:
            raise lk.error("angle_limits_deg", "[lower, upper] with lower < upper", [lo, hi])
        for key, v in (("mass", mass), ("length", length), ("com", com * length),
                       ("inertia", inertia), ("attach", attach), ("tau", tau),
                       ("lo", math.radians(lo)), ("hi", math.radians(hi))):
            cols[key].append(v)
        actuated.append(act)
    sensors = t.table("sensors")
    sensors.check_keys(_SENSOR_KEYS)
    sens: dict[str, int] = {}
    for key in sorted(_SENSOR_KEYS):
        ln = sensors.string(key)
        if ln not in names:
            raise sensors.error(key, f"a link name, one of {names}", ln)
        sens[key] = names.index(ln)

    arr = {k: to_device(v) for k, v in cols.items()}
    return Model(mass=arr["mass"], length=arr["length"], com=arr["com"], inertia=arr["inertia"],
                 attach=arr["attach"], torque_limit=arr["tau"], angle_lower=arr["lo"],
                 angle_upper=arr["hi"], anchor=to_device(anchor), gravity=to_device(gravity),
                 name=name, names=tuple(names), parents=tuple(parents), actuated=tuple(actuated),
                 grasp_link=sens["grasp_link"], trunk_link=sens["trunk_link"],
                 shoulder_link=sens["shoulder_link"])


def model_to_dict(model: Model) -> dict:
    """The TOML-ready table of ``model`` (inverse of :func:`model_from_table`)."""

    f = {k: np.asarray(getattr(model, k), dtype=float) for k in
         ("mass", "length", "com", "inertia", "attach", "torque_limit", "angle_lower",
          "angle_upper")}
    links = []
    for i, nm in enumerate(model.names):  # full precision: a resolved model reruns exactly
        d = {"name": nm}
        if model.parents[i] >= 0:
            d["parent"] = model.names[model.parents[i]]
            d["attach"] = float(f["attach"][i])
        d.update(length=float(f["length"][i]), mass=float(f["mass"][i]),
                 com=float(f["com"][i] / f["length"][i]), inertia=float(f["inertia"][i]),
                 actuated=bool(model.actuated[i]))
        if model.actuated[i]:
            d["torque_limit"] = float(f["torque_limit"][i])
        d["angle_limits_deg"] = [math.degrees(f["angle_lower"][i]),
                                 math.degrees(f["angle_upper"][i])]
        links.append(d)
    return {"name": model.name, "gravity": float(model.gravity),
            "anchor": [float(x) for x in np.asarray(model.anchor)],
            "sensors": {"grasp_link": model.names[model.grasp_link],
                        "trunk_link": model.names[model.trunk_link],
                        "shoulder_link": model.names[model.shoulder_link]},
            "links": links}

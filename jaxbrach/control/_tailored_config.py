"""Load a tailored controller from TOML (configs/controllers/*.toml).

Format (angles in DEGREES, velocities in deg/s, gains in N m/rad and N m s/rad)::

    [controller]
    kind = "tailored"
    model = "nine_link"          # the model the joint names belong to
    release_s = 0.0              # HLD (both hands hold) until then; 0 = release at once
    elbow = -1                   # bend sign of the reach_target IK (LLA relative to LUA)
    alert = "scene"              # GRP's alert angle: the scene's alert_angle_deg, or
                                 # "reach": computed from the target bar (see _tailored)
    alert_lead_deg = 30.0        # with alert = "reach": GRP this far before the reach angle
    hysteresis_m_s = 0.02        # dead band of the swing direction (COM x-velocity, m/s)

    [hold]                       # holding-bar control, eq. 4.9 (used while t < release_s)
    kp = [3000.0, 3000.0]        # N/m
    kd = [15.0, 15.0]            # N s/m

    [phases.SFD]                 # one inline table per actuated joint, every phase
    TRK = { angle_deg = 0.0, kp = 60.0, kd = 4.0, velocity_deg_s = 0.0 }
    LUA = { angle_deg = "point_at_target", kp = 20.0, kd = 1.0 }

Phases SFD, SFU and GRP are required, HLD when ``release_s > 0``; SBD defaults to the
SFD table and SBU to the SFU table (the same intent: extend going down, contract going
up, thesis §3.1.3–3.1.4). ``angle_deg`` is a number or a rule: ``"trunk_vertical"``,
``"point_at_target"``, ``"reach_target"`` (see ``_tailored``). ``velocity_deg_s``
defaults to 0. Bounds: ``release_s`` up to 1000 s, ``angle_deg`` within +-720,
``velocity_deg_s`` within +-36000, ``0 <= kp <= 1e6`` N m/rad, ``0 <= kd <= 1e5`` N m s/rad,
``alert_lead_deg`` within 0-180 (required with ``alert = "reach"``, refused without),
``hysteresis_m_s`` within 0-1 (default :data:`DEFAULT_HYSTERESIS`), hold gains as in an
experiment's ``[hold]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._configs import config_file
from .._toml import Table, read_toml
from ..model import Model, Scene
from ._tailored import ALERT_RULES, PHASES, RULES, TailoredParams

_NAMES = [p.name for p in PHASES]
#: m/s, the swing direction's dead band when a controller file gives none (``_tailored``):
#: passed in ~5 ms by the COM's x-acceleration at a turning point (several m/s^2)
DEFAULT_HYSTERESIS = 0.02
_JOINT_KEYS = {"angle_deg", "kp", "kd", "velocity_deg_s"}


@dataclass(frozen=True)
class TailoredConfig:
    """A validated tailored controller (gains per phase and joint) and its hold gains."""

    source: str
    model_name: str
    release: float
    elbow: int
    hold_kp: tuple[float, float]
    hold_kd: tuple[float, float]
    table: dict  # phase name -> joint name -> {angle (rad or rule), kp, kd, velocity}
    alert: str = "scene"      # one of ALERT_RULES
    alert_lead: float = 0.0   # rad, with alert "reach"
    hysteresis: float = DEFAULT_HYSTERESIS  # m/s

    def params(self, model: Model, scene: Scene) -> TailoredParams:
        n = model.n
        kp, kd, ang, vel = (np.zeros((len(PHASES), n)) for _ in range(4))
        rules = []
        for r, ph in enumerate(_NAMES):
            row = ["fixed"] * n
            for jn, e in self.table[ph].items():
                j = model.index(jn)
                kp[r, j], kd[r, j], vel[r, j] = e["kp"], e["kd"], e["velocity"]
                if isinstance(e["angle"], str):
                    row[j] = e["angle"]
                else:
                    ang[r, j] = e["angle"]
            rules.append(tuple(row))
        dt = model.mass.dtype
        return TailoredParams(
            kp=jnp.asarray(kp, dt), kd=jnp.asarray(kd, dt), angle=jnp.asarray(ang, dt),
            velocity=jnp.asarray(vel, dt), target=jnp.asarray(scene.target_bar, dt),
            release=jnp.asarray(self.release, dt),
            alert_radius=jnp.asarray(scene.alert_radius, dt),
            alert_angle=jnp.asarray(scene.alert_angle, dt),
            alert_lead=jnp.asarray(self.alert_lead, dt),
            hysteresis=jnp.asarray(self.hysteresis, dt), rules=tuple(rules),
            elbow=self.elbow, alert_rule=self.alert)

    def resolved(self) -> dict:
        phases = {}
        for ph, joints in self.table.items():
            phases[ph] = {jn: {"angle_deg": e["angle"] if isinstance(e["angle"], str)
                               else math.degrees(e["angle"]), "kp": e["kp"], "kd": e["kd"],
                               "velocity_deg_s": math.degrees(e["velocity"])}
                          for jn, e in joints.items()}
        c = {"kind": "tailored", "model": self.model_name, "release_s": self.release,
             "elbow": self.elbow, "alert": self.alert, "hysteresis_m_s": self.hysteresis}
        if self.alert == "reach":
            c["alert_lead_deg"] = math.degrees(self.alert_lead)
        return {"controller": c,
                "hold": {"kp": list(self.hold_kp), "kd": list(self.hold_kd)},
                "phases": phases}


def _joint_entry(t: Table) -> dict:
    t.check_keys(_JOINT_KEYS)
    a = t.data.get("angle_deg")
    if isinstance(a, str):
        angle = t.string("angle_deg", choices=set(RULES) - {"fixed"})
    else:
        angle = math.radians(t.number("angle_deg", lo=-720.0, hi=720.0, unit="deg"))
    return {"angle": angle, "kp": t.number("kp", nonneg=True, hi=1e6, unit="N m/rad"),
            "kd": t.number("kd", nonneg=True, hi=1e5, unit="N m s/rad"),
            "velocity": math.radians(t.number("velocity_deg_s", 0.0, lo=-36000.0, hi=36000.0,
                                              unit="deg/s"))}


def tailored_from_table(t: Table, model: Model) -> TailoredConfig:
    t.check_keys({"controller", "hold", "phases"})
    c = t.table("controller")
    c.check_keys({"kind", "model", "release_s", "elbow", "alert", "alert_lead_deg",
                  "hysteresis_m_s", "description"})
    kind = c.string("kind")
    if kind != "tailored":
        raise c.error("kind", '"tailored"', kind)
    mname = c.string("model")
    if mname != model.name:
        raise c.error("model", f"the experiment's model {model.name!r}", mname)
    release = c.number("release_s", 0.0, nonneg=True, hi=1000.0, unit="s")
    elbow = c.integer("elbow", -1)
    if elbow not in (-1, 1):
        raise c.error("elbow", "-1 or 1", elbow)
    alert = c.string("alert", "scene", choices=set(ALERT_RULES))
    if alert == "reach":
        if "alert_lead_deg" not in c:
            raise c.error("alert_lead_deg", 'a lead in degrees (0-180) with alert = "reach"',
                          "nothing (missing)")
        lead = math.radians(c.number("alert_lead_deg", lo=0.0, hi=180.0, unit="deg"))
    else:
        if "alert_lead_deg" in c:
            raise c.error("alert_lead_deg", 'nothing unless alert = "reach" (the scene\'s '
                          "alert angle is used)", c.data["alert_lead_deg"])
        lead = 0.0
    hysteresis = c.number("hysteresis_m_s", DEFAULT_HYSTERESIS, nonneg=True, hi=1.0,
                          unit="m/s")
    h = t.table("hold", {})
    h.check_keys({"kp", "kd"})
    hold_kp = h.numbers("kp", (3000.0, 3000.0), length=2, lo=0.0, hi=1e7, unit="N/m")
    hold_kd = h.numbers("kd", (15.0, 15.0), length=2, lo=0.0, hi=1e5, unit="N s/m")
    ph = t.table("phases")
    ph.check_keys(set(_NAMES))
    actuated = [nm for nm, a in zip(model.names, model.actuated) if a]
    table: dict = {}
    required = ["SFD", "SFU", "GRP"] + (["HLD"] if release > 0 else [])
    for name in _NAMES:
        if name not in ph:
            if name in required:
                raise ph.error(name, f"a table of gains for phase {name}", "nothing (missing)")
            continue
        pt = ph.table(name)
        pt.check_keys(set(model.names))
        entries = {}
        for jn in actuated:
            if jn not in pt:
                raise pt.error(jn, f"gains for actuated joint {jn}", "nothing (missing)")
            entries[jn] = _joint_entry(pt.table(jn))
        for jn in pt.keys():
            if jn not in actuated:
                raise pt.error(jn, "an actuated joint (a passive joint takes no torque)", jn)
        table[name] = entries
    table.setdefault("SBD", table["SFD"])
    table.setdefault("SBU", table["SFU"])
    table.setdefault("HLD", {jn: {"angle": 0.0, "kp": 0.0, "kd": 0.0, "velocity": 0.0}
                             for jn in actuated})
    for name, entries in table.items():
        reach = [jn for jn, e in entries.items() if e["angle"] == "reach_target"]
        g = model.names[model.grasp_link]
        u = model.parents[model.grasp_link]
        pair = {g, model.names[u]} if u >= 0 else {g}
        if reach and set(reach) != pair:
            raise ph.error(f"{name}", f"'reach_target' on exactly the grasping arm's two links "
                           f"{sorted(pair)}", sorted(reach))
    return TailoredConfig(source=t.source, model_name=mname, release=release, elbow=elbow,
                          hold_kp=hold_kp, hold_kd=hold_kd, table=table, alert=alert,
                          alert_lead=lead, hysteresis=hysteresis)


def load_tailored(path: str | Path, model: Model) -> TailoredConfig:
    """Read and validate a tailored-controller TOML for ``model``; ``path`` may be a
    shipped name (``"nine_link_tailored"``)."""
    return tailored_from_table(read_toml(config_file(path, "controllers")), model)

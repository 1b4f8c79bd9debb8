"""The shipped models fitted to the thesis's free swing (thesis §8.1) by least squares
through the rollout.

Per model (bounds and starting values in the ``POSE*`` and ``SEGMENTS*`` tables):

* the starting pose's free joint angles; the grasping arm follows by closed-form inverse
  kinematics that puts its palm on the rear bar (9-link: two-link IK of LUA/LLA with the
  elbow bent; 3-link: LA reaches back to bar height, which fixes the rear bar);
* the bars: the 9-link's rear-bar spacing and target x; the 3-link's target is its rear bar
  mirrored (the thesis gives no distance figure for it). All bars sit at y = 0;
* segment lengths and masses as scale factors on lar-gibbon values (left and right share
  them), the 9-link's COM fractions too (the 3-link's links are uniform, thesis §3.2.1).

Bounded values are sigmoids of unbounded ones. The residuals compare
``experiments.swing_features`` with the thesis figures in units of their tolerance, plus
hinge guards that vanish in the feasible region (reach, mass band, no grasp, well separated
extrema, joints near their anatomical ranges) and a weak prior towards the lar gibbon.
``optimistix.LevenbergMarquardt`` runs from the best points of a seeded sample; each
solution is re-run at dt/2 and with a nudged pose, and a robust one is kept (:func:`fit`).

The pieces here compute; ``jaxbrach calibrate`` writes the configs (:func:`model_toml`,
:func:`experiment_toml`), re-checks them as loaded from disk (:func:`verify`) and writes
the report (:func:`report`, :func:`plot_png`). Everything runs in float64.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._defaults import DEFAULT_DT
from .._toml import Table
from ..dynamics import link_frames, shoulder
from ..experiments import (
    THESIS_FREE_SWING,
    energy_series,
    load_free_swing,
    palm_distance_series,
    swing_features,
)
from ..io import atomic_write_text
from ..model import Scene, model_from_table
from ..sim import RK4, simulate

#: the command that regenerates the calibration, named in what it writes
COMMAND = "jaxbrach calibrate"


def _quiet(msg: str) -> None:
    """The default progress callback: says nothing."""
DEG = math.pi / 180

# Tolerances of the comparison (the tests use the same): relative on energies, absolute
# on heights/distances (m) and times (s).
TOL_ENERGY_REL, TOL_LENGTH, TOL_TIME = 0.05, 0.02, 0.03
MASS_BAND = (5.5, 7.5)  # kg, lar gibbon (Hylobates lar) adult body mass
DURATION = 1.0          # s, see THESIS_WINDOW_NOTE
# s, the RK4 step of the fit, pinned in the written configs (dt_s): jaxbrach.DEFAULT_DT when
# the models were calibrated and the thesis's 5-ms frame. Every fit is re-checked at DT/2.
DT = 0.005
THESIS_WINDOW_NOTE = (
    "The thesis's runs appear to be 1 s long: every time it reports is a multiple of 5 ms "
    "and the last one, 0.995 s (the 9-link's highest COM), is the 200th 5-ms frame. Its "
    "'highest potential energy' after release is then the highest COM within the first "
    "second, whether or not the body is still rising at the end. The shipped free-swing "
    "experiments run for 1.0 s so that `swing_features` measures the same window; the "
    "Notes give what 1.2 s would change (only the highest COM after the lowest point, and "
    "only for the 3-link, whose COM is still rising at 1 s).")


def tolerance(key: str, value: float) -> float:
    if key.endswith("_J"):
        return TOL_ENERGY_REL * abs(value)
    if key.endswith("_time_s"):
        return TOL_TIME
    return TOL_LENGTH


@dataclass(frozen=True)
class Param:
    """A fitted quantity: ``value = lo + (hi - lo) * sigmoid(z)``."""

    name: str
    lo: float
    hi: float
    nominal: float
    unit: str
    prior: float  # weight of the residual prior * (value - nominal) / half-range
    doc: str


# --------------------------------------------------------------------------- 9-link
# Lar-gibbon starting values per segment (left and right share them): length m, mass kg,
# COM fraction from the segment's anatomically proximal end (shoulder, elbow, hip, knee),
# radius m (inertia of a uniform solid cylinder, not fitted), description.
SEGMENTS9 = {
    "forearm": (0.32, 0.30, 0.40, 0.025, "forearm + hand, elbow -> grip"),
    "upper_arm": (0.26, 0.40, 0.45, 0.030, "upper arm, shoulder -> elbow"),
    "trunk": (0.32, 3.60, 0.45, 0.080, "trunk with head, shoulder -> hip"),
    "thigh": (0.20, 0.42, 0.45, 0.040, "thigh, hip -> knee"),
    "shank": (0.22, 0.26, 0.40, 0.030, "shank + foot, knee -> sole"),
}
# name, parent, attach, segment, reversed (link runs distal -> proximal anatomically),
# actuated, torque limit N m, joint limits deg, comment
LINKS9 = [
    ("RLA", None, None, "forearm", True, False, 0.0, (-180.0, 180.0),
     "L0 right lower arm + hand: hand at the bar -> elbow (J_H passive)"),
    ("RUA", "RLA", 1.0, "upper_arm", True, True, 25.0, (-10.0, 150.0),
     "L1 right upper arm: elbow -> shoulder"),
    ("TRK", "RUA", 1.0, "trunk", False, True, 40.0, (-150.0, 150.0),
     "L2 trunk with head: shoulder -> hip"),
    ("LUA", "TRK", 0.0, "upper_arm", False, True, 25.0, (-200.0, 270.0),
     "L3 left upper arm: shoulder -> elbow"),
    ("LLA", "LUA", 1.0, "forearm", False, True, 15.0, (-150.0, 10.0),
     "L4 left lower arm + hand: elbow -> palm"),
    ("RUL", "TRK", 1.0, "thigh", False, True, 20.0, (-30.0, 150.0),
     "L5 right upper leg: hip -> knee"),
    ("RLL", "RUL", 1.0, "shank", False, True, 12.0, (-150.0, 10.0),
     "L6 right lower leg + foot"),
    ("LUL", "TRK", 1.0, "thigh", False, True, 20.0, (-30.0, 150.0),
     "L7 left upper leg: hip -> knee"),
    ("LLL", "LUL", 1.0, "shank", False, True, 12.0, (-150.0, 10.0),
     "L8 left lower leg + foot"),
]
# Starting pose, rear and target bar (angles deg: sensors of Table 3.6; trunk absolute).
# Start values: the thesis's two-bar posture (HLD, Table 4.5): holding arm straight, trunk
# swung back, legs curled (hips 90 deg, knees -90 deg).
POSE9 = [
    Param("RLA", -80.0, -20.0, -55.0, "deg", 0.0,
          "holding forearm from the downward vertical (behind the bar: < 0)"),
    Param("RUA", -10.0, 120.0, 0.0, "deg", 0.0, "holding elbow (RUA to RLA)"),
    Param("trunk", -70.0, 70.0, -30.0, "deg", 0.0,
          "trunk from the downward vertical (sets the TRK sensor)"),
    Param("RUL", -20.0, 130.0, 90.0, "deg", 0.0, "right hip (RUL to TRK)"),
    Param("RLL", -130.0, 0.0, -90.0, "deg", 0.0, "right knee (RLL to RUL)"),
    Param("LUL", -20.0, 130.0, 90.0, "deg", 0.0, "left hip (LUL to TRK)"),
    Param("LLL", -130.0, 0.0, -90.0, "deg", 0.0, "left knee (LLL to LUL)"),
    Param("rear_spacing", 0.4, 1.4, 0.9, "m", 0.0,
          "holding bar to rear bar (the rear bar is at x = -spacing, y = 0)"),
    Param("target_x", 0.4, 1.4, 0.9, "m", 0.0, "target bar at (x, 0)"),
]
REACH9 = (0.5, 0.97)  # shoulder-to-rear-bar distance / (LUA + LLA): no locked or folded elbow

# --------------------------------------------------------------------------- 3-link
# The 3-link is the 9-link lar gibbon lumped: arm = forearm + upper arm (0.58 m, 0.70 kg);
# TK = trunk + both legs hanging straight (0.32 + 0.20 + 0.22 m, 3.6 + 2 (0.42 + 0.26) kg).
SEGMENTS3 = {
    "arm": (0.58, 0.70, 0.5, 0.03, "whole arm, shoulder -> grip"),
    "trunk": (0.74, 4.96, 0.5, 0.08, "trunk, head and legs lumped, shoulder -> feet"),
}
LINKS3 = [
    ("RA", None, None, "arm", True, False, 0.0, (-180.0, 180.0),
     "L0 right (holding) arm: hand at the bar -> shoulder (J_h passive)"),
    ("TK", "RA", 1.0, "trunk", False, True, 40.0, (-150.0, 150.0),
     "L1 trunk with head and legs lumped, on RA's far end (the shoulder)"),
    ("LA", "TK", 0.0, "arm", False, True, 30.0, (-200.0, 270.0),
     "L2 left (grasping) arm, on TK's near end (the shoulder)"),
]
POSE3 = [
    Param("RA", -85.0, -15.0, -50.0, "deg", 0.0,
          "holding arm from the downward vertical (behind the bar: < 0)"),
    Param("trunk", -60.0, 60.0, 0.0, "deg", 0.0,
          "trunk from the downward vertical (sets the TK sensor)"),
]
REACH3 = 0.97  # shoulder depth / LA length: LA not pointing straight up


def segment_params(segments: dict, fit_com: bool) -> list[Param]:
    out = []
    for s, (length, mass, com, _, doc) in segments.items():
        out.append(Param(f"{s}.length", 0.75, 1.25, 1.0, "x", 0.3,
                         f"{doc}: length scale on {length} m"))
        out.append(Param(f"{s}.mass", 0.70, 1.30, 1.0, "x", 0.3,
                         f"{doc}: mass scale on {mass} kg"))
        if fit_com:
            out.append(Param(f"{s}.com", 0.35, 0.65, com, "", 0.3,
                             f"{doc}: COM fraction from the proximal end"))
    return out


def nominal_model(name: str, links: list, segments: dict, sensors: dict):
    """The Model pytree of the nominal segments (topology, limits); fits replace numbers."""
    tab = {"name": name, "gravity": 9.81, "anchor": [0.0, 0.0], "sensors": sensors,
           "links": []}
    for (nm, parent, attach, seg, rev, act, tau, lim, _) in links:
        length, mass, com, radius, _ = segments[seg]
        d = {"name": nm, "length": length, "mass": mass, "com": (1 - com) if rev else com,
             "radius": radius, "actuated": act, "angle_limits_deg": list(lim)}
        if parent is not None:
            d.update(parent=parent, attach=attach)
        if act:
            d["torque_limit"] = tau
        tab["links"].append(d)
    return model_from_table(Table(tab, COMMAND, ""))


class Problem:
    """One model's calibration: parameters, the differentiable build, the residuals."""

    name: str
    links: list
    segments: dict
    params: list[Param]
    targets: dict
    weights: dict = {}  # per-target residual weight (default 1)
    joint_guard: bool = True

    def __init__(self, free_joints: bool = False):
        if free_joints:  # the thesis's setting: no joint ranges at all, every figure weight 1
            self.joint_guard, self.weights = False, {}
        self.lo = np.array([p.lo for p in self.params])
        self.hi = np.array([p.hi for p in self.params])
        self.nom = np.array([p.nominal for p in self.params])
        self.prior = np.array([p.prior for p in self.params])
        self.index = {p.name: i for i, p in enumerate(self.params)}

    # bounded <-> unbounded
    def value(self, z):
        return jnp.asarray(self.lo) + jnp.asarray(self.hi - self.lo) * jax.nn.sigmoid(z)

    def z_of(self, v):
        u = (np.asarray(v) - self.lo) / (self.hi - self.lo)
        return np.log(u) - np.log1p(-u)

    def get(self, v, name):
        return v[self.index[name]]

    def segment_arrays(self, v):
        """(length, mass, com, inertia) per link from the fitted segment scales."""
        L, m, c, r = [], [], [], []
        for (_, _, _, seg, rev, *_rest) in self.links:
            length, mass, com, radius, _ = self.segments[seg]
            li = length * self.get(v, f"{seg}.length")
            mi = mass * self.get(v, f"{seg}.mass")
            ci = self.get(v, f"{seg}.com") if f"{seg}.com" in self.index else jnp.asarray(com)
            L.append(li)
            m.append(mi)
            c.append((1 - ci) if rev else ci)
            r.append(radius)
        L, m, c, r = jnp.stack(L), jnp.stack(m), jnp.stack(c), jnp.asarray(r)
        return L, m, c * L, m * (3 * r ** 2 + L ** 2) / 12

    def make_scene(self, target, rear):
        return Scene(target_bar=target, rear_bar=rear, grasp_radius=jnp.asarray(0.04),
                     alert_radius=jnp.asarray(0.25), alert_angle=jnp.asarray(45 * DEG))

    # the pieces a subclass provides
    def build(self, v):  # -> model, q0, scene, guards (array of hinge residuals)
        raise NotImplementedError

    def extra_guards(self, f, series):
        return jnp.zeros(0)

    # residuals
    def evaluate(self, v, dt=DT, duration=DURATION):
        model, q0, scene, guards = self.build(v)
        traj = simulate(model, q0, solver=RK4(dt), duration=duration)
        f = swing_features(model, scene, traj)
        e = energy_series(model, traj)
        series = {"t": traj.t, "q": traj.q, "com": e["com_height"], "ke": e["kinetic"],
                  "dist": palm_distance_series(model, scene, traj)}
        return model, q0, scene, guards, f, series, traj

    def residuals(self, z, dt=DT, duration=DURATION):
        v = self.value(z)
        model, _, _, guards, f, series, _ = self.evaluate(v, dt, duration)
        r = [self.weights.get(k, 1.0) * (f[k] - t) / tolerance(k, t)
             for k, t in self.targets.items()]
        mass = jnp.sum(model.mass)
        lo, hi = MASS_BAND
        g = [jax.nn.relu(mass - (hi - 0.05)) / 0.01, jax.nn.relu((lo + 0.05) - mass) / 0.01]
        g += list(separation_guards(self, f, series))
        if self.joint_guard:
            g += list(joint_range_guards(model, series["q"]))
        half = jnp.asarray((self.hi - self.lo) / 2)
        pr = jnp.asarray(self.prior) * (v - jnp.asarray(self.nom)) / half
        return jnp.concatenate([jnp.stack(r), guards, jnp.stack(g),
                                self.extra_guards(f, series), pr])

    def n_fit(self):
        return len(self.targets)


def _second(y, t, t0, mask, largest, width=0.08):
    """The most extreme value of ``y`` over ``mask`` farther than ``width`` s from ``t0``."""
    far = mask & (jnp.abs(t - t0) > width)
    return jnp.max(jnp.where(far, y, -jnp.inf)) if largest else \
        jnp.min(jnp.where(far, y, jnp.inf))


def separation_guards(prob: Problem, f, s, margin=0.01, scale=0.005):
    """Each fitted extremum with a time target must beat every other local candidate by
    ``margin`` (m), otherwise a tiny change can move it to another time."""
    t = s["t"]
    out = []
    keys = prob.targets
    every = jnp.ones_like(t, dtype=bool)
    if "com_min_time_s" in keys:
        sec = _second(s["com"], t, f["com_min_time_s"], every, largest=False)
        out.append(jax.nn.relu(f["com_min_m"] + margin - sec) / scale)
    if "com_upswing_max_time_s" in keys:
        after = t > f["com_min_time_s"] + 0.08
        sec = _second(s["com"], t, f["com_upswing_max_time_s"], after, largest=True)
        out.append(jax.nn.relu(sec - (f["com_upswing_max_m"] - margin)) / scale)
    if "closest_approach_time_s" in keys:
        sec = _second(s["dist"], t, f["closest_approach_time_s"], every, largest=False)
        out.append(jax.nn.relu(f["closest_approach_m"] + margin - sec) / scale)
    return jnp.stack(out) if out else jnp.zeros(0)


JOINT_MARGIN_DEG = 30.0  # a joint may pass its anatomical limit by this much
JOINT_SCALE_DEG = 5.0    # one residual unit per 5 deg beyond that


def joint_range_guards(model, q):
    """Hinge residuals keeping every non-root joint within its anatomical
    ``angle_limits_deg`` (+ JOINT_MARGIN_DEG) for the whole swing. The dynamics do not
    enforce the limits (the thesis's free swing has no torque and no joint stops): without
    this guard the only fits of the 9-link figures spin the shanks through the thighs."""
    margin = JOINT_MARGIN_DEG * DEG
    over = jnp.max(jax.nn.relu(q - (model.angle_upper + margin)), axis=0)
    under = jnp.max(jax.nn.relu((model.angle_lower - margin) - q), axis=0)
    return ((over + under) / (JOINT_SCALE_DEG * DEG))[1:]


def joint_excursions(model, q) -> np.ndarray:
    """(n,) deg, how far each joint goes beyond its anatomical ``angle_limits_deg``
    during the swing (0 inside)."""
    q = np.asarray(q)
    over = np.max(np.maximum(q - np.asarray(model.angle_upper), 0.0), axis=0)
    under = np.max(np.maximum(np.asarray(model.angle_lower) - q, 0.0), axis=0)
    return np.degrees(over + under)


class NineLink(Problem):
    name = "nine_link"
    links = LINKS9
    segments = SEGMENTS9
    params = POSE9 + segment_params(SEGMENTS9, fit_com=True)
    targets = {k: THESIS_FREE_SWING["nine_link"][k] for k in (
        "com_start_m", "com_min_m", "com_min_time_s", "peak_kinetic_J", "peak_kinetic_time_s",
        "closest_approach_m", "closest_approach_time_s", "com_upswing_max_m",
        "com_upswing_max_time_s")}
    # The one figure an anatomically moving passive 9-link cannot reach (results/
    # calibration.md, "Notes"): weighted down so that it does not pull the others off.
    weights = {"com_upswing_max_m": 0.2}

    def __init__(self, free_joints: bool = False):
        super().__init__(free_joints)
        self.base = nominal_model("nine_link", LINKS9, SEGMENTS9,
                                  {"grasp_link": "LLA", "trunk_link": "TRK",
                                   "shoulder_link": "RUA"})

    def build(self, v):
        L, m, com, inertia = self.segment_arrays(v)
        model = self.base.replace(length=L, mass=m, com=com, inertia=inertia)
        g = lambda k: self.get(v, k) * DEG  # noqa: E731
        rla, rua = g("RLA"), g("RUA")
        q = jnp.stack([rla, rua, g("trunk") - rla - rua, 0.0, 0.0,
                       g("RUL"), g("RLL"), g("LUL"), g("LLL")])
        # two-link IK of LUA/LLA: palm on the rear bar, elbow bent with LLA < 0
        rear = jnp.stack([-self.get(v, "rear_spacing"), 0.0])
        d = rear - shoulder(model, q)
        dist = jnp.linalg.norm(d)
        a, b = L[3], L[4]
        cos_b = jnp.clip((dist ** 2 - a ** 2 - b ** 2) / (2 * a * b), -1 + 1e-9, 1 - 1e-9)
        beta = -jnp.arccos(cos_b)
        phi_upper = jnp.arctan2(d[0], -d[1]) - jnp.arctan2(b * jnp.sin(beta),
                                                            a + b * jnp.cos(beta))
        q = q.at[3].set(phi_upper - g("trunk")).at[4].set(beta)
        reach = dist / (a + b)
        guards = jnp.stack([jax.nn.relu(reach - REACH9[1]) / 0.005,
                            jax.nn.relu(REACH9[0] - reach) / 0.005])
        scene = self.make_scene(jnp.stack([self.get(v, "target_x"), 0.0]), rear)
        return model, q, scene, guards


class ThreeLink(Problem):
    name = "three_link"
    links = LINKS3
    segments = SEGMENTS3
    params = POSE3 + segment_params(SEGMENTS3, fit_com=False)
    targets = {k: THESIS_FREE_SWING["three_link"][k] for k in (
        "com_start_m", "peak_kinetic_J", "com_upswing_max_m")}

    def __init__(self, free_joints: bool = False):
        super().__init__(free_joints)
        self.base = nominal_model("three_link", LINKS3, SEGMENTS3,
                                  {"grasp_link": "LA", "trunk_link": "TK",
                                   "shoulder_link": "RA"})

    def build(self, v):
        L, m, com, inertia = self.segment_arrays(v)
        model = self.base.replace(length=L, mass=m, com=com, inertia=inertia)
        ra = self.get(v, "RA") * DEG
        trunk = self.get(v, "trunk") * DEG
        q = jnp.stack([ra, trunk - ra, 0.0])
        s = shoulder(model, q)
        # LA reaches back and up to bar height: cos(phi_LA) = s_y / L_LA
        ratio = -s[1] / L[2]
        phi_la = -jnp.arccos(jnp.clip(s[1] / L[2], -1 + 1e-9, 1 - 1e-9))
        q = q.at[2].set(phi_la - trunk)
        rear = jnp.stack([s[0] + L[2] * jnp.sin(phi_la), 0.0])
        guards = jnp.stack([jax.nn.relu(ratio - REACH3) / 0.005])
        scene = self.make_scene(jnp.stack([-rear[0], 0.0]), rear)
        return model, q, scene, guards

    def extra_guards(self, f, series):
        # the thesis's 3-link does not catch the target bar: palm >= 2 grasp radii away
        return jnp.stack([jax.nn.relu(0.08 - f["closest_approach_m"]) / 0.01])


PROBLEMS = {"nine_link": NineLink, "three_link": ThreeLink}

# --------------------------------------------------------------------------- search


@dataclass
class Settings:
    samples: int
    starts: int
    max_steps: int
    seed: int = 20061214


FULL = {"nine_link": Settings(samples=12000, starts=20, max_steps=150),
        "three_link": Settings(samples=2000, starts=4, max_steps=100)}
QUICK = {"nine_link": Settings(samples=100, starts=1, max_steps=4),
         "three_link": Settings(samples=100, starts=1, max_steps=4)}


def sample_starts(prob: Problem, st: Settings) -> np.ndarray:
    """Seeded samples: pose and bars uniform inside their bounds, segment parameters
    near the lar-gibbon values; the ``st.starts`` lowest-cost ones (nominal included)."""
    rng = np.random.default_rng(st.seed)
    seg = np.array([p.prior > 0 for p in prob.params])
    u_nom = (prob.nom - prob.lo) / (prob.hi - prob.lo)
    batch = 250
    cost = jax.jit(jax.vmap(lambda z: jnp.sum(
        prob.residuals(z)[: -len(prob.params)] ** 2)))  # all but the prior
    zs, cs = [prob.z_of(prob.nom)[None]], []
    for _ in range(max(1, st.samples // batch)):
        u = rng.uniform(0.02, 0.98, (batch, len(prob.params)))
        u[:, seg] = np.clip(u_nom[seg] + rng.normal(0.0, 0.2, (batch, seg.sum())), 0.02, 0.98)
        zs.append(np.log(u) - np.log1p(-u))
    Z = np.concatenate(zs)[: st.samples + 1]
    for i in range(0, len(Z), batch):
        cs.append(np.asarray(cost(jnp.asarray(Z[i:i + batch]))))
    c = np.concatenate(cs)
    c = np.where(np.isfinite(c), c, np.inf)
    return Z[np.argsort(c, kind="stable")[: st.starts]], np.sort(c)[: st.starts]


def least_squares(prob: Problem, max_steps: int):
    solver = optx.LevenbergMarquardt(rtol=1e-8, atol=1e-8)

    @jax.jit
    def run(z0):
        sol = optx.least_squares(lambda z, _: prob.residuals(z), solver, z0,
                                 max_steps=max_steps, throw=False,
                                 options={"jac": "fwd"})
        return sol.value, sol.stats["num_steps"], sol.result == optx.RESULTS.successful

    return run


def figures(prob: Problem, v, dt=DT):
    _, _, _, _, f, _, _ = prob.evaluate(jnp.asarray(v), dt)
    return {k: float(x) for k, x in f.items()}


def robustness(prob: Problem, v) -> dict:
    """Figure shifts (in tolerances) at dt/2 and with every pose angle +0.05 deg."""
    base = figures(prob, v)
    half = figures(prob, v, DT / 2)
    vp = np.array(v, dtype=float)
    for i, p in enumerate(prob.params):
        if p.unit == "deg":
            vp[i] = min(vp[i] + 0.05, p.hi - 1e-6)
    pert = figures(prob, vp)
    out = {}
    for label, other in (("dt/2", half), ("pose+0.05deg", pert)):
        out[label] = max(abs(other[k] - base[k]) / tolerance(k, t)
                         for k, t in prob.targets.items())
    return out


ROBUST_TOL = 0.25  # figures may move by less than this (tolerances) at dt/2 or pose+0.05 deg
GOOD_TOL = 0.8     # a fit "matches" when every figure is within 0.8 tolerance


def fit(prob: Problem, st: Settings, log=_quiet) -> dict:
    """Sample, then Levenberg-Marquardt from the best starts; every run with its figures'
    shifts at dt/2 and under a nudged pose, and the one shipped (``best``)."""
    t0 = time.time()
    starts, start_costs = sample_starts(prob, st)
    log(f"[{prob.name}] {st.samples} samples in {time.time() - t0:.0f} s; best start costs "
        + ", ".join(f"{c:.1f}" for c in start_costs))
    run = least_squares(prob, st.max_steps)
    resid = jax.jit(prob.residuals)
    runs = []
    for j, z0 in enumerate(starts):
        t1 = time.time()
        z, steps, ok = run(jnp.asarray(z0))
        r = np.asarray(resid(z))
        v = np.asarray(prob.value(z))
        w = np.array([prob.weights.get(k, 1.0) for k in prob.targets])
        rt = r[: prob.n_fit()] / w  # unweighted, in tolerances
        rob = robustness(prob, v)
        _, _, _, _, _, series, _ = prob.evaluate(jnp.asarray(v))
        exc = joint_excursions(prob.build(jnp.asarray(v))[0], series["q"])
        runs.append({"excursion_deg": exc, "start": j, "z": np.asarray(z), "v": v,
                     "steps": int(steps), "converged": bool(ok),
                     "cost": float(np.sum(r ** 2)), "worst": float(np.max(np.abs(rt))),
                     "worst_full_weight": float(np.max(np.abs(rt[w == 1.0]))), "robust": rob,
                     "seconds": time.time() - t1, "start_cost": float(start_costs[j])})
        log(f"[{prob.name}] start {j}: {int(steps)} LM steps ({'converged' if ok else 'max'}), "
            f"{time.time() - t1:.0f} s, cost {runs[-1]['cost']:.3f}, worst |r| "
            f"{runs[-1]['worst']:.2f} tol, shifts dt/2 {rob['dt/2']:.3f} tol, "
            f"pose {rob['pose+0.05deg']:.3f} tol, joints beyond limits by up to "
            f"{float(np.max(exc)):.0f} deg")
    robust = [r for r in runs if max(r["robust"].values()) < ROBUST_TOL]
    good = [r for r in robust if r["worst_full_weight"] <= GOOD_TOL]
    if good:  # all full-weight figures matched: the one whose joints stay nearest their ranges
        best = min(good, key=lambda r: float(np.sum(r["excursion_deg"])))
    else:
        best = min(robust or runs, key=lambda r: r["cost"])
    return {"runs": runs, "best": best, "seconds": time.time() - t0, "settings": st}


# --------------------------------------------------------------------------- writing


def _fmt(x: float, nd: int = 6) -> str:
    s = f"{x:.{nd}f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def model_toml(prob: Problem, v) -> str:
    model, q0, scene, _ = prob.build(jnp.asarray(v))
    L, m = np.asarray(model.length), np.asarray(model.mass)
    com = np.asarray(model.com) / L
    header = MODEL_HEADERS[prob.name].format(total=float(np.sum(m)), lo=MASS_BAND[0],
                                              hi=MASS_BAND[1])
    lines = [*(f"# {h}" if h else "#" for h in header.splitlines()),
             f'name = "{prob.name}"', "gravity = 9.81        # m/s^2",
             "anchor = [0.0, 0.0]   # m, the holding bar", "", "[sensors]"]
    sens = {"nine_link": [("grasp_link", "LLA", "palm = free end of LLA (collision sensor C_lla)"),
                          ("trunk_link", "TRK", "orientation sensor O_trk"),
                          ("shoulder_link", "RUA", "the holding arm (RLA + RUA) ends at the "
                           "shoulder")],
            "three_link": [("grasp_link", "LA", "palm = free end of LA (collision sensor C_la)"),
                           ("trunk_link", "TK", "orientation sensor O_tk"),
                           ("shoulder_link", "RA", "the holding arm ends at the shoulder")]}
    for k, val, c in sens[prob.name]:
        lines.append(f'{k} = "{val}"  # {c}')
    for i, (nm, parent, attach, seg, rev, act, tau, lim, comment) in enumerate(prob.links):
        length0, mass0, com0, radius, _ = prob.segments[seg]
        sl, sm = float(prob.get(v, f"{seg}.length")), float(prob.get(v, f"{seg}.mass"))
        lines += ["", "[[links]]", f'name = "{nm}"  # {comment}']
        if parent is not None:
            lines.append(f'parent = "{parent}"')
            lines.append(f"attach = {attach}  # fraction along the parent")
        lines.append(f"length = {_fmt(L[i])}  # m; fitted: {seg} x{sl:.4f} of {length0} m "
                     f"(bounds x0.75-1.25)")
        lines.append(f"mass = {_fmt(m[i])}  # kg; fitted: {seg} x{sm:.4f} of {mass0} kg "
                     f"(bounds x0.70-1.30)")
        if f"{seg}.com" in prob.index:
            c = float(prob.get(v, f"{seg}.com"))
            where = "from the proximal joint; " + (
                f"{seg} COM {c:.4f} from its anatomically proximal end, reversed here"
                if rev else "fitted, bounds 0.35-0.65")
            lines.append(f"com = {_fmt(com[i])}  # fraction {where}")
        else:
            lines.append(f"com = {_fmt(com[i])}  # fraction; uniform cylinder (thesis §3.2.1), "
                         "not fitted")
        lines.append(f"radius = {radius}  # m, not fitted; I = m (3 r^2 + L^2) / 12")
        lines.append(f"actuated = {'true' if act else 'false'}")
        if act:
            lines.append(f"torque_limit = {tau}  # N m")
        lines.append(f"angle_limits_deg = [{lim[0]}, {lim[1]}]")
    return "\n".join(lines) + "\n"


MODEL_HEADERS = {
    "nine_link": """\
GENERATED by `jaxbrach calibrate` -- do not edit by hand; rerun it (see
results/calibration.md). 9-link brachiator, thesis §3.2.2 (Tables 3.4-3.6): RLA, RUA,
TRK, LUA, LLA, RUL, RLL, LUL, LLL; the passive joint J_H at the holding hand, eight
actuated joints. Segment numbers: lar-gibbon starting values (left and right segments
share them) scaled by the fit to the free swing of thesis §8.1, within the bounds
lengths x0.75-1.25, masses x0.70-1.30, COM fractions 0.35-0.65 (from the anatomically
proximal end) and total mass {lo}-{hi} kg; here {total:.3f} kg. Inertias: uniform solid
cylinders of the given radius (not fitted). Torque and joint limits are not fitted.""",
    "three_link": """\
GENERATED by `jaxbrach calibrate` -- do not edit by hand; rerun it (see
results/calibration.md). 3-link brachiator, thesis §3.2.1 (Tables 3.1-3.3): right arm RA
hanging from the holding bar by the passive joint J_h, trunk TK and left arm LA in
parallel at the shoulder (TK on RA's far end, LA on TK's near end), uniform solid
cylinders. Starting values: the 9-link lar gibbon lumped (arm = forearm + upper arm,
TK = trunk + legs hanging straight), scaled by the fit to the free swing of thesis §8.1
within lengths x0.75-1.25, masses x0.70-1.30 and total mass {lo}-{hi} kg; here
{total:.3f} kg. Torque and joint limits are not fitted.""",
}


def experiment_toml(prob: Problem, v, model_ref: str) -> str:
    model, q0, scene, _ = prob.build(jnp.asarray(v))
    q = np.degrees(np.asarray(q0))
    rear, target = np.asarray(scene.rear_bar), np.asarray(scene.target_bar)
    th = THESIS_FREE_SWING[prob.name]
    figs = ", ".join(f"{k} {th[k]}" for k in prob.targets)
    if prob.name == "nine_link":
        intro = ("Thesis §8.1, 9-link free swing: both hands on the bars, release the left "
                 "hand at t = 0, no joint torque.")
        sensors = ("angular sensors of Table 3.6 in DEGREES: RLA (from vertical), RUA, TRK, "
                   "LUA, LLA, RUL, RLL, LUL, LLL.\n# Fitted: RLA, RUA, the trunk angle "
                   f"({float(prob.get(v, 'trunk')):.3f} deg from vertical, which sets TRK) "
                   "and the legs;\n# LUA and LLA by two-link IK so the palm is on the rear "
                   "bar (elbow bent, LLA < 0).")
        target_c = "m; fitted x, y fixed at bar height"
        rear_c = "m; fitted spacing, y at bar height; = the starting palm"
    else:
        intro = ("Thesis §8.1, 3-link free swing: both hands on the bars, release LA at "
                 "t = 0, no joint torque.")
        sensors = ("angular sensors of Table 3.3 in DEGREES: RA (from vertical), TK (to RA), "
                   "LA (to TK).\n# Fitted: RA and the trunk angle "
                   f"({float(prob.get(v, 'trunk')):.3f} deg from vertical, which sets TK); LA "
                   "reaches back\n# to bar height (IK), which fixes the rear-bar spacing.")
        target_c = ("m; the rear bar mirrored (even ladder): the thesis gives no 3-link "
                    "distance figure")
        rear_c = "m; derived from the pose (the starting palm), y at bar height"
    lines = [
        "# GENERATED by `jaxbrach calibrate` -- do not edit by hand; rerun it.",
        f"# {intro}",
        f"# Fitted to the thesis figures ({figs}); tolerances 5 % (energies),",
        "# 0.02 m (heights, distances), 0.03 s (times); see results/calibration.md.",
        *([f"# Weighted down, out of reach of a passive swing with joints in range: "
           f"{', '.join(k for k in prob.targets if prob.weights.get(k, 1.0) < 1)}."]
          if any(prob.weights.get(k, 1.0) < 1 for k in prob.targets) else []),
        "[experiment]",
        'kind = "free_swing"',
        f'model = "{model_ref}"',
        f"duration_s = {DURATION}  # s; the thesis's run length as inferred in "
        "results/calibration.md (its times are 5-ms frames, the last at 0.995 s)",
        f"dt_s = {DT}  # s; pinned: the step of the calibration (jaxbrach calibrate)",
        "release_s = 0.0",
        'dtype = "float64"',
        "",
        "[initial]",
        f"# {sensors}",
        "pose_deg = [" + ", ".join(_fmt(x, 6) for x in q) + "]",
        "",
        "[scene]",
        f"target_bar = [{_fmt(target[0])}, 0.0]  # {target_c}",
        f"rear_bar = [{_fmt(rear[0])}, 0.0]  # {rear_c}",
        "grasp_radius = 0.04  # m",
        "alert_radius = 0.25  # m",
        "alert_angle_deg = 45.0",
    ]
    return "\n".join(lines) + "\n"


def verify(exp_path: Path, model_path: Path) -> dict:
    """Figures of the written files, loaded as the CLI and the tests load them."""
    cfg = load_free_swing(exp_path)
    assert Path(cfg.model_path).resolve() == model_path.resolve(), cfg.model_path
    feats, traj = {}, {}
    for label, dt in (("dt", cfg.dt), ("dt/2", cfg.dt / 2)):
        tr = simulate(cfg.model, cfg.q0, cfg.qd0, solver=RK4(dt), duration=cfg.duration)
        feats[label] = {k: float(x) for k, x in
                        swing_features(cfg.model, cfg.scene, tr, cfg.release).items()}
        traj[label] = tr
    tr = simulate(cfg.model, cfg.q0, cfg.qd0, solver=RK4(cfg.dt), duration=1.2)
    long = {k: float(x) for k, x in swing_features(cfg.model, cfg.scene, tr, cfg.release).items()}
    return {"cfg": cfg, "features": feats["dt"], "features_half": feats["dt/2"],
            "features_1p2": long, "traj": traj["dt"]}


def plot_png(prob: Problem, check: dict, note: str = "") -> bytes:
    """The figure of a checked fit: energy, COM height and palm distance against the
    thesis's marks, and nine frames of the swing (PNG bytes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg, tr = check["cfg"], check["traj"]
    model, scene = cfg.model, cfg.scene
    e = energy_series(model, tr)
    t = np.asarray(tr.t)
    d = np.asarray(palm_distance_series(model, scene, tr))
    th = THESIS_FREE_SWING[prob.name]
    fig = plt.figure(figsize=(13, 7.5))
    gs = fig.add_gridspec(3, 5)
    panels = [("kinetic energy [J]", np.asarray(e["kinetic"]),
               [("peak_kinetic_time_s", "peak_kinetic_J")]),
              ("COM height above the bar [m]", np.asarray(e["com_height"]),
               [(None, "com_start_m"), ("com_min_time_s", "com_min_m"),
                ("com_upswing_max_time_s", "com_upswing_max_m")]),
              ("palm to target [m]", d, [("closest_approach_time_s", "closest_approach_m")])]
    for row, (label, y, marks) in enumerate(panels):
        ax = fig.add_subplot(gs[row, :2])
        ax.plot(t, y, color="tab:blue", label="jaxbrach")
        for tk, vk in marks:
            if vk not in th:
                continue
            tt = 0.0 if tk is None else th.get(tk)
            if tt is None:
                ax.axhline(th[vk], color="k", ls=":", lw=1)
                ax.plot([], [], "k:", label=f"thesis {vk} (no time given)")
            else:
                ax.plot([tt], [th[vk]], "kx", ms=9, mew=2)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if row == 0:
            ax.plot([], [], "kx", label="thesis §8.1")
            ax.legend(fontsize=7, loc="upper right")
            ax.set_title(f"{prob.name}: fitted free swing (dt {cfg.dt} s){note}")
        if row == 2:
            ax.set_xlabel("time [s]")
    colors = {"arm_hold": "tab:blue", "trunk": "k", "arm_free": "tab:red", "leg": "tab:green"}
    role = {"RLA": "arm_hold", "RUA": "arm_hold", "TRK": "trunk", "LUA": "arm_free",
            "LLA": "arm_free", "RUL": "leg", "RLL": "leg", "LUL": "leg", "LLL": "leg",
            "RA": "arm_hold", "TK": "trunk", "LA": "arm_free"}
    times = np.linspace(0.0, float(t[-1]), 9)
    ends = np.concatenate([np.asarray(link_frames(model, q)["distal"]) for q in tr.q[::4]])
    ymin = min(-1.5, float(np.min(ends[:, 1])) - 0.05)
    for j, tt in enumerate(times):
        ax = fig.add_subplot(gs[j // 3, 2 + j % 3])
        i = int(np.argmin(np.abs(t - tt)))
        fr = link_frames(model, tr.q[i])
        P, D = np.asarray(fr["proximal"]), np.asarray(fr["distal"])
        for k, nm in enumerate(model.names):
            ax.plot([P[k, 0], D[k, 0]], [P[k, 1], D[k, 1]], "-", color=colors[role[nm]],
                    lw=3.5 if role[nm] == "trunk" else 2.2, solid_capstyle="round")
        com = np.asarray(model.mass) @ np.asarray(fr["com"]) / float(model.total_mass)
        ax.plot(*com, "o", color="tab:orange", ms=4)
        for p, c in ((np.zeros(2), "k"), (np.asarray(scene.rear_bar), "grey"),
                     (np.asarray(scene.target_bar), "tab:red")):
            ax.plot(*p, "o", color=c, ms=6)
        ax.set_xlim(-1.5, 1.5)
        ax.set_ylim(ymin, 0.3)
        ax.set_aspect("equal")
        ax.set_title(f"t = {t[i]:.2f} s", fontsize=8)
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


FIG_LABELS = {
    "com_start_m": ("COM height at start", "m"),
    "com_min_m": ("lowest COM", "m"),
    "com_min_time_s": ("time of the lowest COM", "s"),
    "peak_kinetic_J": ("peak kinetic energy", "J"),
    "peak_kinetic_time_s": ("time of the peak kinetic energy", "s"),
    "closest_approach_m": ("closest approach to target", "m"),
    "closest_approach_time_s": ("time of the closest approach", "s"),
    "com_upswing_max_m": ("highest COM after the lowest point", "m"),
    "com_upswing_max_time_s": ("time of the highest COM after the lowest", "s"),
}
EXTRA = ["com_min_m", "com_min_time_s", "peak_kinetic_time_s", "closest_approach_m",
         "closest_approach_time_s", "com_upswing_max_time_s"]


def table_rows(prob: Problem, check: dict) -> list[list[str]]:
    th = THESIS_FREE_SWING[prob.name]
    f, fh = check["features"], check["features_half"]
    rows = []
    keys = list(prob.targets) + [k for k in EXTRA if k not in prob.targets]
    for k in keys:
        label, unit = FIG_LABELS[k]
        if k in prob.targets:
            tol = tolerance(k, th[k])
            res = f[k] - th[k]
            rows.append([label.strip(), unit, f"{th[k]:.3f}", f"{f[k]:.3f}", f"{res:+.3f}",
                         f"{tol:.3g}", f"{res / tol:+.2f}", f"{(fh[k] - f[k]) / tol:+.3f}"])
        else:
            rows.append([label.strip() + " (not in the thesis)", unit, "-", f"{f[k]:.3f}", "-",
                         "-", "-", "-"])
    rows.append(["total mass", "kg", "~6.4", f"{f['total_mass_kg']:.3f}", "-",
                 f"band {MASS_BAND[0]}-{MASS_BAND[1]}", "-", "-"])
    rows.append(["grasped", "", "no", "yes" if f["grasped"] else "no", "-", "-", "-", "-"])
    return rows


def table_lines(prob: Problem, check: dict) -> list[str]:
    """The figures of a checked fit as an aligned plain-text table."""
    head = ["figure", "unit", "thesis", "jaxbrach", "resid", "tol", "resid/tol", "dt/2 shift/tol"]
    rows = table_rows(prob, check)
    w = [max(len(r[i]) for r in rows + [head]) for i in range(len(head))]
    return [f"{prob.name}:"] + [
        "  " + "  ".join(c.rjust(w[i]) if i else c.ljust(w[i]) for i, c in enumerate(r))
        for r in [head] + rows]


def md_table(head, rows) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def report(results: dict, checks: dict, cmd: str, wall: float, quick: bool) -> str:
    """results/calibration.md: method, per model the figures, fitted parameters, joint
    excursions and optimiser runs, then the notes; ``cmd`` is the command that made it."""
    out = ["# Calibration of the shipped models to the thesis's free swing (§8.1)", "",
           f"Generated by `{COMMAND}`{' in --quick mode (NOT a real fit)' if quick else ''}. "
           f"Regenerate with:", "", "```", cmd, "```", "",
           f"Wall time {wall:.0f} s on this machine (2 CPU cores, float64). JAX "
           f"{jax.__version__}, optimistix {getattr(optx, '__version__', '?')}.",
           "", "## Method", "",
           "Least squares in `optimistix.LevenbergMarquardt` (forward-mode Jacobians through "
           f"the RK4 rollout, `jaxbrach.simulate` at dt = {DT} s, pinned in the configs as "
           f"`dt_s`; jaxbrach.DEFAULT_DT is now {DEFAULT_DT} s; float64). Residuals: "
           "(jaxbrach figure - thesis figure) / tolerance for every thesis figure, from "
           "`jaxbrach.experiments.swing_features`; hinge guards that vanish inside the "
           "feasible region (rear-arm reach, total-mass band, no grasp, every timed extremum "
           "at least 0.01 m better than any other candidate farther than 0.08 s away, every "
           f"joint within its anatomical range + {JOINT_MARGIN_DEG:.0f} deg for the whole "
           f"swing, 1 per {JOINT_SCALE_DEG:.0f} deg beyond); a weak "
           "prior (weight 0.3 per half-range) pulling the segment scales to the lar-gibbon "
           "values. Bounds by sigmoid reparametrisation. Starts: the lowest-cost points of a "
           "seeded sample (pose and bars uniform in their bounds, segments near the nominal "
           "values); every LM solution is re-run at dt/2 and with all pose angles +0.05 deg, "
           "and among the solutions whose figures move by less than 0.25 tolerance the one "
           "with every full-weight figure within 0.8 tolerance and the smallest joint "
           "excursions (else the lowest cost) is shipped. The tables are recomputed from the "
           "written config files.", "",
           "Tolerances (the same as tests/test_calibration.py): 5 % on energies, 0.02 m on "
           "heights and distances, 0.03 s on times.", "",
           "**Run length.** " + THESIS_WINDOW_NOTE, "",
           "**Energy bookkeeping.** The swing is conservative and starts at rest, so the "
           "kinetic energy is M g (COM start - COM now): the peak kinetic energy is reached "
           "at the lowest COM and equals M g (start - lowest). For the 9-link, 19.6 J over the "
           "0.31 m drop means M = 6.44 kg; for the 3-link, 24.7 J needs M (start - lowest) = "
           "2.52 kg m, a drop of 0.34-0.46 m for 5.5-7.5 kg, to a lowest COM of -1.12 to "
           "-1.24 m. The thesis's 3-link is therefore larger than its 9-link (its tailored "
           "control reaches -1.1 m, §8.2.1).", ""]
    for name, res in results.items():
        prob, check = res["problem"], checks[name]
        best = res["fit"]["best"]
        out += [f"## {name}", "", "### Figures", "",
                md_table(["figure", "unit", "thesis", "jaxbrach", "residual", "tolerance",
                          "residual / tol", "shift at dt/2 / tol"], table_rows(prob, check)),
                ""]
        v = best["v"]
        rows = []
        for i, p in enumerate(prob.params):
            rows.append([f"`{p.name}`", p.doc, p.unit or "-", f"{p.lo:g}", f"{p.hi:g}",
                         f"{p.nominal:g}", f"{v[i]:.4f}"])
        model = check["cfg"].model
        qs = np.asarray(check["traj"].q)
        exc = joint_excursions(model, qs)
        qmin, qmax = np.degrees(qs.min(axis=0)), np.degrees(qs.max(axis=0))
        out += ["### Fitted parameters", "",
                md_table(["parameter", "meaning", "unit", "lower", "upper", "start value",
                          "fitted"], rows), "",
                "Resulting links (as written to configs/models/" + name + ".toml):", "",
                md_table(["link", "length [m]", "mass [kg]", "COM fraction", "inertia [kg m^2]"],
                         [[nm, f"{float(model.length[i]):.4f}", f"{float(model.mass[i]):.4f}",
                           f"{float(model.com[i] / model.length[i]):.4f}",
                           f"{float(model.inertia[i]):.5f}"]
                          for i, nm in enumerate(model.names)]), "",
                "Starting pose (sensors, deg): " + ", ".join(
                    f"{nm} {x:.2f}" for nm, x in zip(model.names, np.degrees(check["cfg"].q0)))
                + "; "
                f"rear bar x = {float(check['cfg'].scene.rear_bar[0]):.4f} m, target bar x = "
                f"{float(check['cfg'].scene.target_bar[0]):.4f} m.", "",
                "### Joint excursions", "",
                "How far each joint goes beyond its anatomical range (`angle_limits_deg`) "
                "during the swing, deg (the dynamics do not enforce the ranges):", "",
                md_table(["joint", "range [deg]", "swing min [deg]", "swing max [deg]",
                          "beyond the range [deg]"],
                         [[nm, f"{math.degrees(float(model.angle_lower[i])):.0f} .. "
                               f"{math.degrees(float(model.angle_upper[i])):.0f}",
                           f"{qmin[i]:.0f}", f"{qmax[i]:.0f}", f"{exc[i]:.0f}"]
                          for i, nm in enumerate(model.names) if i > 0]), "",
                "### Optimiser", ""]
        st = res["fit"]["settings"]
        out.append(f"{st.samples} seeded samples (seed {st.seed}), LM (rtol = atol = 1e-8, at "
                   f"most {st.max_steps} steps) from the best {st.starts}; "
                   f"{res['fit']['seconds']:.0f} s in all. Shipped: start "
                   f"{best['start']}.")
        out += ["", md_table(["start", "sample cost", "LM steps", "converged", "cost (all)",
                              "worst target |r| [tol]", "dt/2 shift [tol]",
                              "pose shift [tol]", "max joint excursion [deg]", "time [s]"],
                             [[str(r["start"]) + (" (shipped)" if r is best else ""),
                               f"{r['start_cost']:.2f}", str(r["steps"]),
                               "yes" if r["converged"] else "no", f"{r['cost']:.3f}",
                               f"{r['worst']:.2f}", f"{r['robust']['dt/2']:.3f}",
                               f"{r['robust']['pose+0.05deg']:.3f}",
                               f"{float(np.max(r['excursion_deg'])):.0f}", f"{r['seconds']:.0f}"]
                              for r in res["fit"]["runs"]]), "",
                f"![{name}](calibration_{name}.png)", ""]
    out += notes(results, checks)
    return "\n".join(out) + "\n"


def _other_figures_1p2(results: dict, checks: dict) -> str:
    moved = []
    for n, ck in checks.items():
        prob = results[n]["problem"]
        for k, t in prob.targets.items():
            if k.startswith("com_upswing_max"):
                continue
            d = abs(ck["features_1p2"][k] - ck["features"][k]) / tolerance(k, t)
            if d > 0.01:
                moved.append(f"{n} {k} by {d:.2f} tolerance")
    return ("The other thesis figures do not change." if not moved else
            "Other thesis figures that would move: " + ", ".join(moved) + ".")


def notes(results: dict, checks: dict) -> list[str]:
    out = ["## Notes", ""]
    g = 9.81
    if "nine_link" in results:
        prob, ck = results["nine_link"]["problem"], checks["nine_link"]
        f = ck["features"]
        th = THESIS_FREE_SWING["nine_link"]
        m = f["total_mass_kg"]
        need = m * g * (th["com_start_m"] - th["com_upswing_max_m"])
        have = m * g * (f["com_start_m"] - f["com_upswing_max_m"])
        exc = joint_excursions(ck["cfg"].model, np.asarray(ck["traj"].q))
        full = [k for k in prob.targets if prob.weights.get(k, 1.0) == 1.0]
        n_ok = sum(abs(f[k] - th[k]) <= tolerance(k, th[k]) for k in full)
        text = (
            "**9-link: the weak up-swing is not reachable with an anatomical passive swing.** "
            f"The thesis's highest COM after the lowest point, {th['com_upswing_max_m']} m after "
            f"a start at {th['com_start_m']} m, means that when the COM tops out "
            f"M g x {th['com_start_m'] - th['com_upswing_max_m']:.2f} m = {need:.1f} J "
            f"({100 * need / th['peak_kinetic_J']:.0f} % of the peak) is still kinetic, in "
            "the links' motion relative to each other (the thesis's 'interference between "
            "the links'). A torque-free chain keeps that much only while links whirl. The "
            "shipped swing keeps every joint within its anatomical range + "
            f"{JOINT_MARGIN_DEG:.0f} deg (largest excursion here {float(np.max(exc)):.0f} "
            f"deg); it rises back to {f['com_upswing_max_m']:.3f} m ({have:.1f} J left "
            "kinetic), like a pendulum. That figure is weighted "
            f"{prob.weights.get('com_upswing_max_m', 1.0)} so that it does not pull the "
            f"others off: {n_ok} of the {len(full)} full-weight figures are within tolerance. "
            "tests/test_calibration.py marks the up-swing figure as an expected failure "
            "(strict xfail).")
        alt = results["nine_link"].get("free_joints")
        if alt:
            af = alt["check"]["features"]
            aexc = joint_excursions(alt["check"]["cfg"].model, np.asarray(alt["check"]["traj"].q))
            worst = max(abs(af[k] - t) / tolerance(k, t) for k, t in alt["problem"].targets.items())
            j = int(np.argmax(aexc))
            text += (
                " The same search without the joint-range guard and with every weight 1 "
                "(the thesis's unconstrained chain; `--free-joints --out DIR` writes it) "
                f"matches all nine figures to {worst:.2f} tolerance (highest COM after the "
                f"lowest {af['com_upswing_max_m']:.3f} m at {af['com_upswing_max_time_s']:.3f} "
                f"s), but its {alt['check']['cfg'].model.names[j]} joint goes "
                f"{aexc[j]:.0f} deg beyond its range ({aexc[j] / 360:.1f} turns): a shank "
                "spinning through the thigh, no gibbon motion "
                "(calibration_nine_link_free_joints.png). It is not shipped.")
        text += (
            " Exploratory runs while writing the calibration (same search, all weights 1): "
            "joints within range + 20, + 45 or + 90 deg (clipped at +-170 deg) left the "
            "up-swing 2.8-3.6 tolerances high and the start 1.9-2.5 tolerances low; passive "
            "joint stops as torques (30 N m/rad, 0.3 N m s/rad) left a worst figure of 1.3 "
            "tolerances or more. Making both possible needs a model change: passive joint "
            "stops (and perhaps joint damping) in the dynamics, which jaxbrach does not have.")
        out += [text, ""]
    if "three_link" in results:
        prob, ck = results["three_link"]["problem"], checks["three_link"]
        f, fl = ck["features"], ck["features_1p2"]
        v = results["three_link"]["fit"]["best"]["v"]
        at = [p.name for i, p in enumerate(prob.params) if p.prior > 0 and (
            min(v[i] - p.lo, p.hi - v[i]) < 0.01 * (p.hi - p.lo))]
        out += [
            "**3-link: the largest body the bounds allow.** 24.7 J needs M (start - lowest) "
            "= 2.52 kg m: with at most 7.5 kg a drop of 0.32 m or more, to a lowest COM of "
            "-1.10 m or below, about what the 3-link reaches hanging straight. The fit puts "
            f"{', '.join(at) if at else 'no segment parameter'} at (within 1 % of) the bounds "
            "and the "
            f"total mass at {f['total_mass_kg']:.2f} kg (the mass guard starts at "
            f"{MASS_BAND[1] - 0.05} kg): a large lar gibbon, arm "
            f"{float(ck['cfg'].model.length[0]):.3f} m grip to shoulder, trunk with legs "
            f"{float(ck['cfg'].model.length[1]):.3f} m. Its "
            f"lowest COM is {f['com_min_m']:.3f} m (the thesis's tailored 3-link control "
            "reaches -1.1 m, §8.2.1, so its 3-link is that large too). "
            + (("The COM is still rising at the end of the 1-s run "
                f"({f['com_upswing_max_m']:.3f} m at {f['com_upswing_max_time_s']:.3f} s); over "
                "1.2 s it " + ("keeps rising, to " if fl["com_upswing_max_time_s"] > 1.19
                               else "tops out at ")
                + f"{fl['com_upswing_max_m']:.3f} m at {fl['com_upswing_max_time_s']:.3f} s, "
                "which is why the run length matters for this figure.")
               if f["com_upswing_max_time_s"] > DURATION - 0.01 else
               (f"Its highest COM after the lowest point, {f['com_upswing_max_m']:.3f} m, is "
                f"reached at {f['com_upswing_max_time_s']:.3f} s, inside the run.")), ""]
    out += [
        "**Run length.** Over 1.2 s instead of 1.0 s the highest COM after the lowest point "
        "would be: " + "; ".join(
            f"{n} {checks[n]['features_1p2']['com_upswing_max_m']:.3f} m at "
            f"{checks[n]['features_1p2']['com_upswing_max_time_s']:.3f} s" for n in checks)
        + ". " + _other_figures_1p2(results, checks), "",
        "**Bars.** All bars are at the holding bar's height (y = 0), as on a ladder; the 9-link "
        "rear-bar spacing and target x are fitted separately, the 3-link target is the rear "
        "bar mirrored (the thesis gives no 3-link distance figure). " + " ".join(
            f"{n}: rear bar at x = {float(checks[n]['cfg'].scene.rear_bar[0]):.3f} m, target "
            f"at x = {float(checks[n]['cfg'].scene.target_bar[0]):.3f} m." for n in checks), "",
        "**Not fitted:** gravity 9.81 m/s^2, segment radii (inertia), torque and joint limits, "
        "the link topology of thesis §3.2.", ""]
    return out


def problem(name: str, free_joints: bool = False) -> Problem:
    """The calibration problem of a shipped model (``nine_link`` or ``three_link``);
    ``free_joints``: without the joint-range guard and the target weights (the thesis's
    unconstrained chain, a diagnostic that is not shipped)."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError("the calibration runs in float64: enable jax_enable_x64 first")
    return PROBLEMS[name](free_joints=free_joints)


def check_unsaved(prob: Problem, v) -> dict:
    """:func:`verify` of a fit that is not written out: its configs in a scratch directory."""
    with tempfile.TemporaryDirectory() as tmp:
        mpath = Path(tmp) / "configs" / "models" / f"{prob.name}.toml"
        epath = Path(tmp) / "configs" / "experiments" / f"free_swing_{prob.name}.toml"
        mpath.parent.mkdir(parents=True)
        epath.parent.mkdir(parents=True)
        atomic_write_text(mpath, model_toml(prob, v))
        atomic_write_text(epath, experiment_toml(prob, v, f"../models/{prob.name}.toml"))
        return verify(epath, mpath)


def command_line(*, quick: bool = False, model: str = "all", free_joints: bool = False,
                 out: str | None = None) -> str:
    """The ``jaxbrach calibrate`` command line of these options (the report's)."""
    parts = [COMMAND]
    parts += ["--quick"] if quick else []
    parts += ["--model", model] if model != "all" else []
    parts += ["--free-joints"] if free_joints else []
    parts += ["--out", out] if out else []
    return " ".join(parts)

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
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._toml import Table
from ..dynamics import shoulder
from ..experiments import (
    THESIS_FREE_SWING,
    energy_series,
    palm_distance_series,
    swing_features,
)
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


def problem(name: str, free_joints: bool = False) -> Problem:
    """The calibration problem of a shipped model (``nine_link`` or ``three_link``);
    ``free_joints``: without the joint-range guard and the target weights (the thesis's
    unconstrained chain, a diagnostic that is not shipped)."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError("the calibration runs in float64: enable jax_enable_x64 first")
    return PROBLEMS[name](free_joints=free_joints)


def command_line(*, quick: bool = False, model: str = "all", free_joints: bool = False,
                 out: str | None = None) -> str:
    """The ``jaxbrach calibrate`` command line of these options (the report's)."""
    parts = [COMMAND]
    parts += ["--quick"] if quick else []
    parts += ["--model", model] if model != "all" else []
    parts += ["--free-joints"] if free_joints else []
    parts += ["--out", out] if out else []
    return " ".join(parts)

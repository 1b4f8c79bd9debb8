"""A tailored controller's gains tuned by a batched random search.

The thesis tuned its tailored gains by hand, trial after trial (§8.2.4); here every trial of
a generation is one lane of a vmapped rollout. A candidate scales the PD gains of each
control group of Table 4.1 (3-link: TKC, LAC; 9-link: HAC, TKC, GAC, LLC) and all damping,
and offsets the SFD desired velocities of the trunk and the grasping arm. With a hold-arm
phase (HLD, §4.3.2) its desired angles and the release time are searched too, and a
candidate must lift the COM while both hands hold. Options add: the GRP row's own gain and
damping multipliers (an arm arriving fast must settle on the bar's direction, §4.2.4),
offsets of the fixed SFD/SFU desired angles, the lead of an ``alert = "reach"`` GRP
(§4.2.1), moved target bars, a grasp on the first pass only, a trunk limit at the grasp,
and generations resampled around the best.

Ranking: a grasp with margin first (closest approach under :data:`MARGIN` x the grasp
radius), then the trunk's angle from the vertical at the grasp plus :data:`PER_CM` degrees
per centimetre of closest approach; with moved scenes, the fewest failed scenes first. The
best :data:`N_CHECK` are re-run at dt/2 and with the start pose moved by
±:data:`POSE_JITTER_DEG` on every joint, and the first that grasps in all of them wins.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..control import PHASES, tailored_controller
from ..dynamics import center_of_mass_velocity, com_height
from ..experiments import swing_features
from ..sim import RK4, Phase, simulate

#: the command that writes a tuned controller, named in its header
COMMAND = "jaxbrach tune tailored"

GROUPS = {"three_link": {"TKC": ["TK"], "LAC": ["LA"]},
          "nine_link": {"HAC": ["RUA"], "TKC": ["TRK"], "GAC": ["LUA", "LLA"],
                        "LLC": ["RUL", "RLL", "LUL", "LLL"]}}
SCALE = (0.3, 3.0)          # range of each group's gain multiplier (log-uniform)
DAMP = (0.5, 2.0)           # extra multiplier on every kd (log-uniform)
ALERT_LEAD = (10.0, 50.0)   # deg, alert = "reach": lead of GRP before the reach angle
GRP_DAMP = (0.5, 10.0)      # grp_damping: extra multiplier on the GRP row's kd (log-uniform)
SFD_VEL = (-240.0, 240.0)   # deg/s, SFD desired velocity of the trunk and grasping arm
MARGIN = 0.85               # a grasp counts when the closest approach < MARGIN x grasp radius
PER_CM = 2.0                # deg of trunk angle traded for 1 cm of closest approach
N_CHECK = 32                # candidates re-run for robustness
ELITE = 32                  # refine: candidates the next generation is drawn around
POSE_JITTER_DEG = 0.2
# HLD (§4.3.2, Table 4.5): the thesis's TKC and GAC desired angles are "experimental
# values", so they are searched with the release time; the COM must rise by PULL_UP_M
# above its start while both hands hold (what the HLD posture control is for, Fig. 8.10).
HLD_ANGLES_DEG = {"TRK": (-60.0, 0.0), "LUA": (-180.0, -60.0), "LLA": (-150.0, -20.0)}
RELEASE_S = (0.2, 0.6)
PULL_UP_M = 0.02


def _quiet(msg: str) -> None:
    """The default progress callback: says nothing."""


@dataclass(frozen=True)
class TailoredOptions:
    """What the search varies and requires (``jaxbrach tune tailored``'s options)."""

    n: int = 512                      # candidates per generation
    seed: int = 0
    target_x: str = ""                # comma-separated target-bar x offsets, m
    target_y: str = ""                # comma-separated target-bar y offsets, m
    first_pass: bool = False          # a grasp counts only before the swing turns back
    max_trunk_deg: float | None = None  # ... and only with the trunk this near vertical
    grp_gains: bool = False           # the GRP row's own gain multiplier per group
    grp_damping: bool = False         # ... and its own kd multiplier (GRP_DAMP)
    refine: int = 0                   # generations drawn around the ELITE best
    angles: float = 0.0               # deg, range of offsets of the fixed SFD/SFU angles

    def offsets(self) -> list[tuple[float, float]]:
        """The scenes: the nominal one, then each target-bar offset (m)."""
        out = [(0.0, 0.0)]
        for axis, text in ((0, self.target_x), (1, self.target_y)):
            for v in filter(None, text.split(",")):
                out.append((float(v), 0.0) if axis == 0 else (0.0, float(v)))
        return out

    def flags(self) -> str:
        """These options as command-line flags (beyond ``--n`` and ``--seed``)."""
        extra = "".join(f" --{k.replace('_', '-')} {v}" for k, v in
                        (("target_x", self.target_x), ("target_y", self.target_y),
                         ("max_trunk_deg", self.max_trunk_deg),
                         ("angles", self.angles or None))
                        if v not in ("", None))
        extra += " --first-pass" if self.first_pass else ""
        extra += " --grp-gains" if self.grp_gains else ""
        extra += " --grp-damping" if self.grp_damping else ""
        extra += f" --refine {self.refine}" if self.refine else ""
        return extra.replace("--target-x -", "--target-x=-")


@dataclass
class TailoredTune:
    """A finished search: the winner, whether it qualifies, the report, and (when it
    qualifies) the rewritten controller file."""

    best: int
    good: bool
    lines: list[str]
    text: str | None                  # the controller file with the winner's numbers
    population: dict = field(default_factory=dict)  # last generation, per-scene results


def sample(rng, n: int, groups, hld: dict | None) -> dict[str, np.ndarray]:
    """Candidate draws; ``hld`` (joint -> configured HLD angle, deg, plus "release")
    adds the HLD angles and the release time. Candidate 0 is the controller as configured."""
    lo, hi = np.log(SCALE)
    out = {g: np.exp(rng.uniform(lo, hi, n)) for g in groups}
    out["damping"] = np.exp(rng.uniform(*np.log(DAMP), n))
    out["v_trunk"] = rng.uniform(*SFD_VEL, n)
    out["v_arm"] = rng.uniform(*SFD_VEL, n)
    for k in out:
        out[k][0] = 0.0 if k.startswith("v_") else 1.0
    if hld:
        for jn, (a, b) in HLD_ANGLES_DEG.items():
            out[f"hld_{jn}"] = rng.uniform(a, b, n)
            out[f"hld_{jn}"][0] = hld[jn]
        out["release"] = rng.uniform(*RELEASE_S, n)
        out["release"][0] = hld["release"]
    return out


_ENTRY = re.compile(r"^(?P<joint>\w+)\s*=\s*\{(?P<body>[^}]*)\}(?P<rest>.*)$")
_SECTION = re.compile(r"^\[phases\.(?P<phase>\w+)\]")


def rewrite_gains(text: str, p, names: list[str], angles: set = frozenset()) -> str:
    """The controller file with every inline joint entry's kp, kd and velocity_deg_s
    replaced by the values in ``p`` (comments and rules kept); with an HLD phase also its
    searched desired angles and ``release_s``; with ``alert = "reach"`` its lead."""
    out, phase = [], None
    for line in text.splitlines():
        if p.alert_rule == "reach" and re.match(r"^alert_lead_deg\s*=", line):
            line = re.sub(r"^alert_lead_deg\s*=\s*[-+0-9.eE]+",
                          f"alert_lead_deg = {math.degrees(float(p.alert_lead)):.4g}", line)
        if p.release > 0 and re.match(r"^release_s\s*=", line):
            line = re.sub(r"^release_s\s*=\s*[-+0-9.eE]+", f"release_s = {float(p.release):.4g}",
                          line)
        m = _SECTION.match(line)
        if m:
            phase = m["phase"]
        elif line.startswith("["):
            phase = None
        e = _ENTRY.match(line) if phase else None
        if e:
            r, j = PHASES.index(Phase[phase]), names.index(e["joint"])
            angle = re.search(r"angle_deg\s*=\s*(\"[^\"]*\"|[-+0-9.eE]+)", e["body"])[1]
            if (phase == "HLD" and e["joint"] in HLD_ANGLES_DEG) or (phase, e["joint"]) in angles:
                angle = f"{math.degrees(float(p.angle[r, j])):.4g}"
            line = (f"{e['joint']} = {{ angle_deg = {angle}, kp = {float(p.kp[r, j]):.4g}, "
                    f"kd = {float(p.kd[r, j]):.4g}, velocity_deg_s = "
                    f"{math.degrees(float(p.velocity[r, j])):.4g} }}{e['rest']}")
        out.append(line)
    return "\n".join(out)


def tune_tailored(cfg, opt: TailoredOptions = TailoredOptions(), *, experiment: str = "",
                  log=_quiet) -> TailoredTune:
    """Search the gains of ``cfg``'s tailored controller (a loaded tailored experiment,
    float64). ``experiment`` is the config as named on the command line, for the header of
    the rewritten controller file."""
    offsets = opt.offsets()
    m, tc = cfg.model, cfg.controller
    base = tc.params(m, cfg.scene)
    groups = GROUPS[m.name]
    names = list(m.names)
    trunk = names[m.trunk_link]
    arm = names[m.parents[m.grasp_link]] if m.name == "nine_link" else names[m.grasp_link]
    hrow = PHASES.index(Phase.HLD)
    hld = None
    if tc.release > 0:
        hld = {jn: math.degrees(float(base.angle[hrow, names.index(jn)]))
               for jn in HLD_ANGLES_DEG}
        hld["release"] = tc.release
    rng = np.random.default_rng(opt.seed)
    cand = sample(rng, opt.n, groups, hld)
    if opt.grp_gains:
        for g in groups:
            cand[f"grp_{g}"] = np.exp(rng.uniform(*np.log(SCALE), opt.n))
            cand[f"grp_{g}"][0] = 1.0
    if opt.grp_damping:
        for g in groups:
            cand[f"grpd_{g}"] = np.exp(rng.uniform(*np.log(GRP_DAMP), opt.n))
            cand[f"grpd_{g}"][0] = 1.0
    if tc.alert == "reach":
        cand["lead"] = rng.uniform(*ALERT_LEAD, opt.n)
        cand["lead"][0] = math.degrees(tc.alert_lead)
    moved = []  # (row, joint, key) of the searched desired angles
    if opt.angles:
        for ph in ("SFD", "SFU"):
            r = PHASES.index(Phase[ph])
            for j, rule in enumerate(base.rules[r]):
                if rule == "fixed" and float(base.kp[r, j]) > 0:
                    key_a = f"ang_{ph}_{names[j]}"
                    cand[key_a] = rng.uniform(-opt.angles, opt.angles, opt.n)
                    cand[key_a][0] = 0.0
                    moved.append((r, j, key_a))
    sfd = PHASES.index(Phase.SFD)
    sbd = PHASES.index(Phase.SBD)
    sbd_defaulted = "[phases.SBD]" not in Path(cfg.controller_path).read_text()

    def candidate(c):
        gain = jnp.ones(m.n)
        for g, joints in groups.items():
            for jn in joints:
                gain = gain.at[names.index(jn)].set(c[g])
        vel = base.velocity.at[sfd, names.index(trunk)].add(jnp.radians(c["v_trunk"]))
        vel = vel.at[sfd, names.index(arm)].add(jnp.radians(c["v_arm"]))
        if sbd_defaulted:  # the loader copies SFD into SBD
            vel = vel.at[sbd].set(vel[sfd])
        ang, release = base.angle, base.release
        for r, j, key_a in moved:
            ang = ang.at[r, j].add(jnp.radians(c[key_a]))
            if sbd_defaulted and r in (sfd, sfd + 1):  # SBD/SBU copy SFD/SFU
                ang = ang.at[r + 2, j].add(jnp.radians(c[key_a]))
        if hld:
            for jn in HLD_ANGLES_DEG:
                ang = ang.at[hrow, names.index(jn)].set(jnp.radians(c[f"hld_{jn}"]))
            release = jnp.asarray(c["release"], base.release.dtype)
        gain = jnp.broadcast_to(gain, base.kp.shape)
        if opt.grp_gains:
            grow = PHASES.index(Phase.GRP)
            for g, joints in groups.items():
                for jn in joints:
                    gain = gain.at[grow, names.index(jn)].multiply(c[f"grp_{g}"])
        dgain = gain * c["damping"]
        if opt.grp_damping:
            grow = PHASES.index(Phase.GRP)
            for g, joints in groups.items():
                for jn in joints:
                    dgain = dgain.at[grow, names.index(jn)].multiply(c[f"grpd_{g}"])
        lead = jnp.radians(c["lead"]) if "lead" in c else base.alert_lead
        return dataclasses.replace(base, kp=base.kp * gain, kd=base.kd * dgain,
                                   velocity=vel, angle=ang, release=release,
                                   alert_lead=jnp.asarray(lead, base.alert_lead.dtype))

    def score(c, dq0, refine: int, shift=(0.0, 0.0)):
        p = candidate(c)
        scene = dataclasses.replace(cfg.scene, target_bar=cfg.scene.target_bar + jnp.asarray(
            shift, cfg.scene.target_bar.dtype))
        p = dataclasses.replace(p, target=scene.target_bar)
        hold = cfg.hold()
        if hold is not None:
            hold = dataclasses.replace(hold, release=p.release)
        tr = simulate(m, cfg.q0 + dq0, cfg.qd0, solver=RK4(cfg.dt / refine),
                      n_steps=refine * int(round(cfg.duration / cfg.dt)),
                      controller=tailored_controller, params=(m, p), hold=hold)
        f = swing_features(m, scene, tr, p.release)
        # the HLD pull-up: the highest COM while holding, above the start
        y = jax.vmap(lambda q: com_height(m, q))(tr.q)
        pull = jnp.max(jnp.where(tr.t < p.release, y, -jnp.inf)) - y[0]
        pulls = (pull >= PULL_UP_M) | (p.release <= 0)
        # the first pass ends when the swing first turns back: the COM's horizontal
        # velocity negative after it was positive (as robustness.measure has it)
        vx = jax.vmap(lambda q, qd: center_of_mass_velocity(m, q, qd)[0])(tr.q, tr.qd)
        after = tr.t > p.release
        on = jnp.cumsum(after & (vx > 0)) > 0
        back = on & (vx < 0)
        t_back = jnp.where(jnp.any(back), tr.t[jnp.argmax(back)], jnp.inf)
        first = (f["grasp_time_s"] < t_back) if opt.first_pass else True
        upright = (True if opt.max_trunk_deg is None
                   else jnp.abs(f["trunk_at_closest_deg"]) <= opt.max_trunk_deg)
        return (f["closest_approach_m"], f["trunk_at_closest_deg"],
                f["grasped"] & pulls & first & upright, tr.ok,
                jnp.stack([f["grasped"], f["grasped"] & first, f["grasped"] & upright]))

    batched = jax.jit(jax.vmap(score, in_axes=(0, None, None, None)), static_argnums=2)

    def run(cs, dq0, refine=1, shift=(0.0, 0.0)):  # compiled once per refine
        out = batched({k: jnp.asarray(v) for k, v in cs.items()}, dq0, refine,
                      jnp.asarray(shift))
        return tuple(np.asarray(x) for x in out)

    radius = float(cfg.scene.grasp_radius)
    t0 = time.perf_counter()

    def judge(out):
        d_s, trunk_s, grasped_s, ok_s, parts = out
        log(f"    grasp {int(parts[:, 0].sum())}, on the first pass {int(parts[:, 1].sum())}, "
            f"with the trunk in the limit {int(parts[:, 2].sum())}, with margin "
            f"{int((parts[:, 0] & (d_s < MARGIN * radius)).sum())}")
        good_s = ok_s & grasped_s.astype(bool) & (d_s < MARGIN * radius)
        return good_s, np.where(good_s, np.abs(trunk_s) + PER_CM * 100 * d_s,
                                1e3 + np.where(ok_s, d_s, 1e3))

    per_scene = {}

    def evaluate(cand):
        d, trunk_deg, grasped, ok, parts = run(cand, jnp.zeros(m.n))
        good, key = judge((d, trunk_deg, grasped, ok, parts))
        per_scene[(0.0, 0.0)] = (d, trunk_deg, parts, good)
        log(f"  nominal scene: {int(good.sum())} of {opt.n} grasp with margin")
        fails = np.zeros(opt.n, int)
        worst = np.where(good, key, 0.0)
        short = np.where(good, 0.0, np.maximum(d - MARGIN * radius, 0.0))
        for shift in offsets[1:]:  # every candidate on every moved scene
            out_s = run(cand, jnp.zeros(m.n), 1, shift)
            good_s, key_s = judge(out_s)
            per_scene[shift] = (out_s[0], out_s[1], out_s[4], good_s)
            fails += ~good_s
            short += np.where(good_s, 0.0, np.maximum(out_s[0] - MARGIN * radius, 0.0))
            worst = np.maximum(worst, np.where(good_s, key_s, 0.0))
            log(f"  target moved by {shift} m: {int(good_s.sum())} grasp with margin "
                f"({int((good & (fails == 0)).sum())} on every scene so far)")
        if len(offsets) > 1:
            log(f"  failed moved scenes of the nominal-scene grasps: "
                f"{np.bincount(fails[good], minlength=len(offsets)).tolist()} (0, 1, ...)")
        # every scene counts, for refine; among equal counts of failed scenes the
        # smaller sum of shortfalls (closest approach beyond the margin, PER_CM per cm)
        ranking = 1e3 * (fails + ~good) + worst + PER_CM * 100 * short
        # the nominal scene's grasp with margin first, then the fewest failed moved scenes
        key = np.where(good, 1e3 * fails + worst, 1e6 + key)
        return d, trunk_deg, grasped, ok, good, key, fails, ranking

    d, trunk_deg, grasped, ok, good, key, fails, ranking = evaluate(cand)
    for gen in range(opt.refine):  # resample around the ELITE best (every scene counted)
        elite = np.argsort(ranking)[:ELITE]
        parents = rng.choice(elite, opt.n)
        parents[0] = elite[0]
        new = {}
        for k, v in cand.items():
            x = v[parents].copy()
            if k.startswith(("v_", "ang_", "hld_", "lead")):
                x = x + rng.normal(0.0, 10.0 if k.startswith("v_") else 3.0, opt.n)
            elif k == "release":
                x = x + rng.normal(0.0, 0.02, opt.n)
            else:
                x = x * np.exp(rng.normal(0.0, 0.15, opt.n))
            x[0] = v[parents[0]]
            new[k] = x
        cand = new
        log(f"refinement {gen + 1}: around {ELITE} candidates failing "
            f"{int(ranking[elite[0]] // 1e3)} to {int(ranking[elite[-1]] // 1e3)} scenes")
        d, trunk_deg, grasped, ok, good, key, fails, ranking = evaluate(cand)
    wall = time.perf_counter() - t0
    population = {"offsets": np.asarray(list(per_scene)),
                  **{f"cand_{k}": v for k, v in cand.items()},
                  **{f"{name}_{i}": x for i, (_, v) in enumerate(per_scene.items())
                     for name, x in zip(("closest", "trunk", "parts", "good"), v)}}
    order = np.argsort(key)[:N_CHECK]
    sub = {k: v[order] for k, v in cand.items()}
    jit = math.radians(POSE_JITTER_DEG) * jnp.ones(m.n)
    checks = [run(sub, jnp.zeros(m.n), 2), run(sub, jit), run(sub, -jit)]
    robust = good[order].copy()
    for _, _, gg, oo, _ in checks:
        robust &= oo & gg.astype(bool)
    best = int(order[np.argmax(robust)]) if robust.any() else int(order[0])
    lines = [f"{opt.n} candidates in {wall:.1f} s; {int(good.sum())} grasp with margin; "
             f"{int(robust.sum())} of the best {len(order)} also at dt/2 and pose "
             f"±{POSE_JITTER_DEG} deg; candidate 0 (the configured one, or the best parent "
             f"after --refine): closest {d[0]:.3f} m, grasped {bool(grasped[0])}"]
    good[best] &= bool(robust.any())
    lines.append(f"best #{best}: closest {d[best]:.4f} m, trunk {trunk_deg[best]:.1f} deg from "
                 f"vertical, grasped {bool(grasped[best])}; " + ", ".join(
                     f"{k}={v[best]:.3g}" for k, v in cand.items()))
    if len(offsets) > 1 or opt.refine:
        lines.append(f"best #{best} fails {int(fails[best])} of the {len(offsets) - 1} moved "
                     "scenes")
    text = None
    if good[best]:
        p = candidate({k: jnp.asarray(v[best]) for k, v in cand.items()})
        what = ["kp", "kd", "velocity_deg_s"] + (["the fixed SFD/SFU angles"] if moved else []) \
            + (["alert_lead_deg"] if "lead" in cand else [])
        header = (f"# Gains tuned by `{COMMAND} {experiment} --n {opt.n} --seed {opt.seed}"
                  f"{opt.flags()} --write`\n# (rules "
                  f"{'' if moved else 'and desired angles '}as written by hand; the command "
                  f"replaced {', '.join(what[:-1])} and {what[-1]}).\n")
        old = Path(cfg.controller_path).read_text()
        body = "\n".join(line for line in old.splitlines()
                         if not line.startswith("# Gains tuned by `")
                         and not line.startswith("# (rules "))
        searched = {(PHASES[r].name, names[j]) for r, j, _ in moved}
        text = rewrite_gains(header + body, p, names, searched) + "\n"
    return TailoredTune(best=best, good=bool(good[best]), lines=lines, text=text,
                        population=population)

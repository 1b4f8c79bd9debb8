"""Tune a tailored controller's gains by a batched random search (thesis §8.2.4: the
thesis hand-tuned its gains "with a hundred trial and error experiments"; here the
trials run as one vmapped batch).

The search scales the PD gains of each control group of Table 4.1 (HAC, TKC, GAC, LLC;
for the 3-link TKC and LAC), the damping of all of them, and sets the SFD desired
velocities of the trunk and the grasping arm. Every candidate is scored on the same
ruler: a grasp with margin (closest approach within ``MARGIN`` of the grasp radius) first,
then the trunk's angle from the vertical at the grasp (the thesis's posture requirement)
plus ``PER_CM`` degrees per centimetre of closest approach. The best ``N_CHECK`` are
re-run at dt/2 and with the starting pose moved by ±``POSE_JITTER_DEG`` on every joint;
the first that grasps in all of these is kept, so the shipped gains do not sit on a knife
edge.
With ``--target-x``/``--target-y`` every candidate is also run with the target bar moved
by each of those offsets (m); among those that grasp with margin on the nominal scene, the
fewest failed moved scenes come first, then the worst key over the scenes grasped.
``--first-pass`` counts a grasp only before the swing first turns back (the COM's
horizontal velocity first negative after it was positive, as jaxbrach.robustness
measures it), and ``--max-trunk-deg`` only with the trunk within that angle of the
vertical at the grasp. ``--refine K`` draws K more generations of candidates around the
``ELITE`` best (every scene counted, then the shortfalls of the failed ones; log-normal
steps on the gain multipliers, normal on velocities and angles). ``--grp-gains`` gives the
GRP row of each group its own extra gain multiplier (the arm that points at the bar can
then be stiffer than the swing's); ``--grp-damping`` also its own multiplier on the GRP
row's kd (log-uniform in ``GRP_DAMP``: an arm arriving fast from SFU must be damped to
settle on the bar's direction, thesis §4.2.4). ``--angles DEG`` also moves every fixed
(numeric) desired angle of the SFD and SFU rows by up to ±DEG (uniform; SBD/SBU follow
when the file leaves them to default). A controller whose GRP alert angle follows the
target (``alert = "reach"``, thesis §4.2.1) also has its ``alert_lead_deg`` searched
(uniform in ``ALERT_LEAD``; normal steps under ``--refine``). ``--save F.npz`` keeps the
last generation's candidates and per-scene results for inspection.
The best candidate is written as the controller file (structure and rules unchanged,
numbers replaced), with a header naming this script and the seed.

Usage::

    python scripts/tune_tailored.py configs/experiments/tailored_nine_link.toml [--n 512]
        [--seed 0] [--write]     # --write replaces the experiment's controller file
        [--target-x -0.1,-0.05,0.05,0.1] [--target-y 0.05] [--first-pass] [--max-trunk-deg 10]
        [--angles 30] [--grp-gains] [--grp-damping] [--save pop.npz]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
import time
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from jaxbrach._startup import configure  # noqa: E402

configure(None, False)  # like the CLI: every core a host device, the compilation cache
jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxbrach as jb  # noqa: E402
from jaxbrach.control._tailored import PHASES, tailored_controller  # noqa: E402
from jaxbrach.experiments import load_experiment, swing_features  # noqa: E402
from jaxbrach.io import atomic_write_text  # noqa: E402

GROUPS = {"three_link": {"TKC": ["TK"], "LAC": ["LA"]},
          "nine_link": {"HAC": ["RUA"], "TKC": ["TRK"], "GAC": ["LUA", "LLA"],
                        "LLC": ["RUL", "RLL", "LUL", "LLL"]}}
SCALE = (0.3, 3.0)          # range of each group's gain multiplier (log-uniform)
DAMP = (0.5, 2.0)           # extra multiplier on every kd (log-uniform)
ALERT_LEAD = (10.0, 50.0)   # deg, alert = "reach": lead of GRP before the reach angle
GRP_DAMP = (0.5, 10.0)      # --grp-damping: extra multiplier on the GRP row's kd (log-uniform)
SFD_VEL = (-240.0, 240.0)   # deg/s, SFD desired velocity of the trunk and grasping arm
MARGIN = 0.85               # a grasp counts when the closest approach < MARGIN x grasp radius
PER_CM = 2.0                # deg of trunk angle traded for 1 cm of closest approach
N_CHECK = 32                # candidates re-run for robustness
ELITE = 32                  # --refine: candidates the next generation is drawn around
POSE_JITTER_DEG = 0.2
# HLD (hold-arm control, thesis §4.3.2, Table 4.5): the desired angles of TKC and GAC are
# "experimental values" in the thesis, so they are searched too, with the release time;
# a candidate must do what the HLD posture control is for: pull the COM up while both
# hands hold (by at least PULL_UP_M above its start, thesis Fig. 8.10: -0.45 -> -0.41 m).
HLD_ANGLES_DEG = {"TRK": (-60.0, 0.0), "LUA": (-180.0, -60.0), "LLA": (-150.0, -20.0)}
RELEASE_S = (0.2, 0.6)
PULL_UP_M = 0.02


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
            r, j = PHASES.index(jb.Phase[phase]), names.index(e["joint"])
            angle = re.search(r"angle_deg\s*=\s*(\"[^\"]*\"|[-+0-9.eE]+)", e["body"])[1]
            if (phase == "HLD" and e["joint"] in HLD_ANGLES_DEG) or (phase, e["joint"]) in angles:
                angle = f"{math.degrees(float(p.angle[r, j])):.4g}"
            line = (f"{e['joint']} = {{ angle_deg = {angle}, kp = {float(p.kp[r, j]):.4g}, "
                    f"kd = {float(p.kd[r, j]):.4g}, velocity_deg_s = "
                    f"{math.degrees(float(p.velocity[r, j])):.4g} }}{e['rest']}")
        out.append(line)
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiment")
    ap.add_argument("--n", type=int, default=512)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--target-x", default="", help="comma-separated target-bar x offsets, m")
    ap.add_argument("--target-y", default="", help="comma-separated target-bar y offsets, m")
    ap.add_argument("--first-pass", action="store_true")
    ap.add_argument("--max-trunk-deg", type=float, default=None)
    ap.add_argument("--grp-gains", action="store_true")
    ap.add_argument("--grp-damping", action="store_true")
    ap.add_argument("--refine", type=int, default=0, help="generations drawn around the best")
    ap.add_argument("--angles", type=float, default=0.0,
                    help="range (deg) of offsets of the fixed SFD/SFU desired angles")
    ap.add_argument("--save", default="", help="write the last generation's candidates and "
                    "per-scene results to this .npz (for inspection)")
    args = ap.parse_args(argv)
    offsets = [(0.0, 0.0)]
    for axis, text in ((0, args.target_x), (1, args.target_y)):
        for v in filter(None, text.split(",")):
            offsets.append((float(v), 0.0) if axis == 0 else (0.0, float(v)))
    cfg = load_experiment(args.experiment)
    m, tc = cfg.model, cfg.controller
    base = tc.params(m, cfg.scene)
    groups = GROUPS[m.name]
    names = list(m.names)
    trunk = names[m.trunk_link]
    arm = names[m.parents[m.grasp_link]] if m.name == "nine_link" else names[m.grasp_link]
    hrow = PHASES.index(jb.Phase.HLD)
    hld = None
    if tc.release > 0:
        hld = {jn: math.degrees(float(base.angle[hrow, names.index(jn)]))
               for jn in HLD_ANGLES_DEG}
        hld["release"] = tc.release
    rng = np.random.default_rng(args.seed)
    cand = sample(rng, args.n, groups, hld)
    if args.grp_gains:
        for g in groups:
            cand[f"grp_{g}"] = np.exp(rng.uniform(*np.log(SCALE), args.n))
            cand[f"grp_{g}"][0] = 1.0
    if args.grp_damping:
        for g in groups:
            cand[f"grpd_{g}"] = np.exp(rng.uniform(*np.log(GRP_DAMP), args.n))
            cand[f"grpd_{g}"][0] = 1.0
    if tc.alert == "reach":
        cand["lead"] = rng.uniform(*ALERT_LEAD, args.n)
        cand["lead"][0] = math.degrees(tc.alert_lead)
    moved = []  # (row, joint, key) of the searched desired angles
    if args.angles:
        for ph in ("SFD", "SFU"):
            r = PHASES.index(jb.Phase[ph])
            for j, rule in enumerate(base.rules[r]):
                if rule == "fixed" and float(base.kp[r, j]) > 0:
                    key_a = f"ang_{ph}_{names[j]}"
                    cand[key_a] = rng.uniform(-args.angles, args.angles, args.n)
                    cand[key_a][0] = 0.0
                    moved.append((r, j, key_a))
    sfd = PHASES.index(jb.Phase.SFD)
    sbd = PHASES.index(jb.Phase.SBD)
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
        if args.grp_gains:
            grow = PHASES.index(jb.Phase.GRP)
            for g, joints in groups.items():
                for jn in joints:
                    gain = gain.at[grow, names.index(jn)].multiply(c[f"grp_{g}"])
        dgain = gain * c["damping"]
        if args.grp_damping:
            grow = PHASES.index(jb.Phase.GRP)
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
        tr = jb.simulate(m, cfg.q0 + dq0, cfg.qd0, solver=jb.RK4(cfg.dt / refine),
                         n_steps=refine * int(round(cfg.duration / cfg.dt)),
                         controller=tailored_controller, params=(m, p), hold=hold)
        f = swing_features(m, scene, tr, p.release)
        h = jb.com_height  # the HLD pull-up: highest COM while holding, above the start
        y = jax.vmap(lambda q: h(m, q))(tr.q)
        pull = jnp.max(jnp.where(tr.t < p.release, y, -jnp.inf)) - y[0]
        pulls = (pull >= PULL_UP_M) | (p.release <= 0)
        # the first pass ends when the swing first turns back: the COM's horizontal
        # velocity negative after it was positive (jaxbrach.robustness.measure alike)
        vx = jax.vmap(lambda q, qd: jb.center_of_mass_velocity(m, q, qd)[0])(tr.q, tr.qd)
        after = tr.t > p.release
        on = jnp.cumsum(after & (vx > 0)) > 0
        back = on & (vx < 0)
        t_back = jnp.where(jnp.any(back), tr.t[jnp.argmax(back)], jnp.inf)
        first = (f["grasp_time_s"] < t_back) if args.first_pass else True
        upright = (True if args.max_trunk_deg is None
                   else jnp.abs(f["trunk_at_closest_deg"]) <= args.max_trunk_deg)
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
        print(f"    grasp {int(parts[:, 0].sum())}, on the first pass {int(parts[:, 1].sum())}, "
              f"with the trunk in the limit {int(parts[:, 2].sum())}, with margin "
              f"{int((parts[:, 0] & (d_s < MARGIN * radius)).sum())}", flush=True)
        good_s = ok_s & grasped_s.astype(bool) & (d_s < MARGIN * radius)
        return good_s, np.where(good_s, np.abs(trunk_s) + PER_CM * 100 * d_s,
                                1e3 + np.where(ok_s, d_s, 1e3))

    per_scene = {}

    def evaluate(cand):
        d, trunk_deg, grasped, ok, parts = run(cand, jnp.zeros(m.n))
        good, key = judge((d, trunk_deg, grasped, ok, parts))
        per_scene[(0.0, 0.0)] = (d, trunk_deg, parts, good)
        print(f"  nominal scene: {int(good.sum())} of {args.n} grasp with margin", flush=True)
        fails = np.zeros(args.n, int)
        worst = np.where(good, key, 0.0)
        short = np.where(good, 0.0, np.maximum(d - MARGIN * radius, 0.0))
        for shift in offsets[1:]:  # every candidate on every moved scene
            out_s = run(cand, jnp.zeros(m.n), 1, shift)
            good_s, key_s = judge(out_s)
            per_scene[shift] = (out_s[0], out_s[1], out_s[4], good_s)
            fails += ~good_s
            short += np.where(good_s, 0.0, np.maximum(out_s[0] - MARGIN * radius, 0.0))
            worst = np.maximum(worst, np.where(good_s, key_s, 0.0))
            print(f"  target moved by {shift} m: {int(good_s.sum())} grasp with margin "
                  f"({int((good & (fails == 0)).sum())} on every scene so far)", flush=True)
        if len(offsets) > 1:
            print(f"  failed moved scenes of the nominal-scene grasps: "
                  f"{np.bincount(fails[good], minlength=len(offsets)).tolist()} (0, 1, ...)")
        # every scene counts, for --refine; among equal counts of failed scenes the
        # smaller sum of shortfalls (closest approach beyond the margin, PER_CM per cm)
        ranking = 1e3 * (fails + ~good) + worst + PER_CM * 100 * short
        # the nominal scene's grasp with margin first, then the fewest failed moved scenes
        key = np.where(good, 1e3 * fails + worst, 1e6 + key)
        return d, trunk_deg, grasped, ok, good, key, fails, ranking

    d, trunk_deg, grasped, ok, good, key, fails, ranking = evaluate(cand)
    for gen in range(args.refine):  # resample around the ELITE best (every scene counted)
        elite = np.argsort(ranking)[:ELITE]
        parents = rng.choice(elite, args.n)
        parents[0] = elite[0]
        new = {}
        for k, v in cand.items():
            x = v[parents].copy()
            if k.startswith(("v_", "ang_", "hld_", "lead")):
                x = x + rng.normal(0.0, 10.0 if k.startswith("v_") else 3.0, args.n)
            elif k == "release":
                x = x + rng.normal(0.0, 0.02, args.n)
            else:
                x = x * np.exp(rng.normal(0.0, 0.15, args.n))
            x[0] = v[parents[0]]
            new[k] = x
        cand = new
        print(f"refinement {gen + 1}: around {ELITE} candidates failing "
              f"{int(ranking[elite[0]] // 1e3)} to {int(ranking[elite[-1]] // 1e3)} scenes",
              flush=True)
        d, trunk_deg, grasped, ok, good, key, fails, ranking = evaluate(cand)
    wall = time.perf_counter() - t0
    if args.save:
        np.savez(args.save, offsets=np.asarray(list(per_scene)),
                 **{f"cand_{k}": v for k, v in cand.items()},
                 **{f"{name}_{i}": x for i, (_, v) in enumerate(per_scene.items())
                    for name, x in zip(("closest", "trunk", "parts", "good"), v)})
    order = np.argsort(key)[:N_CHECK]
    sub = {k: v[order] for k, v in cand.items()}
    jit = math.radians(POSE_JITTER_DEG) * jnp.ones(m.n)
    checks = [run(sub, jnp.zeros(m.n), 2), run(sub, jit), run(sub, -jit)]
    robust = good[order].copy()
    for dd, _, gg, oo, _ in checks:
        robust &= oo & gg.astype(bool)
    best = int(order[np.argmax(robust)]) if robust.any() else int(order[0])
    print(f"{args.n} candidates in {wall:.1f} s; {int(good.sum())} grasp with margin; "
          f"{int(robust.sum())} of the best {len(order)} also at dt/2 and pose "
          f"±{POSE_JITTER_DEG} deg; candidate 0 (the configured one, or the best parent after "
          f"--refine): closest {d[0]:.3f} m, grasped "
          f"{bool(grasped[0])}")
    good[best] &= bool(robust.any())
    print(f"best #{best}: closest {d[best]:.4f} m, trunk {trunk_deg[best]:.1f} deg from vertical, "
          f"grasped {bool(grasped[best])}; " + ", ".join(
              f"{k}={v[best]:.3g}" for k, v in cand.items()))
    if len(offsets) > 1 or args.refine:
        print(f"best #{best} fails {int(fails[best])} of the {len(offsets) - 1} moved scenes")
    if args.write and good[best]:
        p = candidate({k: jnp.asarray(v[best]) for k, v in cand.items()})
        text = Path(cfg.controller_path).read_text()
        extra = "".join(f" --{k.replace('_', '-')} {v}" for k, v in
                        (("target_x", args.target_x), ("target_y", args.target_y),
                         ("max_trunk_deg", args.max_trunk_deg), ("angles", args.angles or None))
                        if v not in ("", None))
        extra += " --first-pass" if args.first_pass else ""
        extra += " --grp-gains" if args.grp_gains else ""
        extra += " --grp-damping" if args.grp_damping else ""
        extra += f" --refine {args.refine}" if args.refine else ""
        extra = extra.replace("--target-x -", "--target-x=-")
        what = ["kp", "kd", "velocity_deg_s"] + (["the fixed SFD/SFU angles"] if moved else []) \
            + (["alert_lead_deg"] if "lead" in cand else [])
        header = (f"# Gains tuned by `python scripts/tune_tailored.py {args.experiment} --n "
                  f"{args.n} --seed {args.seed}{extra} --write`\n# (rules "
                  f"{'' if moved else 'and desired angles '}as written by hand; the script "
                  f"replaced {', '.join(what[:-1])} and {what[-1]}).\n")
        text = header + "\n".join(line for line in text.splitlines()
                                   if not line.startswith("# Gains tuned by `python")
                                   and not line.startswith("# (rules "))
        searched = {(PHASES[r].name, names[j]) for r, j, _ in moved}
        atomic_write_text(cfg.controller_path, rewrite_gains(text, p, names, searched) + "\n")
        print(f"wrote {cfg.controller_path}")
    return 0 if good[best] else 1


if __name__ == "__main__":
    sys.exit(main())

"""Tune a tailored controller's gains by a batched random search (thesis §8.2.4: the
thesis hand-tuned its gains "with a hundred trial and error experiments"; here the
trials run as one vmapped batch).

The search scales the PD gains of each control group of Table 4.1 (HAC, TKC, GAC, LLC;
for the 3-link TKC and LAC), the damping of all of them, and sets the SFD desired
velocities of the trunk and the grasping arm. Every candidate is scored on the same
ruler: a grasp (palm within the grasp radius) first, then the trunk's angle from the
vertical at the grasp (the thesis's posture requirement), then the closest approach.
The best candidate is written as the controller file (structure and rules unchanged,
numbers replaced), with a header naming this script and the seed.

Usage::

    python scripts/tune_tailored.py configs/experiments/tailored_nine_link.toml [--n 512]
        [--seed 0] [--write]     # --write replaces the experiment's controller file
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxbrach as jb  # noqa: E402
from jaxbrach.control._tailored import PHASES, tailored_controller  # noqa: E402
from jaxbrach.experiments import load_experiment, swing_features  # noqa: E402
from jaxbrach.io import atomic_write_text, to_toml  # noqa: E402

GROUPS = {"three_link": {"TKC": ["TK"], "LAC": ["LA"]},
          "nine_link": {"HAC": ["RUA"], "TKC": ["TRK"], "GAC": ["LUA", "LLA"],
                        "LLC": ["RUL", "RLL", "LUL", "LLL"]}}
SCALE = (0.3, 3.0)          # range of each group's gain multiplier (log-uniform)
DAMP = (0.5, 2.0)           # extra multiplier on every kd (log-uniform)
SFD_VEL = (-240.0, 240.0)   # deg/s, SFD desired velocity of the trunk and grasping arm


def sample(rng, n: int, groups) -> dict[str, np.ndarray]:
    lo, hi = np.log(SCALE)
    out = {g: np.exp(rng.uniform(lo, hi, n)) for g in groups}
    out["damping"] = np.exp(rng.uniform(*np.log(DAMP), n))
    out["v_trunk"] = rng.uniform(*SFD_VEL, n)
    out["v_arm"] = rng.uniform(*SFD_VEL, n)
    for k in out:  # candidate 0 is the controller as configured
        out[k][0] = 0.0 if k.startswith("v_") else 1.0
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiment")
    ap.add_argument("--n", type=int, default=512)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args(argv)
    cfg = load_experiment(args.experiment)
    m, tc = cfg.model, cfg.controller
    base = tc.params(m, cfg.scene)
    groups = GROUPS[m.name]
    names = list(m.names)
    trunk = names[m.trunk_link]
    arm = names[m.parents[m.grasp_link]] if m.name == "nine_link" else names[m.grasp_link]
    cand = sample(np.random.default_rng(args.seed), args.n, groups)
    sfd = PHASES.index(jb.Phase.SFD)

    def candidate(c):
        gain = jnp.ones(m.n)
        for g, joints in groups.items():
            for jn in joints:
                gain = gain.at[names.index(jn)].set(c[g])
        vel = base.velocity.at[sfd, names.index(trunk)].add(jnp.radians(c["v_trunk"]))
        vel = vel.at[sfd, names.index(arm)].add(jnp.radians(c["v_arm"]))
        return dataclasses.replace(base, kp=base.kp * gain, kd=base.kd * gain * c["damping"],
                                   velocity=vel)

    def score(c):
        p = candidate(c)
        tr = jb.simulate(m, cfg.q0, cfg.qd0, dt=cfg.dt, duration=cfg.duration,
                         controller=tailored_controller, params=(m, p), hold=cfg.hold())
        f = swing_features(m, cfg.scene, tr, cfg.release)
        return f["closest_approach_m"], f["trunk_at_closest_deg"], f["grasped"], tr.ok

    t0 = time.perf_counter()
    d, trunk_deg, grasped, ok = jax.jit(jax.vmap(score))(
        {k: jnp.asarray(v) for k, v in cand.items()})
    wall = time.perf_counter() - t0
    d, trunk_deg, grasped, ok = (np.asarray(x) for x in (d, trunk_deg, grasped, ok))
    good = ok & grasped.astype(bool)
    key = np.where(good, np.abs(trunk_deg), 1e3 + np.where(ok, d, 1e3))
    best = int(np.argmin(key))
    print(f"{args.n} candidates in {wall:.1f} s; {int(good.sum())} grasp; configured one: "
          f"closest {d[0]:.3f} m, grasped {bool(grasped[0])}")
    print(f"best #{best}: closest {d[best]:.4f} m, trunk {trunk_deg[best]:.1f} deg from vertical, "
          f"grasped {bool(grasped[best])}; " + ", ".join(
              f"{k}={v[best]:.3g}" for k, v in cand.items()))
    if args.write and good[best]:
        p = candidate({k: jnp.asarray(v[best]) for k, v in cand.items()})
        res = tc.resolved()
        for r, ph in enumerate(PHASES):
            if ph.name not in res["phases"]:
                continue
            for jn, e in res["phases"][ph.name].items():
                j = names.index(jn)
                e["kp"] = round(float(p.kp[r, j]), 4)
                e["kd"] = round(float(p.kd[r, j]), 4)
                e["velocity_deg_s"] = round(math.degrees(float(p.velocity[r, j])), 3)
        header = (f"tailored controller for {m.name}, gains tuned by\n"
                  f"  python scripts/tune_tailored.py {args.experiment} --n {args.n} "
                  f"--seed {args.seed} --write\n"
                  f"from {tc.source}; phases/rules as in thesis §4.2-4.3; angles in degrees")
        atomic_write_text(cfg.controller_path, to_toml(res, header=header))
        print(f"wrote {cfg.controller_path}")
    return 0 if good[best] else 1


if __name__ == "__main__":
    sys.exit(main())

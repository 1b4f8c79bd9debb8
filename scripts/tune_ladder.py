"""Tune a hold-arm phase (HLD, thesis §4.3.2) for a ladder: a batched random search over the
HLD posture row and the release time of a tailored controller, scored on whole traverses.

The thesis tunes its controllers by hand for one swing (§8.2.4). On a ladder every swing
after the first starts from the state the previous catch left, so a controller must bring
the body back to a swing it can finish, bar after bar. During HLD the old hand holds its
bar (eqs 4.8-4.9) while a posture row pulls the body into shape; then it lets go and the
controller's SFD/SFU/GRP rows (unchanged) swing it on. Every candidate (HLD desired angle,
kp and damping ratio per actuated joint; the release time) is played over the ladder's
first ``--swings`` swings as one vmapped call (``jaxbrach.ladder._batch``), a grasp counting
only within ``MARGIN`` x the grasp radius. The best ``N_CHECK`` are re-run over the whole
ladder at dt and dt/2; the first that catches every bar in both is written (the
controller file with the HLD row, ``release_s`` and a header naming this script and seed).

Usage::

    python scripts/tune_ladder.py configs/ladders/three_link_regular.toml \
        configs/controllers/three_link_tailored.toml --n 1024 --seed 0 \
        [--write configs/controllers/three_link_ladder.toml]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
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

from jaxbrach.backend import shard_batch  # noqa: E402
from jaxbrach.control._tailored_config import load_tailored  # noqa: E402
from jaxbrach.io import atomic_write_text, to_toml  # noqa: E402
from jaxbrach.ladder import load_ladder  # noqa: E402
from jaxbrach.ladder._batch import traverse_tailored  # noqa: E402

#: HLD desired angles searched (deg, relative joint angles of the model's joints)
HLD_ANGLES_DEG = {"three_link": {"TK": (-90.0, 30.0), "LA": (-200.0, 0.0)}}
KP = (3.0, 300.0)          # N m/rad, log-uniform
ZETA = (0.02, 0.3)         # kd = zeta * kp (s)
RELEASE_S = (0.15, 0.9)
MARGIN = 0.85
N_CHECK = 32
RUN_S = 2.2                # s, each swing's rollout


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ladder")
    ap.add_argument("controller")
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--swings", type=int, default=5, help="swings scored in the first pass")
    ap.add_argument("--write", help="controller file to write")
    a = ap.parse_args()
    cfg = load_ladder(a.ladder)
    model = cfg.model
    tc = load_tailored(a.controller, model)
    base = tc.params(model, cfg.scene)
    ranges = HLD_ANGLES_DEG[model.name]
    joints = [model.index(j) for j in ranges]
    rng = np.random.default_rng(a.seed)
    N = a.n
    ang = np.radians(np.stack([rng.uniform(*ranges[model.names[j]], N) for j in joints], 1))
    kp = np.exp(rng.uniform(*np.log(KP), (N, len(joints))))
    zeta = rng.uniform(*ZETA, (N, len(joints)))
    rel = rng.uniform(*RELEASE_S, N)
    J = np.asarray(joints)

    def params(i_ang, i_kp, i_zeta, r):
        return dataclasses.replace(
            base, kp=base.kp.at[0, J].set(i_kp), kd=base.kd.at[0, J].set(i_zeta * i_kp),
            angle=base.angle.at[0, J].set(i_ang), release=r)

    def score(n_bars, dt, radius):
        n_steps = int(round(RUN_S / dt))

        def one(x, k, z, r):
            return traverse_tailored(model, params(x, k, z, r), cfg.bars[:n_bars], cfg.q0,
                                     cfg.qd0, cfg.scene.rear_bar, n_steps=n_steps, dt=dt,
                                     hold_kp=cfg.plans[0].hold_kp,
                                     hold_kd=cfg.plans[0].hold_kd, grasp_radius=radius)
        return shard_batch(jax.vmap(one))  # the candidates split over the devices

    radius = MARGIN * float(cfg.scene.grasp_radius)
    t0 = time.perf_counter()
    out = score(a.swings + 1, cfg.dt, radius)(jnp.asarray(ang), jnp.asarray(kp),
                                               jnp.asarray(zeta), jnp.asarray(rel))
    caught = np.cumprod(np.asarray(out["caught"]), axis=1).sum(axis=1)
    closest = np.nanmean(np.asarray(out["closest_m"]), axis=1)
    order = np.lexsort((closest, -caught))[:N_CHECK]
    print(f"first pass: {N} candidates x {a.swings} swings in {time.perf_counter() - t0:.0f} s;"
          f" caught all: {int((caught == a.swings).sum())}")
    idx = jnp.asarray(order)
    full = [score(len(cfg.bars), dt, radius)(jnp.asarray(ang)[idx], jnp.asarray(kp)[idx],
                                            jnp.asarray(zeta)[idx], jnp.asarray(rel)[idx])
            for dt in (cfg.dt, cfg.dt / 2)]
    ok = [np.asarray(f["caught"]).all(axis=1) for f in full]
    good = np.nonzero(ok[0] & ok[1])[0]
    print(f"second pass: {len(good)} of {len(order)} catch all {cfg.n_swings} bars at dt and "
          "dt/2")
    if not len(good):
        return 1
    best = int(order[good[0]])
    print(f"best: release {rel[best]:.3f} s, HLD " + ", ".join(
        f"{model.names[j]} {math.degrees(ang[best, i]):.1f} deg kp {kp[best, i]:.2f} "
        f"kd {zeta[best, i] * kp[best, i]:.3f}" for i, j in enumerate(joints)))
    for f, dt in zip(full, (cfg.dt, cfg.dt / 2), strict=True):
        print(f"  dt {dt}: closest " + " ".join(
            f"{x:.3f}" for x in np.asarray(f["closest_m"])[good[0]]) + ", grasp times " +
            " ".join(f"{x:.3f}" for x in np.asarray(f["grasp_time_s"])[good[0]]))
    if a.write:
        d = tc.resolved()
        d["controller"]["release_s"] = round(float(rel[best]), 4)
        d["phases"]["HLD"] = {
            model.names[j]: {"angle_deg": round(math.degrees(ang[best, i]), 2),
                             "kp": round(float(kp[best, i]), 4),
                             "kd": round(float(zeta[best, i] * kp[best, i]), 5),
                             "velocity_deg_s": 0.0} for i, j in enumerate(joints)}
        header = (f"GENERATED by `python scripts/tune_ladder.py {a.ladder} {a.controller} --n "
                  f"{a.n} --seed {a.seed} --swings {a.swings} --write {a.write}`:\n"
                  f"{Path(a.controller).name} with a hold-arm phase (HLD, thesis §4.3.2) "
                  f"tuned for ladders: the old hand\nholds its bar until release_s while the "
                  "HLD row sets the posture; SFD/SFU/GRP rows unchanged.\nAngles in degrees.")
        atomic_write_text(a.write, to_toml(d, header=header))
        print(f"wrote {a.write}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

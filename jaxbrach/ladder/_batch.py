"""Whole traverses as one traced function: tailored control over many swings, vmappable.

:func:`traverse_tailored` plays a tailored controller swing after swing along a ladder in
pure JAX: each swing is a fixed-length rollout (``n_steps`` of ``dt``), its grasp the
instant the palm enters the grasp radius of its bar after the release (located between
samples as ``sim._events`` does), the catch (``_reroot._catch_core``) applied to the state
at that instant, and the next swing starts there (its pivot where the palm caught the
bar); a miss's closest approach is the located minimum too. Everything a candidate
controller changes — gains, desired angles, release time, the bars themselves — is an
array, so ``jax.vmap`` runs thousands of candidate traverses (or scenes) in one call: the
ladder counterpart of the tailored tuner's batched trials (thesis §8.2.4). The Python
traverse of ``_traverse`` gives the same swings (tested); this form returns only what a
score needs.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..control import TailoredParams, tailored_controller
from ..dynamics import HoldingBar, energy, palm
from ..model import Model
from ..sim import bisect_entry, golden_min, simulate_steps
from ._reroot import _catch_core, mirror_map, reroot


def traverse_tailored(model: Model, params: TailoredParams, bars, q0, qd0, rear, *,
                      n_steps: int, dt: float, hold_kp, hold_kd, grasp_radius: float,
                      first_release=None):
    """Per swing: caught (bool), grasp time (s), closest approach (m), peak E_k (J),
    energy lost at the catch (J), each (S,) for the S = len(bars) - 1 swings.

    ``model`` is concrete (its anchor is replaced by bars[0]); ``params`` a
    :class:`TailoredParams` whose arrays may be traced (``params.release`` is every
    swing's release, ``first_release`` swing 1's if given); ``bars`` (B, 2) m; ``rear``
    (2,) m, the bar the rear hand holds at the start. Swings after a miss carry on from
    the missed swing's last state and count as missed.
    """
    rr = reroot(model, model.grasp_link, "distal")
    perm = np.asarray(mirror_map(rr, model))
    dtype = model.mass.dtype
    bars = jnp.asarray(bars, dtype)
    S = bars.shape[0] - 1
    t = dt * jnp.arange(n_steps + 1, dtype=dtype)
    r1 = params.release if first_release is None else first_release

    def swing(carry, k):
        anchor, rear_k, q, qd, alive = carry
        m = model.replace(anchor=anchor)
        rel = jnp.where(k == 0, r1, params.release)
        p = dataclasses.replace(params, target=bars[k + 1], release=rel)
        hold = HoldingBar(bar=rear_k, kp=jnp.asarray(hold_kp, dtype),
                          kd=jnp.asarray(hold_kd, dtype), release=rel)
        tr = simulate_steps(m, q, qd, jnp.asarray(dt, dtype), (m, p), hold,
                       jnp.asarray(0.0, dtype), n_steps=n_steps,
                       controller=tailored_controller)
        d = jnp.linalg.norm(jax.vmap(lambda a: palm(m, a))(tr.q) - bars[k + 1], axis=1)
        after = (t >= rel - 1e-12) & (t < tr.failed_at)
        ok = (d < grasp_radius) & after
        hit = jnp.any(ok) & alive
        i = jnp.where(jnp.any(ok), jnp.argmax(ok), n_steps)
        ctl = ((m, p), hold, None)
        # the grasp's instant: from the sample before the first one inside (sim._events)
        j = jnp.maximum(i - 1, 0)
        y = (tr.q[j], tr.qd[j], tr.work[j])
        inside_first = (i == 0) | ~after[j]
        h, qe, qde, _, _ = bisect_entry(m, tailored_controller, *ctl, t[j], y, tr.mode[j],
                                         t[i] - t[j], bars[k + 1], grasp_radius)
        t_hit = jnp.where(inside_first, t[i], t[j] + h)
        qi = jnp.where(inside_first, tr.q[i], qe)
        qdi = jnp.where(inside_first, tr.qd[i], qde)
        # a miss: the located minimum around the closest sample after the release
        jm = jnp.argmin(jnp.where(after, d, jnp.inf))
        lo = jnp.clip(jm - 1, 0, n_steps - 1)
        hm, dm, *_ = golden_min(m, tailored_controller, *ctl, t[lo],
                                 (tr.q[lo], tr.qd[lo], tr.work[lo]), tr.mode[lo],
                                 t[jnp.minimum(lo + 2, n_steps)] - t[lo], bars[k + 1])
        closest = jnp.where(jnp.any(ok), grasp_radius, jnp.minimum(dm, d[jm]))
        upto = jnp.arange(n_steps + 1) < i
        ke = jax.vmap(lambda a, b: energy(m, a, b)[0])(tr.q, tr.qd)
        ke_hit = energy(m, qi, qdi)[0]
        peak = jnp.maximum(jnp.max(jnp.where(upto, ke, -jnp.inf)), ke_hit)
        a2, q2, qd2, _, _ = _catch_core(m, rr, perm, model, qi, qdi)
        lost = ke_hit - energy(model.replace(anchor=a2), q2, qd2)[0]
        nxt = (jnp.where(hit, a2, anchor), jnp.where(hit, anchor, rear_k),
               jnp.where(hit, q2, qi), jnp.where(hit, qd2, qdi), hit)
        return nxt, (hit, jnp.where(hit, t_hit, jnp.nan), closest, peak,
                     jnp.where(hit, lost, jnp.nan))

    init = (bars[0], jnp.asarray(rear, dtype), jnp.asarray(q0, dtype), jnp.asarray(qd0, dtype),
            jnp.asarray(True))
    _, out = jax.lax.scan(swing, init, jnp.arange(S))
    keys = ("caught", "grasp_time_s", "closest_m", "peak_kinetic_J", "energy_lost_J")
    return dict(zip(keys, out, strict=True))

"""The free-swing figures of thesis §8.1 / Table 8.1, computed from a trajectory.

Extrema are located on the samples and refined by a parabola through the three
samples around them, so the values *and times* vary smoothly with the model
parameters: the same function serves the run summary and the gradient-based
calibration (``jaxbrach calibrate``, :mod:`jaxbrach.tune`).

Each function is one compiled program per model and trajectory length: called outside
``jit`` op by op, ``swing_features`` alone compiled ~100 small programs per run (a
``free-swing nine_link`` run compiled 215 programs in all, ~190 of them op by op).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ..dynamics import absolute_angles, com_height, energy, palm
from ..model import Model, Scene
from ..sim import Trajectory


def _refine(t: Array, y: Array, i: Array, mask: Array) -> tuple[Array, Array]:
    """Parabolic refinement of the extremum of ``y`` at sample ``i``: (time s, value).

    Only an interior extremum (both neighbours inside ``mask``) is refined; one at the
    edge of the window (the start, the grasp, the end of the run) is the sample itself.
    """
    n = y.shape[0]
    j = jnp.clip(i, 1, n - 2)
    inner = (i >= 1) & (i <= n - 2) & mask[j - 1] & mask[j + 1]
    y0, y1, y2 = y[j - 1], y[j], y[j + 1]
    den = y0 - 2 * y1 + y2
    use = inner & (jnp.abs(den) > 1e-12)
    safe = jnp.where(use, den, 1.0)
    off = jnp.where(use, jnp.clip(0.5 * (y0 - y2) / safe, -0.5, 0.5), 0.0)
    dt = t[1] - t[0]
    return (jnp.where(inner, t[j] + off * dt, t[i]),
            jnp.where(inner, y1 - 0.25 * (y0 - y2) * off, y[i]))


def _argext(y: Array, mask: Array, largest: bool) -> Array:
    fill = -jnp.inf if largest else jnp.inf
    z = jnp.where(mask, y, fill)
    return jnp.argmax(z) if largest else jnp.argmin(z)


@jax.jit
def energy_series(model: Model, traj: Trajectory) -> dict[str, Array]:
    """(T,) series: kinetic J, potential J, COM height m."""
    ke, pe = jax.vmap(lambda q, qd: energy(model, q, qd))(traj.q, traj.qd)
    return {"kinetic": ke, "potential": pe,
            "com_height": jax.vmap(lambda q: com_height(model, q))(traj.q)}


@jax.jit
def palm_distance_series(model: Model, scene: Scene, traj: Trajectory) -> Array:
    """(T,) m, collision sensor: palm to target bar."""
    return jnp.linalg.norm(jax.vmap(lambda q: palm(model, q))(traj.q) - scene.target_bar, axis=-1)


def swing_features(model: Model, scene: Scene, traj: Trajectory,
                   release: float | Array = 0.0) -> dict[str, Array]:
    """Table 8.1-style figures of a swing (differentiable; see module docstring).

    ``com_upswing_max`` is the highest COM *after its lowest point*: the thesis's
    "highest potential energy after release" (its start is higher still). Only samples
    from ``release`` up to the grasp (palm within ``scene.grasp_radius``) count.
    ``trunk_at_closest_deg`` is the trunk's angle from the vertical at the closest
    approach (at the grasp, if there is one).
    """
    f = _swing_features(model, scene, traj, release)
    return {k: f[k] for k in FEATURES}  # jit returns the keys sorted: the summary's order


#: The keys of :func:`swing_features`, in the order run summaries list them.
FEATURES = ("peak_kinetic_J", "peak_kinetic_time_s", "com_start_m", "com_min_m",
            "com_min_time_s", "com_upswing_max_m", "com_upswing_max_time_s",
            "closest_approach_m", "closest_approach_time_s", "trunk_at_closest_deg",
            "grasped", "grasp_time_s", "total_mass_kg", "failed_at_s")


@jax.jit
def _swing_features(model, scene, traj, release):
    t = traj.t
    e = energy_series(model, traj)
    d = palm_distance_series(model, scene, traj)
    idx = jnp.arange(t.shape[0])
    caught = (t >= release) & (d < scene.grasp_radius)
    grasped = jnp.any(caught)
    i_g = jnp.argmax(caught)
    # the swing ends at the grasp: later samples (hanging from two bars) are not scored
    free = (t >= release) & (~grasped | (idx <= i_g))
    i_ke = _argext(e["kinetic"], free, True)
    i_lo = _argext(e["com_height"], free, False)
    i_hi = _argext(e["com_height"], free & (idx > i_lo), True)
    i_d = _argext(d, free, False)
    t_ke, ke = _refine(t, e["kinetic"], i_ke, free)
    t_lo, lo = _refine(t, e["com_height"], i_lo, free)
    t_hi, hi = _refine(t, e["com_height"], i_hi, free & (idx > i_lo))
    t_d, dmin = _refine(t, d, i_d, free)
    trunk = jax.vmap(lambda q: absolute_angles(model, q)[model.trunk_link])(traj.q)
    return {
        "peak_kinetic_J": ke, "peak_kinetic_time_s": t_ke,
        "com_start_m": e["com_height"][0],
        "com_min_m": lo, "com_min_time_s": t_lo,
        "com_upswing_max_m": hi, "com_upswing_max_time_s": t_hi,
        "closest_approach_m": dmin, "closest_approach_time_s": t_d,
        "trunk_at_closest_deg": jnp.degrees(trunk[i_d]),
        "grasped": grasped, "grasp_time_s": jnp.where(grasped, t[i_g], jnp.nan),
        "total_mass_kg": jnp.sum(model.mass),
        "failed_at_s": traj.failed_at,
    }

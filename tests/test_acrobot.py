"""Independent check against Spong's acrobot, in the closed form of Sutton & Barto's
book that gymnasium's ``Acrobot-v1`` ("book" dynamics) integrates.

The thesis's 3-link model (§3.2.1) with the left arm removed is an acrobot: a
passive joint at the bar and one actuated joint (eq. 3.1, §3.3). The reference
below is written from the published equations, for link masses ``m1, m2``,
lengths ``l1`` (``l2`` does not enter), COM distances ``lc1, lc2`` from the
proximal joint and inertias ``I1, I2`` about the COMs::

    d1   = m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos th2) + I1 + I2
    d2   = m2 (lc2^2 + l1 lc2 cos th2) + I2
    phi2 = m2 lc2 g cos(th1 + th2 - pi/2)
    phi1 = -m2 l1 lc2 th2'^2 sin th2 - 2 m2 l1 lc2 th2' th1' sin th2
           + (m1 lc1 + m2 l1) g cos(th1 - pi/2) + phi2
    th2'' = (tau + d2/d1 phi1 - m2 l1 lc2 th1'^2 sin th2 - phi2) / (m2 lc2^2 + I2 - d2^2/d1)
    th1'' = -(d2 th2'' + phi1) / d1

Angle convention: ``th1`` is link 1's angle from the downward vertical and ``th2``
link 2's angle relative to link 1 — jaxbrach's ``q[0]`` and ``q[1]``. In the
book's drawing the first link's tip is at ``(l1 sin th1, -l1 cos th1)`` (x right,
y up), i.e. jaxbrach's ``u(phi) = (sin phi, -cos phi)``, so both count
anticlockwise as positive and no sign flip is needed; the gravity terms confirm
it (``cos(th1 - pi/2) = sin th1`` is ``dU/dth1`` for ``U = -g (m1 lc1 + m2 l1) cos th1``
with the same sign as jaxbrach's ``G``). ``test_sign_convention`` checks this
independently of the formulas.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach
from jaxbrach._toml import Table
from jaxbrach.model import model_from_table

# (m1, m2, l1, l2, lc1, lc2, I1, I2, g): gymnasium's defaults, and an asymmetric set
# so that a swapped index cannot pass
PARAMS = {
    "gymnasium": (1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 1.0, 1.0, 9.8),
    "asymmetric": (0.7, 1.9, 0.83, 1.21, 0.31, 0.77, 0.045, 0.23, 9.81),
}
TORQUE_LIMIT = 50.0  # N m, large enough that no test torque saturates
# compiled once for both cases (op by op every primitive compiles per shape)
forward_dynamics = jax.jit(jaxbrach.forward_dynamics)
FD_TOL = 1e-10       # relative to each sample's largest acceleration (achieved ~1e-14)
TRAJ_TOL = 1e-9      # rad over 5 s (achieved ~2e-15)


def book_acrobot(p, th1, th2, dth1, dth2, tau):
    """(th1'', th2'') of the book acrobot; works on floats or NumPy arrays."""
    m1, m2, l1, _l2, lc1, lc2, I1, I2, g = p
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(th2)) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * np.cos(th2)) + I2
    phi2 = m2 * lc2 * g * np.cos(th1 + th2 - np.pi / 2)
    phi1 = (-m2 * l1 * lc2 * dth2**2 * np.sin(th2)
            - 2 * m2 * l1 * lc2 * dth2 * dth1 * np.sin(th2)
            + (m1 * lc1 + m2 * l1) * g * np.cos(th1 - np.pi / 2) + phi2)
    ddth2 = ((tau + d2 / d1 * phi1 - m2 * l1 * lc2 * dth1**2 * np.sin(th2) - phi2)
             / (m2 * lc2**2 + I2 - d2**2 / d1))
    ddth1 = -(d2 * ddth2 + phi1) / d1
    return ddth1, ddth2


def acrobot_model(p):
    """The same 2-link tree through jaxbrach's TOML model schema (configs/models)."""
    m1, m2, l1, l2, lc1, lc2, I1, I2, g = p
    table = {
        "name": "acrobot", "gravity": g, "anchor": [0.0, 0.0],
        "sensors": {"grasp_link": "L2", "trunk_link": "L1", "shoulder_link": "L1"},
        "links": [
            {"name": "L1", "length": l1, "mass": m1, "com": lc1 / l1, "inertia": I1,
             "actuated": False},
            {"name": "L2", "parent": "L1", "attach": 1.0, "length": l2, "mass": m2,
             "com": lc2 / l2, "inertia": I2, "actuated": True, "torque_limit": TORQUE_LIMIT},
        ],
    }
    model = model_from_table(Table(table, "<acrobot>", ""))
    # the schema stores com as a fraction of the length: put the exact distances back so
    # that lc/l*l rounding does not enter the 1e-10 comparison
    return model.replace(com=jnp.asarray([lc1, lc2]))


@pytest.fixture(params=sorted(PARAMS))
def case(request):
    p = PARAMS[request.param]
    return p, acrobot_model(p)


def test_model_built(case):
    p, model = case
    m1, m2, l1, l2, lc1, lc2, I1, I2, g = p
    assert model.parents == (-1, 0) and model.actuated == (False, True)
    np.testing.assert_allclose(np.asarray(model.com), [lc1, lc2], rtol=1e-15)
    np.testing.assert_allclose(np.asarray(model.inertia), [I1, I2], rtol=1e-15)
    assert float(model.gravity) == g


def test_sign_convention(case):
    """Raised to the right of the bar (th1 > 0) gravity swings it back (th1'' < 0) in
    both; a positive elbow torque accelerates th2 positively in both."""
    p, model = case
    ref = book_acrobot(p, 0.3, 0.0, 0.0, 0.0, 0.0)
    ours = np.asarray(forward_dynamics(model, jnp.asarray([0.3, 0.0]),
                                                jnp.zeros(2), jnp.zeros(2)))
    assert ref[0] < 0 and ours[0] < 0
    ref = book_acrobot(p, 0.0, 0.0, 0.0, 0.0, 1.0)
    ours = np.asarray(forward_dynamics(model, jnp.zeros(2), jnp.zeros(2),
                                                jnp.asarray([0.0, 1.0])))
    assert ref[1] > 0 and ours[1] > 0
    # the tip of link 1 at th1 > 0 is to the right of and below the bar in jaxbrach
    tip = np.asarray(jaxbrach.point_position(model, jnp.asarray([0.3, 0.0]), 0, model.length[0]))
    l1 = p[2]
    np.testing.assert_allclose(tip, [l1 * math.sin(0.3), -l1 * math.cos(0.3)], rtol=1e-14)


def test_forward_dynamics_matches_book(case, rng):
    p, model = case
    k = 100
    th1 = rng.uniform(-np.pi, np.pi, k)
    th2 = rng.uniform(-np.pi, np.pi, k)
    dth1 = rng.uniform(-4 * np.pi, 4 * np.pi, k)   # gymnasium's MAX_VEL_1
    dth2 = rng.uniform(-9 * np.pi, 9 * np.pi, k)   # gymnasium's MAX_VEL_2
    tau = rng.uniform(-20.0, 20.0, k)
    ref = np.stack(book_acrobot(p, th1, th2, dth1, dth2, tau), axis=-1)
    q = jnp.asarray(np.stack([th1, th2], -1))
    qd = jnp.asarray(np.stack([dth1, dth2], -1))
    taus = jnp.asarray(np.stack([np.zeros(k), tau], -1))
    ours = np.asarray(jax.vmap(forward_dynamics, in_axes=(None, 0, 0, 0))(model, q, qd, taus))
    scale = np.abs(ref).max(axis=1, keepdims=True)
    err = np.abs(ours - ref) / scale
    assert err.max() < FD_TOL, err.max()


def _rk4_reference(p, x0, tau_fn, dt, n_steps):
    """Classical RK4 of the book acrobot, torque evaluated at every stage (as jaxbrach)."""
    def f(t, x):
        tau = tau_fn(t, x)
        a1, a2 = book_acrobot(p, x[0], x[1], x[2], x[3], tau)
        return np.array([x[2], x[3], a1, a2])

    xs = [np.asarray(x0, float)]
    x = xs[0]
    for i in range(n_steps):
        t = i * dt
        k1 = f(t, x)
        k2 = f(t + dt / 2, x + dt / 2 * k1)
        k3 = f(t + dt / 2, x + dt / 2 * k2)
        k4 = f(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x)
    return np.stack(xs)


def _tau_ref(t, x):
    return 4.0 * (0.8 * math.sin(2.0 * t) - x[1]) - 0.3 * x[3]


def _controller(t, q, qd, params):
    """_tau_ref for jaxbrach; at module level, so both cases share one compiled rollout."""
    return jnp.stack([0.0 * t, 4.0 * (0.8 * jnp.sin(2.0 * t) - q[1]) - 0.3 * qd[1]])


def test_trajectory_matches_book(case):
    """5 s with a time- and state-dependent elbow torque (a PD around a sine target)."""
    p, model = case
    dt, n_steps = 0.005, 1000
    tau_ref, controller = _tau_ref, _controller
    x0 = np.array([0.4, -0.7, 0.5, 1.0])
    ref = _rk4_reference(p, x0, tau_ref, dt, n_steps)
    tr = jaxbrach.simulate(model, x0[:2], x0[2:], solver=jaxbrach.RK4(dt), n_steps=n_steps,
                           controller=controller).check()
    assert np.abs(ref[:, :2] - ref[0, :2]).max() > 0.5  # it really swung
    np.testing.assert_allclose(np.asarray(tr.q), ref[:, :2], rtol=0, atol=TRAJ_TOL)
    np.testing.assert_allclose(np.asarray(tr.qd), ref[:, 2:], rtol=0, atol=10 * TRAJ_TOL)

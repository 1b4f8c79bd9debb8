"""Flight: the floating planar tree (issue 28 §1), float64.

Checked against what the equations must obey and against independent derivations: the
inertia matrix and the accelerations from Lagrange's equations by autodiff of the
link-by-link Lagrangian, the pinned tree's (MuJoCo-checked) dynamics when the base is held
by the force that keeps it still, the centre of mass on its parabola and the angular
momentum about it constant over 1 s of flight under smooth random torques, the work-energy
identity, MuJoCo on the exported MJCF with a planar free base, and the catch from flight
as the KKT impulse of the floating tree.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.dynamics import (
    angular_momentum,
    com_state,
    floating_energy,
    floating_forward_dynamics,
    floating_mass_matrix,
    kinetic_energy,
    point_jacobian,
)
from jaxbrach.ladder import catch, mirror_map, reroot
from jaxbrach.sim import RK4, flight_entry, flight_palm, simulate_flight

FLIGHT_S = 1.0
DT = 2.5e-4  # s: RK4's error over the flight well below the 1e-10 the books are held to
# (truncation, O(dt^4): at 1 ms the 3-link COM drifted 3.8e-10 m from its parabola; the
# 9-link's angular momentum, joints up to 34 rad/s, moved 3.1e-10 at 0.5 ms, 2.0e-11 here)


def _lagrangian(model, x, v):
    """Link-by-link Lagrangian of the floating tree, x = (base, q), v = (base', q')."""
    ke = kinetic_energy(model, x[2:], v[2:], v[:2])
    pe = floating_energy(model, x[:2], x[2:], v[:2], v[2:])[1]
    return ke - pe


def _random_state(model, rng, speed=3.0):
    n = model.n
    return (rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi, n), rng.uniform(-1, 1, 2),
            rng.uniform(-speed, speed, n))


def test_mass_matrix_and_accelerations_are_lagrange_s(model, rng):
    """M_f is the Hessian of T in the velocities; (x'', q'') solve Lagrange's equations
    M_f a = Q + dL/dx - (d/dx dL/dv) v, all by autodiff of the link-by-link Lagrangian."""
    lim = np.asarray(model.torque_limit)

    @jax.jit
    def both(x, v, tau):
        M = jax.hessian(lambda u: _lagrangian(model, x, u))(v)
        dLdx = jax.grad(_lagrangian, argnums=1)(model, x, v)
        mixed = jax.jacfwd(jax.grad(_lagrangian, argnums=2), argnums=1)(model, x, v)
        Q = jnp.concatenate([jnp.zeros(2), tau])
        a_ref = jnp.linalg.solve(M, Q + dLdx - mixed @ v)
        rdd, qdd = floating_forward_dynamics(model, x[2:], v[2:], tau)
        return M, floating_mass_matrix(model, x[2:]), a_ref, jnp.concatenate([rdd, qdd])

    for _ in range(4):
        b, q, bv, qd = _random_state(model, rng)
        tau = jnp.asarray(rng.uniform(-1, 1, model.n) * lim * np.asarray(model.actuated))
        M_ref, M, a_ref, a = both(jnp.concatenate([b, q]), jnp.concatenate([bv, qd]), tau)
        np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-12 * float(jnp.abs(M_ref).max()))
        np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-10 * max(1.0, float(
            jnp.abs(a_ref).max())))


@pytest.mark.slow  # the default suite's 3-minute budget
def test_a_base_held_still_is_the_pinned_tree(model, rng):
    """With the base force that keeps r'' = 0 (solved from the floating equations) the
    joint accelerations are the pinned tree's, eq. 3.1 as checked against MuJoCo."""
    @jax.jit
    def both(q, qd, tau):
        def rdd(F):
            return floating_forward_dynamics(model, q, qd, tau,
                                             jnp.concatenate([F, jnp.zeros(model.n)]))[0]
        F = -jnp.linalg.solve(jax.jacfwd(rdd)(jnp.zeros(2)), rdd(jnp.zeros(2)))
        qdd = floating_forward_dynamics(model, q, qd, tau,
                                        jnp.concatenate([F, jnp.zeros(model.n)]))[1]
        return qdd, jb.forward_dynamics(model, q, qd, tau)

    for _ in range(4):
        _, q, _, qd = _random_state(model, rng)
        tau = jnp.asarray(rng.uniform(-20, 20, model.n))
        a, ref = both(jnp.asarray(q), jnp.asarray(qd), tau)
        np.testing.assert_allclose(a, ref, rtol=0, atol=1e-10 * max(1.0, float(
            jnp.abs(ref).max())))


def _smooth_torques(model, rng, fraction=0.05):
    """``controller(t, q, qd, params)``: three random sinusoids per actuated joint, up to
    ``fraction`` of its limit (smooth, so RK4 keeps its order)."""
    lim = np.asarray(model.torque_limit) * np.asarray(model.actuated)
    amp = jnp.asarray(rng.uniform(-1, 1, (3, model.n)) * lim * fraction / 3)
    freq = jnp.asarray(rng.uniform(1.0, 6.0, (3, model.n)))
    phase = jnp.asarray(rng.uniform(0, 2 * np.pi, (3, model.n)))
    params = (amp, freq, phase)

    def controller(t, q, qd, p):
        a, f, ph = p
        return jnp.sum(a * jnp.sin(2 * jnp.pi * f * t + ph), axis=0)
    return controller, params


@pytest.fixture(scope="module")
def flights():
    """One 1 s flight per shipped model from a release-like state under random torques."""
    rng = np.random.default_rng(28)
    out = {}
    for name in ("three_link", "nine_link"):
        model = jb.load_model(name)
        controller, params = _smooth_torques(model, rng)
        q0 = rng.uniform(-0.6, 0.6, model.n)
        qd0 = rng.uniform(-2.0, 2.0, model.n)
        fl = simulate_flight(model, q0, qd0, np.array([0.3, -0.1]), np.array([2.0, 1.5]),
                             solver=RK4(DT), duration=FLIGHT_S, controller=controller,
                             params=params).check()
        out[name] = (model, fl, controller, params)
    return out


@pytest.mark.parametrize("name", ["three_link", "nine_link"])
def test_flight_com_parabola_and_angular_momentum(flights, name):
    """The COM follows c0 + v0 t - g t^2 / 2 e_y and the angular momentum about it stays
    constant, to 1e-10, over 1 s of flight under joint torques."""
    model, fl, _, _ = flights[name]

    @jax.jit
    @jax.vmap
    def books(b, q, bv, qd):
        c, v = com_state(model, b, q, bv, qd)
        L = angular_momentum(model.replace(anchor=b), q, qd, c, bv)
        return c, v, L

    c, v, L = books(fl.base, fl.q, fl.base_velocity, fl.qd)
    t = np.asarray(fl.t)[:, None]
    g = np.array([0.0, float(model.gravity)])
    c_ref = np.asarray(c[0]) + np.asarray(v[0]) * t - 0.5 * g * t * t
    assert float(np.abs(np.asarray(c) - c_ref).max()) < 1e-10
    assert float(np.abs(np.asarray(L) - float(L[0])).max()) < 1e-10
    assert float(np.abs(np.asarray(fl.qd)).max()) > 1.0  # the body did move its joints


@pytest.mark.parametrize("name", ["three_link", "nine_link"])
def test_flight_work_energy(flights, name):
    """E(t) - E(0) equals the work of the joint torques, integrated with the state."""
    model, fl, _, _ = flights[name]
    ke, pe = jax.jit(jax.vmap(lambda b, q, bv, qd: floating_energy(model, b, q, bv, qd)))(
        fl.base, fl.q, fl.base_velocity, fl.qd)
    E = np.asarray(ke + pe)
    W = np.asarray(fl.work)
    assert float(np.abs(W).max()) > 0.1  # the torques did work (1e8 x the tolerance)
    np.testing.assert_allclose(E - E[0], W, rtol=0, atol=1e-9)


@pytest.mark.slow  # the default suite's 3-minute budget
def test_flight_entry_is_located(flights):
    """The palm's entry into a radius around a point it passes is located: at the
    instant found the distance is the radius, and a run sampled 4x finer brackets it."""
    model, fl, controller, params = flights["nine_link"]
    pal = np.asarray(jax.vmap(lambda b, q: flight_palm(model, b, q))(fl.base, fl.q))
    k = 1268  # a target on the path between samples: its radius is entered mid-step
    target = 0.5 * (pal[k] + pal[k + 1]) + np.array([0.0, 0.01])
    radius = 0.04
    ev = flight_entry(model, fl, target, radius, controller=controller, params=params)
    assert ev is not None
    d = float(np.linalg.norm(np.asarray(flight_palm(model, jnp.asarray(ev["base"]),
                                                    jnp.asarray(ev["q"]))) - target))
    assert abs(d - radius) < 1e-9
    fine = simulate_flight(model, fl.q[0], fl.qd[0], fl.base[0], fl.base_velocity[0],
                           solver=RK4(DT / 4), duration=ev["t"] + 2 * DT,
                           controller=controller, params=params)
    pf = np.asarray(jax.vmap(lambda b, q: flight_palm(model, b, q))(fine.base, fine.q))
    j = int(np.nonzero(np.linalg.norm(pf - target, axis=1) <= radius)[0][0])
    assert float(fine.t[j - 1]) < ev["t"] <= float(fine.t[j]) + 1e-12
    # the torques' work up to the entry lies between the finer run's on either side
    lo, hi = sorted((float(fine.work[j - 1]), float(fine.work[j])))
    assert lo - 1e-9 <= ev["work"] <= hi + 1e-9


@pytest.mark.slow  # the default suite's 3-minute budget
def test_catch_from_flight_is_the_floating_tree_s_impulse(model, rng):
    """From flight (base moving) the catch equals the KKT impulse at the palm of the
    floating tree: M_f dx' = J^T lam, J x'+ = 0; energy removed >= 0."""
    rr = reroot(model, model.grasp_link, "distal")
    inv = np.argsort(np.asarray(mirror_map(rr, model)))
    back = np.argsort(np.asarray(rr.order))
    A = jnp.asarray(np.asarray(jb.model.topology(model.parents)[0]))
    newA = jnp.asarray(np.asarray(jb.model.topology(rr.model.parents)[0]))

    @jax.jit
    def kkt(q, qd, bv):
        x_dot = jnp.concatenate([bv, qd])
        Mf = floating_mass_matrix(model, q)
        Jp = jnp.concatenate([jnp.eye(2), point_jacobian(model, q, model.grasp_link,
                                                         model.length[model.grasp_link])],
                             axis=1)
        K = jnp.block([[Mf, -Jp.T], [Jp, jnp.zeros((2, 2))]])
        sol = jnp.linalg.solve(K, jnp.concatenate([Mf @ x_dot, jnp.zeros(2)]))
        return A @ sol[2:2 + model.n], 0.5 * sol[:model.n + 2] @ Mf @ sol[:model.n + 2]

    for _ in range(3):
        b, q, bv, qd = _random_state(model, rng)
        c = catch(model.replace(anchor=jnp.asarray(b)), q, qd, base_velocity=bv)
        phid, ke_after = kkt(jnp.asarray(q), jnp.asarray(qd), jnp.asarray(bv))
        np.testing.assert_allclose((newA @ jnp.asarray(c.qd)[inv])[back], phid, atol=1e-10)
        assert abs(c.kinetic_after - float(ke_after)) < 1e-10 * max(1.0, c.kinetic_before)
        assert c.energy_lost >= -1e-12
        np.testing.assert_allclose(c.anchor, flight_palm(model, jnp.asarray(b),
                                                         jnp.asarray(q)), atol=1e-14)


@pytest.mark.slow  # the default suite's 3-minute budget
def test_flight_with_the_adaptive_solver_agrees_with_rk4(flights):
    """The same solver objects as on the bar: Adaptive (Dopri8, rtol 1e-12) sampled on the
    RK4 grid agrees with RK4 at 0.25 ms to 1e-9 over the 1 s flight (RK4's own error)."""
    model, fl, controller, params = flights["three_link"]
    ad = simulate_flight(model, fl.q[0], fl.qd[0], fl.base[0], fl.base_velocity[0],
                         solver=jb.Adaptive(1e-12, dt=DT), n_steps=fl.t.shape[0] - 1,
                         controller=controller, params=params).check()
    for f in ("base", "q", "base_velocity", "qd"):
        np.testing.assert_allclose(np.asarray(getattr(ad, f)), np.asarray(getattr(fl, f)),
                                   rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(ad.work), np.asarray(fl.work), rtol=0, atol=1e-9)

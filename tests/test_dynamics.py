"""Equations of motion against independent derivations (float64).

Tolerances: M, V, G against autodiff of a Lagrangian built from point kinematics to
1e-10 (relative); hand-computed positions to 1e-12 m.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import jaxbrach as jb
from jaxbrach.dynamics import link_frames

MODELS = {name: jb.load_model(name) for name in ("three_link", "nine_link")}


def lagrangian_terms(model, q, qd):
    """M, V, G from T and U written with point velocities (jvp of positions), no H."""

    def coms(q):
        return link_frames(model, q)["com"]

    def kinetic(q, qd):
        _, v = jax.jvp(coms, (q,), (qd,))
        phid = jnp.asarray(jb.absolute_angles(model, qd))  # linear in qd
        return 0.5 * jnp.sum(model.mass * jnp.sum(v * v, axis=1)) + 0.5 * jnp.sum(
            model.inertia * phid ** 2)

    def potential(q):
        return model.gravity * jnp.sum(model.mass * coms(q)[:, 1])

    M = jax.hessian(kinetic, argnums=1)(q, qd)
    dT_dqd = jax.grad(kinetic, argnums=1)
    V = jax.jacfwd(dT_dqd, argnums=0)(q, qd) @ qd - jax.grad(kinetic, argnums=0)(q, qd)
    G = jax.grad(potential)(q)
    return M, V, G


# the reference compiled once per model (op by op it takes ~1 s per state for the 9-link)
LAGRANGIAN = {name: jax.jit(lambda q, qd, m=m: lagrangian_terms(m, q, qd))
              for name, m in MODELS.items()}


@pytest.mark.parametrize("name", MODELS)
def test_mass_matrix_bias_gravity_match_lagrangian_autodiff(name, rng):
    model = MODELS[name]
    for _ in range(20):
        q = jnp.asarray(rng.uniform(-np.pi, np.pi, model.n))
        qd = jnp.asarray(rng.normal(0, 3, model.n))
        M_ref, V_ref, G_ref = LAGRANGIAN[name](q, qd)
        scale = float(jnp.max(jnp.abs(M_ref)))
        np.testing.assert_allclose(jb.mass_matrix(model, q), M_ref, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(jb.bias_forces(model, q, qd), V_ref, rtol=1e-10,
                                   atol=1e-10 * float(jnp.max(jnp.abs(V_ref))))
        np.testing.assert_allclose(jb.gravity_forces(model, q), G_ref, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("name", MODELS)
def test_forward_dynamics_solves_equation_of_motion(name, rng):
    model = MODELS[name]
    for _ in range(20):
        q = jnp.asarray(rng.uniform(-np.pi, np.pi, model.n))
        qd = jnp.asarray(rng.normal(0, 3, model.n))
        tau = jnp.asarray(rng.normal(0, 5, model.n))
        qdd = jb.forward_dynamics(model, q, qd, tau)
        M, V, G = LAGRANGIAN[name](q, qd)
        np.testing.assert_allclose(M @ qdd + V + G, tau, rtol=1e-9, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(q=arrays(np.float64, 9, elements=st.floats(-7.0, 7.0)))
def test_mass_matrix_symmetric_positive_definite(q):
    for model in MODELS.values():
        M = np.asarray(jb.mass_matrix(model, jnp.asarray(q[: model.n])))
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0


def test_three_link_kinematics_by_hand():
    m = MODELS["three_link"]
    L = np.asarray(m.length)
    th = np.radians([30.0, -50.0, 120.0])  # RA from vertical, TK to RA, LA to TK
    f = link_frames(m, jnp.asarray(th))
    shoulder = L[0] * np.array([np.sin(th[0]), -np.cos(th[0])])
    a_tk, a_la = th[0] + th[1], th[0] + th[1] + th[2]
    hip = shoulder + L[1] * np.array([np.sin(a_tk), -np.cos(a_tk)])
    hand = shoulder + L[2] * np.array([np.sin(a_la), -np.cos(a_la)])
    np.testing.assert_allclose(f["distal"], np.stack([shoulder, hip, hand]), atol=1e-12)
    np.testing.assert_allclose(jb.palm(m, jnp.asarray(th)), hand, atol=1e-12)
    # anticlockwise positive: a positive root angle swings the shoulder forward (+x)
    assert shoulder[0] > 0


def test_external_force_is_jacobian_transpose(rng):
    m = MODELS["nine_link"]
    q = jnp.asarray(rng.uniform(-2, 2, m.n))
    f = jnp.asarray([3.0, -2.0])
    link, s = m.grasp_link, m.length[m.grasp_link]
    J = jax.jit(jax.jacfwd(lambda q: jb.point_position(m, q, link, s)))(q)
    np.testing.assert_allclose(jb.external_force(m, q, link, s, f), J.T @ f, atol=1e-12)
    np.testing.assert_allclose(jb.point_jacobian(m, q, link, s), J, atol=1e-12)


def test_vmap_through_dynamics(rng):
    m = MODELS["nine_link"]
    qs = jnp.asarray(rng.uniform(-1, 1, (5, m.n)))
    qds = jnp.asarray(rng.normal(0, 1, (5, m.n)))
    tau = jnp.zeros(m.n)
    batched = jax.jit(jax.vmap(lambda q, qd: jb.forward_dynamics(m, q, qd, tau)))(qs, qds)
    looped = jnp.stack([jb.forward_dynamics(m, q, qd, tau) for q, qd in zip(qs, qds)])
    np.testing.assert_allclose(batched, looped, atol=1e-12)


# ~6 s (compiles the gradient); tests/test_integration.py differentiates a whole rollout,
# dynamics included, in the default suite
@pytest.mark.slow
def test_grad_through_dynamics(rng):
    m = MODELS["nine_link"]
    qs = jnp.asarray(rng.uniform(-1, 1, (5, m.n)))
    qds = jnp.asarray(rng.normal(0, 1, (5, m.n)))
    tau = jnp.zeros(m.n)

    def ke_after(mass):
        mm = m.replace(mass=mass)
        return jb.energy(mm, qs[0], jb.forward_dynamics(mm, qs[0], qds[0], tau))[0]

    g = jax.jit(jax.grad(ke_after))(m.mass)  # compiled: ~1.5x faster than op by op
    eps = 1e-6
    fd = [(ke_after(m.mass.at[i].add(eps)) - ke_after(m.mass.at[i].add(-eps))) / (2 * eps)
          for i in range(m.n)]
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8)


def test_tree_sparse_cholesky_matches_dense_solve(rng):
    from jaxbrach.dynamics._dynamics import _H, _abs_terms, angle_trig
    from jaxbrach.dynamics._linalg import cholesky_solve, tree_cholesky_solve

    for model in MODELS.values():
        for _ in range(10):
            q = jnp.asarray(rng.uniform(-3, 3, model.n))
            phi, C, _ = _abs_terms(model, q)
            H = _H(model, C, angle_trig(phi)[2])
            b = jnp.asarray(rng.normal(size=model.n))
            x = np.linalg.solve(np.asarray(H), np.asarray(b))
            np.testing.assert_allclose(tree_cholesky_solve(H, b, model.parents), x, rtol=1e-10,
                                       atol=1e-12)
            np.testing.assert_allclose(cholesky_solve(H, b), x, rtol=1e-10, atol=1e-12)
    # links not in parent-first order: the general path gives the same answer
    H = jnp.asarray([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]])
    b = jnp.asarray([1.0, 2.0, 3.0])
    np.testing.assert_allclose(tree_cholesky_solve(H, b, (1, -1, 0)),
                               np.linalg.solve(np.asarray(H), np.asarray(b)), rtol=1e-12)


def test_tree_solve_derivative_matches_dense_solve(rng):
    """The tree solve's hand-written derivative (that of a linear solve, reusing the factor)
    against JAX differentiating ``jnp.linalg.solve``, in both modes, wrt ``H`` and ``b``."""
    from jaxbrach.dynamics._dynamics import _H, _abs_terms, angle_trig
    from jaxbrach.dynamics._linalg import tree_cholesky_solve

    model = MODELS["nine_link"]
    q = jnp.asarray(rng.uniform(-3, 3, model.n))
    phi, C, _ = _abs_terms(model, q)
    H = _H(model, C, angle_trig(phi)[2])
    b = jnp.asarray(rng.normal(size=model.n))
    mask = np.asarray(H) != 0  # the tree's structure: perturb only entries that can be nonzero

    def ours(H, b):
        return tree_cholesky_solve(H * mask, b, model.parents)

    def dense(H, b):
        Hs = H * mask
        return jnp.linalg.solve((Hs + Hs.T) / 2, b)  # the tree solve reads the lower part

    def sym(H):  # perturbations of H kept symmetric, as the inertia matrix's are
        return (H + H.T) / 2

    for jac in (jax.jacfwd, jax.jacrev):
        got = jax.jit(jac(lambda H, b: ours(sym(H), b), argnums=(0, 1)))(H, b)
        ref = jax.jit(jac(lambda H, b: dense(sym(H), b), argnums=(0, 1)))(H, b)
        for g, r in zip(got, ref):
            np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-11)


def test_link_trig_matches_direct_formula(rng):
    """Entry-wise trigonometry of forward_dynamics and its hand-written derivative against
    jnp.cos/jnp.sin of the differences differentiated by JAX."""
    from jaxbrach.dynamics._dynamics import link_trig

    pairs = ((1, 0), (2, 1), (2, 0), (3, 1))

    def direct(pairs, phi):
        return (tuple(jnp.cos(p) for p in phi), tuple(jnp.sin(p) for p in phi),
                tuple(jnp.cos(phi[i] - phi[j]) for i, j in pairs),
                tuple(jnp.sin(phi[i] - phi[j]) for i, j in pairs))

    phi = tuple(jnp.asarray(x) for x in rng.uniform(-7, 7, 4))
    for got, ref in zip(link_trig(pairs, phi), direct(pairs, phi)):
        np.testing.assert_allclose(jnp.stack(got), jnp.stack(ref), rtol=0, atol=1e-15)
    jac = jax.jit(jax.jacfwd(lambda p: link_trig(pairs, p)))(phi)
    jac_ref = jax.jit(jax.jacrev(lambda p: direct(pairs, p)))(phi)
    np.testing.assert_allclose(np.asarray(jax.tree.leaves(jac)),
                               np.asarray(jax.tree.leaves(jac_ref)), rtol=0, atol=1e-14)


def test_angle_trig_values_and_derivatives_match_direct_formula(rng):
    """Angle addition and its hand-written derivative against jnp.cos/jnp.sin of the
    differences differentiated by JAX (first and second order)."""
    from jaxbrach.dynamics._dynamics import angle_trig, computed_once

    def direct(phi):
        d = phi[:, None] - phi[None, :]
        return jnp.cos(phi), jnp.sin(phi), jnp.cos(d), jnp.sin(d)

    phi = jnp.asarray(rng.uniform(-7, 7, 9))
    v = jnp.asarray(rng.normal(size=9))
    for got, ref in zip(angle_trig(phi), direct(phi)):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
    jac, jac_ref = jax.jit(lambda p: (jax.jacfwd(angle_trig)(p), jax.jacrev(direct)(p)))(phi)
    for got, ref in zip(jac, jac_ref):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)

    def curvature(f):  # second derivative along v of the sum of the outputs
        return jax.grad(lambda p: jax.jvp(lambda x: sum(jnp.sum(a) for a in f(x)), (p,),
                                          (v,))[1])

    hv, hv_ref = jax.jit(lambda p: (curvature(angle_trig)(p), curvature(direct)(p)))(phi)
    np.testing.assert_allclose(hv, hv_ref, rtol=0, atol=1e-12)
    y = jnp.asarray([1.5, -2.0, 0.0, 1e300, -1e-300])
    np.testing.assert_array_equal(computed_once(y), y)  # bit-exact for finite values

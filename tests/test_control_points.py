"""B-spline torque curves, control-point files, transfer and state inheritance."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.control import (
    basis,
    fit_control_points,
    load_control_points,
    load_state,
    make_control_points,
    open_loop,
    save_control_points,
    save_state,
    state_at,
)

NINE = jb.load_model("nine_link")
# the basis compiled (as every rollout uses it): op by op, each new n costs ~60 small
# compilations; test_curves_identical_under_jit_and_vmap checks jit against op by op
jit_basis = jax.jit(basis, static_argnums=1)


@pytest.mark.parametrize("n", [2, 3, 4, 6, 9])
def test_partition_of_unity_and_clamped_ends(n, rng):
    ts = np.concatenate([[0.2, 1.4], rng.uniform(0.2, 1.4, 50)])
    B = jax.jit(jax.vmap(lambda t: basis(t, n, 0.2, 1.4)))(jnp.asarray(ts))
    np.testing.assert_allclose(B.sum(axis=1), 1.0, atol=1e-14)
    assert bool(jnp.all(B >= -1e-15))
    P = jnp.asarray(rng.normal(size=(3, n)))
    np.testing.assert_allclose(P @ jit_basis(0.2, n, 0.2, 1.4), P[:, 0], atol=1e-14)
    np.testing.assert_allclose(P @ jit_basis(1.4, n, 0.2, 1.4), P[:, -1], atol=1e-14)
    np.testing.assert_allclose(P @ jit_basis(5.0, n, 0.2, 1.4), P[:, -1], atol=1e-14)  # held


@pytest.mark.parametrize("n", [4, 7])
def test_curve_derivative_matches_finite_differences(n, rng):
    P = jnp.asarray(rng.normal(size=n))
    f = jax.jit(lambda t: P @ basis(t, n, 0.0, 1.0))
    df = jax.jit(jax.grad(f))
    for t in rng.uniform(0.02, 0.98, 10):
        eps = 1e-6
        fd = (f(t + eps) - f(t - eps)) / (2 * eps)
        np.testing.assert_allclose(df(t), fd, rtol=1e-6, atol=1e-7)
    # derivative with respect to the control points is the basis itself
    np.testing.assert_allclose(jax.jit(jax.grad(lambda p: p @ basis(0.37, n, 0.0, 1.0)))(P),
                               jit_basis(0.37, n, 0.0, 1.0), atol=1e-15)


def test_curves_identical_under_jit_and_vmap(rng):
    cp = make_control_points(NINE, ["RUA", "TRK", "LUA"], 6, (0.0, 1.0)).with_points(
        rng.normal(size=(3, 6)))
    ts = jnp.linspace(0.0, 1.0, 23)
    q = jnp.zeros(NINE.n)
    plain = jnp.stack([open_loop(t, q, q, cp) for t in ts])
    jitted = jax.jit(open_loop)
    # identical up to rounding: XLA may fuse and reorder the same sums (measured: 1 ulp)
    np.testing.assert_allclose(jnp.stack([jitted(t, q, q, cp) for t in ts]), plain,
                               rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(jax.jit(jax.vmap(lambda t: open_loop(t, q, q, cp)))(ts), plain,
                               rtol=1e-14, atol=1e-15)
    assert bool(jnp.all(plain[:, [0, 4, 5, 6, 7, 8]] == 0.0))  # only the chosen joints


# The two 9-link rollouts below play two joints' five points over 400 steps: one
# compilation serves both (each new shape of points or number of steps recompiles).
N_STEPS = 400


def test_played_points_are_saturated_at_torque_limits():
    cp = make_control_points(NINE, ["TRK", "LUA"], 5, (0.0, 0.1), value=1e4)
    tr = jb.simulate(NINE, jnp.zeros(NINE.n), n_steps=N_STEPS, controller=open_loop, params=cp)
    assert float(tr.tau[0, 2]) == float(NINE.torque_limit[2])


def test_transfer_recovers_a_spline_exactly(rng):
    """A torque that is itself a B-spline is fitted back to its own control points."""
    cp = make_control_points(NINE, ["RUA", "LUL"], 7, (0.1, 0.9)).with_points(
        rng.normal(0, 3, (2, 7)))
    ts = jnp.linspace(0.0, 1.0, 401)
    tau = jax.jit(jax.vmap(lambda t: open_loop(t, jnp.zeros(9), jnp.zeros(9), cp)))(ts)[:, [1, 7]]
    back = fit_control_points(ts, tau, 7, (0.1, 0.9), cp.joints)
    np.testing.assert_allclose(back.points, cp.points, atol=1e-10)


def test_control_point_file_roundtrip(tmp_path, rng):
    cp = make_control_points(NINE, ["RUA", "TRK"], 5, (0.0, 0.8)).with_points(
        rng.normal(size=(2, 5)))
    p = tmp_path / "cp.json"
    save_control_points(p, cp, NINE, {"made_by": "test", "config": "none"})
    back, prov = load_control_points(p, NINE)
    np.testing.assert_array_equal(back.points, cp.points)
    assert back.joints == cp.joints and float(back.t1) == 0.8
    assert prov["made_by"] == "test" and "created" in prov
    assert json.loads(p.read_text())["units"]["points"] == "N m"


@pytest.mark.parametrize("key,value,field", [
    ("joints", ["RUA", "ELBOW"], "joints"),
    ("joints", ["RLA", "TRK"], "joints"),  # passive joint
    ("points", [[1.0, 2.0], [1.0]], "points"),
    ("points", [["a", 2.0], [1.0, 2.0]], "points"),
    ("interval_s", [1.0, 0.5], "interval_s"),
    ("model", "three_link", "model"),
    ("format", "something", "format"),
])
def test_bad_control_point_file(tmp_path, key, value, field):
    cp = make_control_points(NINE, ["RUA", "TRK"], 2, (0.0, 0.8))
    p = tmp_path / "cp.json"
    save_control_points(p, cp, NINE)
    data = json.loads(p.read_text())
    data[key] = value
    p.write_text(json.dumps(data))
    with pytest.raises(jb.ConfigError, match=f"{p}: {field}: expected"):
        load_control_points(p, NINE)


def test_state_inheritance_continues_the_run_exactly(tmp_path):
    """Restarting from a stored state at t = 0.4 s reproduces the rest of the source run."""
    cp = make_control_points(NINE, ["TRK", "LUA"], 5, (0.0, 1.0)).with_points(
        jnp.array([[1.0, -2.0, 0.5, 1.0, 0.0], [0.0, 1.0, 2.0, -1.0, 0.5]]))
    q0 = jnp.radians(jnp.array([-35.0, 0, 35, -130, -30, 0, 0, 0, 0]))
    src = jb.simulate(NINE, q0, n_steps=N_STEPS, controller=open_loop, params=cp)  # 1.0 s
    t, q, qd = state_at(src, 0.4)
    save_state(tmp_path / "s.json", NINE, t, q, qd, {"run": "test"})
    t, q, qd = load_state(tmp_path / "s.json", NINE)
    # the same number of steps (one compilation): the continuation runs on to 1.4 s and
    # its first 0.6 s are compared
    cont = jb.simulate(NINE, q, qd, t0=t, n_steps=N_STEPS, controller=open_loop, params=cp)
    k = int(round(t / jb.DEFAULT_DT))
    n = N_STEPS + 1 - k
    np.testing.assert_allclose(cont.t[:n], src.t[k:], atol=1e-12)
    np.testing.assert_allclose(cont.q[:n], src.q[k:], atol=1e-9)
    with pytest.raises(ValueError, match="within the run"):
        state_at(src, 2.0)


def test_bad_state_file_names_field(tmp_path):
    p = tmp_path / "s.json"
    save_state(p, NINE, 0.1, np.zeros(9), np.zeros(9))
    data = json.loads(p.read_text())
    data["q_rad"] = [0.0] * 8
    p.write_text(json.dumps(data))
    with pytest.raises(jb.ConfigError, match=f"{p}: q_rad: expected a list of 9 numbers"):
        load_state(p, NINE)
    p.write_text("[1, 2]")
    with pytest.raises(jb.ConfigError, match=f"{p}: <file>: expected a JSON object"):
        load_state(p, NINE)

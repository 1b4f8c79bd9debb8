"""Cross-check against MuJoCo's C engine through the exported MJCF (jaxbrach.mjcf).

MuJoCo builds M, V and G by its own recursive algorithms (composite rigid body,
RNE), so agreement checks eq. 3.1 of the thesis (§3.3) and the §3.2 model
geometry of both implementations, and the RK4 of §3.3 step by step.

Achieved (float64, this machine, measured at dt = 5 ms, the default step then; DEFAULT_DT is
2.5 ms now): M and qfrc_bias to ~1e-15
relative, one RK4 step to ~2e-15 rad (qd ~6e-13 rad/s from 20 rad/s starts with
saturated torques), 1.2 s trajectories to ~2e-15 rad (3-link) and ~7e-12 rad
(9-link). Both engines run the same classical RK4 on the same ODE, so the only
difference is floating-point rounding (different summation orders); that 1e-16
seed is amplified by the flow's sensitivity to initial conditions, which is why
the trajectory tolerance is looser than the one-step one, and why the random
torques are kept to a few percent of the limits: at ~20 % of the limits the
light 9-link feet spin at ~700 rad/s and the two integrators (measured at
dt = 2 ms), still agreeing to 1e-13 after 0.2 s, separate chaotically by t = 1 s.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach
from jaxbrach.mjcf import export_mjcf, joint_order

mujoco = pytest.importorskip("mujoco")

MODELS = ["three_link", "nine_link"]
DURATION = 1.2        # s (thesis free-swing length)
TRAJ_TOL = 1e-10      # rad, 1.2 s trajectories (achieved ~7e-12)
STEP_TOL = 1e-12      # rad (and rad/s per rad/s of qd), one RK4 step (achieved ~2e-15)
MATRIX_RTOL = 1e-12   # relative, M and V + G (achieved ~1e-15)
N_STEPS = int(round(DURATION / jaxbrach.DEFAULT_DT))


@pytest.fixture(scope="module", params=MODELS)
def pair(request):
    """(jaxbrach model, MjModel) of one shipped model, float64."""
    model = jaxbrach.load_model(request.param)
    assert model.mass.dtype == jnp.float64
    mj = mujoco.MjModel.from_xml_string(export_mjcf(model))
    return model, mj


def _constant(t, q, qd, tau):
    return tau


def _set_state(mj, data, q, qd, ctrl):
    mujoco.mj_resetData(mj, data)
    data.qpos[:] = q
    data.qvel[:] = qd
    data.ctrl[:] = ctrl


def _ctrl(model, tau):
    """MuJoCo's ctrl vector (actuated joints in joint order) from a (n,) torque."""
    return np.asarray([tau[i] for i in joint_order(model) if model.actuated[i]])


def test_export_structure(pair):
    model, mj = pair
    n = model.n
    assert joint_order(model) == tuple(range(n))  # qpos is q for the shipped models
    assert (mj.nq, mj.nv, mj.njnt, mj.nbody) == (n, n, n, n + 1)
    assert mj.nu == sum(model.actuated)
    for i, nm in enumerate(model.names):
        assert mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, nm) == i + 1
        assert mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, nm) == i
        assert mj.body_parentid[i + 1] == model.parents[i] + 1
    np.testing.assert_array_equal(mj.body_mass[1:], np.asarray(model.mass))
    np.testing.assert_array_equal(mj.body_inertia[1:, 1], np.asarray(model.inertia))
    np.testing.assert_array_equal(mj.body_ipos[1:, 2], -np.asarray(model.com))
    np.testing.assert_array_equal(mj.body_iquat[1:], np.tile([1.0, 0, 0, 0], (n, 1)))
    np.testing.assert_array_equal(mj.jnt_axis, np.tile([0.0, -1.0, 0.0], (n, 1)))
    assert not mj.jnt_limited.any()
    assert not (mj.dof_damping.any() or mj.dof_armature.any() or mj.dof_frictionloss.any())
    assert not (mj.geom_contype.any() or mj.geom_conaffinity.any())
    assert mj.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert mj.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert mj.opt.timestep == jaxbrach.DEFAULT_DT
    np.testing.assert_array_equal(mj.opt.gravity, [0.0, 0.0, -float(model.gravity)])
    act = [i for i in range(n) if model.actuated[i]]
    np.testing.assert_array_equal(mj.actuator_trnid[:, 0], act)
    np.testing.assert_array_equal(mj.actuator_gear[:, 0], 1.0)
    np.testing.assert_array_equal(mj.actuator_ctrlrange[:, 1], np.asarray(model.torque_limit)[act])
    assert mj.actuator_ctrllimited.all()


def test_export_dt_and_cli(tmp_path):
    model = jaxbrach.load_model("three_link")
    assert mujoco.MjModel.from_xml_string(export_mjcf(model, dt=0.0005)).opt.timestep == 0.0005
    with pytest.raises(ValueError, match="dt"):
        export_mjcf(model, dt=0.0)
    from jaxbrach.cli import main

    out = tmp_path / "three_link.xml"
    assert main(["export-mjcf", "three_link", "--out", str(out), "--dt", "0.001"]) == 0
    assert mujoco.MjModel.from_xml_path(str(out)).opt.timestep == 0.001


def test_kinematics_match(pair, rng):
    """Body origins and COMs in MuJoCo's x-z plane are jaxbrach's (x, y)."""
    model, mj = pair
    data = mujoco.MjData(mj)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, model.n)
        _set_state(mj, data, q, np.zeros(model.n), np.zeros(mj.nu))
        mujoco.mj_kinematics(mj, data)
        fr = jaxbrach.link_frames(model, jnp.asarray(q))
        np.testing.assert_allclose(data.xpos[1:][:, [0, 2]], np.asarray(fr["proximal"]),
                                   rtol=0, atol=1e-14)
        np.testing.assert_allclose(data.xipos[1:][:, [0, 2]], np.asarray(fr["com"]),
                                   rtol=0, atol=1e-14)
        np.testing.assert_allclose(data.xipos[1:][:, 1], 0.0, atol=1e-15)


def test_mass_matrix_and_bias_match(pair, rng):
    model, mj = pair
    data = mujoco.MjData(mj)
    n = model.n
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, n)
        qd = rng.uniform(-8.0, 8.0, n)
        _set_state(mj, data, q, qd, np.zeros(mj.nu))
        mujoco.mj_forward(mj, data)
        M_mj = np.zeros((n, n))
        mujoco.mj_fullM(mj, data, M_mj)
        M = np.asarray(jaxbrach.mass_matrix(model, jnp.asarray(q)))
        np.testing.assert_allclose(M_mj, M, rtol=0, atol=MATRIX_RTOL * np.abs(M).max())
        vg = np.asarray(jaxbrach.bias_forces(model, jnp.asarray(q), jnp.asarray(qd))
                        + jaxbrach.gravity_forces(model, jnp.asarray(q)))
        np.testing.assert_allclose(data.qfrc_bias, vg, rtol=0,
                                   atol=MATRIX_RTOL * np.abs(vg).max())
        # and the forward dynamics with a random torque (MuJoCo: qacc = M^-1 (tau - bias))
        tau = np.where(model.actuated, rng.uniform(-1, 1, n), 0.0) * np.asarray(model.torque_limit)
        data.ctrl[:] = _ctrl(model, tau)
        mujoco.mj_forward(mj, data)
        qdd = np.asarray(jaxbrach.forward_dynamics(model, jnp.asarray(q), jnp.asarray(qd),
                                                   jnp.asarray(tau)))
        np.testing.assert_allclose(data.qacc, qdd, rtol=0, atol=MATRIX_RTOL * np.abs(qdd).max())


def test_off_axis_inertia_has_no_effect(pair, rng):
    """The off-hinge-axis diaginertia entries of the export cannot change planar motion."""
    model, mj = pair
    data = mujoco.MjData(mj)
    q, qd = rng.uniform(-np.pi, np.pi, model.n), rng.uniform(-5, 5, model.n)
    _set_state(mj, data, q, qd, np.zeros(mj.nu))
    mujoco.mj_forward(mj, data)
    qacc = data.qacc.copy()
    mj2 = mujoco.MjModel.from_xml_string(export_mjcf(model))
    mj2.body_inertia[1:, 0] *= 7.0
    mj2.body_inertia[1:, 2] *= 1e3
    data2 = mujoco.MjData(mj2)
    _set_state(mj2, data2, q, qd, np.zeros(mj.nu))
    mujoco.mj_forward(mj2, data2)
    np.testing.assert_array_equal(data2.qacc, qacc)


def test_one_rk4_step_matches(pair, rng):
    """One step from hard states (fast spin, torques up to 1.5x the limits: both saturate).

    jaxbrach's first step is taken from a rollout as long as test_trajectories_match's
    (one compilation serves both; the steps after the first are not looked at)."""
    model, mj = pair
    data = mujoco.MjData(mj)
    n = model.n
    lim = np.asarray(model.torque_limit)
    for _ in range(10):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.uniform(-20, 20, n)
        tau = rng.uniform(-1.5, 1.5, n) * lim
        tr = jaxbrach.simulate(model, q, qd, n_steps=N_STEPS, controller=_constant,
                               params=jnp.asarray(tau))
        _set_state(mj, data, q, qd, _ctrl(model, tau))
        mujoco.mj_step(mj, data)
        np.testing.assert_allclose(data.qpos, np.asarray(tr.q[1]), rtol=0, atol=STEP_TOL)
        np.testing.assert_allclose(data.qvel, np.asarray(tr.qd[1]), rtol=0,
                                   atol=STEP_TOL * max(1.0, np.abs(qd).max()))


def _mujoco_rollout(mj, q0, qd0, ctrl, n_steps):
    data = mujoco.MjData(mj)
    _set_state(mj, data, q0, qd0, ctrl)
    qs = np.empty((n_steps + 1, mj.nq))
    qs[0] = data.qpos
    for k in range(n_steps):
        mujoco.mj_step(mj, data)
        qs[k + 1] = data.qpos
    return qs


def test_trajectories_match(pair, rng):
    """1.2 s of RK4 at DEFAULT_DT from random states with random constant torques,
    plus the thesis free-swing start (§8.1) for the 9-link model."""
    model, mj = pair
    n, dt = model.n, jaxbrach.DEFAULT_DT
    n_steps = N_STEPS
    lim = np.asarray(model.torque_limit)
    cases = []
    for _ in range(3):
        q0 = rng.uniform(-1.0, 1.0, n)
        qd0 = rng.uniform(-1.0, 1.0, n)
        tau = np.where(model.actuated, rng.uniform(-0.02, 0.02, n), 0.0) * lim
        cases.append((q0, qd0, tau))
    if model.name == "nine_link":
        from jaxbrach.experiments import load_free_swing

        cfg = load_free_swing("free_swing_nine_link")  # a shipped name
        cases.append((cfg.q0, cfg.qd0, np.zeros(n)))
    worst = 0.0
    for q0, qd0, tau in cases:
        tr = jaxbrach.simulate(model, q0, qd0, solver=jaxbrach.RK4(dt),
                               n_steps=n_steps, controller=_constant,
                               params=jnp.asarray(tau)).check()
        q_mj = _mujoco_rollout(mj, q0, qd0, _ctrl(model, tau), n_steps)
        err = np.abs(q_mj - np.asarray(tr.q)).max()
        assert np.abs(np.asarray(tr.q) - q0).max() > 0.1  # it really moved
        assert err < TRAJ_TOL, (model.name, err)
        worst = max(worst, err)
    print(f"{model.name}: max |q_jax - q_mujoco| over {DURATION} s = {worst:.2e} rad")


def test_flight_matches_a_free_base(pair, rng):
    """Issue 28 §1: 1 s of flight (the MJCF's root on two slide joints and its hinge)
    against jaxbrach.simulate_flight, same RK4 and step, random states and small constant
    torques: base and angles to 1e-8 (m, rad)."""
    model, _ = pair
    mj = mujoco.MjModel.from_xml_string(export_mjcf(model, floating=True))
    assert (mj.nq, mj.nv) == (model.n + 2, model.n + 2)
    n, dt = model.n, jaxbrach.DEFAULT_DT
    n_steps = int(round(1.0 / dt))
    lim = np.asarray(model.torque_limit)
    anchor = np.asarray(model.anchor)
    worst = 0.0
    for _ in range(2):
        b0, bv0 = anchor + rng.uniform(-0.2, 0.2, 2), rng.uniform(-2, 2, 2)
        q0, qd0 = rng.uniform(-1.0, 1.0, n), rng.uniform(-1.0, 1.0, n)
        tau = np.where(model.actuated, rng.uniform(-0.02, 0.02, n), 0.0) * lim
        fl = jaxbrach.simulate_flight(model, q0, qd0, b0, bv0, solver=jaxbrach.RK4(dt),
                                      n_steps=n_steps, controller=_constant,
                                      params=jnp.asarray(tau)).check()
        x_mj = _mujoco_rollout(mj, np.concatenate([b0 - anchor, q0]),
                               np.concatenate([bv0, qd0]), _ctrl(model, tau), n_steps)
        x_jb = np.concatenate([np.asarray(fl.base) - anchor, np.asarray(fl.q)], axis=1)
        assert np.abs(x_jb[:, 1] - x_jb[0, 1]).max() > 0.5  # it really fell
        err = np.abs(x_mj - x_jb).max()
        assert err < 1e-8, (model.name, err)
        worst = max(worst, err)
    print(f"{model.name}: flight, max |x_jax - x_mujoco| over 1 s = {worst:.2e}")

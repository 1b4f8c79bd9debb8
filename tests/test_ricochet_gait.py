"""The periodic ricochetal gait (issue 28): its residual against the simulators, and a
converged 9-link gait with its multipliers against finite differences. float64."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.control import ControlPoints, open_loop
from jaxbrach.ladder import catch
from jaxbrach.ladder._ricochet_gait import RicochetProblem, catch_of, residual
from jaxbrach.sim import RK4, flight_palm, simulate, simulate_flight


@pytest.mark.slow  # the default suite's 3-minute budget
def test_the_residual_s_segments_are_the_simulators_swing_and_flight():
    """Nodes taken from jaxbrach.simulate (pinned, open-loop control points) and
    simulate_flight (let go at rest at the pivot) on the same RK4 grid close every segment
    gap to rounding; the catch rows are the flying palm's miss and the state
    ladder.catch hands over from the floating state."""
    model = jb.load_model("three_link").replace(anchor=jnp.zeros(2))
    n, dt = model.n, 0.005
    seg_bar, steps_bar, seg_fly, steps_fly = 4, 10, 2, 10
    t_r, t_c = seg_bar * steps_bar * dt, seg_bar * steps_bar * dt + seg_fly * steps_fly * dt
    joints = tuple(j for j in range(n) if model.actuated[j])
    pts = np.random.default_rng(3).uniform(-20, 20, (len(joints), 8))
    rp = RicochetProblem(model=model, step=np.array([1.6, 0.05]), joints=joints, n_points=8,
                         seg_bar=seg_bar, steps_bar=steps_bar, seg_fly=seg_fly,
                         steps_fly=steps_fly, torque_limit=None)
    cp = ControlPoints(points=jnp.asarray(pts), t0=jnp.asarray(0.0),
                       t1=jnp.asarray(t_c + rp.tail_s), joints=joints, model_name=model.name)
    q0, qd0 = jnp.array([-0.6, 0.4, -0.3]), jnp.array([1.5, -0.5, 0.8])
    bar = simulate(model, q0, qd0, solver=RK4(dt), n_steps=seg_bar * steps_bar,
                   controller=open_loop, params=cp)
    fl = simulate_flight(model, bar.q[-1], bar.qd[-1], jnp.zeros(2), jnp.zeros(2),
                         solver=RK4(dt), n_steps=seg_fly * steps_fly, controller=open_loop,
                         params=cp, t0=t_r)
    ib = np.arange(seg_bar) * steps_bar
    jf = np.arange(seg_fly) * steps_fly
    Xb = np.concatenate([np.asarray(bar.q)[ib], np.asarray(bar.qd)[ib]], axis=1)
    Xf = np.concatenate([np.asarray(fl.base)[jf], np.asarray(fl.q)[jf],
                         np.asarray(fl.base_velocity)[jf], np.asarray(fl.qd)[jf]], axis=1)
    z = rp.pack(pts, Xb, Xf, t_r, t_c)
    R = np.asarray(jax.jit(residual, static_argnums=1)(z, rp))
    k = 2 + 2 * n
    assert np.abs(R[k:]).max() < 1e-12  # every segment gap, the let-go's included
    miss = np.asarray(flight_palm(model, fl.base[-1], fl.q[-1])) - rp.step
    np.testing.assert_allclose(R[:2], miss, atol=1e-13)
    assert np.linalg.norm(miss) > 0.1  # not a gait: the rows are not trivially zero
    c = catch(model.replace(anchor=fl.base[-1]), fl.q[-1], fl.qd[-1],
              base_velocity=fl.base_velocity[-1])
    y = jnp.concatenate([fl.base[-1], fl.q[-1], fl.base_velocity[-1], fl.qd[-1]])
    _, q1, qd1, ke0, ke1 = catch_of(rp, y)
    np.testing.assert_allclose(np.asarray(qd1), np.asarray(c.qd), atol=1e-12)
    np.testing.assert_allclose(float(ke0 - ke1), c.energy_lost, atol=1e-10)
    per = R[2:k]
    d = np.asarray(q1) - np.asarray(q0)
    np.testing.assert_allclose(per[:n], (d + np.pi) % (2 * np.pi) - np.pi, atol=1e-12)
    np.testing.assert_allclose(per[n:], rp.velocity_scale * (np.asarray(qd1) - np.asarray(qd0)),
                               atol=1e-12)


@pytest.mark.slow
def test_a_ricochetal_gait_converges_and_its_multipliers_are_finite_differences(tmp_path):
    """`jaxbrach gait nine_link_ricochetal_regular` from its searched traverse: converged
    (every residual part < 1e-10) with a flight of real length, one shot at its step
    catches the bar, and the return map's Jacobian by jacfwd equals central differences.
    From the gait, a transfer swing leaving a disturbed start (0.3 rad/s velocity noise)
    for a bar moved 0.1 m out and 0.05 m up converges too."""
    import json

    from jaxbrach.cli import main
    from jaxbrach.ladder import RicochetProblem as RP
    from jaxbrach.ladder._ricochet_gait import is_converged, return_map_fn, transfer

    out = tmp_path / "g"
    assert main(["gait", "nine_link_ricochetal_regular", "--out", str(out)]) == 0
    g = json.loads((out / "gait.json").read_text())
    assert g["converged"] and g["kind"] == "ricochetal"
    assert all(v < 1e-10 for v in g["residual"].values())
    assert g["gait"]["flight_s"] > 0.1 and g["gait"]["single_shot_miss_m"] < 1e-8
    assert (out / "strobe.png").exists()
    assert "NOT CONVERGED" not in (out / "gait.md").read_text().splitlines()[0]
    # rebuild the problem from the report and check the Jacobian
    from jaxbrach.ladder import ladder_path, load_ladder

    cfg = load_ladder(ladder_path("nine_link_ricochetal_regular"))
    model = cfg.model.replace(anchor=jnp.zeros(2))
    joints = tuple(j for j in range(model.n) if model.actuated[j])
    rp = RP(model=model, step=np.asarray(g["step_m"]), joints=joints, n_points=g["n_points"],
            seg_bar=g["segments"][0], steps_bar=round(g["let_go_s"] / g["segments"][0]
                                                      / g["dt_s"][0]),
            seg_fly=g["segments"][1], steps_fly=round((g["catch_time_s"] - g["let_go_s"])
                                                     / g["segments"][1] / g["dt_s"][1]),
            torque_limit=tuple(float(model.torque_limit[j]) for j in joints))
    z = jnp.asarray(g["z"])
    F = return_map_fn(rp, z)
    n = model.n
    x = jnp.concatenate([rp.unpack(z)[1][0], jnp.zeros(2)])
    f = jax.jit(lambda y: F(y)[0])
    J = np.asarray(jax.jit(jax.jacfwd(lambda y: F(y)[0]))(x))
    np.testing.assert_allclose(np.abs(np.linalg.eigvals(J)).max(),
                               g["multipliers_abs"][0], rtol=1e-9)
    e = 1e-6
    for i in (0, n - 1, n, 2 * n - 1, 2 * n):
        dx = jnp.zeros_like(x).at[i].set(e)
        fd = (np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * e)
        assert np.abs(fd - J[:, i]).max() < 1e-4 * max(1.0, np.abs(J[:, i]).max()), i
    x0 = np.asarray(x[:2 * n])
    start = x0.copy()
    start[n:] += np.random.default_rng(0).normal(0.0, 0.3, n)
    step = np.asarray(g["step_m"]) + [0.1, 0.05]
    hard, zs, r, _ = transfer(rp, z, start, step, aim=x0, dt=0.0025)
    assert is_converged(r), r
    pts, Xb, Xf, t_r, t_c = hard.unpack(jnp.asarray(zs))
    np.testing.assert_allclose(np.asarray(Xb[0]), start, atol=1e-8)
    assert float(t_c - t_r) > 0.1

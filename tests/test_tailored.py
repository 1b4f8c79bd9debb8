"""Tailored control (thesis Chapter 4): PD laws by hand, phases, geometric desired angles,
and config errors."""

import math
import re
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxbrach as jb
from jaxbrach.control._tailored import (
    PHASES,
    desired_angles,
    grasp_arm_chain,
    reach_angle,
    tailored,
    tailored_phase,
)
from jaxbrach.control._tailored_config import load_tailored
from jaxbrach.model import Scene
from jaxbrach.sim import Phase

THREE = jb.load_model("three_link")
NINE = jb.load_model("nine_link")
SCENE = Scene(target_bar=jnp.array([0.7, 0.0]), rear_bar=jnp.array([-0.7, 0.0]),
              grasp_radius=jnp.asarray(0.04), alert_radius=jnp.asarray(0.25),
              alert_angle=jnp.asarray(math.radians(45.0)))
ROW = {p: i for i, p in enumerate(PHASES)}


def params(name, model, suffix=""):
    return load_tailored(f"configs/controllers/{name}_tailored{suffix}.toml", model).params(
        model, SCENE)


def test_three_link_pd_laws_by_hand():
    """Eqs 4.2-4.7 evaluated by hand on one state per phase (the desired angles of the
    thesis's laws as written by hand: three_link_tailored_v1.toml; the re-tuned
    three_link_tailored.toml moves the fixed ones)."""
    p = params("three_link", THREE, "_v1")
    kp_tk, kd_tk = float(p.kp[ROW[Phase.SFU], 1]), float(p.kd[ROW[Phase.SFU], 1])
    kp_la, kd_la = float(p.kp[ROW[Phase.SFU], 2]), float(p.kd[ROW[Phase.SFU], 2])
    q = jnp.array([0.3, -0.1, 0.8])
    qd = jnp.array([1.0, 0.5, -0.7])  # COM ahead of the bar moving forward: SFU
    assert int(tailored_phase(THREE, p, 1.0, q, qd)) == ROW[Phase.SFU]
    tau = tailored(1.0, q, qd, p, THREE)
    np.testing.assert_allclose(tau[1], kp_tk * (-0.3 - (-0.1)) + kd_tk * (0 - 0.5), rtol=1e-12)
    np.testing.assert_allclose(tau[2], kp_la * (math.pi - 0.8) + kd_la * (0 + 0.7), rtol=1e-12)
    # SFD: COM behind the bar moving forward, desired angles 0 (eqs 4.2, 4.3)
    q2 = jnp.array([-0.4, 0.2, 0.5])
    r = ROW[Phase.SFD]
    assert int(tailored_phase(THREE, p, 0.1, q2, qd)) == r
    tau2 = tailored(0.1, q2, qd, p, THREE)
    np.testing.assert_allclose(
        tau2[1], float(p.kp[r, 1]) * (-0.2) + float(p.kd[r, 1]) * (float(p.velocity[r, 1]) - 0.5))
    np.testing.assert_allclose(
        tau2[2], float(p.kp[r, 2]) * (-0.5) + float(p.kd[r, 2]) * (float(p.velocity[r, 2]) + 0.7))


def test_grasp_angle_points_arm_at_target():
    """GRP desired LA angle (Fig. 4.6): the arm from the shoulder points at the target."""
    p = params("three_link", THREE)
    q = jnp.array([0.6, -0.2, 1.0])
    th = desired_angles(THREE, p, q)[ROW[Phase.GRP]]
    L = np.asarray(THREE.length)
    shoulder = L[0] * np.array([math.sin(0.6), -math.cos(0.6)])
    phi_la = 0.6 + (-0.2) + float(th[2])
    direction = np.array([math.sin(phi_la), -math.cos(phi_la)])
    to_target = np.array([0.7, 0.0]) - shoulder
    np.testing.assert_allclose(direction, to_target / np.linalg.norm(to_target), atol=1e-12)
    np.testing.assert_allclose(th[1], -0.6, atol=1e-12)  # trunk vertical: -theta_ra


def test_nine_link_reach_target_is_two_link_ik():
    p = params("nine_link", NINE)
    q = jnp.radians(jnp.array([40.0, 5.0, -30.0, 150.0, -20.0, 10.0, 0, 0, 0]))
    # move the target within reach of the shoulder so the IK is exact
    sh = np.asarray(jb.dynamics.shoulder(NINE, q))
    target = sh + np.array([0.35, 0.25])
    p = p.__class__(**{**{f: getattr(p, f) for f in p.__dataclass_fields__},
                       "target": jnp.asarray(target)})
    th = desired_angles(NINE, p, q)[ROW[Phase.GRP]]
    q_des = q.at[3].set(th[3]).at[4].set(th[4])
    np.testing.assert_allclose(jb.palm(NINE, q_des), target, atol=1e-10)
    assert float(th[4]) < 0  # elbow = -1
    phi = jb.absolute_angles(NINE, q)
    np.testing.assert_allclose(float(phi[1] + th[2]), 0.0, atol=1e-12)  # trunk vertical


def test_phase_grp_by_alert_angle_and_hld_before_release():
    p = params("three_link", THREE, "_v1")  # the scene's alert angle (45 deg)
    q = jnp.array([math.radians(50.0), 0.0, 0.0])
    assert int(tailored_phase(THREE, p, 0.5, q, jnp.zeros(3))) == ROW[Phase.GRP]
    p_hold = p.__class__(**{**{f: getattr(p, f) for f in p.__dataclass_fields__},
                            "release": jnp.asarray(0.3)})
    assert int(tailored_phase(THREE, p_hold, 0.2, q, jnp.zeros(3))) == ROW[Phase.HLD]


def _with(p, **changes):
    return p.__class__(**{**{f: getattr(p, f) for f in p.__dataclass_fields__}, **changes})


@pytest.mark.parametrize("target", [(0.7, 0.0), (1.1677, 0.0), (1.2677, 0.0), (1.1, 0.1)])
def test_reach_angle_puts_the_target_at_arm_length(target):
    """alert = "reach" (thesis §4.2.1 alpha_grp from the target): with the holding arm at
    the reach angle the shoulder is one arm length from the target (checked by forward
    kinematics, not by the law of cosines), and closer just past it."""
    T = jnp.asarray(target)
    now, at = reach_angle(THREE, T, jnp.array([0.3, 0.1, -0.4]))
    assert float(now) == pytest.approx(0.3, abs=1e-12)  # 3-link: theta_ra itself
    la = float(THREE.length[THREE.grasp_link])
    for da, sign in ((0.0, 0), (0.02, -1)):
        sh = np.asarray(jb.dynamics.shoulder(THREE, jnp.array([float(at) + da, 0.0, 0.0])))
        gap = np.linalg.norm(sh - np.asarray(T)) - la
        assert (abs(gap) < 1e-9) if sign == 0 else (gap < -1e-4)


def test_reach_alert_starts_grp_lead_before_the_reach_angle():
    p = params("three_link", THREE)
    assert p.alert_rule == "reach"
    p = _with(p, alert_lead=jnp.asarray(math.radians(20.0)), target=jnp.array([1.1, 0.0]))
    _, at = reach_angle(THREE, p.target, jnp.zeros(3))
    qd = jnp.array([1.0, 0.0, 0.0])  # swinging forward: SFU before the alert
    for da, row in ((-0.01, ROW[Phase.SFU]), (0.01, ROW[Phase.GRP])):
        q = jnp.array([float(at) - math.radians(20.0) + da, 0.0, 3.0])  # palm far from bar
        assert float(jnp.linalg.norm(jb.palm(THREE, q) - p.target)) > 0.25
        assert int(tailored_phase(THREE, p, 0.5, q, qd)) == row
    # nine-link: the grasping arm is LUA + LLA, its root the trunk's shoulder joint
    assert [NINE.names[k] for k in grasp_arm_chain(NINE)] == ["LLA", "LUA"]


@pytest.mark.parametrize("old,new,field", [
    ('alert = "reach"', 'alert = "early"', r"controller\.alert: expected one of"),
    ("alert_lead_deg =", "lead =", r"controller\.lead"),
    ("alert_lead_deg =", "# alert_lead_deg =", r"controller\.alert_lead_deg: expected a lead"),
    ('alert = "reach"', 'alert = "scene"', r"controller\.alert_lead_deg: expected nothing unless"),
    ("alert_lead_deg = [-+0-9.e]+", "alert_lead_deg = 200.0", r"controller\.alert_lead_deg"),
])
def test_bad_alert_rule_names_field(tmp_path, old, new, field):
    text = Path("configs/controllers/three_link_tailored.toml").read_text()
    bad, count = re.subn("^" + old, new, text, count=1, flags=re.M)  # the line, not comments
    assert count == 1
    p = tmp_path / "c.toml"
    p.write_text(bad)
    with pytest.raises(jb.ConfigError, match=f"{p}: {field}"):
        load_tailored(p, THREE)


@pytest.mark.parametrize("pattern,new,field", [
    (r"^TK = \{ angle_deg = [-0-9.e]+", "XX = { angle_deg = 0.0", r"phases\.SFD\.XX"),
    (r"kp = [-0-9.e]+, (kd = [-0-9.e]+, velocity_deg_s = [-0-9.e]+ \})", r"\1",
     r"phases\.SFD\.TK\.kp"),
    (r"kp = [-0-9.e]+, kd", 'kp = "big", kd', r"phases\.SFD\.TK\.kp"),
    (r"LA = \{ angle_deg = [-0-9.e]+,", 'LA = { angle_deg = "sideways",',
     r"phases\.SFD\.LA\.angle_deg"),
    (r'kind = "tailored"', 'kind = "magic"', r"controller\.kind"),
])
def test_bad_controller_config_names_field(tmp_path, pattern, new, field):
    """Each edit hits the first match in the shipped file (the SFD row of TK comes first)."""
    text = Path("configs/controllers/three_link_tailored.toml").read_text()
    bad, count = re.subn(pattern, new, text, count=1, flags=re.M)
    assert count == 1
    p = tmp_path / "c.toml"
    p.write_text(bad)
    with pytest.raises(jb.ConfigError, match=f"{p}: {field}"):
        load_tailored(p, THREE)

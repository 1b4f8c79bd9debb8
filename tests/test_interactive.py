"""Interactive control on its own (thesis §8.4): config, replay, stages, run directory, and
the shipped experiments (each grasps; the over-head one keeps the arm over the head)."""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxbrach import ConfigError
from jaxbrach._configs import shipped_dir
from jaxbrach.cli import main
from jaxbrach.control import load_control_points, make_control_points, save_control_points
from jaxbrach.edit import (
    EditSession,
    arm_path,
    load_interactive,
    open_interactive_session,
    replay,
    start_points,
)
from jaxbrach.experiments import load_experiment
from jaxbrach.runs import run_interactive

ROOT = Path(__file__).resolve().parents[1]
EXP3 = ROOT / "configs" / "experiments" / "free_swing_three_link.toml"


def _config(tmp_path: Path, *, duration=1.0, dt=0.005, ops=True, extra="") -> Path:
    """A 3-link interactive run in tmp_path: zero start points and a staged log (1 s at 5 ms
    with six points per joint, as test_edit's editor: the rollout is compiled already)."""
    cfg = load_experiment(EXP3)
    cp = make_control_points(cfg.model, ["TK", "LA"], 6, (0.0, duration))
    save_control_points(tmp_path / "start.json", cp, cfg.model, {"made_by": "tests"})
    s = EditSession(cfg.model, cp, q0=cfg.q0, qd0=cfg.qd0, dt=dt, n_steps=round(duration / dt),
                    hold=cfg.hold(), scene=cfg.scene, source=str(tmp_path / "start.json"))
    if ops:
        s.select("TK", 1)
        for _ in range(3):
            s.raise_point()
        s.backup(note="trunk pumps")
        s.select("LA", 3)
        s.lower_point()
        s.set_step("LA", 0.25)
        s.lower_point()
    s.save_log(tmp_path / "log.json")
    (tmp_path / "run.toml").write_text(
        f'[interactive]\nexperiment = "{EXP3}"\nstart_points = "start.json"\n'
        f'edit_log = "log.json"\ndt_s = {dt}\nduration_s = {duration}\n{extra}')
    return tmp_path / "run.toml"


@pytest.mark.slow  # moved out of the default suite (< 3 min): ~33 s
def test_run_directory_replays_the_log_and_scores_each_stage(tmp_path):

    (tmp_path / "cfg").mkdir()
    path = _config(tmp_path / "cfg", extra='table81 = "3-Link Interactive"\n')
    cfg = load_interactive(path)
    out = tmp_path / "run"
    s = run_interactive(cfg, out)
    for f in ("summary.json", "energy_distance.png", "strobe.png", "stages.png", "config.toml",
              "model.toml", "edit_log.json", "points/start.json", "points/edited.json"):
        assert (out / f).exists(), f
    m = cfg.model
    start, _ = load_control_points(out / "points/start.json", m)
    edited, _ = load_control_points(out / "points/edited.json", m)
    want = replay(json.loads((out / "edit_log.json").read_text()), start)
    assert np.array_equal(np.asarray(edited.points), np.asarray(want.points))
    # the edits by hand: TK point 1 three steps of limit/25 up, LA point 3 one default step
    # and one 0.25 N m step down
    lim = dict(zip(m.names, np.asarray(m.torque_limit), strict=True))
    expect = np.zeros((2, 6))
    expect[0, 1] = 3 * lim["TK"] / 25
    expect[1, 3] = -lim["LA"] / 25 - 0.25
    np.testing.assert_allclose(np.asarray(edited.points), expect, rtol=0, atol=1e-12)
    assert s["edits"] == {"ops": 9, "raise_lower": 5, "per_joint": {"TK": 3, "LA": 2},
                          "backups": 1, "restores": 0}
    assert [st["note"] for st in s["stages"]] == ["trunk pumps", "final"]
    assert [st["after_ops"] for st in s["stages"]] == [5, 9]
    assert s["table81"] == "3-Link Interactive" and s["kind"] == "interactive"
    # the last stage is the run itself
    assert s["stages"][-1]["peak_kinetic_J"] == pytest.approx(s["peak_kinetic_J"], rel=1e-12)
    assert s["stages"][0]["peak_kinetic_J"] != s["stages"][1]["peak_kinetic_J"]
    assert "resolved from" in (out / "config.toml").read_text()
    assert s["integration"]["relative_to_peak_kinetic"] < s["integration"]["tolerance"]
    assert s["half_step_check"]["dt_s"] == cfg.dt / 2


def test_bad_configs_name_the_field(tmp_path):
    path = _config(tmp_path)
    text = path.read_text()
    cases = [
        (text.replace('edit_log = "log.json"', 'edit_log = "nope.json"'), "edit_log"),
        (text.replace("duration_s = 1.0", "duration_s = 1.0013"), "duration_s"),
        (text + "bogus = 1\n", "bogus"),
    ]
    for body, field in cases:
        path.write_text(body)
        with pytest.raises(ConfigError) as e:
            load_interactive(path)
        assert field in str(e.value)
    path.write_text(text)
    load_interactive(path)
    # a log made on another run length, or from other points
    log = json.loads((tmp_path / "log.json").read_text())
    (tmp_path / "log.json").write_text(json.dumps({**log, "duration_s": 1.3}))
    with pytest.raises(ConfigError, match="duration_s"):
        load_interactive(path)
    (tmp_path / "log.json").write_text(json.dumps(
        {**log, "start": {**log["start"], "points_sha256": "0" * 64}}))
    with pytest.raises(ConfigError, match="points_sha256"):
        load_interactive(path)


def test_cli_interactive_errors_are_one_line(tmp_path, capsys):
    assert main(["interactive", "no_such_run"]) == 2
    err = capsys.readouterr().err
    assert "no_such_run" in err and "Traceback" not in err


def test_arm_path_by_hand():
    """A 3-link arm held straight up, then swept down: over-head only for the first."""
    cfg = load_experiment(EXP3)
    m = cfg.model

    class T:  # the two fields arm_path reads
        def __init__(self, q):
            self.q, self.t = np.asarray(q), np.linspace(0.0, 1.0, len(q))

    # absolute LA angle = q0 + q1 + q2 (from the downward vertical); pi = straight up
    up = np.array([[0.0, 0.0, np.pi - a] for a in np.linspace(-0.3, 0.3, 7)])
    r = arm_path(m, T(up), 0.0, 1.0)
    assert r["over_head"] and r["palm_above_shoulder_min_m"] > 0
    lo, hi = r["arm_direction_deg"]
    assert lo < 90 < hi
    down = np.array([[0.0, 0.0, a] for a in np.linspace(-2.0, 2.0, 9)])  # through hanging
    r = arm_path(m, T(down), 0.0, 1.0)
    assert not r["over_head"] and r["palm_above_shoulder_min_m"] < 0


SHIPPED = shipped_dir("interactive")
SHIPPED_RUNS = sorted(p.stem for p in SHIPPED.glob("*.toml"))


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED_RUNS)
def test_shipped_interactive_runs_grasp(name, tmp_path):

    cfg = load_interactive(SHIPPED / f"{name}.toml")
    s = run_interactive(cfg, tmp_path / name)
    assert s["grasped"], (name, s["closest_approach_m"])
    if "over_head" in name:
        assert s["over_head"], s["arm_direction_deg"]
    session = open_interactive_session(cfg)
    assert np.array_equal(session.points, np.asarray(
        load_control_points(tmp_path / name / "points/edited.json", cfg.model)[0].points))
    # not an artefact of the step: the same points grasp at dt / 2 (open loop, so a
    # sensitive run would drift)
    e = cfg.experiment
    half = EditSession(cfg.model, session.control_points, q0=e.q0, qd0=e.qd0, dt=cfg.dt / 2,
                       n_steps=2 * cfg.n_steps, hold=e.hold(), scene=e.scene,
                       release=e.release)
    d = np.asarray(half.series["palm_distance"])
    assert d.min() < cfg.scene.grasp_radius
    if "over_head" in name:
        i = int(np.argmax(d < cfg.scene.grasp_radius))
        assert arm_path(cfg.model, half.trajectory, e.release, float(half.series["t"][i]))[
            "over_head"]


@pytest.mark.slow  # ~10 s; the editor itself is tested in tests/test_edit.py
def test_edit_opens_an_interactive_config_and_continues_its_log(tmp_path):
    path = _config(tmp_path)
    n0 = len(json.loads((tmp_path / "log.json").read_text())["ops"])
    out = tmp_path / "more.json"
    assert main(["edit", str(path), "--out", str(out), "--keys", "]as"]) == 0
    log = json.loads((tmp_path / "log.json").read_text())  # the config's log, continued
    assert len(log["ops"]) == n0 + 2 and log["ops"][-1]["op"] == "raise"
    cfg = load_interactive(path)  # still consistent with its start file
    edited, _ = load_control_points(out, cfg.model)
    assert np.array_equal(np.asarray(edited.points),
                          np.asarray(replay(cfg.log, start_points(cfg)).points))
    assert main(["edit", str(path), "--experiment", str(EXP3), "--keys", ""]) == 2

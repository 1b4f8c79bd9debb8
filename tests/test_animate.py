"""Animations of run directories (``jaxbrach animate``) and of segment arrays."""

import json
import shutil

import numpy as np
import pytest
from PIL import Image

from jaxbrach.cli import main
from jaxbrach.io import frame_times

MB = 1e6


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A 0.4 s 3-link free swing (float64): the files of a run directory that animate
    reads, written as ``write_run`` writes them (its features and plots take ~15 s more)."""
    from jaxbrach.experiments import experiment_trajectory, load_experiment
    from jaxbrach.io import save_npz, to_toml, write_json
    from jaxbrach.model._load import model_to_dict

    root = tmp_path_factory.mktemp("anim")
    path = root / "fs.toml"
    path.write_text("""
[experiment]
kind = "free_swing"
model = "three_link"
duration_s = 0.4
dt_s = 0.005
dtype = "float64"
[initial]
pose_deg = [-35.0, 35.0, -145.0]
[scene]
target_bar = [0.65, 0.0]
""")
    cfg = load_experiment(path)
    traj = experiment_trajectory(cfg)
    out = root / "run"
    save_npz(out / "trajectory.npz", t=traj.t, q=traj.q, qd=traj.qd)
    (out / "config.toml").write_text(to_toml(cfg.resolved("model.toml")))
    (out / "model.toml").write_text(to_toml(model_to_dict(cfg.model)))
    write_json(out / "summary.json", {"experiment": cfg.name, "model": "three_link",
                                      "grasped": False, "grasp_time_s": None,
                                      "n_steps": int(traj.t.shape[0] - 1)})
    return out


def _frames(path) -> int:
    with Image.open(path) as im:
        return im.n_frames


def test_animate_run_dir_writes_small_gif(run_dir, tmp_path, capsys):
    out = tmp_path / "a.gif"
    assert main(["animate", str(run_dir), "--out", str(out), "--no-mp4"]) == 0
    assert out.stat().st_size < 2 * MB
    assert _frames(out) == len(frame_times(np.arange(0, 0.4 + 1e-9, 0.005))) == 10
    text = capsys.readouterr().out
    assert "rendering" in text and "10 frames" in text and f"wrote {out}" in text
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind
    # the body is drawn: frames differ where it moves
    with Image.open(out) as im:
        first = np.asarray(im.convert("RGB"), dtype=int)
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"), dtype=int)
    assert np.abs(first - last).sum(axis=2).astype(bool).mean() > 0.002
    # half speed: twice the frames for the same motion
    slow = tmp_path / "slow.gif"
    assert main(["animate", str(run_dir), "--out", str(slow), "--speed", "0.5", "--fps", "10",
                 "--no-mp4"]) == 0
    assert _frames(slow) == 8


def test_grasped_run_ends_at_the_grasp(run_dir, tmp_path, capsys):
    run = tmp_path / "grasped"
    shutil.copytree(run_dir, run)
    s = json.loads((run / "summary.json").read_text())
    s.update(grasped=True, grasp_time_s=0.23)
    (run / "summary.json").write_text(json.dumps(s))
    assert main(["animate", str(run), "--fps", "40", "--no-mp4"]) == 0
    assert abs(_frames(run / "animation.gif") - 0.23 * 40) <= 1
    assert "0.23 s of motion" in capsys.readouterr().out


def test_blown_up_run_ends_at_its_last_finite_sample(run_dir, tmp_path):
    run = tmp_path / "blown"
    shutil.copytree(run_dir, run)
    with np.load(run / "trajectory.npz") as z:
        data = dict(z)
    data["q"][50:] = np.nan  # t[49] = 0.245 s is the last finite sample
    np.savez(run / "trajectory.npz", **data)
    assert main(["animate", str(run), "--fps", "20", "--no-mp4"]) == 0
    assert _frames(run / "animation.gif") == round(0.245 * 20)


def _ladder(n_bars=10, duration=10.0, dt=0.005):
    """A made-up traverse: a 3-link stick figure hanging from bar k during second k."""
    bars = np.stack([np.arange(n_bars) * 1.0, np.zeros(n_bars)], axis=1)
    t = np.arange(0.0, duration, dt)
    k = np.minimum(t.astype(int), n_bars - 1)
    a = -0.6 + 1.2 * (t - k) + 0.2 * np.sin(6 * t)

    def link(start, ang, length):
        return start + length * np.stack([np.sin(ang), -np.cos(ang)], axis=-1)

    p0 = bars[k]
    p1 = link(p0, a, 0.6)
    p2 = link(p1, a + 0.3 * np.sin(3 * t), 0.7)
    p3 = link(p1, np.pi - a - 1.0, 0.6)
    seg = np.stack([np.stack([p0, p1], 1), np.stack([p1, p2], 1), np.stack([p1, p3], 1)], 1)
    return t, seg, bars, np.arange(1.0, n_bars) - 0.01


def test_segments_npz_traverse_followed_and_small(tmp_path, capsys):
    t, seg, bars, catches = _ladder(duration=1.2)
    run = tmp_path / "traverse"
    run.mkdir()
    np.savez(run / "trajectory.npz", t=t, segments=seg, bars=bars, catch_times_s=catches[:2])
    assert main(["animate", str(run), "--fps", "10", "--no-mp4"]) == 0
    gif = run / "animation.gif"
    assert _frames(gif) == 12 and "12 frames" in capsys.readouterr().out
    # per frame within the budget of a 10 s traverse at 25 frames/s in 2 MB
    assert gif.stat().st_size / 12 < 2 * MB / 250


def test_follow_camera_on_a_ten_bar_ladder():
    from jaxbrach.io._animate import camera

    t, seg, bars, catches = _ladder()
    lim, ylim = camera(seg[::8], bars, window_m=3.0, smooth=12)
    x0, x1 = seg[..., 0].min() - 0.15, seg[..., 0].max() + 0.15
    assert np.allclose(lim[:, 1] - lim[:, 0], 3.0)          # a fixed-width window
    assert lim[0, 0] < 1.0 and lim[-1, 1] > 8.5             # that travels the ladder
    assert lim[:, 0].min() >= x0 - 1e-9 and lim[:, 1].max() <= x1 + 1e-9  # in the scene
    assert ylim[0] < seg[..., 1].min() and ylim[1] > 0.0
    small, _ = camera(seg[:50], bars[:2])                   # a 1-bar-wide scene: fixed view
    assert np.ptp(small, axis=0).max() == 0


def test_bad_run_dirs_exit_2_naming_the_path(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert main(["animate", str(missing)]) == 2
    err = capsys.readouterr().err
    assert f"{missing}: RUN_DIR: expected an existing run directory" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["animate", str(empty)]) == 2
    err = capsys.readouterr().err
    assert f"{empty / 'trajectory.npz'}" in err and "Traceback" not in err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "trajectory.npz").write_bytes(b"not an archive")
    assert main(["animate", str(bad)]) == 2
    assert f"{bad / 'trajectory.npz'}: <file>: expected a .npz archive" in capsys.readouterr().err
    np.savez(bad / "trajectory.npz", t=np.arange(3.0), segments=np.zeros((2, 1, 2, 2)),
             bars=np.zeros((1, 2)))
    assert main(["animate", str(bad)]) == 2
    assert "trajectory.npz: segments: expected shape (T, L, 2, 2)" in capsys.readouterr().err


def test_bad_output_exits_2_before_rendering(run_dir, tmp_path, capsys):
    assert main(["animate", str(run_dir), "--out", str(tmp_path / "a.png")]) == 2
    assert "--out: expected a file name ending in .gif" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["animate", str(run_dir), "--out", str(blocker / "a.gif")]) == 2
    err = capsys.readouterr().err
    assert f"{blocker / 'a.gif'}: --out: expected a writable place" in err
    assert main(["animate", str(run_dir), "--fps", "0"]) == 2
    assert "--fps: expected a positive" in capsys.readouterr().err


def test_compare_directory_animates_each_method_or_one(run_dir, tmp_path, capsys):
    cmp = tmp_path / "cmp"
    for m in ("free_swing", "tailored"):
        shutil.copytree(run_dir, cmp / m)
    (cmp / "table.md").write_text("")
    assert main(["animate", str(cmp), "--fps", "10", "--no-mp4"]) == 0
    assert all((cmp / m / "animation.gif").exists() for m in ("free_swing", "tailored"))
    assert main(["animate", str(cmp), "--out", str(tmp_path / "x.gif")]) == 2
    assert "add --method" in capsys.readouterr().err
    assert main(["animate", str(cmp), "--method", "tailored", "--fps", "10", "--no-mp4",
                 "--out", str(tmp_path / "x.gif")]) == 0
    assert f'rendering "tailored (three_link)" from {cmp / "tailored"}' in capsys.readouterr().out
    assert main(["animate", str(cmp), "--method", "phc"]) == 2
    assert "--method: expected one of its run directories ['free_swing', 'tailored']" in \
        capsys.readouterr().err

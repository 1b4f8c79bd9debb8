"""Bad input of every kind (issue 12 §1) ends in one line naming the file and the field,
``jaxbrach: error: <file>: <field>: expected ..., got ...``, exit status 2, before any
work and without a traceback; nothing is silently accepted.

Every case works on a copy of ``configs/`` with one file spoiled, and calls the CLI in
process (``jaxbrach.cli.main``); none of them gets as far as a simulation.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from jaxbrach import ConfigError
from jaxbrach.cli import main
from jaxbrach.io import check_output_dir, prepare_output_dir, remove_orphans
from jaxbrach.io._files import TMP_SUFFIX

ROOT = Path(__file__).resolve().parents[1]
BINARY = bytes(range(128, 256)) * 4  # not UTF-8 anywhere


@pytest.fixture
def cfg(tmp_path):
    """A copy of the shipped configs (relative references between them still work)."""
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    return tmp_path / "configs"


def edit(path: Path, old: str, new: str) -> Path:
    text = path.read_text()
    assert old in text, (path, old)
    path.write_text(text.replace(old, new, 1))
    return path


def edit_json(path: Path, **changes) -> Path:
    d = json.loads(path.read_text())
    d.update(changes)
    path.write_text(json.dumps(d))
    return path


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def assert_error(rc: int, err: str, file, field: str) -> None:
    """Exit 2, one line, naming ``file`` and ``field``, no traceback."""
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"jaxbrach: error: {file}: {field}: expected "), lines[0]


# --- each case: (configs copy, tmp dir) -> (argv, file named, field named) -------------

CASES = {}


def case(name):
    def register(f):
        CASES[name] = f
        return f
    return register


def free(c):
    return c / "experiments" / "free_swing_three_link.toml"


def search(c):
    return c / "search" / "three_link.toml"


def binary(c, name="bin.toml"):
    p = c / name
    p.write_bytes(BINARY)
    return p


def directory(c, name="d.toml"):
    p = c / name
    p.mkdir()
    return p


def start_from(c, ref):
    """A free-swing experiment taking [initial] and [scene] from ``ref``."""
    p = c / "experiments" / "from.toml"
    p.write_text('[experiment]\nkind = "free_swing"\nmodel = "three_link"\n'
                 f'start_from = "{ref}"\n')
    return p


def COPIED_MODEL(c):  # noqa: N802 -- the model path as the experiment names it
    return c / "experiments" / "../models/three_link.toml"


def copied_model(c):
    """The free-swing experiment on the copy of the model file (not the shipped one)."""
    return edit(free(c), 'model = "three_link"', 'model = "../models/three_link.toml"')


def compare_with(c, old, new):
    return ["compare", edit(search(c), old, new), "--out", c / "out"]


def a_file(t):
    (t / "f").write_text("x")
    return t / "f"


# binary (non-UTF-8) files, given or named by a field
@case("binary model")
def _(c, t):
    return ["export-mjcf", b := binary(c)], b, "<file>"


@case("binary experiment")
def _(c, t):
    return ["free-swing", b := binary(c)], b, "<file>"


@case("binary controller")
def _(c, t):
    binary(c)
    e = edit(c / "experiments" / "tailored_three_link.toml",
             "../controllers/three_link_tailored.toml", "../bin.toml")
    return ["tailored", e], e, "experiment.controller"


@case("binary search config")
def _(c, t):
    return ["compare", b := binary(c), "--out", t / "out"], b, "<file>"


@case("binary control-point file")
def _(c, t):
    return ["edit", b := binary(c, "cp.json"), "--keys", "s"], b, "<file>"


@case("binary edit log")
def _(c, t):
    return (["edit", c / "interactive" / "three_link_zero.json", "--log",
             b := binary(c, "log.json"), "--keys", "s"], b, "<file>")


@case("binary recipe")
def _(c, t):
    return ["integrate", b := binary(c)], b, "<file>"


@case("binary interactive config")
def _(c, t):
    return ["interactive", b := binary(c)], b, "<file>"


@case("binary start_from")
def _(c, t):
    binary(c)
    return ["free-swing", e := start_from(c, "../bin.toml")], e, "experiment.start_from"


@case("binary search start_from")
def _(c, t):
    binary(c)
    return (compare_with(c, "../experiments/free_swing_three_link.toml", "../bin.toml"),
            search(c), "search.start_from")


@case("binary interactive start_points")
def _(c, t):
    binary(c)
    i = edit(c / "interactive" / "three_link.toml", "three_link_zero.json", "../bin.toml")
    return ["interactive", i], i, "interactive.start_points"


@case("binary recipe start_from")
def _(c, t):
    binary(c)
    r = edit(c / "integrate" / "three_link_itsc.toml",
             "../experiments/free_swing_three_link.toml", "../bin.toml")
    return ["integrate", r], r, "recipe.start_from"


# directories where a file is expected
@case("directory model")
def _(c, t):
    return ["export-mjcf", d := directory(c)], d, "<file>"


@case("directory experiment")
def _(c, t):
    return ["free-swing", d := directory(c)], d, "<file>"


@case("directory experiment.model")
def _(c, t):
    directory(c)
    return (["free-swing", edit(free(c), 'model = "three_link"', 'model = "../d.toml"')],
            free(c), "experiment.model")


@case("directory start_from")
def _(c, t):
    directory(c)
    return ["free-swing", e := start_from(c, "../d.toml")], e, "experiment.start_from"


# compare on a missing or truncated search config (and no output directory made)
@case("compare missing config")
def _(c, t):
    return ["compare", c / "none.toml", "--out", t / "out"], c / "none.toml", "<file>"


@case("compare truncated config")
def _(c, t):
    s = search(c)
    text = s.read_text()
    s.write_text(text[:text.index("[phc.SFD]") + 5])  # cut off mid-header
    return ["compare", s, "--out", t / "out"], s, "<syntax>"


# numbers: overflow, wrong types, absurd values and sizes
@case("mass 1 and 400 zeros")
def _(c, t):
    m = edit(c / "models" / "three_link.toml", "mass = 0.508632", "mass = 1" + "0" * 400)
    return ["export-mjcf", m], m, "links[0].mass"


@case("integer of 5000 digits")
def _(c, t):
    m = edit(c / "models" / "three_link.toml", "mass = 0.508632", "mass = 1" + "0" * 5000)
    return ["export-mjcf", m], m, "<syntax>"


@case("JSON nested 100000 deep")
def _(c, t):
    (p := c / "deep.json").write_text("[" * 100000 + "]" * 100000)
    return ["edit", p, "--keys", "s"], p, "<syntax>"


@case("control-point joint null")
def _(c, t):
    p = edit_json(c / "interactive" / "three_link_zero.json", joints=[None, "LA"])
    return ["edit", p, "--keys", "s"], p, "joints"


@case("control-point provenance a string")
def _(c, t):
    p = edit_json(c / "interactive" / "three_link_zero.json", provenance="by hand")
    return ["edit", p, "--keys", "s"], p, "provenance"


@case("control point 1 and 400 zeros")
def _(c, t):
    p = edit(c / "interactive" / "three_link_zero.json", '"points": [\n    [\n      0.0',
             '"points": [\n    [\n      1' + "0" * 400)
    return ["edit", p, "--keys", "s"], p, "points"


@case("n_points 100000")
def _(c, t):
    return (compare_with(c, "n_points = 12", "n_points = 100000"), search(c),
            "search.n_points")


@case("recipe n_points 100000")
def _(c, t):
    r = edit(c / "integrate" / "three_link_itsc.toml", "n_points = 6", "n_points = 100000")
    return ["integrate", r], r, "interval[0].n_points"


@case("mass 1e300")
def _(c, t):
    edit(c / "models" / "three_link.toml", "mass = 0.508632", "mass = 1e300")
    return ["free-swing", copied_model(c)], COPIED_MODEL(c), "links[0].mass"


@case("gravity 1e300")
def _(c, t):
    edit(c / "models" / "three_link.toml", "gravity = 9.81", "gravity = 1e300")
    return ["free-swing", copied_model(c)], COPIED_MODEL(c), "gravity"


@case("negative hold gain")
def _(c, t):
    free(c).write_text(free(c).read_text() + "\n[hold]\nkp = [-3000.0, 3000.0]\n")
    return ["free-swing", free(c)], free(c), "hold.kp"


@case("controller gain 1e300")
def _(c, t):
    k = c / "controllers" / "three_link_tailored.toml"
    text = k.read_text()
    i = text.index("kp = ", text.index("[phases.SFD]"))
    k.write_text(text[:i] + "kp = 1e300," + text[text.index(",", i) + 1:])
    return ["tailored", c / "experiments" / "tailored_three_link.toml"], k, "phases.SFD.TK.kp"


@case("too many links")
def _(c, t):
    m = c / "models" / "three_link.toml"
    m.write_text(m.read_text() + "".join(
        f'\n[[links]]\nname = "X{i}"\nparent = "TK"\nattach = 0.5\nlength = 0.1\n'
        'mass = 0.1\ncom = 0.5\nradius = 0.01\nactuated = false\n' for i in range(40)))
    return ["export-mjcf", m], m, "links"


# run lengths (XLA aborted on these)
@case("duration_s 1e12")
def _(c, t):
    return (["free-swing", edit(free(c), "duration_s = 1.0", "duration_s = 1e12")], free(c),
            "experiment.duration_s")


@case("dt_s 1e-12")
def _(c, t):
    return (["free-swing", edit(free(c), "dt_s = 0.005", "dt_s = 1e-12")], free(c),
            "experiment.dt_s")


@case("search duration_s 1e12")
def _(c, t):
    return (compare_with(c, "duration_s = 1.2", "duration_s = 1e12"), search(c),
            "search.duration_s")


@case("interactive dt_s 1e-12")
def _(c, t):
    i = edit(c / "interactive" / "three_link.toml", "dt_s = 0.0025", "dt_s = 1e-12")
    return ["interactive", i], i, "interactive.dt_s"


@case("recipe t_end_s 1e12")
def _(c, t):
    r = edit(c / "integrate" / "three_link_itsc.toml", "t_end_s = 1.5", "t_end_s = 1e12")
    return ["integrate", r], r, "interval[1].t_end_s"


@case("gait --points 2")  # refused before the traverse the gait starts from
def _(c, t):
    return (["gait", c / "ladders" / "three_link_regular.toml", "--points", "2", "--out",
             t / "out"], "command line", "--points")


@case("gait --economy 1.2")
def _(c, t):
    return (["gait", c / "ladders" / "three_link_regular.toml", "--economy", "0.2,1.2",
             "--out", t / "out"], "command line", "--economy")


@case("gait --feedback on a ricochetal ladder")
def _(c, t):
    return (["gait", c / "ladders" / "nine_link_ricochetal_regular.toml", "--feedback",
             "--out", t / "out"], "command line", "--feedback")


@case("gait --from-swing 1 on a ricochetal ladder")  # swing 1 hangs by both hands
def _(c, t):
    return (["gait", c / "ladders" / "nine_link_ricochetal_regular.toml", "--from-swing", "1",
             "--out", t / "out"], "command line", "--from-swing")


# an output place that cannot be written, refused before the work
@case("free-swing --out a file")
def _(c, t):
    return ["free-swing", free(c), "--out", f := a_file(t)], f, "--out"


@case("compare --out a file")
def _(c, t):
    return ["compare", search(c), "--out", f := a_file(t)], f, "--out"


@case("sweep --out under a file")
def _(c, t):
    return (["sweep", search(c), "--strategy", "phc", "--out", (f := a_file(t)) / "run"],
            f / "run", "--out")


@case("integrate --out a file")
def _(c, t):
    return ["integrate", c / "integrate" / "three_link_itsc.toml", "--out", f := a_file(t)], \
        f, "--out"


@case("interactive --out a file")
def _(c, t):
    return ["interactive", c / "interactive" / "three_link.toml", "--out", f := a_file(t)], \
        f, "--out"


@case("export-mjcf --out a directory")
def _(c, t):
    return ["export-mjcf", "three_link", "--out", t], t, "--out"


@case("edit --out a directory")
def _(c, t):
    return (["edit", c / "interactive" / "three_link_zero.json", "--out", t, "--keys", "s"],
            t, "--out")


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_exit_2(case, cfg, tmp_path, capsys):
    argv, file, field = CASES[case](cfg, tmp_path)
    rc, err = run(argv, capsys)
    assert_error(rc, err, file, field)
    assert not (tmp_path / "out").exists()  # nothing made before the config was read


def test_sweep_grid_rejects_nan_and_huge_weights(capsys):
    for bad in ("distance=nan", "distance=inf", "distance=1e300"):
        rc, err = run(["sweep", "three_link", "--grid", bad, "gesture=1"], capsys)
        assert_error(rc, err, "--grid", "distance")


@pytest.mark.parametrize("value", ["-1", "nan", "inf", "0", "fast"])
def test_command_line_numbers_are_checked_by_argparse(value, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["export-mjcf", "three_link", "--dt", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --dt: expected a" in err and value in err and "Traceback" not in err


def test_state_file_errors_name_the_file(tmp_path):
    from jaxbrach import load_model
    from jaxbrach.control import load_state

    model = load_model("three_link")
    for name, text, field in [("bin.json", None, "<file>"),
                              ("big.json", '{"format": "jaxbrach-state", "model": "three_link",'
                               ' "t_s": 1' + "0" * 400 + ', "q_rad": [0, 0, 0], '
                               '"qd_rad_s": [0, 0, 0]}', "t_s")]:
        p = tmp_path / name
        p.write_bytes(BINARY if text is None else text.encode())
        with pytest.raises(ConfigError, match=f"{p}: {field}: expected"):
            load_state(p, model)


# --- resume ------------------------------------------------------------------------------

def _started_run(cfg, tmp_path, **settings):
    """A run directory as `compare` leaves it when interrupted, from the copied config."""
    out = tmp_path / "run"
    out.mkdir()
    shutil.copy(search(cfg), out / "search.toml")
    if settings:
        (out / "settings.json").write_text(json.dumps(settings))
    return out


def test_resume_refuses_a_changed_config(cfg, tmp_path, capsys):
    out = _started_run(cfg, tmp_path)
    edit(search(cfg), "[phc.SFD]   # eq. 5.2: M = P_E E_K - P_A G, kinetic energy at the "
         "end of SFD\nenergy = 1.0", "[phc.SFD]\nenergy = 3.0")
    before = (out / "search.toml").read_text()
    rc, err = run(["compare", search(cfg), "--resume", "--out", out], capsys)
    assert_error(rc, err, search(cfg), "phc.SFD.energy")
    assert "--force-resume" in err and "got 3.0" in err
    assert (out / "search.toml").read_text() == before  # the record is kept


def test_force_resume_accepts_a_changed_config_but_not_a_changed_budget(cfg, tmp_path):
    from jaxbrach.commands._compare import check_resume

    out = _started_run(cfg, tmp_path, quick=True, greedy_max_rounds=2, gradient_max_steps=10)
    edit(search(cfg), "distance = 100.0", "distance = 300.0")
    now = {"quick": True, "greedy_max_rounds": 2, "gradient_max_steps": 10, "inputs": {}}
    check_resume(out, search(cfg), now, force=True)  # accepted
    with pytest.raises(ConfigError, match="phc.GRP.distance: expected 100.0"):
        check_resume(out, search(cfg), now)
    with pytest.raises(ConfigError, match="settings.json: quick: expected True.*with --quick"):
        check_resume(out, search(cfg), {**now, "quick": False}, force=True)


def test_resume_refuses_a_changed_input_file(cfg, tmp_path):
    from jaxbrach.commands._compare import _inputs, check_resume
    from jaxbrach.search._problem import load_problem

    p = load_problem(search(cfg), "phc")
    now = {"quick": False, "greedy_max_rounds": 20, "gradient_max_steps": 60,
           "inputs": _inputs(p, p.experiment)}
    out = _started_run(cfg, tmp_path, **now)
    ctl = Path(p.controller_path)  # the controller the search config reads
    ctl.write_text(ctl.read_text() + "\n# edited\n")
    now["inputs"] = _inputs(load_problem(search(cfg), "phc"), p.experiment)
    with pytest.raises(ConfigError, match=f"{ctl.name}: <contents>: expected"):
        check_resume(out, search(cfg), now)


def test_resume_without_quick_of_a_quick_run(cfg, tmp_path, capsys):
    out = _started_run(cfg, tmp_path, quick=True, greedy_max_rounds=2, gradient_max_steps=10)
    rc, err = run(["compare", search(cfg), "--resume", "--out", out], capsys)
    assert_error(rc, err, out / "settings.json", "quick")


@pytest.mark.parametrize("label,text,field", [
    ("phc_greedy", '{"run": {"format": "jaxbrach-search-run", "ver', "<syntax>"),
    ("phc_greedy", json.dumps({"format": "jaxbrach-control-points"}), "format"),
    ("phc_greedy", json.dumps({"run": {"format": "jaxbrach-search-run", "method": "greedy",
                                       "strategy": "fhc"}, "state": None}), "run.strategy"),
    ("phc_greedy", json.dumps({"run": {"format": "jaxbrach-search-run", "method": "greedy",
                                       "strategy": "phc", "points": [[0.0] * 12] * 2,
                                       "stages": [{"name": "SFD"}]}, "state": None}),
     "run.stages"),
])
def test_resume_refuses_a_bad_checkpoint(cfg, tmp_path, capsys, label, text, field):
    out = _started_run(cfg, tmp_path)
    (out / "checkpoints").mkdir()
    ck = out / "checkpoints" / f"{label}.json"
    ck.write_text(text)
    rc, err = run(["compare", search(cfg), "--resume", "--out", out], capsys)
    assert_error(rc, err, ck, field)


def test_resume_refuses_a_truncated_result(cfg, tmp_path, capsys):
    out = _started_run(cfg, tmp_path)
    (out / "phc_bfgs").mkdir()
    (out / "phc_bfgs" / "result.json").write_text('{"format": "jaxbrach-search-run", "fea')
    rc, err = run(["compare", search(cfg), "--resume", "--out", out], capsys)
    assert_error(rc, err, out / "phc_bfgs" / "result.json", "<syntax>")


# --- output places, orphans, signals -----------------------------------------------------

def _orphan(directory: Path, name: str) -> Path:
    """The temporary an atomic write of ``name`` leaves when killed before its rename."""
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{name}.", suffix=TMP_SUFFIX)
    os.close(fd)
    return Path(tmp)


def test_orphaned_temporaries_are_removed_from_the_run_directory(tmp_path):
    run_dir = tmp_path / "run"
    orphans = [_orphan(run_dir, "summary.json"), _orphan(run_dir / "phc_greedy", "result.json")]
    keep = [run_dir / "summary.json", run_dir / ".notes.tmp", run_dir / ".x.abc.tmp"]
    for k in keep:
        k.write_text("mine")
    prepare_output_dir(run_dir)
    assert not any(o.exists() for o in orphans)
    assert all(k.read_text() == "mine" for k in keep)
    assert remove_orphans(tmp_path / "missing") == []


def test_export_removes_its_own_orphans_only(tmp_path, capsys):
    mine, other = _orphan(tmp_path, "m.xml"), _orphan(tmp_path, "other.xml")
    assert main(["export-mjcf", "three_link", "--out", str(tmp_path / "m.xml")]) == 0
    assert not mine.exists() and other.exists()
    assert (tmp_path / "m.xml").read_text().startswith("<mujoco")


def test_check_output_dir_creates_nothing(tmp_path):
    check_output_dir(tmp_path / "a" / "b")
    assert not (tmp_path / "a").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write a read-only directory")
def test_read_only_places_are_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        for argv, file in ((["free-swing", "three_link", "--out", ro / "run"], ro / "run"),
                           (["free-swing", "three_link", "--out", ro], ro),
                           (["export-mjcf", "three_link", "--out", ro / "m.xml"], ro / "m.xml")):
            rc, err = run(argv, capsys)
            assert_error(rc, err, file, "--out")
        secret = tmp_path / "secret.toml"
        secret.write_text("x = 1")
        secret.chmod(0)
        rc, err = run(["free-swing", secret], capsys)
        assert_error(rc, err, secret, "<file>")
    finally:
        ro.chmod(0o755)


@pytest.mark.slow  # a subprocess per case (the import alone takes seconds)
@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("setpriv"),
                    reason="runs the CLI as user nobody via setpriv (as root)")
def test_read_only_places_are_refused_for_another_user():
    base = Path(tempfile.mkdtemp(prefix="jaxbrach-ro-"))
    try:
        base.chmod(0o755)
        ro = base / "ro"
        ro.mkdir(mode=0o555)
        secret = base / "secret.toml"
        secret.write_text("x = 1")
        secret.chmod(0o600)
        mpl = base / "mpl"  # matplotlib's cache: writable for nobody, or it warns on stderr
        mpl.mkdir()
        mpl.chmod(0o777)
        for argv, file, field in ((["free-swing", "three_link", "--out", ro / "run"],
                                   ro / "run", "--out"),
                                  (["export-mjcf", "three_link", "--out", ro / "m.xml"],
                                   ro / "m.xml", "--out"),
                                  (["free-swing", secret], secret, "<file>")):
            r = subprocess.run(["setpriv", "--reuid=nobody", "--regid=nogroup",
                                "--clear-groups", sys.executable, "-m", "jaxbrach",
                                *map(str, argv)], cwd=ROOT, capture_output=True, text=True,
                               env={**os.environ, "HOME": str(base),
                                    "MPLCONFIGDIR": str(mpl)}, timeout=300)
            assert_error(r.returncode, r.stderr, file, field)
    finally:
        shutil.rmtree(base)


def test_sigterm_outside_a_search_says_so_and_exits_143(monkeypatch, capsys):
    import jaxbrach.commands.swing as swing

    def busy(args):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # interrupted by the handler long before this ends
        return 0

    before = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(swing, "cmd_free_swing", busy)
    t0 = time.monotonic()
    assert main(["free-swing", "three_link"]) == 143
    assert time.monotonic() - t0 < 4
    assert capsys.readouterr().err.strip() == "jaxbrach: terminated (SIGTERM)"
    assert signal.getsignal(signal.SIGTERM) is before  # restored


@pytest.mark.slow  # ~1-2 min: compare end to end with a tiny budget
def test_finished_resume_leaves_no_stale_files(tmp_path):
    from jaxbrach.commands._compare import compare
    from jaxbrach.search import Budget

    out = tmp_path / "run"
    stale = out / "phc_bfgs" / "best_so_far.json"
    stale.parent.mkdir(parents=True)
    stale.write_text("{}")
    orphan = _orphan(out / "checkpoints", "phc_greedy.json")
    compare(ROOT / "configs" / "search" / "three_link.toml", out, resume=True,
            budget=Budget(max_rounds=1, max_steps=1), progress=False)
    assert not stale.exists() and not orphan.exists()
    assert not list(out.rglob("best_so_far.json")) and not list(out.rglob(f"*{TMP_SUFFIX}"))


def test_compare_refresh_needs_resume(capsys):
    assert main(["compare", "three_link", "--refresh"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jaxbrach: error: command line: --refresh: expected --resume")
    assert "\n" not in err


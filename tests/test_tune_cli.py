"""The fitting and tuning commands (``jaxbrach calibrate``, ``tune tailored|ladder|
scene-checks``, ``make-ladders``): they parse, refuse bad input in one line with exit 2
before any work, and the generated ladder bars are the shipped ones. Fast: nothing here
fits, tunes or simulates (the calibration's end-to-end run is in test_calibration.py)."""

import subprocess
import sys
from pathlib import Path

import pytest

from jaxbrach import ConfigError
from jaxbrach.cli import build_parser, main


def _one_line_error(rc: int, err: str, field: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("jaxbrach: error: ") and f"{field}: expected " in lines[0], err


@pytest.mark.parametrize("argv", [
    ["calibrate"],
    ["calibrate", "--quick", "--model", "three_link", "--out", "x"],
    ["calibrate", "--free-joints", "--out", "x"],
    ["tune", "tailored", "nine_link", "--n", "64", "--target-x=-0.1,0.1", "--first-pass",
     "--max-trunk-deg", "10", "--grp-gains", "--grp-damping", "--refine", "2", "--angles",
     "30", "--save", "p.npz", "--write"],
    ["tune", "ladder", "three_link_regular", "three_link_tailored", "--n", "8", "--swings",
     "2", "--write", "c.toml"],
    ["tune", "scene-checks"],
    ["tune", "scene-checks", "three_link", "--out", "checks.md"],
    ["make-ladders", "--check"],
])
def test_the_commands_parse(argv):
    args = build_parser().parse_args(argv)
    assert callable(args.func)


def test_parsing_does_not_import_jax():
    code = ("import sys; from jaxbrach.commands import build_parser; "
            "build_parser().parse_args(['tune', 'tailored', 'x']); "
            "assert 'jax' not in sys.modules, 'jax imported at parse time'")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("argv, field", [
    (["calibrate", "--free-joints"], "--out"),
    (["tune", "tailored", "nine_link", "--n", "0"], "--n"),
    (["tune", "tailored", "nine_link", "--refine", "-1"], "--refine"),
    (["tune", "tailored", "nine_link", "--angles", "-5"], "--angles"),
    (["tune", "tailored", "nine_link", "--max-trunk-deg", "0"], "--max-trunk-deg"),
    (["tune", "tailored", "nine_link", "--target-x", "0.1,abc"], "--target-x"),
    (["tune", "tailored", "nine_link", "--target-y", "nan"], "--target-y"),
    (["tune", "tailored", "no_such_model"], "<experiment>"),
    (["tune", "ladder", "three_link_regular", "three_link_tailored", "--n", "0"], "--n"),
    (["tune", "scene-checks", "no_such_model"], "<experiment>"),
])
def test_bad_input_is_one_line_and_exit_2(argv, field, capsys):
    rc = main(argv)
    _one_line_error(rc, capsys.readouterr().err, field)


@pytest.mark.parametrize("argv", [
    ["tune"],
    ["tune", "bogus"],
    ["calibrate", "--model", "ten_link"],
    ["tune", "tailored", "nine_link", "--n", "many"],
    ["make-ladders", "extra"],
])
def test_argparse_refuses_malformed_commands(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error:" in err.strip().splitlines()[-1]


def test_calibrate_writes_under_the_current_directory(tmp_path, monkeypatch, capsys):
    """Without ``--out`` the full calibration writes configs/ and results/ here (stopped at
    its output check, before any fit)."""
    import jaxbrach.io

    seen = []

    def stop(path, field="--out"):
        seen.append(Path(path))
        raise ConfigError(str(path), field, "(stopped by the test)")

    monkeypatch.setattr(jaxbrach.io, "check_output_dir", stop)
    monkeypatch.chdir(tmp_path)
    assert main(["calibrate"]) == 2
    assert seen == [Path("configs") / "models"]
    assert list(tmp_path.iterdir()) == []


def test_make_ladders_reproduces_the_shipped_bars(capsys):
    assert main(["make-ladders", "--check"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == ["nine_link_regular: matches", "nine_link_irregular: matches",
                   "three_link_regular: matches"]
    assert main(["make-ladders"]) == 0
    text = capsys.readouterr().out
    assert text.count("bars = [") == 3 and "    [1.045512, 0.000000]," in text

"""``jaxbrach ladder make``: a random ladder config, deterministic in its seed, within its
ranges, loadable by :func:`jaxbrach.ladder.load_ladder`; bad input is one line and exit 2.
And the crossing report's pieces. Fast: nothing here simulates."""

import numpy as np
import pytest

from jaxbrach.cli import build_parser, main
from jaxbrach.commands import ladders as command
from jaxbrach.tune import _ladders as lib


def _make(tmp_path, name, *extra, model="nine_link", gaps="0.85,1.25", heights="0.12"):
    out = tmp_path / name
    rc = main(["ladder", "make", "--model", model, "--gaps", gaps, "--heights", heights,
               *extra, "--out", str(out)])
    assert rc == 0
    return out


def test_the_command_parses():
    args = build_parser().parse_args(["ladder", "make", "--model", "three_link", "--gaps",
                                      "1,1.35", "--heights", "0.1", "--seed", "3"])
    assert args.func is command.cmd_ladder_make and args.bars == 10


def test_the_models_agree():
    assert command.MODELS == lib.MODELS and set(lib.RANGES) == set(lib.MODELS)


def test_make_is_deterministic_in_the_seed(tmp_path):
    a = _make(tmp_path, "a.toml", "--seed", "7").read_text()
    b = _make(tmp_path, "b.toml", "--seed", "7").read_text()
    c = _make(tmp_path, "c.toml", "--seed", "8").read_text()
    strip = lambda t: t.split("\n", 3)[-1]  # noqa: E731 (the header names --out)
    assert strip(a) == strip(b) and strip(a) != strip(c)
    assert "jaxbrach ladder make --model nine_link" in a.splitlines()[0]


@pytest.mark.parametrize("model, gaps, h", [("nine_link", (0.85, 1.25), 0.12),
                                            ("three_link", (1.0, 1.35), 0.1)])
def test_make_respects_the_ranges_and_loads(tmp_path, model, gaps, h):
    from jaxbrach.ladder import load_ladder

    out = _make(tmp_path / "sub", "l.toml", "--bars", "12", "--seed", "1", model=model,
                gaps=f"{gaps[0]},{gaps[1]}", heights=str(h))
    cfg = load_ladder(out)
    regular = load_ladder(f"{model}_regular")
    bars = cfg.bars
    assert bars.shape == (12, 2) and np.all(bars[0] == 0)
    dx = np.diff(bars[:, 0])
    assert np.all(dx >= gaps[0] - 1e-6) and np.all(dx <= gaps[1] + 1e-6)
    assert np.all(np.abs(bars[1:, 1]) <= h + 1e-6)
    assert cfg.model.name == model and cfg.n_swings == 11
    assert cfg.dt == regular.dt and cfg.start_ref == regular.start_ref
    assert cfg.plans[0].controller == regular.plans[0].controller
    assert cfg.plans[0].release == regular.plans[0].release


def test_printed_config_names_absolute_files(capsys):
    assert main(["ladder", "make", "--model", "three_link", "--gaps", "1,1.35", "--heights",
                 "0.1"]) == 0
    text = capsys.readouterr().out
    start = next(x for x in text.splitlines() if x.startswith("start = "))
    assert start.startswith('start = "/') and "bars = [\n    [0.000000, 0.000000]," in text


def test_the_generator_makes_the_shipped_irregular_ladder():
    bars = lib.random_bars(10, (0.8 * lib.S9, 1.2 * lib.S9), 0.1, lib.SEED)
    assert lib.same_bars(lib.ladders()["nine_link_irregular"], bars)


@pytest.mark.parametrize("argv, field", [
    (["--model", "ten_link", "--gaps", "1,2", "--heights", "0.1"], "--model"),
    (["--model", "nine_link", "--gaps", "1.3,1.0", "--heights", "0.1"], "--gaps"),
    (["--model", "nine_link", "--gaps=-1,1", "--heights", "0.1"], "--gaps"),
    (["--model", "nine_link", "--gaps", "1", "--heights", "0.1"], "--gaps"),
    (["--model", "nine_link", "--gaps", "a,b", "--heights", "0.1"], "--gaps"),
    (["--model", "nine_link", "--gaps", "1,2", "--heights=-0.1"], "--heights"),
    (["--model", "nine_link", "--gaps", "1,2", "--heights", "nan"], "--heights"),
    (["--model", "nine_link", "--gaps", "1,2", "--heights", "0.1", "--bars", "1"], "--bars"),
    (["--model", "nine_link", "--gaps", "1,2", "--heights", "0.1", "--seed=-1"], "--seed"),
])
def test_bad_input_is_one_line_and_exit_2(argv, field, capsys):
    rc = main(["ladder", "make", *argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("jaxbrach: error: ") and f"{field}: expected " in lines[0]


def test_the_miss_is_read_from_the_reason():
    why = ("the palm came closest at 1.720 s, 0.051 m from bar (grasp radius 0.040 m): "
           "0.042 m beyond the bar, 0.029 m above it; fastest joint LA 27.1 rad/s")
    assert lib.miss_offset(why) == (0.042, 0.029) and lib.miss_kind(why) == "beyond"
    why = why.replace("0.042 m beyond", "0.010 m short of").replace("above", "below")
    assert lib.miss_kind(why) == "below"
    assert lib.miss_kind("the state became non-finite at 0.3 s") == "non-finite"


def test_the_report_marks_the_goal():
    bars = lib.random_bars(10, (1.0, 1.35), 0.1, 0)
    acc = {"relative_to_peak_kinetic": 2e-4, "within_tolerance": True, "worst_swing": 4,
           "tolerance": 1e-3}
    ok = {"swings_caught": 9, "completed": True, "failed_swing": None, "why": "",
          "integration": acc}
    miss = {"swings_caught": 2, "completed": False, "failed_swing": 3, "why":
            "0.100 m short of the bar, 0.020 m above it", "swings": [
                {"swing": 3, "closest_m": 0.1}]}
    rows = [lib.ladder_row("three_link", 0, bars, ok, 30.0),
            lib.ladder_row("three_link", 1, bars, miss, 10.0)]
    assert rows[1]["miss"] == "short" and rows[1]["gap_m"] == round(bars[3, 0] - bars[2, 0], 4)
    md = lib.crossing_report(rows, {("three_link", 0): bars, ("three_link", 1): bars},
                             command="x", n_goal=2)
    assert "1 (50 %)" in md and "≥ 95 %: not met" in md
    md = lib.crossing_report(rows[:1], {("three_link", 0): bars}, command="x", n_goal=2)
    assert "not measured (N = 1 < 2)" in md
    # a crossing the step does not resolve (a swing's work-energy residual beyond its
    # tolerance) is crossed, but does not count toward the goal
    loose = {**ok, "integration": {**acc, "relative_to_peak_kinetic": 4e-3,
                                   "within_tolerance": False}}
    rows = [lib.ladder_row("three_link", s, bars, loose if s else ok, 30.0) for s in (0, 1)]
    md = lib.crossing_report(rows, {("three_link", s): bars for s in (0, 1)}, command="x",
                             n_goal=2)
    line = next(x for x in md.splitlines() if x.startswith("| three_link |"))
    assert "| 2 (100 %) | 1 (50 %) |" in line and "not met" in line
    assert "0.004 (4) **> 0.001**" in md

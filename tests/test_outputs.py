"""What the outputs say (issue 12 §3): exact MJCF numbers, orphaned temporaries of every
atomic writer cleaned, Table 8.1 rows validated, compare's history on one axis."""

import jax
import pytest

from jaxbrach import ConfigError
from jaxbrach.cli import main
from jaxbrach.io._files import atomic_path, prepare_output_dir, remove_orphans


def test_export_mjcf_writes_the_toml_numbers_exactly(tmp_path):
    """The command switches float64 on itself: gravity 9.81, not 9.8100004196167."""
    out = tmp_path / "nine_link.xml"
    was = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", False)  # as a fresh process starts
    try:
        assert main(["export-mjcf", "nine_link", "--out", str(out)]) == 0
    finally:
        jax.config.update("jax_enable_x64", was)
    text = out.read_text()
    assert 'gravity="0 0 -9.81"' in text
    assert "0.339079" in text and "0.33907899" not in text  # RLA length of the TOML


def test_atomic_path_temporaries_are_orphans_the_cleanup_finds(tmp_path):
    """A writer killed inside ``atomic_path`` (e.g. an animation) leaves its temporary; the
    next run's prepare_output_dir removes it, and the older ``.<name>.XXXXXXXX<suffix>``
    form, and nothing else."""
    run = tmp_path / "run"
    with pytest.raises(RuntimeError):
        with atomic_path(run / "animation.gif") as tmp:
            assert tmp.suffix == ".gif"  # writers pick the format from it
            name = tmp.name
            raise RuntimeError
    (run / name).write_bytes(b"half a gif")  # what a SIGKILL inside the block leaves
    legacy = run / ".animation.gif.k3j2h1g0.gif"
    legacy.write_bytes(b"")
    keep = [run / "notes.gif", run / ".animation.gif.keep", run / "animation.gif"]
    for p in keep:
        p.write_bytes(b"")
    prepare_output_dir(run)
    assert sorted(p.name for p in run.iterdir()) == sorted(p.name for p in keep)
    assert remove_orphans(run) == []


def test_table81_row_is_checked(tmp_path):
    """An experiment's ``table81`` must name a row of thesis Table 8.1."""
    from pathlib import Path

    from jaxbrach.experiments import load_experiment

    exp = Path("configs/experiments").resolve()
    src = (exp / "tailored_three_link.toml").read_text()
    src = src.replace('"../controllers/', f'"{exp.parent}/controllers/').replace(
        'start_from = "', f'start_from = "{exp}/')
    good = tmp_path / "good.toml"
    good.write_text(src)
    assert load_experiment(good).table81 == "3-Link Tailored"
    bad = tmp_path / "bad.toml"
    bad.write_text(src.replace('"3-Link Tailored"', '"3-Link Tailord"'))
    with pytest.raises(ConfigError, match=r"table81.*Table 8\.1"):
        load_experiment(bad)


def test_compare_history_counts_rollouts_one_at_a_time_and_marks_stage_ends():
    """The plot's x is the count the sequential rule needs (each stage's own history),
    not the batched evaluations of ``rollouts``; each stage's end is on the same axis."""
    from jaxbrach.commands._compare import _history

    rec = {"stages": [
        {"name": "SFD", "rollouts": 100, "history": [[1, 5.0], [7, 4.0], [12, 3.0]]},
        {"name": "SFU", "rollouts": 60, "history": [[1, 9.0], [4, 8.0]]}]}
    hist, ends = _history(rec)
    assert ends == [("SFD", 12), ("SFU", 16)]
    assert hist[-1] == (16, 8.0) and hist[3] == (13, 9.0)


def test_spin_note_and_beyond_range_text():
    from jaxbrach.experiments._report import format_beyond, spin_note

    free = {"peak_kinetic_J": 20.0, "com_upswing_max_m": -0.5}
    assert spin_note({"peak_kinetic_J": 654.6, "com_upswing_max_m": 0.477}, free) == \
        "spins: E_k 33x the free swing's; COM 0.48 m above the holding bar"
    assert spin_note({"peak_kinetic_J": 39.0, "com_upswing_max_m": -0.37}, free) == ""
    assert format_beyond({}) == "none"
    assert format_beyond({"A": 1.0, "B": 30.2, "C": 5.0, "D": 2.0}) == "B 30, C 5, D 2 (+1 more)"

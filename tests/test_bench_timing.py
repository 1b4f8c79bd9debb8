"""The benchmarks' timing helper (jaxbrach.io._machine): cpu/wall of a child process and
of a block, the validity rule, an earlier revision's module."""

import sys

import pytest

from jaxbrach.io import Timed, got_cores, md_table, module_at_revision, ratio_text, time_child


def test_child_process_cpu_wall_and_validity():
    busy = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.3: pass"
    t = time_child([sys.executable, "-c", busy], check=True)
    assert t.returncode == 0 and 0.3 <= t.wall_s < 30
    assert 0.3 <= t.cpu_s <= 1.05 * t.wall_s + 0.05  # one busy thread: at most one core
    assert t.got(1, fraction=0.0) and not t.got(1, fraction=2.0)
    assert t.got(1) == (t.cpu_wall >= 0.8) and t.peak_mb > 0


def test_sleeping_child_is_not_valid_and_failure_is_reported():
    t = time_child([sys.executable, "-c", "import time; time.sleep(0.4)"], sample_memory=True)
    assert t.wall_s >= 0.4 and t.cpu_wall < 0.8 and not t.got(1) and t.peak_mb > 0
    with pytest.raises(RuntimeError, match="exited 3"):
        time_child([sys.executable, "-c", "raise SystemExit(3)"], check=True)


def test_block_and_rule():
    with Timed() as t:
        sum(range(200_000))
    assert t.wall_s > 0 and t.cpu_s >= 0
    assert got_cores(1.7, 2) and not got_cores(1.5, 2) and got_cores(0.9, 1, 0.9)
    assert ratio_text(1.234, True) == "1.23" and ratio_text(1.234, False) == "invalid (1.23)"
    assert md_table(["a", "b"], [[1, 2]]).splitlines()[1] == "| --- | ---: |"


def test_missing_revision_is_a_note_not_an_error():
    mod, note = module_at_revision("0" * 40, "dynamics")
    assert mod is None and "not available" in note

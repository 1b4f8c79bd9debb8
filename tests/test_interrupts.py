"""Signals reach a running command at once (issue 12): SIGTERM while JAX is still being
imported ends with the one-line message and 143, and SIGINT inside a long compiled call
(here a long C loop standing in for an XLA compilation) ends the process within a few
seconds with 130, where Python's own handler would wait for the call to return."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(),
                                reason="reads the signal mask from /proc")


def _catches(pid: int, sig: int) -> bool:
    """True once process ``pid`` has a handler for ``sig`` (its SigCgt mask)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    except OSError:
        pass
    return False


def _wait_for(cond, timeout=60.0):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.005)


def test_sigterm_while_jax_imports_says_so(tmp_path):
    p = subprocess.Popen([sys.executable, "-m", "jaxbrach", "free-swing", "three_link",
                          "--out", str(tmp_path / "run")], cwd=ROOT, env=ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: _catches(p.pid, signal.SIGTERM) or p.poll() is not None)
    p.send_signal(signal.SIGTERM)  # the CLI has its handler; JAX is not imported yet
    out, err = p.communicate(timeout=60)
    assert p.returncode == 143, (p.returncode, err)
    assert "jaxbrach: terminated (SIGTERM)" in err
    assert "Traceback" not in err


CHILD = """
import hashlib, signal
from jaxbrach import cli
from jaxbrach._interrupt import Watchdog
signal.signal(signal.SIGINT, cli._on_sigint)
w = Watchdog()
print("ready", flush=True)
hashlib.pbkdf2_hmac("sha256", b"x", b"y", 10**9)  # minutes in C, no bytecode runs
print("finished", flush=True)
"""


def test_sigint_inside_a_long_compiled_call_stops_within_seconds():
    p = subprocess.Popen([sys.executable, "-c", CHILD], cwd=ROOT, env=ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    try:
        out, err = p.communicate(timeout=30)  # the loop runs for minutes
    finally:
        if p.poll() is None:
            p.kill()
    waited = time.monotonic() - t0
    assert p.returncode == 130, (p.returncode, err)
    assert "interrupted (SIGINT) while a compiled computation ran" in err
    assert "finished" not in out
    print(f"SIGINT took effect after {waited:.2f} s")


def test_a_signal_wrapped_by_python_still_exits_by_its_code(monkeypatch, capsys):
    """SIGTERM's exception raised inside ``__set_name__`` (a class body being made during
    an import, as when the signal lands while JAX imports) reaches the CLI as a
    RuntimeError whose cause is it: the exit is still 143 (and 130 for Ctrl-C), and any
    other RuntimeError is not swallowed."""
    import jaxbrach.cli as cli

    def wrapped(exc):
        def run(argv):
            class Raise:
                def __set_name__(self, owner, name):
                    raise exc

            class Body:  # noqa: F841 - its creation raises
                a = Raise()
        return run

    monkeypatch.setattr(cli, "_main", wrapped(cli.Terminated()))
    assert cli.main([]) == 143 and "terminated" in capsys.readouterr().err
    monkeypatch.setattr(cli, "_main", wrapped(KeyboardInterrupt()))
    assert cli.main([]) == 130 and "interrupted" in capsys.readouterr().err
    monkeypatch.setattr(cli, "_main", wrapped(ValueError("not a signal")))
    with pytest.raises(RuntimeError):
        cli.main([])

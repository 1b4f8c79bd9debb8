"""Prompt interrupts and signs of life for the command line (no JAX here).

A Python signal handler runs only when the main thread executes Python bytecode. While
it sits inside one compiled call (an XLA compilation of a long rollout, a long jitted
loop) a Ctrl-C waits for that call to return, tens of seconds in a long ``compare``.
:class:`Watchdog` closes that gap. The C-level handler still writes the signal's number
to a wakeup file descriptor at once (``signal.set_wakeup_fd``); a daemon thread reads it.
If no Python handler has *acknowledged* the signal (:func:`acknowledge`, called by the
CLI's handlers and by :func:`stop_on_signals`) within ``grace_s``, the main
thread is stuck in compiled code: the thread prints one line and ends the process with
130 (SIGINT) or 143 (SIGTERM). An acknowledged signal gets ``finish_s`` for the clean
stop the handler started (a search writes its best points so far, a traverse its
partial outputs). Files are never left half-written by the hard exit: every output is
written atomically (``io._files``), and orphaned temporaries are removed by the next run.

Inside a search, :func:`stop_on_signals` turns SIGINT/SIGTERM into a stop flag the
search polls (``should_stop``), so it ends after its current decision with its best
points written.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

_ACKS = [0]  # Python-level handlings of a signal so far (a counter: no lost wake-ups)
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}
NAMES = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}


def acknowledge(signum: int | None = None) -> None:
    """Tell the watchdog that Python code has seen the signal (call it in a handler)."""
    _ACKS[0] += 1


class Watchdog:
    """See the module docstring; :meth:`close` when the command ends (main thread only)."""

    def __init__(self, grace_s: float = 1.5, finish_s: float = 15.0):
        self.grace_s, self.finish_s = grace_s, finish_s
        self.done = threading.Event()
        self._r, self._w = os.pipe()
        os.set_blocking(self._w, False)
        self._old_fd = signal.set_wakeup_fd(self._w, warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._watch, name="jaxbrach-watchdog",
                                        daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        seen = _ACKS[0]
        while True:
            try:
                data = os.read(self._r, 64)
            except OSError:
                return
            if not data or self.done.is_set():
                return
            signum = next((s for s in reversed(data) if s in EXIT), None)
            if signum is None:
                continue
            t0 = time.monotonic()
            # stuck in compiled code: no Python handler runs within the grace period
            while _ACKS[0] == seen and time.monotonic() - t0 < self.grace_s:
                if self.done.wait(0.05):
                    return
            acked, seen = _ACKS[0] > seen, _ACKS[0]
            if acked and self.done.wait(self.finish_s):
                return
            if self.done.is_set():
                return
            where = ("while a compiled computation ran" if not acked else
                     f"the clean stop took over {self.finish_s:.0f} s")
            msg = (f"\njaxbrach: {'interrupted' if signum == signal.SIGINT else 'terminated'}"
                   f" ({NAMES[signum]}) {where}; stopped now (finished files and the last "
                   "checkpoint are kept; --resume continues where there is one)\n")
            with contextlib.suppress(Exception):
                sys.stdout.flush()
            with contextlib.suppress(Exception):
                os.write(2, msg.encode())
            os._exit(EXIT[signum])

    def close(self) -> None:
        self.done.set()
        with contextlib.suppress(ValueError):
            signal.set_wakeup_fd(self._old_fd)
        with contextlib.suppress(OSError):
            os.write(self._w, b"\0")  # wakes the thread, which sees ``done`` and ends
        self._thread.join(0.5)
        for fd in (self._w, self._r):
            with contextlib.suppress(OSError):
                os.close(fd)


class StopFlag:
    """Callable as ``should_stop``: True once a signal arrived (``signum`` says which)."""

    def __init__(self):
        self.signum: int | None = None

    def __call__(self) -> bool:
        return self.signum is not None


@contextlib.contextmanager
def stop_on_signals(signals=(signal.SIGINT, signal.SIGTERM)) -> Iterator[StopFlag]:
    """Within the block, SIGINT/SIGTERM set a :class:`StopFlag` instead of killing the
    process (a second SIGINT raises KeyboardInterrupt, for a hung evaluator); the old
    handlers are restored on exit. Main thread only (a Python restriction)."""
    flag = StopFlag()

    def handler(signum, frame):
        acknowledge(signum)  # the CLI's watchdog: Python code has seen it
        if flag.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        flag.signum = signum

    old: dict[int, Any] = {}
    try:
        for sig in signals:
            old[sig] = signal.signal(sig, handler)
        yield flag
    finally:
        for sig, h in old.items():
            signal.signal(sig, signal.SIG_DFL if h is None else h)

"""Progress lines for long searches (``compare``, ``sweep``): never a silent stretch.

:class:`Reporter` writes status lines to stderr (rewritten with ``\\r`` on a terminal,
one line each otherwise) at most every ``every_s`` seconds, and a background
*heartbeat* writes "still working" when nothing was written for ``quiet_s`` seconds
(a compilation of a batched program can take tens of seconds on a loaded machine and
reports nothing itself). :class:`LockstepStatus` turns the greedy searches' and the
lockstep driver's callbacks into one line naming every live search.
"""

from __future__ import annotations

import sys
import threading
import time


class Reporter:
    """Status lines on ``stream`` (default stderr); ``enabled=False`` writes nothing."""

    def __init__(self, enabled: bool = True, *, every_s: float | None = None,
                 quiet_s: float = 5.0, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(callable(isatty) and isatty())
        self.every_s = every_s if every_s is not None else (0.2 if self.tty else 3.0)
        self.quiet_s = quiet_s
        self.t0 = time.monotonic()
        self.last = -1e9
        self.doing = "starting"
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    def status(self, text: str, *, force: bool = False) -> None:
        """A status line (throttled to ``every_s`` unless ``force``)."""
        now = time.monotonic()
        if not self.enabled or (not force and now - self.last < self.every_s):
            return
        self._write(f"{text}  [{self.elapsed():.0f} s]")

    def phase(self, text: str) -> None:
        """Name what runs now (shown by the heartbeat) and write it at once."""
        self.doing = text
        self.status(text, force=True)

    def _write(self, text: str) -> None:
        with self._lock:
            self.last = time.monotonic()
            if self.tty:
                self.stream.write("\r" + text.ljust(110)[:max(110, len(text))])
            else:
                self.stream.write(text + "\n")
            self.stream.flush()

    def _beat(self) -> None:
        while not self._stop.wait(1.0):
            if time.monotonic() - self.last >= self.quiet_s:
                self._write(f"{self.doing}: still working (compiling or computing)  "
                            f"[{self.elapsed():.0f} s]")

    def __enter__(self) -> Reporter:
        """Start the heartbeat; a reporter can be entered again after it was left."""
        if self.enabled and (self._thread is None or not self._thread.is_alive()):
            self._stop.clear()
            self._thread = threading.Thread(target=self._beat, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


class LockstepStatus:
    """Collects each search's latest decision (``search_progress(label)`` is its greedy
    ``progress`` callback) and writes one line per lockstep round (throttled)."""

    def __init__(self, reporter: Reporter, title: str = "greedy lockstep"):
        self.reporter, self.title = reporter, title
        self.latest: dict[str, str] = {}

    def search_progress(self, label: str):
        def progress(state, info):
            self.latest[label] = (f"{label} {info.get('stage', '')} r{info['round']} "
                                  f"{state.cost:.4g}")
        return progress

    def __call__(self, info: dict) -> None:
        live = info["live"]
        parts = [self.latest.get(lab, lab) for lab in live]
        self.reporter.status(f"{self.title}: round {info['round']}, {len(live)} live, "
                             f"{info['rows']} rows | " + " | ".join(parts))

"""The commands' progress meter on the console: phases at once, status lines throttled,
and a heartbeat while nothing else is written."""

from __future__ import annotations

import sys
import threading
import time


class Console:
    """A progress meter (``jaxbrach._progress.Meter``) writing to ``stream`` (default
    stderr); ``enabled=False`` writes nothing. Inside ``with console:`` a heartbeat says
    "still working" when nothing was written for ``quiet_s`` s (a compilation reports
    nothing itself); status lines are throttled to one per ``every_s`` s."""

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
                self._write(f"{self.doing.rstrip(' .')}: still working (compiling or computing)  "
                            f"[{self.elapsed():.0f} s]")

    def __enter__(self) -> Console:
        """Start the heartbeat; a console can be entered again after it was left."""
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

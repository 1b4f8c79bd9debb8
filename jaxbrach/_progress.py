"""The progress protocol: what a long computation tells its caller while it runs.

A library function that runs for long takes a ``progress`` meter (default
:data:`SILENT`) and calls ``progress.phase(text)`` when it starts something new (a
search, a batch, a swing) and ``progress.status(text)`` for frequent updates (a round,
a step), which a meter may throttle. The library prints nothing itself; the commands
pass a console meter (``jaxbrach.commands``), a Python caller any object with these two
methods.
"""

from __future__ import annotations

from typing import Protocol


class Meter(Protocol):
    def phase(self, text: str) -> None:
        """Something new starts (always worth showing)."""

    def status(self, text: str) -> None:
        """A frequent update of what runs now (may be throttled or dropped)."""


class Silent:
    """The meter that shows nothing."""

    def phase(self, text: str) -> None:
        pass

    def status(self, text: str) -> None:
        pass


#: the default meter: nothing is shown
SILENT = Silent()


def meter(progress: Meter | None | bool) -> Meter:
    """``progress`` as a meter: None and False are :data:`SILENT`."""
    if progress is None or progress is False:
        return SILENT
    if progress is True or not (hasattr(progress, "phase") and hasattr(progress, "status")):
        raise TypeError(f"progress: expected a meter (phase and status methods), None or "
                        f"False, got {progress!r}")
    return progress


__all__ = ["SILENT", "Meter", "Silent", "meter"]

"""One status line for the greedy searches running in lockstep (thesis §5.2)."""

from __future__ import annotations

from .._progress import Meter


class LockstepStatus:
    """Collects each search's latest decision (``search_progress(label)`` is its greedy
    ``progress`` callback) and writes one line per lockstep round (throttled)."""

    def __init__(self, reporter: Meter, title: str = "greedy lockstep"):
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

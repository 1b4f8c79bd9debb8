"""The resume rules every command's run directory follows.

A run directory records what its results depend on: the resolved settings (config, budget,
step, ...) and the sha256 of every input file (the configs, models and controllers it
loaded). ``--resume`` continues it only when both are as they were: a changed setting is
refused naming the field, a changed file naming the file. ``--force-resume`` accepts changed
file contents (the finished parts keep their old results), never a changed budget.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

from .._configs import display_path
from .._errors import ConfigError


def file_hashes(files: Iterable[str | Path | None]) -> dict[str, str]:
    """``{display path: sha256 hex}`` of every named file (empty names skipped, each once)."""
    out: dict[str, str] = {}
    for f in files:
        if f and display_path(Path(f)) not in out:
            out[display_path(Path(f))] = hashlib.sha256(Path(f).read_bytes()).hexdigest()
    return out


def check_inputs(out: Path, before: object, now: dict[str, str], *, force: bool = False
                 ) -> None:
    """Refuse (:class:`ConfigError` naming the file) to resume the run in ``out`` when an
    input file's contents differ from what the run started with (``before``, as recorded;
    a file it did not record is not compared); ``force`` accepts them."""
    if force or not isinstance(before, dict):
        return
    for f, h in now.items():
        if f in before and before[f] != h:
            raise ConfigError(f, "<contents>", f"the contents the run in {out} started with "
                              f"(sha256 {str(before[f])[:12]}...; --force-resume resumes "
                              "anyway)", f"a changed file (sha256 {h[:12]}...)")

"""Typed access to parsed TOML tables, with errors that name file and field.

Every config loader in jaxbrach reads through :class:`Table` so that a wrong
value is reported as ``<file>: <dotted.field>: expected <what>, got <value>``.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from ._errors import ConfigError

_MISSING = object()


MAX_FILE_BYTES = 64 * 2**20  # a config, control-point file, edit log or checkpoint


def read_text(path: str | Path, what: str = "config file") -> str:
    """The text of the file ``path`` (``what``: e.g. "TOML file"), the one place where
    jaxbrach reads a file it is given: a missing path, a directory, an unreadable or
    over-large file, or bytes that are not UTF-8 raise :class:`ConfigError` naming the
    file (field ``<file>``)."""
    src = str(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(src, "<file>", f"an existing {what}", "no such file") from None
    except IsADirectoryError:
        raise ConfigError(src, "<file>", f"{_a(what)} (a file)", "a directory") from None
    except PermissionError:
        raise ConfigError(src, "<file>", f"a readable {what}", "permission denied") from None
    except OSError as exc:
        raise ConfigError(src, "<file>", f"a readable {what}",
                          exc.strerror or type(exc).__name__) from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(src, "<file>", f"{_a(what)} of at most {MAX_FILE_BYTES // 2**20} MiB",
                          "a larger file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(src, "<file>", f"a UTF-8 text {what}",
                          f"byte 0x{data[exc.start]:02x} at offset {exc.start} (a binary "
                          "file?)") from None


def _a(what: str) -> str:
    return f"{'an' if what[:1] in 'aeiou' else 'a'} {what}"


def _syntax_error(src: str, lang: str, exc: Exception) -> ConfigError:
    # ValueError: an integer of over 4300 digits; RecursionError: nesting too deep
    reason = "nesting too deep" if isinstance(exc, RecursionError) else str(exc)
    return ConfigError(src, "<syntax>", f"valid {lang} ({reason})")


def read_toml(path: str | Path) -> Table:
    """Parse a TOML file into a :class:`Table`; unreadable files and syntax errors name
    the file."""
    text = read_text(path, "TOML file")
    try:
        data = tomllib.loads(text)
    except (ValueError, RecursionError) as exc:  # TOMLDecodeError is a ValueError
        raise _syntax_error(str(path), "TOML", exc) from None
    return Table(data, str(path), "")


def read_json(path: str | Path, what: str) -> Table:
    """Parse a JSON object file (``what``: e.g. "control-point file") into a :class:`Table`;
    an unreadable file, bad syntax or a non-object names the file."""
    import json

    src = str(path)
    text = read_text(path, what)
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise _syntax_error(src, "JSON", exc) from None
    if not isinstance(data, dict):
        raise ConfigError(src, "<file>", f"a JSON object ({what})", type(data).__name__)
    return Table(data, src, "")


def finite(v: Any) -> float | None:
    """``v`` as a float if it is a finite real number (not a bool), else None; an integer
    too large for a float (``1`` and 400 zeros) is not finite."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    try:
        x = float(v)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def _range(positive: bool, nonneg: bool, lo, hi, unit: str) -> str:
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        kind = "a positive number" if positive or lo > 0 else "a number"
        return f"{kind} in [{lo:g}, {hi:g}]{u}"
    kind = "a positive number" if positive else "a non-negative number" if nonneg \
        else "a number"
    if lo is not None:
        kind += f" >= {lo:g}"
    if hi is not None:
        kind += f" up to {hi:g}"
    return kind + u


class Table:
    """A TOML table plus where it came from (file and dotted prefix)."""

    def __init__(self, data: dict[str, Any], source: str, prefix: str):
        self.data, self.source, self.prefix = data, source, prefix

    def path(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, expected: str, got: object = None) -> ConfigError:
        return ConfigError(self.source, self.path(key), expected, got)

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def keys(self):
        return self.data.keys()

    def check_keys(self, allowed: set[str]) -> None:
        """Reject unknown keys (typos) with the list of known ones."""
        for key in self.data:
            if key not in allowed:
                raise self.error(key, f"one of the known fields {sorted(allowed)}", "unknown field")

    def _get(self, key: str, default: Any) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise self.error(key, "this field to be present", "nothing (missing)")
        return default

    def number(self, key: str, default: Any = _MISSING, *, positive: bool = False,
               nonneg: bool = False, lo: float | None = None, hi: float | None = None,
               unit: str = "") -> float:
        """A finite number, optionally > 0 (``positive``), >= 0 (``nonneg``) and within
        ``[lo, hi]``; ``unit`` only words the error."""
        v = self._get(key, default)
        x = finite(v)
        if x is None:
            raise self.error(key, "a finite number", v)
        if (positive and not x > 0 or nonneg and x < 0 or lo is not None and x < lo
                or hi is not None and x > hi):
            raise self.error(key, _range(positive, nonneg, lo, hi, unit), x)
        return x

    def integer(self, key: str, default: Any = _MISSING, *, lo: int | None = None,
                hi: int | None = None) -> int:
        v = self._get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(key, "an integer", v)
        if lo is not None and v < lo or hi is not None and v > hi:
            what = (f"an integer in [{lo}, {hi}]" if lo is not None and hi is not None
                    else f"an integer >= {lo}" if lo is not None else f"an integer <= {hi}")
            raise self.error(key, what, v)
        return v

    def string(self, key: str, default: Any = _MISSING, *, choices=None) -> str:
        v = self._get(key, default)
        if not isinstance(v, str):
            raise self.error(key, "a string", v)
        if choices is not None and v not in choices:
            raise self.error(key, f"one of {sorted(choices)}", v)
        return v

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        v = self._get(key, default)
        if not isinstance(v, bool):
            raise self.error(key, "true or false", v)
        return v

    def numbers(self, key: str, default: Any = _MISSING, *, length: int | None = None,
                lo: float | None = None, hi: float | None = None, unit: str = ""
                ) -> tuple[float, ...]:
        """A list of finite numbers (``length`` of them if given), each within
        ``[lo, hi]`` if given."""
        v = self._get(key, default)
        xs = [finite(x) for x in v] if isinstance(v, list | tuple) else None
        if xs is None or None in xs or (length is not None and len(xs) != length):
            what = f"a list of {length} numbers" if length else "a list of numbers"
            raise self.error(key, what, v)
        if any(lo is not None and x < lo or hi is not None and x > hi for x in xs):
            raise self.error(key, f"a list of numbers, each {_range(False, False, lo, hi, unit)}",
                             v)
        return tuple(xs)

    def table(self, key: str, default: Any = _MISSING) -> Table:
        v = self._get(key, default)
        if not isinstance(v, dict):
            raise self.error(key, "a table", v)
        return Table(v, self.source, self.path(key))

    def tables(self, key: str) -> list[Table]:
        v = self._get(key, _MISSING)
        if not isinstance(v, list) or not v or not all(isinstance(x, dict) for x in v):
            raise self.error(key, "a non-empty array of tables ([[...]])", v)
        return [Table(x, self.source, f"{self.path(key)}[{i}]") for i, x in enumerate(v)]


def existing_file(t: Table, key: str, config: str | Path, what: str) -> str:
    """The absolute path of the file that field ``key`` of ``t`` names, relative to the
    ``config`` file it was read from; a missing, unreadable or non-text file raises
    :class:`ConfigError` naming the field and ``what`` was expected (e.g.
    "control-point file")."""
    ref = t.string(key)
    p = Path(ref) if Path(ref).is_absolute() else Path(config).parent / ref
    if not p.exists():
        raise t.error(key, f"an existing {what} (path relative to this file)", ref)
    try:
        read_text(p, what)  # small files: read once more here so that the field is named
    except ConfigError as exc:
        raise t.error(key, f"{exc.expected} (path relative to this file)",
                      f"{ref}: {exc.got}") from None
    return str(p.resolve())


#: refused run lengths: more RK4 steps than this, or a trajectory larger than this
MAX_STEPS = 200_000
MAX_RUN_BYTES = 256 * 2**20
MAX_DT = 0.1  # s, the largest step a config may ask for (the shipped runs use 2.5-5 ms)
_ARRAYS_PER_LINK = 8  # q, qd, tau and the link frames a run directory stores per sample


def check_run_length(t: Table, key: str, duration: float, dt: float, n_links: int, *,
                     dt_key: str | None = None) -> int:
    """The number of RK4 steps of a run of ``duration`` s at ``dt`` s, refused with
    :class:`ConfigError` if it exceeds :data:`MAX_STEPS` or its trajectory
    :data:`MAX_RUN_BYTES`. The error names field ``key`` of ``t`` (the run length), or
    ``dt_key`` when the run length alone would fit at the default step (the step is
    what is too small)."""
    steps = duration / dt
    nbytes = (steps + 1) * (n_links * _ARRAYS_PER_LINK + 8) * 8
    if steps <= MAX_STEPS and nbytes <= MAX_RUN_BYTES:
        return int(round(steps))
    limit = int(min(MAX_STEPS, MAX_RUN_BYTES / ((n_links * _ARRAYS_PER_LINK + 8) * 8) - 1))
    what = (f"(run-length limit: {MAX_STEPS} RK4 steps and {MAX_RUN_BYTES // 2**20} MiB of "
            f"trajectory, {limit} steps for {n_links} links)")
    from .sim import DEFAULT_DT

    if dt_key is not None and duration <= limit * DEFAULT_DT:
        raise t.error(dt_key, f"a step of at least {duration / limit:.3g} s for {key} = "
                      f"{duration:g} s {what}", dt)
    raise t.error(key, f"at most {limit * dt:.6g} s at dt = {dt:g} s {what}", duration)

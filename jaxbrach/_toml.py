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


def read_toml(path: str | Path) -> Table:
    """Parse a TOML file into a :class:`Table`; syntax errors name the file."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(str(path), "<file>", "an existing TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), "<syntax>", f"valid TOML ({exc})") from None
    return Table(data, str(path), "")


def read_json(path: str | Path, what: str) -> Table:
    """Parse a JSON object file (``what``: e.g. "control-point file") into a :class:`Table`;
    a missing file, bad syntax or a non-object names the file."""
    import json

    src = str(path)
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(src, "<file>", f"an existing {what}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(src, "<syntax>", f"valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(src, "<file>", f"a JSON object ({what})", type(data).__name__)
    return Table(data, src, "")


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
               nonneg: bool = False, lo: float | None = None, hi: float | None = None) -> float:
        v = self._get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.error(key, "a finite number", v)
        v = float(v)
        if positive and not v > 0:
            raise self.error(key, "a positive number", v)
        if nonneg and v < 0:
            raise self.error(key, "a non-negative number", v)
        if lo is not None and v < lo or hi is not None and v > hi:
            raise self.error(key, f"a number in [{lo}, {hi}]", v)
        return v

    def integer(self, key: str, default: Any = _MISSING, *, lo: int | None = None) -> int:
        v = self._get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(key, "an integer", v)
        if lo is not None and v < lo:
            raise self.error(key, f"an integer >= {lo}", v)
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

    def numbers(self, key: str, default: Any = _MISSING, *, length: int | None = None
                ) -> tuple[float, ...]:
        v = self._get(key, default)
        ok = isinstance(v, list | tuple) and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in v)
        if not ok or (length is not None and len(v) != length):
            what = f"a list of {length} numbers" if length else "a list of numbers"
            raise self.error(key, what, v)
        return tuple(float(x) for x in v)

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


def resolve_config(ref: str, folder: Path, *, prefix: str = "", field: str, expected: str
                   ) -> Path:
    """``ref`` itself if it names a ``.toml`` file, else the shipped
    ``folder/<prefix><ref>.toml``; an unknown name raises :class:`ConfigError` with
    ``field``, ``expected`` and the shipped names."""
    p = Path(ref)
    if p.suffix == ".toml":
        return p
    cand = folder / f"{prefix}{ref}.toml"
    if cand.exists():
        return cand
    known = sorted(f.stem.removeprefix(prefix) for f in folder.glob(f"{prefix}*.toml"))
    raise ConfigError(ref, field, f"{expected}, one of {known}")


def existing_file(t: Table, key: str, config: str | Path, what: str) -> str:
    """The absolute path of the file that field ``key`` of ``t`` names, relative to the
    ``config`` file it was read from; a missing file raises :class:`ConfigError` naming the
    field and ``what`` was expected (e.g. "control-point file")."""
    ref = t.string(key)
    p = Path(ref) if Path(ref).is_absolute() else Path(config).parent / ref
    if not p.exists():
        raise t.error(key, f"an existing {what} (path relative to this file)", ref)
    return str(p.resolve())

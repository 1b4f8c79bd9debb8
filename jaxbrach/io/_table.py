"""A results table described once and written twice: markdown for reading, CSV for
reading back.

A :class:`Table` is a list of :class:`Column` and a list of rows (dicts by column
key). Each column says how its markdown cell is made (a format spec for its value, or
a function of the whole row), how a missing value (``None``) reads, its alignment, and
whether it appears in the markdown, the CSV or both. The CSV holds the raw values under
the columns' keys (``csv="raw"``, the default: numbers at full precision, ``None``
empty) or the markdown cells under the markdown headers (``csv="text"``).
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Callable, Sequence
from typing import Any


@dataclasses.dataclass(frozen=True)
class Column:
    """One column: ``key`` names the row field (and the CSV header of a raw CSV);
    ``header`` is the markdown header (default ``key``). The markdown cell is
    ``cell(row)`` if given, else ``format(value, fmt)``, or ``missing`` for ``None``.
    ``right`` aligns it right in the markdown; ``md`` / ``csv`` say where it appears."""

    key: str
    header: str = ""
    fmt: str = ""
    cell: Callable[[dict], str] | None = None
    missing: str = "—"
    right: bool = False
    md: bool = True
    csv: bool = True

    @property
    def title(self) -> str:
        return self.header or self.key

    def text(self, row: dict) -> str:
        """The markdown cell of ``row``."""
        if self.cell is not None:
            return self.cell(row)
        v = row.get(self.key)
        return self.missing if v is None else format(v, self.fmt)


@dataclasses.dataclass(frozen=True)
class Table:
    """Columns and rows; :meth:`markdown` and :meth:`to_csv` render the same rows."""

    columns: Sequence[Column]
    rows: Sequence[dict] = ()
    csv: str = "raw"  # "raw": values under the keys; "text": markdown cells and headers

    def __post_init__(self):
        if self.csv not in ("raw", "text"):
            raise ValueError(f"Table.csv: expected 'raw' or 'text', got {self.csv!r}")
        keys = [c.key for c in self.columns]
        if len(set(keys)) != len(keys):
            raise ValueError(f"Table: duplicate column keys in {keys}")

    @classmethod
    def text(cls, headers: Sequence[str], rows: Sequence[Sequence[str]]) -> Table:
        """A table of ready-made cells: ``rows`` of strings under ``headers``, the same
        cells in the markdown and the CSV (``csv="text"``)."""
        cols = [Column(key=h, cell=(lambda r, _h=h: r[_h])) for h in headers]
        return cls(cols, [dict(zip(headers, r, strict=True)) for r in rows], csv="text")

    def markdown_lines(self) -> list[str]:
        """The header, the alignment row and one line per row (no trailing blank)."""
        cols = [c for c in self.columns if c.md]
        lines = ["| " + " | ".join(c.title for c in cols) + " |",
                 "|" + "".join("---:|" if c.right else "---|" for c in cols)]
        lines += ["| " + " | ".join(c.text(r) for c in cols) + " |" for r in self.rows]
        return lines

    def markdown(self) -> str:
        return "\n".join(self.markdown_lines()) + "\n"

    def csv_rows(self) -> list[list[Any]]:
        """The CSV's header and rows, before quoting."""
        cols = [c for c in self.columns if c.csv]
        if self.csv == "text":
            return [[c.title for c in cols]] + [[c.text(r) for c in cols] for r in self.rows]
        return [[c.key for c in cols]] + [[r.get(c.key) for c in cols] for r in self.rows]

    def to_csv(self) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(self.csv_rows())
        return buf.getvalue()

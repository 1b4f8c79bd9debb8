"""Atomic file output, checks of an output place before a run, and a small TOML writer
for resolved configs.

An atomic write goes to ``.<name>.XXXXXXXX.jaxbrach.tmp`` beside its target (``atomic_path``,
for writers that pick the format from the suffix: ``.<name>.XXXXXXXX.jaxbrach.tmp<suffix>``)
and is renamed over it; a process killed mid-write (SIGKILL) leaves that temporary behind,
and :func:`prepare_output_dir` (every command calls it on its run directory before the run)
and :func:`check_output_file` delete such orphans.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()  # what open() would give a new file (mkstemp makes it 0600)
TMP_SUFFIX = ".jaxbrach.tmp"
# the 8 characters are tempfile's; an atomic_path temporary ends in its target's suffix too
_ORPHAN = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]{8}" + re.escape(TMP_SUFFIX)
                     + r"(?P<suffix>\.[^.]*)?$")
# what atomic_path wrote before it used TMP_SUFFIX: ``.<name>.XXXXXXXX<suffix of name>``
_LEGACY = re.compile(r"^\.(?P<name>.+(?P<suffix>\.[^.]+))\.[a-z0-9_]{8}(?P=suffix)$")


def remove_orphans(directory: str | Path, name: str | None = None, *,
                   recursive: bool = True) -> list[Path]:
    """Delete the temporaries that interrupted atomic writes left in ``directory`` (and
    its subdirectories), only those of file ``name`` if given; returns them."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = []
    walk = os.walk(directory) if recursive else [(directory, [], os.listdir(directory))]
    for root, _dirs, files in walk:
        for f in files:
            m = _ORPHAN.match(f) or _LEGACY.match(f)
            p = Path(root) / f
            if m and m["suffix"] and not m["name"].endswith(m["suffix"]):
                m = None  # an atomic_path temporary repeats its target's suffix
            if m and (name is None or m["name"] == name) and p.is_file():
                p.unlink(missing_ok=True)
                found.append(p)
    return found


def _writable_base(path: Path, field: str, what: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable directory."""
    from .._errors import ConfigError

    base = path.parent
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise ConfigError(str(path), field, f"a path for {what} inside a directory",
                          f"{base} is a file")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ConfigError(str(path), field, f"a writable place for {what}",
                          f"{base} is not writable")


def check_output_dir(path: str | Path, field: str = "--out") -> Path:
    """Refuse (:class:`~jaxbrach.ConfigError` naming ``field``) a run directory that
    cannot be written, before any work: an existing non-directory, a directory without
    write permission, or a new path under a file or an unwritable directory. Creates
    nothing."""
    from .._errors import ConfigError

    path = Path(path)
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise ConfigError(str(path), field, "a directory for the run (new or existing)",
                              "an existing file")
        if not os.access(path, os.W_OK | os.X_OK):
            raise ConfigError(str(path), field, "a writable directory for the run",
                              "a directory without write permission")
        return path
    _writable_base(path, field, "the run directory")
    return path


def prepare_output_dir(path: str | Path, field: str = "--out") -> Path:
    """:func:`check_output_dir`, then create the directory and delete the orphaned
    temporaries of interrupted writes in it (module docstring)."""
    path = check_output_dir(path, field)
    path.mkdir(parents=True, exist_ok=True)
    remove_orphans(path)
    return path


def check_output_file(path: str | Path, field: str = "--out") -> Path:
    """Refuse (:class:`~jaxbrach.ConfigError`) an output file that cannot be written
    (a directory, or a place without write permission), before any work; deletes the
    orphaned temporaries of earlier interrupted writes of this file."""
    from .._errors import ConfigError

    path = Path(path)
    if path.is_dir():
        raise ConfigError(str(path), field, "a file to write", "a directory")
    _writable_base(path, field, "the file")
    remove_orphans(path.parent, path.name, recursive=False)
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and ``os.replace``; the file gets
    the usual permissions of a new file (``0666 & ~umask``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TMP_SUFFIX)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary file name beside ``path`` with the same suffix (writers such as
    Pillow and ffmpeg pick the format from it), moved onto ``path`` when the block ends
    without an error and removed otherwise."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                               suffix=TMP_SUFFIX + path.suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def written(path: str | Path, text: str) -> str:
    """Write ``text`` to ``path`` atomically; returns it followed by a line naming the
    file, for a script to print."""
    atomic_write_text(path, text)
    return f"{text}\nwrote {path}"


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if hasattr(x, "shape") and getattr(x, "shape", None) == ():
        x = x.item()
    elif hasattr(x, "tolist"):
        return _plain(np.asarray(x).tolist())
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def write_json(path: str | Path, obj) -> None:
    atomic_write_text(path, json.dumps(_plain(obj), indent=2) + "\n")


def save_npz(path: str | Path, **arrays) -> None:
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    atomic_write_bytes(path, buf.getvalue())


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else
                                                  ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_toml(data: dict, header: str = "") -> str:
    """Serialise nested dicts (tables), lists of dicts (arrays of tables) and scalars."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []

    def emit(d: dict, prefix: str):
        simple = {k: v for k, v in d.items() if not isinstance(v, dict)
                  and not (isinstance(v, list) and v and isinstance(v[0], dict))}
        for k, v in simple.items():
            lines.append(f"{k} = {_toml_value(_plain(v))}")
        for k, v in d.items():
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                lines.extend(["", f"[{name}]"])
                emit(v, name)
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                for item in v:
                    lines.extend(["", f"[[{name}]]"])
                    emit(item, name)

    emit(data, "")
    return "\n".join(lines).lstrip("\n") + "\n"

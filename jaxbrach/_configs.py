"""The shipped configs, found in one place.

The repository's top-level ``configs/`` is their source of truth. A wheel carries a copy
inside the package, ``jaxbrach/_shipped_configs/`` (pyproject's hatch ``force-include``);
a source checkout or an editable install reads the repository's own. The two trees are the
same, so the relative references between configs (``start_from =
"../experiments/free_swing_nine_link.toml"``) resolve inside either.

Every lookup of a config by shipped name goes through :func:`resolve_config` (the
command line's ``jaxbrach compare nine_link``) or :func:`config_file` (a ``load_*``
given ``"nine_link_regular"``). A path is taken as given, except that a relative
``configs/<kind>/<file>`` that does not exist from the current directory — the README's
commands, run from elsewhere — is the shipped file (:func:`as_file`). A run directory
records a shipped config as ``configs/<kind>/<file>`` from a checkout and from an
installed package alike (:func:`display_path`); :func:`recorded_file` reads it back.
"""

from __future__ import annotations

import functools
from pathlib import Path

from ._errors import ConfigError

PACKAGE = Path(__file__).resolve().parent
#: where a wheel puts its copy of ``configs/`` (pyproject.toml's force-include)
INSTALLED = PACKAGE / "_shipped_configs"
#: the folders of ``configs/``, one per kind of config
KINDS = ("controllers", "experiments", "integrate", "interactive", "ladders", "models",
         "search")


@functools.cache
def source_root() -> Path | None:
    """The source checkout the package is imported from (an editable install, or the
    repository on ``sys.path``), else None (an installed wheel)."""
    root = PACKAGE.parent
    if INSTALLED.is_dir() or not (root / "configs").is_dir() \
            or not (root / "pyproject.toml").is_file():
        return None
    return root


@functools.cache
def configs_dir() -> Path:
    """The shipped configs: the installed package's copy, else the checkout's ``configs/``."""
    if INSTALLED.is_dir():
        return INSTALLED
    return PACKAGE.parent / "configs"


def shipped_dir(kind: str) -> Path:
    """The folder of shipped configs of ``kind`` (one of :data:`KINDS`)."""
    if kind not in KINDS:
        raise ValueError(f"unknown kind of config {kind!r}, expected one of {KINDS}")
    return configs_dir() / kind


def shipped_names(kind: str, prefix: str = "") -> list[str]:
    """The names of the shipped ``<prefix><name>.toml`` configs of ``kind``, sorted."""
    return sorted(f.stem.removeprefix(prefix)
                  for f in shipped_dir(kind).glob(f"{prefix}*.toml"))


def _shipped_path(p: Path) -> Path | None:
    """The shipped file a relative ``configs/<kind>/...`` names, if there is one."""
    parts = p.parts
    if len(parts) >= 3 and parts[0] == "configs" and parts[1] in KINDS:
        cand = configs_dir().joinpath(*parts[1:])
        if cand.exists():
            return cand
    return None


def as_file(ref: str | Path) -> Path:
    """The file a path on the command line or in a call names: the path itself, unless it
    is relative, does not exist from the current directory and reads
    ``configs/<kind>/<file>`` (as the README writes them): then that shipped file."""
    p = Path(ref)
    if p.is_absolute() or p.exists():
        return p
    return _shipped_path(p) or p


def resolve_config(ref: str | Path, kind: str, *, prefix: str = "", field: str,
                   expected: str) -> Path:
    """``ref`` itself if it names a ``.toml`` file (:func:`as_file`), else the shipped
    ``<kind>/<prefix><ref>.toml``; an unknown name raises :class:`ConfigError` with
    ``field``, ``expected`` and the shipped names."""
    p = Path(ref)
    if p.suffix == ".toml":
        return as_file(p)
    cand = shipped_dir(kind) / f"{prefix}{ref}.toml"
    if cand.is_file():
        return cand
    raise ConfigError(str(ref), field, f"{expected}, one of {shipped_names(kind, prefix)}")


def config_file(ref: str | Path, kind: str) -> Path:
    """What a ``load_*`` function reads: a path (a ``.toml`` name, or any file that
    exists) as :func:`as_file` finds it, else the shipped config of ``kind`` named
    ``ref`` (``load_ladder("nine_link_regular")``). A name that is neither raises
    :class:`ConfigError` (field ``<file>``) with the shipped names."""
    p = Path(ref)
    if p.suffix == ".toml" or p.exists():
        return as_file(p)
    return resolve_config(ref, kind, field="<file>", expected="an existing file or the name "
                          f"of a shipped config in configs/{kind}")


def display_path(path: str | Path) -> str:
    """``path`` as a run directory records it: a shipped config as
    ``configs/<kind>/<file>`` (the same from a checkout and from an installed package),
    another file of the source checkout relative to it, anything else absolute; a relative
    path that does not exist from here (already recorded) as it is."""
    p = Path(path)
    if not p.is_absolute() and not p.exists():
        return str(p)
    r = p.resolve()
    shipped = configs_dir().resolve()
    if r.is_relative_to(shipped):
        return str(Path("configs") / r.relative_to(shipped))
    root = source_root()
    if root is not None and r.is_relative_to(root):
        return str(r.relative_to(root))
    return str(r)


def recorded_file(ref: str | Path) -> Path:
    """The file a record ``ref`` of :func:`display_path` names: itself if absolute, a
    ``configs/<kind>/...`` the shipped file, another relative path the source checkout's
    (relative to the current directory without one)."""
    p = Path(ref)
    if p.is_absolute():
        return p
    shipped = _shipped_path(p)
    if shipped is not None:
        return shipped
    root = source_root()
    return root / p if root is not None else p


def in_installed_copy(path: str | Path) -> bool:
    """Whether ``path`` lies in the installed package's copy of the configs (where nothing
    is written: a default output beside such a file goes to the current directory)."""
    return INSTALLED.is_dir() and Path(path).resolve().is_relative_to(INSTALLED.resolve())


def writable_default(path: str | Path) -> Path:
    """A default output ``path`` beside an input: itself, or the same name in the current
    directory when it would land in the installed package's copy of the configs."""
    p = Path(path)
    return Path(p.name) if in_installed_copy(p) else p

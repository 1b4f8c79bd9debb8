"""One cache of built programs: a jitted function (or a tuple of them) kept per key for the
life of the process, so that every caller with the same physics shares its compilation.

A key is a tuple of hashable settings plus :func:`value_key` of the arrays the program
holds as constants (a model, a start state, a scene): two programs are shared only when
those values are equal, bit for bit.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

_PROGRAMS: dict[tuple, Any] = {}


def value_key(*trees) -> str:
    """A digest of every array leaf of ``trees`` (dtype, shape and bytes)."""
    h = hashlib.sha1()
    for x in jax.tree_util.tree_leaves(trees):
        a = np.asarray(x)
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def program(key: tuple, build: Callable[[], Any]) -> Any:
    """The program cached under ``key``, built by ``build()`` the first time."""
    if key not in _PROGRAMS:
        _PROGRAMS[key] = build()
    return _PROGRAMS[key]


def clear_programs() -> None:
    """Forget every cached program (their compilations go with ``jax.clear_caches``)."""
    _PROGRAMS.clear()

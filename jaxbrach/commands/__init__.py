"""The commands layer: ``jaxbrach <command>``, each a thin recipe over the library.

A command loads its config, calls the library (``model`` … ``ladder``, which compute and
return values) and reports: it alone prints, and writes run directories. Each module
registers its sub-commands with ``register(sub)``; ``jaxbrach.cli`` builds the parser from
:data:`MODULES` and owns the process: signal handlers, exit codes, one-line user errors.
Importing a module here is light (no JAX): the commands import the library when they run.
"""

from __future__ import annotations

import argparse
import importlib

#: the command modules, in the order their commands are listed by ``jaxbrach --help``
MODULES = ("swing", "search", "interactive", "ladder", "ladders", "tune", "report")


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxbrach`` argument parser with every command of :data:`MODULES`."""
    p = argparse.ArgumentParser(prog="jaxbrach", description="jaxbrach: differentiable "
                                "physics and control of brachiation (Zhang 2006).")
    p.add_argument("--devices", type=int, default=None, metavar="N",
                   help="split batched work over N CPU devices, one core each (default: "
                   "$JAXBRACH_DEVICES, else the number of cores)")
    p.add_argument("--no-cache", action="store_true",
                   help="no persistent compilation cache (default: on, in $JAXBRACH_CACHE, "
                   "else $XDG_CACHE_HOME/jaxbrach/jax or ~/.cache/jaxbrach/jax)")
    sub = p.add_subparsers(dest="command", required=True)
    for name in MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return p

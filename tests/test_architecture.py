"""The package's layering, read from its source: every subpackage is used through its
``__init__`` (no import of another subpackage's private ``_module``), and the subpackages
import each other without a cycle (function-level imports included)."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "jaxbrach"
SUBPACKAGES = {p.name for p in PKG.iterdir() if (p / "__init__.py").exists()}


def _imports():
    """(file, line, importing subpackage or None, imported module path as a list)."""
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(PKG).parts
        here = rel[0] if len(rel) > 1 else None
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                base = list(rel[:-1])
                up = node.level - 1
                base = base[:len(base) - up] if up else base
                target = base + (node.module.split(".") if node.module else [])
                yield f, node.lineno, here, target


def test_no_subpackage_reaches_into_another_ones_private_modules():
    reach = [f"{f.relative_to(PKG.parent)}:{line} imports {'.'.join(t)}"
             for f, line, here, t in _imports()
             if len(t) >= 2 and t[0] in SUBPACKAGES and t[0] != here and t[1].startswith("_")]
    assert not reach, "\n".join(reach)


def test_subpackages_import_each_other_without_a_cycle():
    edges: dict[str, set[str]] = {p: set() for p in SUBPACKAGES}
    for _, _, here, t in _imports():
        if here in SUBPACKAGES and t and t[0] in SUBPACKAGES and t[0] != here:
            edges[here].add(t[0])
    state: dict[str, int] = {}

    def visit(p, path):
        state[p] = 1
        for q in sorted(edges[p]):
            if state.get(q) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*path, p, q]))
            if q not in state:
                visit(q, [*path, p])
        state[p] = 2

    for p in sorted(edges):
        if p not in state:
            visit(p, [])
    assert edges["model"] <= set() and "search" not in edges["sim"]  # the floors' order


def test_the_library_leaves_the_process_to_the_commands():
    """Below the commands layer nothing installs signal handlers or sets process-wide
    options: no import of ``_startup``, ``_interrupt``, ``cli`` or ``commands``."""
    process = {"_startup", "_interrupt", "cli", "commands"}
    reach = [f"{f.relative_to(PKG.parent)}:{line} imports {'.'.join(t)}"
             for f, line, here, t in _imports()
             if here in SUBPACKAGES - {"commands"} and t and t[0] in process]
    assert not reach, "\n".join(reach)


def test_the_library_prints_nothing():
    """Below the commands layer nothing writes to the console: progress goes to a meter
    (``jaxbrach._progress``), results are returned."""
    skip = {"commands", "cli.py", "_interrupt.py", "__main__.py"}
    found = []
    for f in sorted(PKG.rglob("*.py")):
        if f.relative_to(PKG).parts[0] in skip:
            continue
        for n in ast.walk(ast.parse(f.read_text())):
            if (isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
                    and n.func.id == "print") or (
                    isinstance(n, ast.Attribute) and n.attr in ("stdout", "stderr")
                    and isinstance(n.value, ast.Name) and n.value.id == "sys"):
                found.append(f"{f.relative_to(PKG.parent)}:{n.lineno}")
    assert not found, "\n".join(found)


def test_meter_refuses_what_is_not_one():
    import pytest

    from jaxbrach._progress import SILENT, meter

    assert meter(None) is SILENT and meter(False) is SILENT
    with pytest.raises(TypeError, match="progress: expected a meter"):
        meter(True)

    class Recorder:
        def __init__(self):
            self.seen = []

        def phase(self, text):
            self.seen.append(("phase", text))

        def status(self, text):
            self.seen.append(("status", text))

    r = Recorder()
    assert meter(r) is r


def test_every_module_compiles_without_warnings():
    """A SyntaxWarning (e.g. a string literal followed by a parenthesis: a call of a str)
    is an error in waiting; every module of the package compiles cleanly."""
    import warnings

    for f in sorted(PKG.rglob("*.py")):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            compile(f.read_text(), str(f), "exec")


UPPER = {"commands", "runs", "report", "tune"}  # write run directories, reports and configs


def test_the_library_writes_no_run_directory():
    """The floors that compute (model ... ladder, io, backend) never import the ones that
    write run directories and reports: ``runs``, ``report``, ``tune``, ``commands``."""
    reach = [f"{f.relative_to(PKG.parent)}:{line} imports {'.'.join(t)}"
             for f, line, here, t in _imports()
             if here in SUBPACKAGES - UPPER and t and t[0] in UPPER]
    assert not reach, "\n".join(reach)
    assert UPPER <= SUBPACKAGES


def test_every_subpackage_is_reachable_as_an_attribute():
    """``jaxbrach.<subpackage>`` works for every subpackage (they load on first use)."""
    import jaxbrach

    for name in sorted(SUBPACKAGES):
        assert getattr(jaxbrach, name).__name__ == f"jaxbrach.{name}"


def test_scripts_hold_benchmarks_only():
    """scripts/ is the benchmarks (thin: their logic lives in the package): at most 3,000
    lines in all, and no test loads a script."""
    scripts = PKG.parent / "scripts"
    total = sum(len(f.read_text().splitlines()) for f in scripts.glob("*.py"))
    assert total <= 3000, total
    tests = PKG.parent / "tests"
    loads = [f.name for f in tests.glob("*.py") if f.name != Path(__file__).name
             and "spec_from_file" in f.read_text() and "scripts" in f.read_text()]
    assert not loads, loads

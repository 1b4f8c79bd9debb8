"""scripts/editor_window_check.py: ``jaxbrach edit`` in a real window on Xvfb, driven by
X key events (needs Xvfb and xdotool; ~2 min)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load():
    spec = importlib.util.spec_from_file_location("editor_window_check",
                                                  ROOT / "scripts" / "editor_window_check.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow  # ~2 min: two editor processes, each compiling the 9-link rollout
def test_editor_in_a_window_on_xvfb(tmp_path):
    mod = _load()
    missing = mod.missing_tools()
    if missing:
        pytest.skip(f"{' and '.join(missing)} not on PATH (apt-get install xvfb xdotool)")
    res = mod.run_check(tmp_path, say=lambda _msg: None)
    failed = [f"{name}: {detail}" for name, ok, detail in res["checks"] if not ok]
    assert res["passed"] and not failed, failed
    assert len(res["checks"]) >= 10
    assert [op["op"] for op in res["ops"]] == [
        "select", "raise", "raise", "raise", "lower", "select", "raise", "backup", "raise",
        "restore", "set_repetition"]
    assert (tmp_path / "report.md").read_text().count("| PASS |") == len(res["checks"])
    png = (tmp_path / "screenshot.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) < 300_000

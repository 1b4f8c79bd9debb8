"""tests/_editor_window.py: ``jaxbrach edit`` in a real window on Xvfb, driven by
X key events (needs Xvfb and xdotool; ~2 min)."""

import pytest


@pytest.mark.slow  # ~2 min: two editor processes, each compiling the 9-link rollout
def test_editor_in_a_window_on_xvfb(tmp_path):
    import _editor_window as ewc  # here: it turns on float64 when imported

    missing = ewc.missing_tools()
    if missing:
        pytest.skip(f"{' and '.join(missing)} not on PATH (apt-get install xvfb xdotool)")
    res = ewc.run_check(tmp_path, say=lambda _msg: None)
    failed = [f"{name}: {detail}" for name, ok, detail in res["checks"] if not ok]
    assert res["passed"] and not failed, failed
    assert len(res["checks"]) >= 10
    assert [op["op"] for op in res["ops"]] == [
        "select", "raise", "raise", "raise", "lower", "select", "raise", "backup", "raise",
        "restore", "set_repetition"]
    assert (tmp_path / "report.md").read_text().count("| PASS |") == len(res["checks"])
    png = (tmp_path / "screenshot.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) < 300_000

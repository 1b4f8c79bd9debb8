"""Ricochetal swings (issue 28 §2): let go, fly, catch a bar beyond the arms' reach."""

from __future__ import annotations

import dataclasses
import re

import jax.numpy as jnp
import numpy as np
import pytest

from jaxbrach.dynamics import palm
from jaxbrach.ladder import ladder_path, load_ladder
from jaxbrach.ladder._adapt import Adapt
from jaxbrach.ladder._ricochet import play_ricochet, search_ricochet
from jaxbrach.ladder._traverse import first_start, swing_control


@pytest.mark.slow
def test_a_searched_ricochetal_swing_catches_a_bar_beyond_reach():
    """From the 9-link ladder's start, a bar 1.5 m away (the palms are at most 1.305 m
    apart): the search finds a swing, and played on the ladder's grid it lets go, flies
    and catches, the palm's entry located on the grasp radius, the catch removing energy
    (>= 0) and leaving the pivot within the radius of the bar."""
    cfg = load_ladder(ladder_path("nine_link_regular"))
    start = first_start(cfg)
    bars = np.array([[0.0, 0.0], [1.5, 0.0]])
    c2 = dataclasses.replace(cfg, bars=bars, plans=cfg.plans[:1])
    model, scene, _, _, _, (_, p), hold, _ = swing_control(c2, 1, start, None)
    dt, radius = cfg.dt, float(scene.grasp_radius)
    n_fly = int(round(0.7 / dt))
    theta, found = search_ricochet(model, p, hold, start, bars[1], n_bar=int(round(1.7 / dt)),
                                   n_fly=n_fly, dt=dt, radius=radius,
                                   spec=Adapt(batch=64, rounds=6, max_rounds=16),
                                   let_go=(0.7, 1.7), index=1)
    assert found["feasible"], found
    out = play_ricochet(model, p, hold, start, bars[1], theta, n_bar=int(round(1.7 / dt)),
                        n_fly=n_fly, dt=dt, radius=radius)
    assert out["entry"] is not None and out["t_let_go"] > float(hold.release)
    assert out["flight_s"] > 0.05
    c = out["catch"]
    assert c.energy_lost >= -1e-12
    assert np.linalg.norm(c.anchor - bars[1]) <= radius + 1e-9
    assert abs(np.linalg.norm(c.anchor - bars[1]) - radius) < 1e-9  # located on the radius
    # the new pivot is where the flying palm was
    q = out["entry"]["q"]
    mb = model.replace(anchor=jnp.asarray(out["entry"]["base"]))
    np.testing.assert_allclose(np.asarray(palm(mb, jnp.asarray(q))), c.anchor, atol=1e-12)


def _ricochetal(tmp_path, bars, extra=""):
    from jaxbrach.tune import random_ladder_toml

    text = random_ladder_toml("nine_link", np.asarray(bars, float), out_dir=tmp_path,
                              strategy="ricochetal")
    text = re.sub(r"^from_swing = .*$", "from_swing = 1", text, count=1, flags=re.M)
    for line in extra.splitlines():  # replaces the generated line of the same key
        key = line.split("=")[0].strip()
        text = re.sub(rf"^{key} = .*$", line, text, count=1, flags=re.M)
    path = tmp_path / "ricochetal.toml"
    path.write_text(text)
    return load_ladder(path)


def test_a_ricochetal_plan_reads_its_let_go_and_flight(tmp_path):
    cfg = _ricochetal(tmp_path, [[0, 0], [1.5, 0.0]], "let_go_s = [0.8, 1.6]")
    p = cfg.plans[0]
    assert p.ricochetal and p.let_go == (0.8, 1.6) and p.flight_max == 0.7


@pytest.mark.parametrize("line, field", [("let_go_s = [1.6, 0.8]", "let_go_s"),
                                         ("let_go_s = [0.3, 1.6]", "let_go_s"),
                                         ("let_go_s = [0.8, 2.5]", "let_go_s"),
                                         ("flight_max_s = -1", "flight_max_s"),
                                         ("flight_max_s = 5", "flight_max_s")])
def test_bad_ricochetal_keys_name_the_field(tmp_path, line, field):
    from jaxbrach._errors import ConfigError

    with pytest.raises(ConfigError) as e:
        _ricochetal(tmp_path, [[0, 0], [1.5, 0.0]], line)
    assert e.value.field == f"plan.{field}"


@pytest.mark.slow
def test_a_ricochetal_traverse_flies_catches_and_resumes(tmp_path):
    """Two ricochetal swings (gaps 1.5 and 1.7 m) by run_traverse: both let go, fly and
    catch; each row names its kind and flight; the flight's samples join the traverse's
    series; a checkpoint replays the same catches."""
    from jaxbrach.ladder import run_traverse, swing_rows, traverse_accuracy, traverse_series
    from jaxbrach.runs._brachiate import load_checkpoint, write_checkpoint

    cfg = _ricochetal(tmp_path, [[0, 0], [1.5, 0.0], [3.2, 0.05]])
    tr = run_traverse(cfg)
    assert tr.completed, [s.why for s in tr.swings]
    for s, row in zip(tr.swings, swing_rows(tr), strict=True):
        assert row["kind"] == "ricochetal" and row["flight_s"] > 0.05
        assert s.flight is not None and float(s.flight.t[-1]) == pytest.approx(s.grasp_time)
        assert s.catch.energy_lost >= -1e-12
    series = traverse_series(tr)
    assert np.all(np.diff(series["t"]) > 0)
    assert series["segments"].shape[0] == series["t"].shape[0]
    assert traverse_accuracy(tr)["integration"]["within_tolerance"]
    write_checkpoint(tmp_path / "checkpoint.json", tr)
    again = load_checkpoint(tmp_path / "checkpoint.json", cfg, False)
    assert [s.grasp_time for s in again] == [s.grasp_time for s in tr.swings]

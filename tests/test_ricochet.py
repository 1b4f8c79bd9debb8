"""Ricochetal swings (issue 28 §2): let go, fly, catch a bar beyond the arms' reach."""

from __future__ import annotations

import dataclasses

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
    out = play_ricochet(model, p, hold, start, bars[1], theta, n_fly=n_fly, dt=dt,
                        radius=radius)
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

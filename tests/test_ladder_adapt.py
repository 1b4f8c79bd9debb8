"""Strategy ``adaptive`` (``jaxbrach.ladder._adapt``): the tailored controller re-tuned per
swing for its bar. θ at its nominal value is the plan's own controller; on bars the
regular ladder's controller misses, the adaptive swings catch, and a checkpoint replays
them exactly; bad adapt_* keys name the field. float64."""

import numpy as np
import pytest

from jaxbrach._errors import ConfigError
from jaxbrach.ladder import load_ladder
from jaxbrach.ladder._adapt import (
    adapted,
    nominal_theta,
    theta_bounds,
    theta_names,
)
from jaxbrach.ladder._traverse import first_start, play_swing, run_traverse, swing_control
from jaxbrach.tune import random_bars, random_ladder_toml

# 3-link random ladder, seed 1 (gaps 1.00-1.35 m, heights +-0.10 m): its first gap is
# 1.179 m, 0.094 m down, and the regular ladder's controller misses it (0.051 m away,
# grasp radius 0.04 m); the second, 1.333 m and 0.240 m up, is near the arm's reach
BARS = random_bars(10, (1.0, 1.35), 0.1, 1)[:3]


def _ladder(tmp_path, strategy, extra=""):
    text = random_ladder_toml("three_link", BARS, out_dir=tmp_path, strategy=strategy)
    text = text.replace(f'strategy = "{strategy}"', f'strategy = "{strategy}"\n{extra}')
    path = tmp_path / f"{strategy}.toml"
    path.write_text(text)
    return load_ladder(path)


def test_theta_names_bounds_and_nominal_agree(tmp_path):
    cfg = _ladder(tmp_path, "adaptive")
    lo, hi = theta_bounds(cfg.model)
    th = nominal_theta(cfg.model)
    names = theta_names(cfg.model)
    assert len(names) == lo.size == hi.size == th.size
    assert np.all(lo <= th) and np.all(th <= hi) and np.all(lo < hi)
    assert names[:3] == ("release_scale", "pump_scale", "alert_shift")


def test_the_nominal_theta_is_the_plans_own_controller(tmp_path):
    cfg = _ladder(tmp_path, "adaptive")
    start = first_start(cfg)
    a = play_swing(cfg, 1, start, None)
    b = play_swing(cfg, 1, start, None, adapt=nominal_theta(cfg.model))
    np.testing.assert_array_equal(np.asarray(a.q), np.asarray(b.q))
    # and θ does move what it names
    model, _, _, _, _, (_, p), hold, _ = swing_control(cfg, 1, start, None)
    th = nominal_theta(model)
    th[0], th[1], th[3] = 1.2, 0.5, 0.1
    p2, h2 = adapted(model, p, hold, th)
    assert float(p2.release) == pytest.approx(1.2 * float(p.release))
    assert float(h2.release) == float(p2.release)
    np.testing.assert_allclose(np.asarray(p2.velocity[1]), 0.5 * np.asarray(p.velocity[1]))
    np.testing.assert_array_equal(np.asarray(p2.velocity[2]), np.asarray(p.velocity[2]))
    act = [j for j in range(model.n) if model.actuated[j]]
    assert float(p2.angle[0, act[0]]) == pytest.approx(float(p.angle[0, act[0]]) + 0.1)


@pytest.mark.slow  # ~1 min: two adaptive swings searched end to end (the default suite's largest)
def test_adaptive_swings_catch_where_the_tuned_controller_misses(tmp_path):
    from jaxbrach.runs._brachiate import load_checkpoint, write_checkpoint

    fixed = run_traverse(_ladder(tmp_path, "tailored"))
    assert not fixed.swings[0].grasped
    cfg = _ladder(tmp_path, "adaptive", "adapt_batch = 32\nadapt_rounds = 2")
    tr = run_traverse(cfg)
    assert tr.completed, [s.why for s in tr.swings]
    for s in tr.swings:
        found = s.search["adapt"]
        assert found["feasible"] and found["closest_m"] < 0.5 * 0.04
        assert set(found["theta"]) == set(theta_names(cfg.model))
        assert s.release == pytest.approx(found["theta"]["release_scale"] * s.plan.release)
    # a checkpoint replays the chosen θ: the same grasps
    write_checkpoint(tmp_path / "checkpoint.json", tr)
    again = load_checkpoint(tmp_path / "checkpoint.json", cfg, False)
    assert [s.grasp_time for s in again] == [s.grasp_time for s in tr.swings]


@pytest.mark.parametrize("line, field", [("adapt_batch = 2", "adapt_batch"),
                                         ("adapt_rounds = 0", "adapt_rounds"),
                                         ("adapt_rounds = 5\nadapt_max_rounds = 4",
                                          "adapt_max_rounds"),
                                         ("adapt_margin = 1.5", "adapt_margin"),
                                         ('adapt_seed = "a"', "adapt_seed")])
def test_bad_adapt_keys_name_the_field(tmp_path, line, field):
    with pytest.raises(ConfigError) as e:
        _ladder(tmp_path, "adaptive", line)
    assert e.value.field == f"plan.{field}"

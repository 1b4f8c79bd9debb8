"""The bars of the shipped ladders (``configs/ladders/*.toml``), generated.

Each model's regular ladder spaces ten bars at its calibrated bar spacing (the target bar
of its shipped free swing, thesis §8.1), all at the holding bar's height. The irregular
9-link ladder draws each gap within ±20 % of that spacing and each bar's height within
±0.1 m (bar 0 at the origin) from a seeded generator.
"""

from __future__ import annotations

import numpy as np

#: m, the bar spacings of the calibrated models: the target-bar x of
#: configs/experiments/free_swing_{nine_link,three_link}.toml
S9, S3 = 1.045512, 1.167722
#: the irregular ladder's generator seed (``numpy.random.default_rng``)
SEED = 2026


def ladders() -> dict[str, np.ndarray]:
    """Every shipped ladder's bars, ``(n_bars, 2)`` in m, by config name."""
    rng = np.random.default_rng(SEED)
    gaps = S9 * (1 + rng.uniform(-0.2, 0.2, 9))
    ys = np.concatenate([[0.0], rng.uniform(-0.1, 0.1, 9)])
    irr = np.stack([np.concatenate([[0.0], np.cumsum(gaps)]), ys], axis=1)
    return {"nine_link_regular": np.stack([S9 * np.arange(10), np.zeros(10)], axis=1),
            "nine_link_irregular": irr,
            "three_link_regular": np.stack([S3 * np.arange(10), np.zeros(10)], axis=1)}


def bars_block(name: str, bars: np.ndarray) -> str:
    """The ``bars = [...]`` block of a ladder config, headed by its name."""
    return f"# {name}\nbars = [\n" + "".join(f"    [{x:.6f}, {y:.6f}],\n"
                                             for x, y in bars) + "]"


def same_bars(shipped, bars: np.ndarray) -> bool:
    """Whether a config's ``bars`` are these (to the six decimals written)."""
    shipped = np.asarray(shipped)
    return shipped.shape == bars.shape and bool(np.allclose(shipped, bars, atol=5e-7))

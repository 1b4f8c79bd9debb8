"""The bars of the shipped ladders (configs/ladders/*.toml), generated, and checked.

* regular 9-link: 10 bars at the calibrated spacing, the free swing's target bar
  (configs/experiments/free_swing_nine_link.toml: 1.045512 m), y = 0;
* irregular 9-link: gaps 1.045512 m x (1 + u), u uniform in [-0.2, 0.2], heights uniform in
  [-0.10, 0.10] m (bar 0 at the origin), numpy ``default_rng(2026)``;
* regular 3-link: 10 bars at the 3-link free swing's spacing (1.167722 m).

Usage: ``python scripts/make_ladders.py`` prints each ``bars = [...]`` block;
``--check`` compares them with the shipped configs (exit 1 on a difference).
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
S9, S3 = 1.045512, 1.167722


def ladders() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(2026)
    gaps = S9 * (1 + rng.uniform(-0.2, 0.2, 9))
    ys = np.concatenate([[0.0], rng.uniform(-0.1, 0.1, 9)])
    irr = np.stack([np.concatenate([[0.0], np.cumsum(gaps)]), ys], axis=1)
    return {"nine_link_regular": np.stack([S9 * np.arange(10), np.zeros(10)], axis=1),
            "nine_link_irregular": irr,
            "three_link_regular": np.stack([S3 * np.arange(10), np.zeros(10)], axis=1)}


def main() -> int:
    bad = 0
    for name, bars in ladders().items():
        if "--check" in sys.argv:
            with open(ROOT / "configs" / "ladders" / f"{name}.toml", "rb") as fh:
                shipped = np.asarray(tomllib.load(fh)["ladder"]["bars"])
            ok = shipped.shape == bars.shape and np.allclose(shipped, bars, atol=5e-7)
            print(f"{name}: {'matches' if ok else 'DIFFERS'}")
            bad += not ok
        else:
            print(f"# {name}\nbars = [\n" + "".join(f"    [{x:.6f}, {y:.6f}],\n"
                                                   for x, y in bars) + "]")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

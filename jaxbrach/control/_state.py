"""Kinematic-data inheritance (thesis §7.1): start a run from another run's state.

A state file (JSON, ``"format": "jaxbrach-state"``) stores one sample of a trajectory:
model name, time (s), joint angles (rad) and velocities (rad/s), and where it came
from. A directory of them is the "kinematic database".
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .._errors import ConfigError
from ..model._model import Model
from ..sim._integrate import Trajectory

STATE_FORMAT = "jaxbrach-state"


def state_at(traj: Trajectory, t: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(t_k, q, qd) of the sample nearest to ``t`` (s); raises if ``t`` is outside the run."""
    ts = np.asarray(traj.t)
    if not ts[0] - 1e-12 <= t <= ts[-1] + 1e-12:
        raise ValueError(f"t: expected a time within the run [{ts[0]}, {ts[-1]}] s, got {t}")
    k = int(np.argmin(np.abs(ts - t)))
    if not np.isinf(float(traj.failed_at)) and ts[k] >= float(traj.failed_at):
        raise ValueError(f"t: the run blew up at {float(traj.failed_at)} s, before {t} s")
    return float(ts[k]), np.asarray(traj.q[k]), np.asarray(traj.qd[k])


def save_state(path, model: Model, t: float, q, qd, source: dict | None = None) -> None:
    from ..io._files import atomic_write_text

    data = {"format": STATE_FORMAT, "version": 1, "model": model.name, "t_s": float(t),
            "q_rad": np.asarray(q, float).tolist(), "qd_rad_s": np.asarray(qd, float).tolist(),
            "joints": list(model.names), "source": source or {}}
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def load_state(path, model: Model) -> tuple[float, np.ndarray, np.ndarray]:
    """(t, q, qd) from a state file, validated against ``model``."""
    src = str(path)
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(src, "<file>", "an existing state file") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(src, "<syntax>", f"valid JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != STATE_FORMAT:
        raise ConfigError(src, "format", f'"{STATE_FORMAT}"')
    if data.get("model") != model.name:
        raise ConfigError(src, "model", repr(model.name), data.get("model"))
    out = []
    for key in ("q_rad", "qd_rad_s"):
        v = data.get(key)
        if not (isinstance(v, list) and len(v) == model.n and all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in v)):
            raise ConfigError(src, key, f"{model.n} finite numbers", v)
        out.append(np.asarray(v, float))
    t = data.get("t_s")
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        raise ConfigError(src, "t_s", "a finite time in s", t)
    return float(t), out[0], out[1]

"""Kinematic-data inheritance (thesis §7.1): start a run from another run's state.

A state file (JSON, ``"format": "jaxbrach-state"``) stores one sample of a trajectory:
model name, time (s), joint angles (rad) and velocities (rad/s), and where it came
from. A directory of them is the "kinematic database".
"""

from __future__ import annotations

import json

import numpy as np

from .._toml import read_json
from ..model import Model
from ..sim import Trajectory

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
    from ..io import atomic_write_text

    data = {"format": STATE_FORMAT, "version": 1, "model": model.name, "t_s": float(t),
            "q_rad": np.asarray(q, float).tolist(), "qd_rad_s": np.asarray(qd, float).tolist(),
            "joints": list(model.names), "source": source or {}}
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def load_state(path, model: Model) -> tuple[float, np.ndarray, np.ndarray]:
    """(t, q, qd) from a state file, validated against ``model``."""
    t = read_json(path, "state file")
    if t.data.get("format") != STATE_FORMAT:
        raise t.error("format", f'"{STATE_FORMAT}"', t.data.get("format"))
    if t.data.get("model") != model.name:
        raise t.error("model", repr(model.name), t.data.get("model"))
    q = np.asarray(t.numbers("q_rad", length=model.n))
    qd = np.asarray(t.numbers("qd_rad_s", length=model.n))
    return t.number("t_s"), q, qd

"""Experiments of thesis Chapter 8: free swing (§8.1), tailored control (§8.2)."""

from ._animation import animate_run
from ._free_swing import (
    ExperimentConfig,
    FreeSwingConfig,
    experiment_trajectory,
    load_experiment,
    load_free_swing,
    run_experiment,
    run_free_swing,
)
from ._metrics import energy_series, palm_distance_series, swing_features

__all__ = ["ExperimentConfig", "FreeSwingConfig", "animate_run", "energy_series",
           "experiment_trajectory", "load_experiment", "load_free_swing",
           "palm_distance_series", "run_experiment", "run_free_swing", "swing_features"]

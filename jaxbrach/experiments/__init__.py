"""Experiments of thesis Chapter 8: free swing (§8.1) and their figures."""

from ._free_swing import FreeSwingConfig, load_free_swing, run_free_swing
from ._metrics import energy_series, palm_distance_series, swing_features

__all__ = ["FreeSwingConfig", "energy_series", "load_free_swing", "palm_distance_series",
           "run_free_swing", "swing_features"]

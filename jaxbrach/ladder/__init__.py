"""Brachiation as locomotion: ladders of bars, the catch and hand-over, periodic gaits.

* ``reroot`` / ``catch`` — the grasp as a change of root with an inelastic catch (``_reroot``);
* ``load_ladder`` — ``configs/ladders/*.toml`` (``_config``);
* ``run_traverse`` / ``brachiate`` — swing after swing, run directory, resume (``_traverse``,
  ``_run``); ``jaxbrach brachiate`` on the command line;
* ``find_gait`` — a periodic gait by least squares on the return map (``_gait``).
"""

from ._batch import traverse_tailored
from ._config import LadderConfig, SwingPlan, ladder_path, load_ladder
from ._gait import find_gait, write_gait
from ._reroot import (
    Catch,
    Rerooted,
    angular_momentum,
    catch,
    catch_state,
    kinetic_energy,
    map_state,
    mirror_map,
    permuted,
    reroot,
)
from ._run import brachiate, traverse_series
from ._traverse import SwingResult, Traverse, measure_traverse, run_swing, run_traverse

__all__ = ["Catch", "LadderConfig", "Rerooted", "SwingPlan", "SwingResult", "Traverse",
           "angular_momentum", "brachiate", "catch", "catch_state", "find_gait",
           "kinetic_energy", "ladder_path", "load_ladder", "map_state", "measure_traverse",
           "mirror_map", "permuted", "reroot", "run_swing", "run_traverse", "traverse_series",
           "traverse_tailored", "write_gait"]

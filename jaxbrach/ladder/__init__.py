"""Brachiation as locomotion: ladders of bars, the catch and hand-over, periodic gaits.

* ``reroot`` / ``catch`` — the grasp as a change of root with an inelastic catch (``_reroot``);
* ``load_ladder`` — ``configs/ladders/*.toml`` (``_config``);
* ``run_traverse`` — swing after swing (``_traverse``), its series and per-swing rows
  (``_run``); the run directory and resume are ``jaxbrach.runs.brachiate``;
* ``find_gait`` — a periodic gait by least squares on the return map (``_gait``), measured
  (``_find``): multipliers and open loop from the swing's step maps (``_tracking``);
* ``hold_gait`` — a swing-to-swing LQR that holds it, and its basin (``_feedback``), and a
  time-varying LQR along the swing (``_tracking``);
* strategy ``adaptive`` — the tailored controller re-tuned before every swing for its bar
  (``_adapt``); strategy ``ricochetal`` — let go, fly and catch a bar beyond reach
  (``_ricochet``);
* ``find_ricochet_gait`` — a periodic ricochetal gait (``_ricochet_gait``), continued over
  the gap and the catch's loss by ``continue_ricochet``.
"""

from ._batch import traverse_tailored
from ._config import MAX_BARS, LadderConfig, SwingPlan, ladder_path, load_ladder
from ._economy import economy_family, reach_margin
from ._family import gait_family
from ._feedback import (
    Feedback,
    bisect_basin,
    design_feedback,
    dlqr,
    hold_gait,
    linearise,
    run_closed_loop,
)
from ._find import GaitResult, find_gait
from ._gait import (
    GAIT_DT_S,
    TOLERANCE,
    GaitProblem,
    gait_control_points,
    gait_energy,
    gp_dt,
    shot_path,
    swing_path,
    swing_to,
)
from ._plots import plot_traverse_energy, plot_traverse_strobe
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
    point_mass_catch,
    reroot,
)
from ._ricochet_gait import (
    RicochetGait,
    RicochetProblem,
    continue_ricochet,
    find_ricochet_gait,
    ricochet_multipliers,
    ricochet_paths,
    ricochet_reach_margin,
)
from ._run import swing_rows, traverse_accuracy, traverse_economy, traverse_series
from ._traverse import (
    CHECKPOINT_FORMAT,
    SwingResult,
    Traverse,
    finish_swing,
    first_start,
    measure_traverse,
    next_start,
    run_swing,
    run_traverse,
    swing_model,
    world_segments,
)

__all__ = ["CHECKPOINT_FORMAT", "Catch", "Feedback", "GAIT_DT_S", "GaitProblem", "GaitResult",
           "LadderConfig", "MAX_BARS", "Rerooted", "RicochetGait", "RicochetProblem", "SwingPlan",
           "SwingResult", "TOLERANCE", "Traverse", "angular_momentum", "bisect_basin", "catch",
           "catch_state", "continue_ricochet", "design_feedback", "dlqr", "economy_family",
           "find_gait", "find_ricochet_gait", "finish_swing", "first_start", "gait_control_points",
           "gait_energy", "gait_family", "gp_dt", "hold_gait", "kinetic_energy", "ladder_path",
           "linearise", "load_ladder", "map_state", "measure_traverse", "mirror_map", "next_start",
           "permuted", "plot_traverse_energy", "plot_traverse_strobe", "point_mass_catch",
           "reach_margin", "reroot", "ricochet_multipliers", "ricochet_paths",
           "ricochet_reach_margin", "run_closed_loop", "run_swing", "run_traverse", "shot_path",
           "swing_model", "swing_path", "swing_rows", "swing_to", "traverse_accuracy",
           "traverse_economy", "traverse_series", "traverse_tailored", "world_segments"]

"""Run directories: what a run writes, above the library that computes it.

The library (``model`` … ``ladder``) computes and returns values; this layer turns a
computed run into its directory — trajectory, summary beside the thesis's figures, plots,
resolved configs — and holds the resume rules every run directory follows. The commands
(``jaxbrach.commands``) call it and print.

* ``write_run`` / ``run_experiment`` — a single swing's directory (``_experiment``);
* ``animate_run`` — a run directory's stick-figure animation (``_animation``);
* ``strobe_frames`` / ``scene_bars`` — the postures and bars a strobe draws;
* ``brachiate`` — a ladder traverse's directory, checkpoint and resume (``_brachiate``);
* ``write_gait`` — a periodic gait's report (``_gait``), ``write_gait_family`` the gaits over
  the gap, ``write_gait_families`` every model's families in one report,
  ``write_economy`` the economy families (loss share against reach margin);
  ``write_ricochet_gait`` / ``write_ricochet_family`` the same for a ricochetal gait
  (``_ricochet_gait``);
* ``sweep`` — objective weights over a grid, run and reported (``_sweep``, thesis §5.7);
* ``file_hashes`` / ``check_inputs`` — the resume rules every run directory follows
  (``_resume``);
* ``write_integrate_run`` — an integrative-control run (``_integrate``, thesis Ch. 7);
* ``run_interactive`` — an interactive-control run replayed and written (``_interactive``,
  thesis §8.4).
"""

from ._animation import animate_run
from ._brachiate import brachiate
from ._experiment import (
    AFTER_GRASP,
    cut_at_grasp,
    run_experiment,
    scene_bars,
    strobe_frames,
    write_run,
)
from ._gait import write_economy, write_gait, write_gait_families, write_gait_family
from ._integrate import write_integrate_run
from ._interactive import run_interactive
from ._resume import check_inputs, file_hashes
from ._ricochet_gait import write_ricochet_family, write_ricochet_gait
from ._sweep import sweep

__all__ = ["AFTER_GRASP", "animate_run", "brachiate", "check_inputs", "cut_at_grasp",
           "file_hashes", "run_experiment", "run_interactive", "scene_bars", "strobe_frames",
           "sweep", "write_economy", "write_gait", "write_gait_families", "write_gait_family",
           "write_ricochet_family", "write_ricochet_gait",
           "write_integrate_run", "write_run"]

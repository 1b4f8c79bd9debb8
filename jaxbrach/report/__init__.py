"""The committed results reports (``jaxbrach report <name>``): each computes its tables
and returns their text; the command writes them.

* ``integrate_report`` — the integrative-control recipes beside thesis Table 8.1 (§8.5);
* ``tailored_report`` — tailored control beside Table 8.1 and the claims of §8.2;
* ``interactive_report`` — interactive control on its own beside Table 8.1 (§8.4);
* ``robustness_summary`` — every method on moved target bars, without and with a margin;
* ``transfer_report`` — tailored torques fitted onto control points (§7.1);
* ``convergence_report`` — every shipped result at its step and at half of it (§3.3);
* ``dt_convergence_report`` — the default RK4 step by a convergence study (§3.3);
* ``stage_edit_log`` — an interactive run's edit log from its plan (§6.3).
"""

from ._convergence import SECTIONS as CONVERGENCE_SECTIONS
from ._convergence import convergence_report
from ._dt import dt_convergence_report
from ._robustness import RUNS as ROBUSTNESS_RUNS
from ._robustness import robustness_run, robustness_summary
from ._stage import StagedLog, stage_edit_log
from ._tables import (
    TAILORED_PERTURB,
    integrate_recipes,
    integrate_report,
    interactive_configs,
    interactive_report,
    run_integrate_recipe,
    run_interactive_config,
    tailored_experiments,
    tailored_report,
    tailored_runs,
    tailored_scene_lines,
)
from ._transfer import DEFAULT_N as TRANSFER_N
from ._transfer import transfer_report

__all__ = ["CONVERGENCE_SECTIONS", "ROBUSTNESS_RUNS", "TAILORED_PERTURB", "TRANSFER_N",
           "StagedLog", "convergence_report", "dt_convergence_report", "integrate_recipes",
           "integrate_report", "interactive_configs", "interactive_report", "robustness_run",
           "robustness_summary", "run_integrate_recipe", "run_interactive_config",
           "stage_edit_log", "tailored_experiments", "tailored_report", "tailored_runs",
           "tailored_scene_lines", "transfer_report"]

"""Experiments of thesis Chapter 8: free swing (§8.1), tailored control (§8.2)."""

from ._accuracy import (
    ENERGY_TOLERANCE,
    TABLE_HEAD,
    TABLE_NOTE,
    accuracy_line,
    accuracy_warning,
    half_step_check,
    half_step_rollout,
    run_accuracy,
    summary_lines,
    table_cells,
    work_energy_residual,
    worst_of,
)
from ._convergence import TOLERANCES
from ._convergence import compare as half_step_compare
from ._convergence import measure as convergence_measure
from ._free_swing import (
    THESIS_FREE_SWING,
    ExperimentConfig,
    FreeSwingConfig,
    experiment_control,
    experiment_trajectory,
    half_step_trajectory,
    load_experiment,
    load_free_swing,
    located_features,
    peek_dtype,
    reference_marks,
    run_thesis_row,
    set_precision,
    thesis_summary,
)
from ._metrics import energy_series, palm_distance_series, swing_features
from ._report import TABLE_81, format_beyond, format_energy, joint_report, spin_note, table81_row

__all__ = ["ENERGY_TOLERANCE", "TABLE_81", "TABLE_HEAD", "TABLE_NOTE", "THESIS_FREE_SWING",
           "TOLERANCES",
           "ExperimentConfig", "FreeSwingConfig", "accuracy_line", "accuracy_warning",
           "convergence_measure", "energy_series", "experiment_control",
           "experiment_trajectory", "format_beyond", "format_energy", "half_step_check",
           "half_step_compare", "half_step_rollout", "half_step_trajectory", "joint_report",
           "load_experiment", "load_free_swing", "located_features", "palm_distance_series",
           "peek_dtype", "reference_marks", "run_accuracy", "run_thesis_row", "set_precision",
           "spin_note", "summary_lines", "swing_features", "table81_row", "table_cells",
           "thesis_summary", "work_energy_residual", "worst_of"]

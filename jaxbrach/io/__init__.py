"""Run directories: atomic writes, output checks, resolved configs, results tables
(``Table``: markdown and CSV from one description), plots, animations; and what a
benchmark records (the machine, timings with their cpu/wall, an earlier revision's code).

The plots (``save_figure``, ``subplots``, ``plot_*``), ``animate`` and ``frame_times``
load matplotlib with its non-interactive Agg backend, so they are imported on first use:
importing ``jaxbrach.io`` (as the interactive editor does) must leave the backend choice
to the caller.
"""

from ._files import (
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    prepare_output_dir,
    remove_orphans,
    save_npz,
    to_toml,
    write_json,
    written,
)
from ._table import Column, Table

_LAZY = {  # name -> module, imported on first use (module docstring)
    **{n: "_animate" for n in ("animate", "frame_times")},
    **{n: "_machine" for n in ("Timed", "got_cores", "machine_info", "machine_lines",
                               "md_table", "module_at_revision", "process_memory_mb",
                               "ratio_text", "reset_peak_memory", "rotated", "time_child",
                               "timed_call")},
    **{n: "_plots" for n in ("Circle", "colormaps", "place_labels", "plot_energy_distance",
                             "plot_strobe", "plot_strobe_stages", "save_figure", "subplots")},
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'jaxbrach.io' has no attribute {name!r}")


__all__ = ["Circle", "Column", "Table", "Timed", "animate", "atomic_path", "atomic_write_bytes",
           "atomic_write_text", "check_output_dir", "check_output_file", "colormaps",
           "frame_times", "got_cores", "machine_info", "machine_lines", "md_table",
           "module_at_revision", "place_labels", "plot_energy_distance", "plot_strobe",
           "plot_strobe_stages", "prepare_output_dir", "process_memory_mb", "ratio_text",
           "remove_orphans", "reset_peak_memory", "rotated", "save_figure", "save_npz", "subplots",
           "time_child", "timed_call", "to_toml", "write_json", "written"]

"""Run directories: atomic writes, output checks, resolved configs, plots, animations.

``animate`` and ``frame_times`` load matplotlib with its non-interactive Agg backend, so
they are imported on first use: importing ``jaxbrach.io`` (as the interactive editor does)
must leave the backend choice to the caller.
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
)


def __getattr__(name: str):
    if name in ("animate", "frame_times"):
        from . import _animate

        return getattr(_animate, name)
    raise AttributeError(f"module 'jaxbrach.io' has no attribute {name!r}")


__all__ = ["animate", "atomic_path", "atomic_write_bytes", "atomic_write_text",
           "check_output_dir", "check_output_file", "frame_times", "prepare_output_dir",
           "remove_orphans", "save_npz", "to_toml", "write_json"]

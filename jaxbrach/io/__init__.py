"""Run directories: atomic writes, output checks, resolved configs, plots, animations."""

from ._animate import animate, frame_times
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

__all__ = ["animate", "atomic_path", "atomic_write_bytes", "atomic_write_text",
           "check_output_dir", "check_output_file", "frame_times", "prepare_output_dir",
           "remove_orphans", "save_npz", "to_toml", "write_json"]

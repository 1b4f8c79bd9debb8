"""Run directories: atomic writes, output checks, resolved configs, plots."""

from ._files import (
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

__all__ = ["atomic_write_bytes", "atomic_write_text", "check_output_dir", "check_output_file",
           "prepare_output_dir", "remove_orphans", "save_npz", "to_toml", "write_json"]

"""Run directories: atomic writes, resolved configs, plots, animations."""

from ._animate import animate, frame_times
from ._files import (
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    save_npz,
    to_toml,
    write_json,
)

__all__ = ["animate", "atomic_path", "atomic_write_bytes", "atomic_write_text", "frame_times",
           "save_npz", "to_toml", "write_json"]

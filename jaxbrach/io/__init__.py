"""Run directories: atomic writes, resolved configs, plots."""

from ._files import atomic_write_bytes, atomic_write_text, save_npz, to_toml, write_json

__all__ = ["atomic_write_bytes", "atomic_write_text", "save_npz", "to_toml", "write_json"]

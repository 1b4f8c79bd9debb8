"""How the library's compiled work runs: batches split over the devices, the compiler
options of reverse-mode programs, one cache of built programs, and compiled programs'
memory handed back.

Process-wide settings (how many host devices, the compilation cache) are the command
line's (``jaxbrach._startup``); a Python program sets them itself before JAX starts.
"""

from ._compile import CPU_GRADIENT_OPTIONS, gradient_options
from ._devices import AXIS, batch_mesh, device_count, padded_size, shard_batch
from ._memory import drop_compiled_programs, release_memory
from ._programs import clear_programs, program, value_key

__all__ = ["AXIS", "CPU_GRADIENT_OPTIONS", "batch_mesh", "clear_programs", "device_count",
           "drop_compiled_programs", "gradient_options", "padded_size", "program",
           "release_memory", "shard_batch", "value_key"]

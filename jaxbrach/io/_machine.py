"""What a benchmark records about the machine it ran on."""

from __future__ import annotations

import os
import platform
import sys


def machine_info(**extra: str) -> dict:
    """CPU model, core count, platform and library versions (``extra`` adds more)."""
    import jax
    import jaxlib
    import numpy as np

    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": sys.version.split()[0],
            "platform": platform.platform(), "jax": jax.__version__,
            "jaxlib": jaxlib.__version__, "numpy": np.__version__,
            "jax_backend": jax.default_backend(), **extra}


def process_memory_mb(field: str = "VmRSS") -> float | None:
    """This process's resident memory now (``"VmRSS"``) or its high-water mark
    (``"VmHWM"``), in MB (2^20 bytes), from ``/proc/self/status``; None where that is not
    available (not Linux)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def reset_peak_memory() -> bool:
    """Reset the resident high-water mark (``VmHWM``) to the current size (Linux
    ``/proc/self/clear_refs``); False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False

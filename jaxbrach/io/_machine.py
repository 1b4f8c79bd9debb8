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

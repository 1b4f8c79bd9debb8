"""Process-wide JAX settings of the command line: host devices and the compilation cache.

Only ``jaxbrach`` (the CLI) applies these; the Python API leaves global settings to the
user. Both must be in place before JAX creates its backend (its first array or
compilation; importing ``jax`` alone does not create it), so ``cli.main`` applies them
right after parsing the arguments. When the backend already exists (``main`` called from
a Python program that has used JAX) nothing is changed.

Host devices (``--devices N``, environment ``JAXBRACH_DEVICES``; default: the cores this
process may run on). XLA's CPU backend is one device; it runs the batch of a ``vmap``
on one core. ``--xla_force_host_platform_device_count=N`` (added to ``XLA_FLAGS``)
splits the CPU into N devices, and batched work (``backend.shard_batch``) is divided
among them, one thread each. It changes nothing on GPU machines (their devices are the
GPUs) and is left alone when ``XLA_FLAGS`` already sets it and no ``--devices`` is given.

Compilation cache (``--no-cache``, environment ``JAXBRACH_CACHE``: a directory, or
``off``; default ``$XDG_CACHE_HOME/jaxbrach/jax``, else ``~/.cache/jaxbrach/jax``). JAX's
persistent compilation cache keeps the compiled programs on disk, keyed on the program,
the JAX/XLA version and the devices, so a second run of the same command skips their
compilation. It can be deleted at any time.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DEVICES_ENV = "JAXBRACH_DEVICES"
CACHE_ENV = "JAXBRACH_CACHE"
_FLAG = "--xla_force_host_platform_device_count"
#: programs compiling faster than this (s) are not written to the cache: most of the
#: start-up time of a run is many small programs (0.1-1 s each), so the default of 1 s
#: would leave most of it in place
CACHE_MIN_COMPILE_S = 0.0
_OFF = ("", "0", "off", "no", "false", "none")


def default_devices() -> int:
    """The number of cores this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "jaxbrach" / "jax"


def _jax_started() -> bool:
    if "jax" not in sys.modules:
        return False
    from jax._src import xla_bridge

    return xla_bridge.backends_are_initialized()


def parse_devices(text: str, source: str, field: str) -> int:
    """A device count ``1..1024`` from ``text``; else :class:`ConfigError` naming
    ``source`` and ``field``."""
    from ._errors import ConfigError

    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= 1024:
        raise ConfigError(source, field, "a whole number of devices in 1..1024", text)
    return n


def resolve_cache(no_cache: bool) -> Path | None:
    """The cache directory to use, or None (``--no-cache`` or ``JAXBRACH_CACHE=off``)."""
    if no_cache:
        return None
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return None if env.strip().lower() in _OFF else Path(env).expanduser()
    return default_cache_dir()


def configure(devices: int | None, no_cache: bool) -> dict:
    """Apply the settings (module docstring) unless JAX has started; returns what was set:
    ``{"devices": N or None, "cache": path or None, "applied": bool}``."""
    if devices is None and os.environ.get(DEVICES_ENV):
        devices = parse_devices(os.environ[DEVICES_ENV], "environment", DEVICES_ENV)
    flags = os.environ.get("XLA_FLAGS", "")
    if devices is None and _FLAG not in flags:
        devices = default_devices()
    cache = resolve_cache(no_cache)
    if _jax_started():
        return {"devices": None, "cache": None, "applied": False}
    if devices is not None:
        kept = [f for f in flags.split() if not f.startswith(_FLAG)]
        os.environ["XLA_FLAGS"] = " ".join(kept + [f"{_FLAG}={devices}"])
    if cache is not None:
        import jax

        jax.config.update("jax_compilation_cache_dir", str(cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return {"devices": devices, "cache": cache, "applied": True}

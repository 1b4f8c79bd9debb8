"""Memory of the compiled programs: handed back between a run's phases."""

from __future__ import annotations


def release_memory() -> None:
    """Hand freed heap memory back to the system (glibc ``malloc_trim``; elsewhere only a
    garbage collection). XLA's compiler frees most of what it allocates, but glibc keeps
    the pages in its arenas, so the resident size of a run that compiles program after
    program climbs by each compilation's peak; the searches call this between stages,
    before the next stage compiles."""
    import ctypes
    import gc

    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def drop_compiled_programs() -> None:
    """Drop every compiled JAX program of this process (``jax.clear_caches``, and the
    package's cache of built programs) and hand the
    memory back (:func:`release_memory`). ``compare`` calls this before its greedy phase
    and before each gradient method's batch, whose programs the earlier phases do not
    share: the executables of a 9-link phase and what their compilation left in glibc's
    arenas stay resident otherwise (results/bench/compare.md measures the difference). A
    program needed again compiles again (or comes from the persistent cache)."""
    import jax

    from ._programs import clear_programs

    clear_programs()
    jax.clear_caches()
    release_memory()

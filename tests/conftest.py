"""Physics tests run in float64 (switched on here, never inside the library)."""

import os

# The CLI (``cli.main``, which tests call in-process) would otherwise switch on the
# persistent compilation cache in the user's home and split the CPU into host devices
# when it is the first to start JAX: tests keep neither (tests/test_devices.py runs both
# in subprocesses with their own settings).
os.environ.setdefault("JAXBRACH_CACHE", "off")
os.environ.setdefault("JAXBRACH_DEVICES", "1")

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxbrach.backend import drop_compiled_programs  # noqa: E402
from jaxbrach.io._machine import process_memory_mb  # noqa: E402

jax.config.update("jax_enable_x64", True)

# Compiled programs accumulate over a session (~1.5 MB each; the default suite compiles
# ~1500, most of them small op-by-op programs that later modules reuse). Clearing JAX's
# caches after every module costs ~20 % more time in recompilation, so they are cleared
# after a module only once the process is larger than this (each worker then stays near
# it), and the freed memory is handed back. Measured with scripts/bench_suite.py on a
# quiet machine, back to back: 800 MB gave 153 s and a 1862 MB peak over pytest and its
# two workers, 1500 MB 161 s and 3073 MB; with 424 tests (tests/test_linesearch.py added)
# 800 MB gave 108 s and 2024 MB, 700 MB 112 s and 1819 MB. (``JAXBRACH_TEST_CLEAR_MB``
# overrides it.)
CLEAR_CACHES_ABOVE_MB = float(os.environ.get("JAXBRACH_TEST_CLEAR_MB", "700"))


@pytest.fixture(autouse=True, scope="module")
def _bounded_compilation_caches():
    yield
    rss = process_memory_mb("VmRSS")
    if rss is not None and rss > CLEAR_CACHES_ABOVE_MB:
        drop_compiled_programs()  # jax.clear_caches, gc, malloc_trim


@pytest.fixture
def rng():
    """A seeded NumPy generator: tests are deterministic."""
    return np.random.default_rng(20061214)


@pytest.fixture(scope="session", params=["three_link", "nine_link"])
def model(request):
    import jaxbrach

    return jaxbrach.load_model(request.param)

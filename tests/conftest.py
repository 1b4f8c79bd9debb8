"""Physics tests run in float64 (switched on here, never inside the library)."""

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture
def rng():
    """A seeded NumPy generator: tests are deterministic."""
    return np.random.default_rng(20061214)


@pytest.fixture(scope="session", params=["three_link", "nine_link"])
def model(request):
    import jaxbrach

    return jaxbrach.load_model(request.param)

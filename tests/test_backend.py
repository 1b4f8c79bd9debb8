"""The package's one cache of built programs (``jaxbrach.backend.program``)."""

import numpy as np

from jaxbrach.backend import clear_programs, program, value_key


def test_programs_are_shared_only_for_equal_values():
    built = []

    def build():
        built.append(1)
        return object()

    a = np.arange(3.0)
    k1 = ("t", value_key(a, {"x": np.float64(2.0)}))
    k2 = ("t", value_key(a.copy(), {"x": np.float64(2.0)}))  # equal values: the same key
    k3 = ("t", value_key(a + np.array([0, 0, 1e-12]), {"x": np.float64(2.0)}))  # one bit
    k4 = ("t", value_key(a.astype(np.float32), {"x": np.float64(2.0)}))  # another dtype
    assert k1 == k2 and len({k1, k3, k4}) == 3
    p = program(k1, build)
    assert program(k2, build) is p and len(built) == 1
    assert program(k3, build) is not p and len(built) == 2
    clear_programs()
    assert program(k1, build) is not p and len(built) == 3
    clear_programs()

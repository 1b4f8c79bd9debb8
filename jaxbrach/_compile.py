"""XLA compiler options of the programs that differentiate a rollout (issue 11 §4).

XLA's CPU backend has two code generators for its fused kernels: the MLIR "fusion
emitters" (the default) and the older LLVM IR emitters
(``xla_cpu_use_fusion_emitters=False``). Both compute the same operations; they may
contract or order floating-point operations differently (gradients agree to ~1e-14
relative). Measured on this project's programs:

* a 9-link FHC ``vmap(value_and_grad)`` over 1024 candidates compiles with a resident
  peak of 614 MB with the LLVM IR emitters against 1153 MB with the fusion emitters
  (268 MB of either is the imports and the problem; results/bench/memory.md, one process
  per row). Run times, interleaved in one process (scratch runs, not a committed
  benchmark; medians): batch 1024 2.45 s against 2.56 s (before the gesture chunks of
  ``search._gradient``), batch 64 0.164 s against 0.160 s, batch 6 0.056 s against
  0.042 s;
* forward rollouts ran 14-34 % *slower* with the LLVM IR emitters (scratch, interleaved in
  one process: 9-link, batch 1024, float64 and float32, one and two devices; bitwise the
  same states), so they keep XLA's defaults.

So the reverse-mode programs (the gradient searches' steps and evaluations) are compiled
with :func:`gradient_options`, and every other program with XLA's defaults. On other
backends (GPU, TPU) nothing is changed.
"""

from __future__ import annotations

from typing import Any

#: the options of :func:`gradient_options` on the CPU backend
CPU_GRADIENT_OPTIONS: dict[str, Any] = {"xla_cpu_use_fusion_emitters": False}


def gradient_options() -> dict[str, Any]:
    """Compiler options (``jax.jit(..., compiler_options=...)``) for a program that
    differentiates a rollout in reverse mode: :data:`CPU_GRADIENT_OPTIONS` when JAX's
    default backend is the CPU, else none. Reads the backend, so call it when the program
    is built (JAX's backend then starts, if it had not)."""
    import jax

    return dict(CPU_GRADIENT_OPTIONS) if jax.default_backend() == "cpu" else {}


__all__ = ["CPU_GRADIENT_OPTIONS", "gradient_options"]

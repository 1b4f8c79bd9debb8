"""XLA compiler options of the programs that differentiate a rollout.

XLA's CPU backend has two code generators for its fused kernels: the MLIR "fusion
emitters" (the default) and the older LLVM IR emitters
(``xla_cpu_use_fusion_emitters=False``). Both compute the same operations; they may
contract or order floating-point operations differently (gradients agree to rounding).
The LLVM IR emitters compile a batched ``vmap(value_and_grad)`` of a 9-link rollout with
about half the resident peak, at about the same run time, while forward rollouts run
slower with them (results/bench/memory.md and compile.md measure both). So the
reverse-mode programs (the gradient searches' steps and evaluations) are compiled with
:func:`gradient_options`, and every other program with XLA's defaults. On other backends
(GPU, TPU) nothing is changed.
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


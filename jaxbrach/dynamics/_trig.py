"""``sincos`` from adds, multiplies and selects, for the rollout's inner loop.

Why not ``jnp.sin``/``jnp.cos``: on XLA's CPU backend they lower to scalar libm
calls, one element at a time, and XLA duplicates each into every fused kernel
that consumes it. A profile of the 9-link RK4 rollout (issue 11) put 45-80 % of
the float64 time in libm's ``sincos``. Written as a polynomial, the same
function is plain arithmetic that XLA's loops vectorise (AVX2: 4 float64 or 8
float32 lanes) and that is cheap to duplicate into fusions; measured in
scripts/bench_rollout.py (results/bench/rollout.md, "formulation" section).

Method: Cody-Waite range reduction ``x = k pi/2 + r`` with ``|r| <= pi/4``
(``pi/2`` split in three parts whose leading ones have few enough bits that
``k * part`` is exact for ``|k| < 2**20``, i.e. ``|x| < 1.6e6`` rad in float64,
``|k| < 2**11`` in float32), then the Taylor series of sin and cos on ``r``
(on ``|r| <= pi/4`` the first omitted term is below 1e-19 in float64) and the
quadrant of ``k`` picking ``±sin r`` or ``±cos r``. Agrees with libm to a few
ulp (tests/test_dynamics.py). Differentiable: ``d sin = cos``, ``d cos = -sin``.
"""

from __future__ import annotations

from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

# pi to 60 decimals (exact enough for a three-part split of pi/2 in float64)
_PI = Fraction("3.141592653589793238462643383279502884197169399375105820974944")


def _split(value: Fraction, bits: int, parts: int, dtype) -> tuple[float, ...]:
    """``value`` as a sum of ``parts`` floats, all but the last with ``bits`` significant bits."""
    out = []
    rest = value
    for i in range(parts):
        f = float(rest)
        if i < parts - 1:
            m, e = np.frexp(f)
            f = float(np.ldexp(np.trunc(np.ldexp(m, bits)), e - bits))
        f = float(np.asarray(f, dtype))
        out.append(f)
        rest = rest - Fraction(f)
    return tuple(out)


# (pi/2 parts, number of sin terms after r, number of cos terms after 1) per dtype
_CONST = {
    np.dtype(np.float64): (_split(_PI / 2, 32, 3, np.float64), 8, 9),
    np.dtype(np.float32): (_split(_PI / 2, 12, 3, np.float32), 4, 5),
}


def _taylor(n_terms: int, first: int) -> list[float]:
    """Coefficients ``(-1)^j / (first + 2j)!`` for j = 1..n_terms (the series after its
    leading term)."""
    out, fact = [], Fraction(1)
    for k in range(1, first + 2 * n_terms + 1):
        fact *= k
        if k > first and (k - first) % 2 == 0:
            j = (k - first) // 2
            out.append(float((-1) ** j / fact))
    return out


@jax.custom_jvp
def sincos(x: Array) -> tuple[Array, Array]:
    """``(cos x, sin x)`` elementwise, float32 or float64, to a few ulp of libm.

    Exact range reduction needs ``|x| < 1.6e6`` rad (float64) or ``|x| < 3200`` rad
    (float32); beyond that accuracy degrades gracefully (no error is raised).
    Non-finite ``x`` gives NaN.
    """
    x = jnp.asarray(x)
    (p1, p2, p3), ns, nc = _CONST[np.dtype(x.dtype)]
    k = jnp.round(x * (2.0 / np.pi))
    r = ((x - k * p1) - k * p2) - k * p3
    r2 = r * r
    ps = 0.0
    for a in reversed(_taylor(ns, 1)):
        ps = a + r2 * ps
    pc = 0.0
    for a in reversed(_taylor(nc, 0)):
        pc = a + r2 * pc
    s = r + r * r2 * ps         # sin r, leading term kept exact
    c = 1.0 + r2 * pc           # cos r
    quad = k - 4.0 * jnp.floor(k * 0.25)  # k mod 4 in {0, 1, 2, 3}
    odd = (quad == 1.0) | (quad == 3.0)
    sin_x = jnp.where(odd, c, s)
    cos_x = jnp.where(odd, s, c)
    sin_x = jnp.where(quad >= 2.0, -sin_x, sin_x)
    cos_x = jnp.where((quad == 1.0) | (quad == 2.0), -cos_x, cos_x)
    return cos_x, sin_x


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    c, s = sincos(x)
    return (c, s), (-s * dx, c * dx)


def computed_once(*xs: Array) -> tuple[Array, ...]:
    """``xs`` unchanged, but computed once by XLA rather than once per consumer.

    XLA's CPU fusion copies *cheap* elementwise producers (add, multiply, select: all
    of :func:`sincos`) into every fused kernel that consumes them; an *expensive* op
    (divide, sqrt) it never duplicates. ``lax.optimization_barrier`` is removed before
    fusion, and a division by a loop-invariant 1 is rewritten as a multiply. So each
    value is divided by ``x * 0 + 1``, which is exactly 1 for finite ``x`` (NaN for
    non-finite ``x``, which stays non-finite either way) and which XLA cannot fold.
    Measured on the 9-link RK4 rollout (batch 1024, float64, ``compile().as_text()``):
    without it XLA made 30 copies of the polynomial per dynamics evaluation, with it 2
    (one kernel for cos, one for sin); the speed-up is in results/bench/rollout.md
    ("f64 no once" against "jax f64").
    """
    return tuple(x / (x * 0.0 + 1.0) for x in xs)


__all__ = ["computed_once", "sincos"]

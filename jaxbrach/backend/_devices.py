"""Batched work over every device: a 1-D mesh over the leading (batch) axis.

:func:`shard_batch` turns a batched function (candidates, grid points, rollouts along
axis 0) into one that splits that axis over ``jax.devices()``: the batch is padded to a
multiple of the device count (with copies of its first entry), each device runs the
function on its own contiguous slice (``jax.shard_map`` over a mesh with one axis,
:data:`AXIS`; no communication between devices), and the padding is dropped from the
result. One device: the function is called as it is. The same code therefore uses

* the CPU cores of one machine, once they are exposed as host devices (the CLI does this,
  ``jaxbrach --devices N``; in Python set ``XLA_FLAGS=--xla_force_host_platform_device_count=N``
  or ``jax.config.update("jax_num_cpu_devices", N)`` before JAX creates its backend);
* every GPU of a machine (``jax.devices()`` lists them);
* many hosts after ``jax.distributed.initialize()`` (``jax.devices()`` is then global;
  every process must call the function with the same inputs, and the result is gathered
  to every process).

Each device runs the single-device program on a narrower batch, so results equal the
single-device ones to rounding: bitwise for the greedy search's candidate costs
(tests/test_devices.py), while XLA may vectorise another batch width differently
(scripts/bench_devices.py measures it).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

AXIS = "batch"


def device_count() -> int:
    """Devices the batch is split over: ``jax.device_count()`` (every process's)."""
    return jax.device_count()


@functools.cache
def batch_mesh(n: int) -> Mesh:
    """The 1-D :class:`~jax.sharding.Mesh` of the first ``n`` devices, axis :data:`AXIS`."""
    return Mesh(np.asarray(jax.devices()[:n]), (AXIS,))


def padded_size(b: int, n: int | None = None) -> int:
    """``b`` rounded up to a multiple of ``n`` devices (default: all of them)."""
    n = device_count() if n is None else n
    return -(-b // n) * n


def _pad(x, extra: int):
    if extra == 0:
        return x
    if isinstance(x, np.ndarray) or np.isscalar(x):
        x = np.asarray(x)
        return np.concatenate([x, np.repeat(x[:1], extra, axis=0)])
    return jnp.concatenate([x, jnp.repeat(x[:1], extra, axis=0)])


def _to_host_global(out):
    """Gather arrays spread over several processes (multi-host) to every process."""
    leaves = jax.tree_util.tree_leaves(out)
    if all(getattr(x, "is_fully_addressable", True) for x in leaves):
        return out
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(out, tiled=True)


def shard_batch(fn: Callable, in_axes: int | None | Sequence[int | None] = 0, *,
                n_devices: int | None = None,
                compiler_options: dict | None = None) -> Callable:
    """``fn`` with the leading axis of its batched arguments split over the devices.

    ``fn(*args)`` must map batched arguments (leading axis B on every array leaf) to a
    pytree whose leaves all have leading axis B, each output row depending only on the
    same row of the inputs (a ``vmap``, typically). ``in_axes`` says per positional
    argument whether it is batched (``0``) or shared by every row (``None``); one value
    applies to all. The result is jitted. ``n_devices`` (default: every device, read at
    call time) limits the mesh. With one device this is ``jax.jit(fn)``.
    ``compiler_options``: XLA's, for every program compiled (``_compile``).
    """
    plain = jax.jit(fn, compiler_options=compiler_options)
    compiled: dict = {}

    def run(*args):
        axes = tuple(in_axes) if isinstance(in_axes, Sequence) else (in_axes,) * len(args)
        if len(axes) != len(args):
            raise ValueError(f"in_axes: expected one entry per argument ({len(args)}), got "
                             f"{len(axes)}")
        if any(a not in (0, None) for a in axes):
            raise ValueError(f"in_axes: expected 0 (batched) or None (shared), got {axes}")
        n = device_count() if n_devices is None else n_devices
        if n <= 1:
            return plain(*args)
        sizes = {np.shape(x)[0] for a, arg in zip(axes, args, strict=True) if a == 0
                 for x in jax.tree_util.tree_leaves(arg)}
        if len(sizes) != 1:
            raise ValueError(f"batched arguments: expected one leading size, got {sorted(sizes)}")
        b = sizes.pop()
        if b == 1:  # nothing to split
            return plain(*args)
        extra = padded_size(b, n) - b
        args = tuple(jax.tree.map(lambda x: _pad(x, extra), arg) if a == 0 else arg
                     for a, arg in zip(axes, args, strict=True))
        if n not in compiled:
            specs = tuple(PartitionSpec(AXIS) if a == 0 else PartitionSpec() for a in axes)
            compiled[n] = jax.jit(jax.shard_map(fn, mesh=batch_mesh(n), in_specs=specs,
                                                out_specs=PartitionSpec(AXIS), check_vma=False),
                                  compiler_options=compiler_options)
        out = _to_host_global(compiled[n](*args))
        return out if extra == 0 else jax.tree.map(lambda x: x[:b], out)

    run.__wrapped__ = fn
    return run


__all__ = ["AXIS", "batch_mesh", "device_count", "padded_size", "shard_batch"]

"""Independent runs spread over the devices: one worker thread per device (issue 11 §2-3).

A gradient run (``_gradient.gradient_search``) is a Python loop of jitted steps whose
next step depends on the last; runs of a ``compare`` or ``robustness`` do not depend on
each other. :func:`on_devices` gives every device a worker thread that takes the next
unstarted run from a shared queue and runs it to its end with that device as JAX's
default device (``jax.default_device`` is thread-local), so each run's steps execute on
its device while the other devices run theirs: JAX releases the GIL while a program
runs. On CPU, ``jaxbrach --devices N`` exposes the cores as host devices.

Every run computes what it computes alone: the same program, compiled for another
device of the same kind, on the same inputs (tests/test_devices.py: bitwise). Each
device compiles the programs once for itself (in parallel, on its own core).
One device (or one run): the runs execute in order in the calling thread.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import TypeVar

import jax

T = TypeVar("T")


def on_devices(tasks: dict[str, Callable[[], T]], *, devices: Sequence | None = None,
               should_stop: Callable[[], bool] | None = None) -> dict[str, T]:
    """``{label: task}`` -> ``{label: task()}``, the tasks spread over ``devices``
    (default ``jax.local_devices()``; module docstring). Tasks start in the order given;
    once ``should_stop()`` is true no further task starts (running ones end as their own
    ``should_stop`` checks decide) and the unstarted ones are missing from the result.
    An exception in a task is raised here after the running tasks end."""
    devices = list(jax.local_devices() if devices is None else devices)
    labels = list(tasks)
    out: dict[str, T] = {}
    if len(devices) <= 1 or len(labels) <= 1:
        for lab in labels:
            if should_stop is not None and should_stop():
                break
            out[lab] = tasks[lab]()
        return out
    lock = threading.Lock()
    errors: list[BaseException] = []

    def worker(dev) -> None:
        with jax.default_device(dev):
            while True:
                with lock:
                    if not labels or errors or (should_stop is not None and should_stop()):
                        return
                    lab = labels.pop(0)
                try:
                    res = tasks[lab]()
                except BaseException as e:  # noqa: BLE001 (re-raised in the caller)
                    with lock:
                        errors.append(e)
                    return
                with lock:
                    out[lab] = res

    threads = [threading.Thread(target=worker, args=(d,), daemon=True)
               for d in devices[:len(labels)]]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return {lab: out[lab] for lab in tasks if lab in out}


__all__ = ["on_devices"]

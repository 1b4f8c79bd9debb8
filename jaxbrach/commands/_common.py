"""What every command shares: where runs go, the ``--dt`` override, progress and accuracy
lines."""

from __future__ import annotations

import argparse
from pathlib import Path

#: where a command writes by default: ``results/runs/<name>`` under the current directory
RUNS = Path("results") / "runs"

DT_HELP = ("RK4 step in s (1e-5 to 0.05) replacing the config's ([solver] dt_s or dt_s, "
           "or the step it inherits) for the whole run, recorded in the run directory's "
           "resolved config (e.g. half of it, to check that a result is converged)")


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (``--dt -1``, ``nan`` and ``inf`` are refused
    with argparse's one-line usage error)."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite positive number, got {text!r}")
    return v


def experiment_path(ref: str, prefix: str) -> Path:
    """An experiment config path, or a model name resolved to ``<prefix>_<name>.toml``."""
    from .._configs import resolve_config

    return resolve_config(ref, "experiments", prefix=f"{prefix}_", field="<experiment>",
                          expected="an experiment .toml file or a model name with a shipped "
                          f"{prefix} config")


DT_HELP = ("RK4 step in s (1e-5 to 0.05) replacing the config's ([solver] dt_s or dt_s, "
           "or the step it inherits) for the whole run, recorded in the run directory's "
           "resolved config (e.g. half of it, to check that a result is converged)")


def dt_override(args):
    """``args.dt`` checked (a step in [1e-5, 0.05] s), or None."""
    if getattr(args, "dt", None) is None:
        return None
    from .._errors import ConfigError

    if not 1e-5 <= args.dt <= 0.05:
        raise ConfigError("command line", "--dt", "a step in [1e-5, 0.05] s", args.dt)
    return float(args.dt)


def print_accuracy(summary: dict) -> None:
    """The run's integration error, half-step check and warnings (``_accuracy``)."""
    from ..experiments import summary_lines

    for line in summary_lines(summary):
        print(line)

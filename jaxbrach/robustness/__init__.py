"""Robustness as a measurement: every method on perturbed scenes (``jaxbrach robustness``).

* ``parse_perturbations`` / ``Perturbation`` — ``--perturb`` specs (``_perturb``);
* ``batch_simulate`` — rollouts of many scenes, starts or models in one ``vmap``;
* ``run_searches`` — the searches of every method and scene in lockstep;
* ``measure`` / ``success`` — what is measured of a rollout, and when it succeeded.
"""

from ._perturb import FIELDS, Perturbation, parse_perturbations, perturbed_start
from ._run import (
    DEFAULT_SEARCHES,
    SEARCHES,
    batch_simulate,
    experiment_run,
    measure,
    plan_run,
    run_control,
    run_searches,
    success,
)

__all__ = ["DEFAULT_SEARCHES", "FIELDS", "SEARCHES", "Perturbation", "batch_simulate",
           "experiment_run", "measure", "parse_perturbations", "perturbed_start", "plan_run",
           "run_control", "run_searches", "success"]

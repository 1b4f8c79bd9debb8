"""Robustness as a measurement (issue 13): every method on perturbed scenes.

* ``parse_perturbations`` / ``Perturbation`` — ``--perturb`` specs (``_perturb``);
* ``robustness`` — the ``jaxbrach robustness`` command (``_run``);
* ``batch_simulate`` — rollouts of many scenes, starts or models in one ``vmap``.
"""

from ._perturb import FIELDS, Perturbation, parse_perturbations, perturbed_start
from ._run import batch_simulate, measure, robustness

__all__ = ["FIELDS", "Perturbation", "batch_simulate", "measure", "parse_perturbations",
           "perturbed_start", "robustness"]

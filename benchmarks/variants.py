"""The controller variants the benchmarks compare: shipped definitions, some fields replaced.

Each variant is a definition of ``controllers/`` (:meth:`ControllerDefinition.load`) with
documented fields replaced (:func:`dataclasses.replace`); :func:`definition` gives it, named
after the variant, for :func:`raven_wbc.experiments.run.run`. The HQP's solver shortcut is a
setting of the built controller (:attr:`HQPController.shortcut`), not a definition field: the
one variant that turns it off is built with :func:`controller`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from raven_wbc.controllers.definition import ControllerDefinition
from raven_wbc.core.contact import ContactState
from raven_wbc.core.model import RobotModel
from raven_wbc.experiments.run import build
from raven_wbc.experiments.scenario import Scenario

NODIAG = {"diagnostics": False}
# label: (shipped definition, its fields replaced, HQPController.shortcut, what differs)
VARIANTS: dict[str, tuple[str, dict[str, Any], bool, str]] = {
    "nullspace": ("nullspace", {}, True, "paper cascade, standard recursion (N_{i-1})"),
    "nullspace_printed": ("nullspace_printed", {}, True, "paper cascade, recursion as printed"),
    "nullspace_nodiag": ("nullspace", NODIAG, True, "nullspace with diagnostics=False"),
    "nullspace_printed_nodiag": ("nullspace_printed", NODIAG, True, "diagnostics=False"),
    "hqp_proxqp": ("hqp", {}, True, "controllers/hqp.toml, shortcut on (default)"),
    "hqp_proxqp_noshortcut": ("hqp", {}, False, "hqp, every level through ProxQP"),
    "hqp_daqp_native": ("hqp_daqp_native", {}, True, "DAQP hierarchical"),
    "hqp_weighted": ("hqp_weighted", {}, True, "one weighted QP (ProxQP), not strict"),
    "hqp_paper_order": ("hqp_paper_order", {}, True, "HQP with the paper's task order"),
    "hqp_qpsolvers_daqp": ("hqp", {"backend": "qpsolvers:daqp"}, True, "hqp, qpsolvers daqp"),
    "hqp_qpsolvers_quadprog": ("hqp", {"backend": "qpsolvers:quadprog"}, True, "quadprog"),
    "hqp_qpsolvers_osqp": ("hqp", {"backend": "qpsolvers:osqp"}, True, "hqp, qpsolvers osqp"),
    "hqp_qpsolvers_daqp_eps1e-6": (
        "hqp",
        {"backend": "qpsolvers:daqp", "regularization.epsilon": 1e-6},
        True,
        "qpsolvers daqp with the Tikhonov epsilon raised 1e-10 -> 1e-6",
    ),
}


def definition(label: str, **changes: Any) -> ControllerDefinition:
    """Variant ``label``'s definition (named ``label``), with further ``changes``.

    A change ``"a.b"`` replaces field b of the definition's field a (``regularization``).
    """
    base, own, _, _ = VARIANTS[label]
    d = ControllerDefinition.load(base)
    for key, value in {**own, **changes}.items():
        name, _, sub = key.partition(".")
        d = replace(d, **{name: replace(getattr(d, name), **{sub: value}) if sub else value})
    return replace(d, name=label)


def note(label: str) -> str:
    """What variant ``label`` changes."""
    return VARIANTS[label][3]


def controller(
    label: str, scenario: Scenario, robot: RobotModel, q0: np.ndarray, contact0: ContactState
) -> Any:
    """Variant ``label``'s controller for ``scenario`` on ``robot`` (the model it believes)."""
    _, built = build(scenario, robot, definition(label), q0, contact0)
    if hasattr(built, "shortcut"):
        built.shortcut = VARIANTS[label][2]
    return built

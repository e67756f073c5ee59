"""raven_wbc: whole-body control of legged robots that jump into flight.

A robot (:mod:`raven_wbc.robots`: the shipped bird-inspired drone, example-robot-data robots,
any Pinocchio model with named feet), a behaviour (:mod:`raven_wbc.experiments.behaviour`,
following a :mod:`raven_wbc.references` reference), a controller
(:mod:`raven_wbc.controllers`: a strict-priority HQP, the null-space cascade) and the
simulator (:mod:`raven_wbc.sim`), joined by one run (:func:`raven_wbc.experiments.run`).

The names below are imported on first use (PEP 562): ``import raven_wbc`` and the
``raven-wbc`` command start without loading Pinocchio, so that Ctrl-C or a bad argument is
answered at once; the exceptions are always loaded.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from raven_wbc.exceptions import (
    ConfigError,
    ControlDesignError,
    DynamicsError,
    FrameNotFoundError,
    InfeasibleStackError,
    ModelError,
    OutputError,
    QPError,
    RavenError,
    SimulationError,
    StateError,
    TerrainCollisionError,
    UnknownNameError,
)

if TYPE_CHECKING:
    from raven_wbc.core.actuators import ActuatorModel, TorqueBounds
    from raven_wbc.core.contact import (
        ContactConstraints,
        ContactState,
        Element,
        FootContact,
        Phase,
        contact_constraints,
        initial_contact,
    )
    from raven_wbc.core.dynamics import (
        ConstrainedDynamics,
        DynamicsTerms,
        compute_terms,
        constrained_dynamics,
        impact_map,
        unilateral_dynamics,
    )
    from raven_wbc.core.feet import Foot, JointStop
    from raven_wbc.core.forces import ExternalForceModel, ExternalForces
    from raven_wbc.core.model import RobotModel
    from raven_wbc.core.terrain import Terrain, TerrainPiece
    from raven_wbc.robots.legged import ContactPoint, legged_robot

__version__ = "0.1.0"

_LAZY = {
    "ActuatorModel": "raven_wbc.core.actuators",
    "ConstrainedDynamics": "raven_wbc.core.dynamics",
    "ContactConstraints": "raven_wbc.core.contact",
    "ContactPoint": "raven_wbc.robots.legged",
    "ContactState": "raven_wbc.core.contact",
    "DynamicsTerms": "raven_wbc.core.dynamics",
    "Element": "raven_wbc.core.contact",
    "ExternalForceModel": "raven_wbc.core.forces",
    "ExternalForces": "raven_wbc.core.forces",
    "Foot": "raven_wbc.core.feet",
    "FootContact": "raven_wbc.core.contact",
    "JointStop": "raven_wbc.core.feet",
    "Phase": "raven_wbc.core.contact",
    "RobotModel": "raven_wbc.core.model",
    "Terrain": "raven_wbc.core.terrain",
    "TerrainPiece": "raven_wbc.core.terrain",
    "TorqueBounds": "raven_wbc.core.actuators",
    "compute_terms": "raven_wbc.core.dynamics",
    "constrained_dynamics": "raven_wbc.core.dynamics",
    "contact_constraints": "raven_wbc.core.contact",
    "impact_map": "raven_wbc.core.dynamics",
    "initial_contact": "raven_wbc.core.contact",
    "legged_robot": "raven_wbc.robots.legged",
    "unilateral_dynamics": "raven_wbc.core.dynamics",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is not None:
        return getattr(importlib.import_module(module), name)
    try:  # a submodule, e.g. raven_wbc.core after a bare ``import raven_wbc``
        return importlib.import_module(f"raven_wbc.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"raven_wbc.{name}":
            raise
        raise AttributeError(f"module 'raven_wbc' has no attribute {name!r}") from None


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "ActuatorModel",
    "ConfigError",
    "ConstrainedDynamics",
    "ContactConstraints",
    "ContactPoint",
    "ContactState",
    "ControlDesignError",
    "DynamicsError",
    "DynamicsTerms",
    "Element",
    "ExternalForceModel",
    "ExternalForces",
    "Foot",
    "FootContact",
    "FrameNotFoundError",
    "InfeasibleStackError",
    "JointStop",
    "ModelError",
    "OutputError",
    "Phase",
    "QPError",
    "RavenError",
    "RobotModel",
    "SimulationError",
    "StateError",
    "Terrain",
    "TerrainCollisionError",
    "TerrainPiece",
    "TorqueBounds",
    "UnknownNameError",
    "__version__",
    "compute_terms",
    "constrained_dynamics",
    "contact_constraints",
    "impact_map",
    "initial_contact",
    "legged_robot",
    "unilateral_dynamics",
]

"""raven_wbc: whole-body control research on RAVEN, a bird-inspired jumping drone.

The names below are imported on first use (PEP 562): ``import raven_wbc`` and the
``raven-wbc`` command start without loading Pinocchio, so that Ctrl-C or a bad argument is
answered at once; the exceptions are always loaded.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from raven_wbc.exceptions import (
    ConfigError,
    DynamicsError,
    FrameNotFoundError,
    InfeasibleStackError,
    ModelError,
    OutputError,
    QPError,
    RavenError,
    SimulationError,
    StateError,
    UnknownNameError,
)

if TYPE_CHECKING:
    from raven_wbc.actuators import ActuatorModel, TorqueBounds
    from raven_wbc.contact import (
        ContactConstraints,
        ContactState,
        Element,
        FootContact,
        Phase,
        contact_constraints,
        initial_contact,
    )
    from raven_wbc.dynamics import (
        ConstrainedDynamics,
        DynamicsTerms,
        compute_terms,
        constrained_dynamics,
        impact_map,
        unilateral_dynamics,
    )
    from raven_wbc.feet import Foot, JointStop, RavenFoot
    from raven_wbc.forces import ExternalForces, external_forces, spring_torques
    from raven_wbc.model import RavenModel, RobotModel, load_raven
    from raven_wbc.params import RavenParams, parameter_table

__version__ = "0.1.0"

_LAZY = {
    "ActuatorModel": "raven_wbc.actuators",
    "ConstrainedDynamics": "raven_wbc.dynamics",
    "ContactConstraints": "raven_wbc.contact",
    "ContactState": "raven_wbc.contact",
    "DynamicsTerms": "raven_wbc.dynamics",
    "Element": "raven_wbc.contact",
    "ExternalForces": "raven_wbc.forces",
    "Foot": "raven_wbc.feet",
    "FootContact": "raven_wbc.contact",
    "JointStop": "raven_wbc.feet",
    "Phase": "raven_wbc.contact",
    "RavenFoot": "raven_wbc.feet",
    "RavenModel": "raven_wbc.model",
    "RavenParams": "raven_wbc.params",
    "RobotModel": "raven_wbc.model",
    "TorqueBounds": "raven_wbc.actuators",
    "compute_terms": "raven_wbc.dynamics",
    "constrained_dynamics": "raven_wbc.dynamics",
    "contact_constraints": "raven_wbc.contact",
    "external_forces": "raven_wbc.forces",
    "impact_map": "raven_wbc.dynamics",
    "initial_contact": "raven_wbc.contact",
    "load_raven": "raven_wbc.model",
    "parameter_table": "raven_wbc.params",
    "spring_torques": "raven_wbc.forces",
    "unilateral_dynamics": "raven_wbc.dynamics",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is not None:
        return getattr(importlib.import_module(module), name)
    try:  # a submodule, e.g. raven_wbc.model after a bare ``import raven_wbc``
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
    "ContactState",
    "DynamicsError",
    "DynamicsTerms",
    "Element",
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
    "RavenFoot",
    "RavenModel",
    "RavenParams",
    "RobotModel",
    "SimulationError",
    "StateError",
    "TorqueBounds",
    "UnknownNameError",
    "__version__",
    "compute_terms",
    "constrained_dynamics",
    "contact_constraints",
    "external_forces",
    "impact_map",
    "initial_contact",
    "load_raven",
    "parameter_table",
    "spring_torques",
    "unilateral_dynamics",
]

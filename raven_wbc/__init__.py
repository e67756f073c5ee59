"""raven_wbc: whole-body control research on RAVEN, a bird-inspired jumping drone."""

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
from raven_wbc.exceptions import (
    ConfigError,
    DynamicsError,
    FrameNotFoundError,
    InfeasibleStackError,
    ModelError,
    QPError,
    RavenError,
    SimulationError,
    StateError,
    UnknownNameError,
)
from raven_wbc.feet import Foot, JointStop, RavenFoot
from raven_wbc.forces import ExternalForces, external_forces, spring_torques
from raven_wbc.model import RavenModel, RobotModel, load_raven
from raven_wbc.params import RavenParams, parameter_table

__version__ = "0.1.0"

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

"""RAVEN, the bird-inspired drone that jumps into flight (Shin et al.), as a robot package.

Its parameters (:mod:`~raven_wbc.robots.raven.params`, each given by the paper or assumed),
the URDF generated from them (:mod:`~raven_wbc.robots.raven.urdf`), the planar and 3D models
(:mod:`~raven_wbc.robots.raven.model`), springs, thrust and aerodynamics as its external-force
model (:mod:`~raven_wbc.robots.raven.forces`), the jumping take-off behaviour
(:mod:`~raven_wbc.robots.raven.takeoff`), its scenario options, summary, plots and drawing.

>>> from raven_wbc.robots.raven import load_raven
>>> robot = load_raven("planar")                          # doctest: +SKIP
>>> forces = robot.external_force_model(throttle=0.9)     # doctest: +SKIP

The names below are imported on first use, so that ``python -m`` runs the generators
(``raven_wbc.robots.raven.urdf``, ``raven_wbc.robots.raven.assumptions``) cleanly.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from raven_wbc.robots.raven.forces import RavenForces
    from raven_wbc.robots.raven.model import RavenFoot, RavenModel, load_raven
    from raven_wbc.robots.raven.params import RavenParams, parameter_table

_LAZY = {
    "RavenFoot": "raven_wbc.robots.raven.model",
    "RavenForces": "raven_wbc.robots.raven.forces",
    "RavenModel": "raven_wbc.robots.raven.model",
    "RavenParams": "raven_wbc.robots.raven.params",
    "load_raven": "raven_wbc.robots.raven.model",
    "parameter_table": "raven_wbc.robots.raven.params",
}

__all__ = [
    "RavenFoot",
    "RavenForces",
    "RavenModel",
    "RavenParams",
    "load_raven",
    "parameter_table",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)

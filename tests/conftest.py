"""Shared fixtures: the planar and 3D RAVEN models, a seeded rng, random states.

Random states draw joint angles uniformly inside the joint limits, a random base pose (any
pitch in the planar model, any orientation in 3D) and random velocities, from a generator
seeded per test so that every failure is reproducible.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from raven_wbc.core.model import RobotModel
from raven_wbc.robots.raven.model import load_raven

SEED = 20240611

RandomState = Callable[..., tuple[np.ndarray, np.ndarray]]


@pytest.fixture(scope="session")
def planar() -> RobotModel:
    return load_raven("planar")


@pytest.fixture(scope="session")
def robot3d() -> RobotModel:
    return load_raven("3d")


@pytest.fixture(params=["planar", "3d"])
def robot(request: pytest.FixtureRequest, planar: RobotModel, robot3d: RobotModel) -> RobotModel:
    """Each test using it runs on both models."""
    return planar if request.param == "planar" else robot3d


@pytest.fixture
def rng(request: pytest.FixtureRequest) -> np.random.Generator:
    """A generator seeded from the test's name: reproducible, different per test."""
    salt = sum(ord(c) * (i + 1) for i, c in enumerate(request.node.name)) % 100_000
    return np.random.default_rng(SEED + salt)


def random_configuration(robot: RobotModel, rng: np.random.Generator) -> np.ndarray:
    """Joint angles uniform within their limits, random base pose."""
    model = robot.model
    q = np.zeros(robot.nq)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    if robot.kind == "planar":
        q[:2] = rng.uniform(-1.0, 1.0, 2)
        q[2] = rng.uniform(-np.pi, np.pi)
        start = 3
    else:
        q[:3] = rng.uniform(-1.0, 1.0, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        start = 7
    q[start:] = rng.uniform(lo[start:], hi[start:])
    return q


def random_velocity(robot: RobotModel, rng: np.random.Generator, scale: float = 2.0) -> np.ndarray:
    return scale * rng.normal(size=robot.nv)


@pytest.fixture
def random_state(rng: np.random.Generator) -> RandomState:
    """``random_state(robot)`` -> (q, v), drawn from the test's seeded generator."""

    def draw(robot: RobotModel, scale: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
        return random_configuration(robot, rng), random_velocity(robot, rng, scale)

    return draw

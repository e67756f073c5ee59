"""The HQP's decision variables and their index layout, fixed when the controller is built."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from raven_wbc.core.contact import max_constraint_rows, max_friction_rows, max_support_rows
from raven_wbc.core.model import RobotModel


class DecisionSpace(NamedTuple):
    """Sizes and offsets of ``x = (qddot, tau, f)``.

    ``f`` is padded to the largest contact-row count of the robot's feet, so that every QP
    keeps its size across contact phases (unused force slots are held at 0).

    Attributes:
        nv: velocity size (qddot occupies ``x[:nv]``), rad/s^2 or m/s^2.
        na: number of actuated joints (tau occupies ``x[nv:nv + na]``), N m.
        m_max: force slots (``x[nv + na:]``), N or N m.
        n_friction: largest friction-pyramid row count.
        n_support: largest support-row count (the soles' hull edges; 0 without soles).
        actuated_v: velocity indices of the actuated joints.
        actuated_q: configuration indices of the actuated joints.
    """

    nv: int
    na: int
    m_max: int
    n_friction: int
    actuated_v: np.ndarray
    actuated_q: np.ndarray
    n_support: int = 0

    @classmethod
    def of(cls, robot: RobotModel) -> DecisionSpace:
        """The layout for ``robot``'s feet (the body contacts are the simulator's only)."""
        return cls(
            robot.nv,
            len(robot.actuated_v),
            max_constraint_rows(robot),
            max_friction_rows(robot),
            np.asarray(robot.actuated_v, dtype=int),
            np.asarray(robot.actuated_q, dtype=int),
            max_support_rows(robot),
        )

    @property
    def n(self) -> int:
        """Number of decision variables."""
        return self.nv + self.na + self.m_max

    @property
    def tau(self) -> slice:
        """Slice of the torques in x."""
        return slice(self.nv, self.nv + self.na)

    @property
    def force_offset(self) -> int:
        """Index of the first force slot in x."""
        return self.nv + self.na

"""Feet: the points of a robot that touch the ground, and an optional one-sided joint stop.

A foot has one or two ground-contact *points* (frames), each a contact :class:`Element`:

* a toe on a passive joint: ``JOINT_POINT`` (the toe joint) and ``TIP`` (the toe tip), plus the
  ``STOP`` of that joint (its maximum deflection, where the foot starts to pivot);
* a point foot (solo12, bolt): one point, its ``TIP``;
* a line foot (a biped's sole seen as its heel-toe line): ``JOINT_POINT`` = heel, ``TIP`` = toe.

Contact phases (:class:`raven_wbc.core.contact.Phase`) are sets of these elements.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Element(str, Enum):
    """A unilateral contact element of a foot."""

    JOINT_POINT = "joint_point"
    TIP = "tip"
    STOP = "stop"
    LIMIT = "limit"
    """A joint's position limit reached (not a foot's: :attr:`RobotModel.joint_stops`)."""


@dataclass(frozen=True)
class JointStop:
    """A one-sided stop on a joint coordinate, pushed back when reached.

    ``side = +1`` is an upper stop (``q <= position``), ``side = -1`` a lower one
    (``q >= position``).

    Attributes:
        q: index of the coordinate in q.
        v: index of its rate in v.
        position: the stop (rad, or m for a prismatic joint).
        side: +1 (upper) or -1 (lower).
        joint: the joint's name (for events; may be empty).
    """

    q: int
    v: int
    position: float
    side: int = 1
    joint: str = ""

    def excess(self, q: float) -> float:
        """How far ``q`` (the coordinate's value) is beyond the stop; <= 0 inside."""
        return self.side * (q - self.position)

    @property
    def label(self) -> str:
        """``"upper"`` or ``"lower"``."""
        return "upper" if self.side > 0 else "lower"

    @property
    def name(self) -> str:
        """``"<joint>.<upper|lower>"``, e.g. ``"ankle.lower"`` (the element of its events)."""
        return f"{self.joint}.{self.label}"


@dataclass(frozen=True, kw_only=True)
class Foot:
    """A foot: its name, ground-contact points and optional joint stop.

    Attributes:
        name: foot name (``left``, ``FL``...).
        points: (element, frame id) of each ground-contact point, in row order.
        stop: the foot's joint stop (a passive toe's), or None.
    """

    name: str
    points: tuple[tuple[Element, int], ...]
    stop: JointStop | None = None

    @property
    def elements(self) -> frozenset[Element]:
        """Every element this foot has (its points and its stop)."""
        own = {e for e, _ in self.points}
        return frozenset(own | ({Element.STOP} if self.stop is not None else set()))

    def frame(self, element: Element) -> int:
        """Frame id of one of the foot's points."""
        for e, fid in self.points:
            if e is element:
                return fid
        raise KeyError(f"foot {self.name!r} has no {element.value} point")

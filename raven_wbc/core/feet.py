"""Feet: the points of a robot that touch the ground, and an optional one-sided joint stop.

A foot is a set of ground-contact *points* (frames), each a contact element:

* a toe on a passive joint: ``JOINT_POINT`` (the toe joint) and ``TIP`` (the toe tip), plus the
  ``STOP`` of that joint (its maximum deflection, where the foot starts to pivot);
* a point foot (solo12, bolt): one point, its ``TIP``;
* a line foot (a biped's sole seen as its heel-toe line): ``JOINT_POINT`` = heel, ``TIP`` = toe;
* a many-point foot (a flat sole given as its corners): three or more points on one rigid
  body, in one plane, each a :class:`SolePoint` (its index among the foot's points). The
  points' coordinates in that plane are the foot's :attr:`Foot.sole`.

Contact phases (:class:`raven_wbc.core.contact.Phase`) are sets of these elements; a
many-point foot's are named by :func:`raven_wbc.core.contact.phase_name`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from raven_wbc.exceptions import ModelError


class Element(str, Enum):
    """A unilateral contact element of a foot."""

    JOINT_POINT = "joint_point"
    TIP = "tip"
    STOP = "stop"
    LIMIT = "limit"
    """A joint's position limit reached (not a foot's: :attr:`RobotModel.joint_stops`)."""


@dataclass(frozen=True, order=True)
class SolePoint:
    """One point of a many-point foot: a contact element like ``TIP``, named by its index.

    Attributes:
        index: the point's index among its foot's points (0-based, the order they were given).
        count: how many points the foot has (so that a phase of all of them reads ``FLAT``).
    """

    index: int
    count: int

    @property
    def value(self) -> str:
        """``"point<index>"``: the element's name in events and row names."""
        return f"point{self.index}"


ContactElement = Element | SolePoint
"""A contact element: one of :class:`Element` or a :class:`SolePoint`."""

POINT_ELEMENTS_OF_LINE = (Element.JOINT_POINT, Element.TIP)
"""The elements of a two-point foot's points, in order (heel or toe joint point, then tip)."""


def point_slot(element: ContactElement) -> int:
    """Index of a point element among a foot's point slots (the log's layout).

    ``JOINT_POINT`` is 0 and ``TIP`` 1 (a point foot's one point keeps slot 1, as in the
    two-point layout); a :class:`SolePoint` is its index.

    Raises:
        ModelError: ``element`` is not a point (``STOP``, ``LIMIT``).
    """
    if isinstance(element, SolePoint):
        return element.index
    if element is Element.JOINT_POINT:
        return 0
    if element is Element.TIP:
        return 1
    raise ModelError(f"{element.value} is not a ground-contact point")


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

    A foot has one point (``TIP``), two (``JOINT_POINT``, ``TIP``) or three and more (each a
    :class:`SolePoint`, on one rigid body and in one plane: a flat sole).

    Attributes:
        name: foot name (``left``, ``FL``...).
        points: (element, frame id) of each ground-contact point, in row order.
        stop: the foot's joint stop (a passive toe's), or None.
        sole: for a many-point foot, each point's coordinates (m) in the plane of its points
            (any origin and in-plane axes: only distances within the plane are used); empty
            for one- and two-point feet. :class:`~raven_wbc.core.model.RobotModel` fills it
            from the model when it is not given.

    Raises:
        ModelError: no points, repeated elements, or a mix of :class:`SolePoint` and named
            elements, or sole points that are not ``SolePoint(k, n)`` for k = 0 .. n - 1.
    """

    name: str
    points: tuple[tuple[ContactElement, int], ...]
    stop: JointStop | None = None
    sole: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        elements = [e for e, _ in self.points]
        if not elements:
            raise ModelError(f"foot {self.name!r} has no contact point")
        if len(set(elements)) != len(elements):
            raise ModelError(f"foot {self.name!r} repeats a contact element: {elements}")
        sole = [e for e in elements if isinstance(e, SolePoint)]
        if not sole:
            if len(elements) > 2 or any(e not in POINT_ELEMENTS_OF_LINE for e in elements):
                raise ModelError(
                    f"foot {self.name!r}: named points are one TIP or JOINT_POINT and TIP, got "
                    f"{[e.value for e in elements]}; a foot of three or more points uses "
                    "SolePoint elements"
                )
            if self.sole:
                raise ModelError(f"foot {self.name!r}: only a many-point foot has a sole")
            return
        n = len(elements)
        if len(sole) != n or n < 3 or sole != [SolePoint(k, n) for k in range(n)]:
            raise ModelError(
                f"foot {self.name!r}: the points of a many-point foot (three or more) are "
                f"SolePoint(k, {n}) for k = 0 .. {n - 1} in order, got {elements}"
            )
        if self.sole and len(self.sole) != n:
            raise ModelError(
                f"foot {self.name!r}: sole has {len(self.sole)} coordinates, the foot {n} points"
            )

    @property
    def many_points(self) -> bool:
        """True for a foot of three or more points (:class:`SolePoint` elements)."""
        return isinstance(self.points[0][0], SolePoint)

    @property
    def elements(self) -> frozenset[ContactElement]:
        """Every element this foot has (its points and its stop)."""
        own: set[ContactElement] = {e for e, _ in self.points}
        return frozenset(own | ({Element.STOP} if self.stop is not None else set()))

    def frame(self, element: ContactElement) -> int:
        """Frame id of one of the foot's points."""
        for e, fid in self.points:
            if e is element:
                return fid
        raise KeyError(f"foot {self.name!r} has no {element.value} point")

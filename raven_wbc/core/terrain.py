"""Terrain: the base ground plus rectangular pieces at their own height (boxes and gaps).

The ground is the plane ``z = base_height`` except over each :class:`TerrainPiece`, an
axis-aligned rectangle ``x_min <= x <= x_max``, ``y_min <= y <= y_max`` (the y range may be
unbounded, as for the planar model) whose surface is the horizontal plane ``z = height``:

* a *box* (``height`` above the base ground): a block to jump onto, e.g. the paper's 26 cm
  obstacle;
* a *gap* (``height`` below it): a pit of finite depth, e.g. the paper's 11.5 cm gap to hop
  over; its floor is a surface like any other.

:meth:`Terrain.height_at` is the surface height under a point: the highest piece whose closed
rectangle holds it, so an edge belongs to the higher side (a foot exactly on a gap's rim
stands on the rim). Pieces may not overlap (touching edges are fine).

What the contact model does with it (:class:`~raven_wbc.sim.simulator.Simulator`): a point
that crosses the surface under it moving down touches down on that surface; a point that ends
a step under the surface of a piece it was already below at the step's start came in from the
side (a box's wall, a gap's far wall). The model has no vertical walls, so that is a
:class:`~raven_wbc.exceptions.TerrainCollisionError`, not a result. A foot rests on one surface:
a point of it touching down on another (a foot across an edge) is an error too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from raven_wbc.exceptions import ConfigError

KINDS = ("box", "gap")
"""The kinds of terrain piece."""


@dataclass(frozen=True)
class TerrainPiece:
    """An axis-aligned rectangle of ground at its own height.

    Attributes:
        name: the piece's name (in errors and events).
        kind: ``"box"`` (surface above the base ground) or ``"gap"`` (below it).
        x_range: (x_min, x_max) of the rectangle, world frame (m), finite.
        y_range: (y_min, y_max) (m); ``(-inf, inf)`` for a piece across the whole width.
        height: the surface's height, world frame (m): a box's top, a gap's floor.
    """

    name: str
    kind: str
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    height: float

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(
                f"terrain piece {self.name!r}: kind {self.kind!r} is not one of {', '.join(KINDS)}"
            )
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        if not (math.isfinite(x0) and math.isfinite(x1) and x0 < x1):
            raise ConfigError(
                f"terrain piece {self.name!r}: x range [{x0}, {x1}] must be finite with "
                "x_min < x_max (m)"
            )
        if math.isnan(y0) or math.isnan(y1) or not y0 < y1:
            raise ConfigError(
                f"terrain piece {self.name!r}: y range [{y0}, {y1}] must have y_min < y_max "
                "(m; infinite bounds allowed)"
            )
        if not math.isfinite(self.height):
            raise ConfigError(f"terrain piece {self.name!r}: height {self.height} is not finite")

    def contains(self, x: float, y: float) -> bool:
        """True if (x, y) (m) is in the closed rectangle."""
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        return x0 <= x <= x1 and y0 <= y <= y1

    def overlaps(self, other: TerrainPiece) -> bool:
        """True if the open rectangles intersect (shared edges do not count)."""
        (a0, a1), (b0, b1) = self.x_range, other.x_range
        (c0, c1), (d0, d1) = self.y_range, other.y_range
        return a0 < b1 and b0 < a1 and c0 < d1 and d0 < c1


@dataclass(frozen=True)
class Terrain:
    """The base ground plane and the pieces over it.

    Attributes:
        pieces: boxes and gaps (validated: a box above the base, a gap below, no overlap,
            distinct names).
        base_height: height of the ground outside every piece (m).

    Raises:
        ConfigError: a box not above the base ground, a gap not below it, two pieces that
            overlap, or a name given twice.
    """

    pieces: tuple[TerrainPiece, ...] = ()
    base_height: float = 0.0

    def __post_init__(self) -> None:
        names = [p.name for p in self.pieces]
        for name in names:
            if names.count(name) > 1:
                raise ConfigError(f"terrain piece name {name!r} is given twice")
        for piece in self.pieces:
            above = piece.height > self.base_height
            if piece.kind == "box" and not above:
                raise ConfigError(
                    f"terrain box {piece.name!r}: its top ({piece.height} m) must be above the "
                    f"base ground ({self.base_height} m)"
                )
            if piece.kind == "gap" and piece.height >= self.base_height:
                raise ConfigError(
                    f"terrain gap {piece.name!r}: its floor ({piece.height} m) must be below the "
                    f"base ground ({self.base_height} m)"
                )
        for i, a in enumerate(self.pieces):
            for b in self.pieces[i + 1 :]:
                if a.overlaps(b):
                    raise ConfigError(
                        f"terrain pieces {a.name!r} and {b.name!r} overlap: pieces may share "
                        "edges, not area"
                    )

    @property
    def flat(self) -> bool:
        """True if there is no piece (the ground is the base plane everywhere)."""
        return not self.pieces

    def piece_at(self, x: float, y: float) -> TerrainPiece | None:
        """The piece whose surface is under (x, y) (m); None: the base ground.

        The highest of the surfaces that meet at (x, y): the pieces whose closed rectangle
        holds it, and the base ground unless (x, y) is inside a piece.
        """
        best: TerrainPiece | None = None
        inside = False
        for piece in self.pieces:
            if piece.contains(x, y):
                (x0, x1), (y0, y1) = piece.x_range, piece.y_range
                inside = inside or (x0 < x < x1 and y0 < y < y1)
                if best is None or piece.height > best.height:
                    best = piece
        if best is None or (not inside and best.height < self.base_height):
            return None
        return best

    def height_at(self, x: float, y: float) -> float:
        """Height (m) of the ground surface under (x, y) (m)."""
        piece = self.piece_at(x, y)
        return self.base_height if piece is None else piece.height

    def surface_name(self, x: float, y: float) -> str:
        """Name of the surface under (x, y): a piece's name, or ``"ground"``."""
        piece = self.piece_at(x, y)
        return "ground" if piece is None else piece.name


FLAT_GROUND = Terrain()
"""The base plane z = 0 and nothing else."""

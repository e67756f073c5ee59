"""Terrain: the surface under a point (pieces, edges, the base ground) and its validation."""

from __future__ import annotations

import math

import pytest

from raven_wbc import ConfigError
from raven_wbc.core.terrain import FLAT_GROUND, Terrain, TerrainPiece

ALL_Y = (-math.inf, math.inf)


def box(name="box", x=(0.4, 0.8), y=ALL_Y, height=0.26):
    return TerrainPiece(name, "box", x, y, height)


def gap(name="gap", x=(0.1, 0.215), y=ALL_Y, floor=-0.5):
    return TerrainPiece(name, "gap", x, y, floor)


def test_flat_ground_is_the_base_plane_everywhere():
    assert FLAT_GROUND.flat
    assert FLAT_GROUND.height_at(3.0, -7.0) == 0.0
    assert FLAT_GROUND.surface_name(0.0, 0.0) == "ground"


def test_a_box_and_a_gap_set_the_surface_over_their_rectangles():
    terrain = Terrain((gap(), box()))
    assert not terrain.flat
    assert terrain.height_at(0.0, 0.0) == 0.0  # before the gap
    assert terrain.height_at(0.15, 5.0) == -0.5  # in the gap, any y (planar: unbounded)
    assert terrain.surface_name(0.15, 0.0) == "gap"
    assert terrain.height_at(0.3, 0.0) == 0.0  # between the gap and the box
    assert terrain.height_at(0.6, 0.0) == 0.26
    assert terrain.surface_name(0.6, 0.0) == "box"
    assert terrain.height_at(0.9, 0.0) == 0.0  # past the box


def test_an_edge_belongs_to_the_higher_side():
    terrain = Terrain((gap(), box()))
    assert terrain.height_at(0.4, 0.0) == 0.26  # the box's near edge: on the box
    assert terrain.height_at(0.8, 0.0) == 0.26
    assert terrain.height_at(0.1, 0.0) == 0.0  # a gap's rim: on the ground
    assert terrain.height_at(0.215, 0.0) == 0.0
    # A box and a gap sharing an edge: the edge is the box's.
    shared = Terrain((gap(x=(0.0, 0.4)), box(x=(0.4, 0.8))))
    assert shared.height_at(0.4, 0.0) == 0.26
    assert shared.height_at(0.4 - 1e-9, 0.0) == -0.5


def test_a_bounded_box_leaves_the_ground_around_it():
    terrain = Terrain((box(y=(-0.1, 0.1)),))
    assert terrain.height_at(0.6, 0.0) == 0.26
    assert terrain.height_at(0.6, 0.2) == 0.0
    assert terrain.height_at(0.6, 0.1) == 0.26  # its side edge


@pytest.mark.parametrize(
    ("piece", "message"),
    [
        (lambda: TerrainPiece("p", "ramp", (0.0, 1.0), ALL_Y, 0.1), "kind 'ramp'"),
        (lambda: box(x=(0.8, 0.4)), "x_min < x_max"),
        (lambda: box(x=(0.0, math.inf)), "must be finite"),
        (lambda: box(y=(0.1, 0.1)), "y_min < y_max"),
        (lambda: box(height=math.nan), "not finite"),
    ],
)
def test_a_malformed_piece_is_refused(piece, message):
    with pytest.raises(ConfigError, match=message):
        piece()


@pytest.mark.parametrize(
    ("pieces", "message"),
    [
        ((box(height=-0.1),), "must be above the base ground"),
        ((gap(floor=0.1),), "must be below the base ground"),
        ((gap(floor=0.0),), "must be below the base ground"),
        ((box(), box(name="other", x=(0.7, 1.0))), "'box' and 'other' overlap"),
        ((box(), gap(name="box", x=(1.0, 1.2))), "given twice"),
    ],
)
def test_an_inconsistent_terrain_is_refused(pieces, message):
    with pytest.raises(ConfigError, match=message):
        Terrain(pieces)


def test_pieces_may_share_an_edge():
    terrain = Terrain((box(x=(0.0, 0.4)), box(name="higher", x=(0.4, 0.8), height=0.5)))
    assert terrain.height_at(0.4, 0.0) == 0.5
    assert terrain.height_at(0.2, 0.0) == 0.26

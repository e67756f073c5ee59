"""The friction pyramid is inscribed in the simulator's Coulomb cone."""

import math

import numpy as np

from raven_wbc.core.contact import PYRAMID_FACES, Element, RowKind, friction_pyramid

J, T = Element.JOINT_POINT, Element.TIP


def test_3d_pyramid_rows_lie_inside_the_coulomb_cone():
    kinds = [
        RowKind(0, J, "x"),
        RowKind(0, J, "y"),
        RowKind(0, J, "z"),
        RowKind(0, T, "y"),
        RowKind(0, T, "z"),
    ]
    mu = 0.8
    F = friction_pyramid(kinds, mu, 1)
    assert F.shape == (PYRAMID_FACES, len(kinds))
    rng = np.random.default_rng(0)
    inside = 0
    for _ in range(20000):
        f = rng.normal(size=len(kinds))
        f[[2, 4]] = np.abs(f[[2, 4]])
        if np.all(F @ f <= 0.0):
            inside += 1
            fn = f[2] + f[4]
            ft = math.hypot(f[0], f[1] + f[3])
            assert ft <= mu * fn * (1 + 1e-12)
    assert inside > 100
    # ... and it is not much smaller than the cone: the inscribed radius between vertices,
    f = np.zeros(len(kinds))
    f[2] = 1.0
    half = math.pi / PYRAMID_FACES
    f[0], f[1] = mu * math.cos(half) * math.cos(half), mu * math.cos(half) * math.sin(half)
    assert np.all(F @ f <= 1e-12)
    f[0] *= 1 + 1e-9
    assert np.any(F @ f > 0)


def test_3d_pyramid_has_the_full_cone_along_the_tangential_axes():
    """Vertices on the cone along x and y: a sagittal or lateral push gets all of mu."""
    kinds = [RowKind(0, J, "x"), RowKind(0, J, "y"), RowKind(0, J, "z")]
    mu = 0.6
    F = friction_pyramid(kinds, mu, 1)
    for axis in (0, 1):
        for sign in (1.0, -1.0):
            f = np.array([0.0, 0.0, 2.0])
            f[axis] = sign * mu * 2.0
            assert np.all(F @ f <= 1e-12), (axis, sign)
            f[axis] *= 1 + 1e-9
            assert np.any(F @ f > 0), (axis, sign)


def test_planar_pyramid_is_exact():
    kinds = [RowKind(0, J, "x"), RowKind(0, J, "z"), RowKind(0, T, "z")]
    F = friction_pyramid(kinds, 0.5, 1)
    assert F.shape == (2, 3)
    assert np.all(F @ np.array([0.5, 1.0, 0.0]) <= 1e-15)
    assert np.any(F @ np.array([0.5 + 1e-9, 1.0, 0.0]) > 0)

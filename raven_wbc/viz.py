"""Meshcat pages of a robot, or of any Pinocchio model: chosen poses and animated runs.

Every page is one self-contained HTML file (meshcat's viewer and the scene inlined, about
1 MB) that opens offline in any browser with WebGL.

* :func:`pose_html` / :func:`scene_html`: several instants of a run in one static scene, side
  by side in a row along world +x (each copy labelled), seen from the robot's right side.
  The row runs along x, not y: a winged robot's span is often larger than its length, so
  copies spaced along y would overlap wing to wing, and a side view would hide the legs of
  one copy behind another.
* :func:`animation_html` / :func:`scene_animation_html`: one copy of the robot driven by a
  ``meshcat.animation.Animation`` (``fps`` frames per simulated second, by default 50 x
  ``slow_motion``) that plays when the page opens, ``slow_motion`` times slower than real
  time; the "Animations" panel replays, pauses and scrubs it.

A robot is drawn with the model and geometry of its
:meth:`~raven_wbc.core.model.RobotModel.visual_geometry`, each configuration mapped by
:meth:`~raven_wbc.core.model.RobotModel.drawn_configuration` (a planar model is drawn with
its 3D twin).

meshcat's static export needs a live ``meshcat.Visualizer`` (it starts a zmq server process on
127.0.0.1); each call here starts its own and always stops it before returning.

Units: metres, radians, seconds, frames per simulated second.
"""

from __future__ import annotations

import contextlib
import html
import io
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import coal
import meshcat
import meshcat.animation
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from raven_wbc.core.model import RobotModel
from raven_wbc.core.terrain import Terrain
from raven_wbc.exceptions import ModelError, RavenError, StateError, UnknownNameError
from raven_wbc.io import write_text_atomic

__all__ = [
    "LAYOUTS",
    "PLAYBACK_FPS",
    "animation_html",
    "pose_html",
    "visual_model",
    "scene_animation_html",
    "scene_html",
]


def _frozen(values: Sequence[float] | Sequence[Sequence[float]]) -> np.ndarray:
    """Return a read-only float array (module constants must not be mutable)."""
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


LAYOUTS = ("one_page", "overlay")
"""Valid ``layout`` values: ``one_page`` puts the instants side by side in a row along +x;
``overlay`` draws every instant where its configuration puts it (a strobe of a motion)."""
PLAYBACK_FPS = 50.0
"""Frames per second of the viewer's clock by default: an animation is sampled at
``PLAYBACK_FPS * slow_motion`` frames per simulated second (500 at x10: a take-off's 0.14 s
push gets 70 frames)."""

_VERTICAL_FOV_DEG = 40.0  # narrower than meshcat's 75 deg: less distortion
_VERTICAL_FOV = math.radians(_VERTICAL_FOV_DEG)
_ASSUMED_ASPECT = 4.0 / 3.0  # frame for a 4:3 window; wider windows only add margin
_VIEW_DIRECTION = _frozen([0.3, -1.0, 0.18])  # centre -> camera; low: wings must not hide legs
_GROUND_RGBA = (0.80, 0.82, 0.78, 1.0)
_GROUND_THICKNESS = 0.004  # m
_BOX_RGBA = (0.62, 0.50, 0.38, 1.0)  # a terrain box: wood
_GAP_RGBA = (0.12, 0.12, 0.14, 1.0)  # a terrain gap: a dark pit
_CAMERA_NEAR = 0.05  # m
_SKY_TOP = (0.98, 0.98, 1.0)
_SKY_BOTTOM = (0.72, 0.78, 0.86)
_CYLINDER_TO_Z = _frozen(  # three.js cylinders run along y, coal's along z: turn y to z
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
_MESH_FORMATS = MappingProxyType(
    {".stl": mg.StlMeshGeometry, ".obj": mg.ObjMeshGeometry, ".dae": mg.DaeMeshGeometry}
)


Configurations = Mapping[str, np.ndarray] | Sequence[np.ndarray] | np.ndarray
"""Instants to draw: a mapping label -> q, or a sequence (or 2-D array, one row each) of q."""


@dataclass(frozen=True)
class _Part:
    """One meshcat object of a geometry: its geometry, material and fixed local transform."""

    geometry: mg.Geometry
    material: mg.Material
    local: np.ndarray  # 4x4, in the geometry object's frame (includes meshScale)


def visual_model(robot: RobotModel) -> tuple[pin.Model, pin.GeometryModel]:
    """The model and visual geometry that draw ``robot`` (:meth:`RobotModel.visual_geometry`).

    Raises:
        ModelError: the robot has no visual geometry.
    """
    return robot.visual_geometry()


def _drawn_q(robot: RobotModel, q: np.ndarray, name: str) -> np.ndarray:
    """Validate one configuration and return the one that draws it."""
    q = robot.check_configuration(q, name=name, limits=False)
    return np.asarray(robot.drawn_configuration(q), dtype=float)


def pose_html(
    robot: RobotModel,
    configurations: Configurations,
    path: str | Path,
    *,
    layout: str = "one_page",
    title: str | None = None,
) -> Path:
    """Write a static meshcat page showing a robot at chosen instants.

    Args:
        robot: the robot (drawn with its :meth:`~RobotModel.visual_geometry`).
        configurations: the instants: a mapping label -> q (labels are drawn above each copy),
            or a sequence of q (labelled ``#0``, ``#1``...). Each q has ``robot.nq`` entries.
        path: the HTML file to write (written atomically; parent folders are created).
        layout: ``"one_page"`` (side by side along +x, each copy moved so it stands at its own
            slot) or ``"overlay"`` (every copy where its configuration puts it).
        title: the page title; default ``"<robot name> poses"``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        StateError: a configuration has the wrong shape, a NaN, or a non-unit quaternion;
            or there is none.
        UnknownNameError: ``layout`` is not one of :data:`LAYOUTS`.

    """
    labels, qs = _split_configurations(configurations)
    qs3 = [
        _drawn_q(robot, q, f"configurations[{lab!r}]") for lab, q in zip(labels, qs, strict=True)
    ]
    model3d, visual = visual_model(robot)
    return scene_html(
        model3d,
        visual,
        dict(zip(labels, qs3, strict=True)),
        path,
        layout=layout,
        title=title or f"{robot.name} poses",
    )


def animation_html(
    robot: RobotModel,
    times: np.ndarray,
    configurations: np.ndarray,
    path: str | Path,
    *,
    fps: float | None = None,
    slow_motion: float = 1.0,
    title: str | None = None,
    terrain: Terrain | None = None,
) -> Path:
    """Write a meshcat page with an animation of a run that plays offline.

    Args:
        robot: the robot (drawn with its :meth:`~RobotModel.visual_geometry`).
        times: sample times, shape ``(N,)``, non-decreasing (s).
        configurations: the configurations at ``times``, shape ``(N, robot.nq)``.
        path: the HTML file to write (written atomically; parent folders are created).
        fps: frames per *simulated* second; the run is decimated to it by taking, at each
            frame time, the latest sample at or before it (default
            :data:`PLAYBACK_FPS` x ``slow_motion``: 500 at x10, but no more than the
            samples' rate).
        slow_motion: the page plays ``slow_motion`` times slower than real time (10: a
            take-off or a jump; 1: standing or walking; below 1: faster), at
            ``fps / slow_motion`` frames per second of the viewer's clock; the factor is in
            the title and the caption.
        title: the page title; default ``"<robot name> run"``.
        terrain: the run's boxes and gaps, drawn on the ground (default none).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        StateError: wrong shapes, NaN, non-increasing times, a non-unit quaternion, or
            ``fps`` or ``slow_motion`` not positive.

    """
    times, configurations, fps, slow_motion = _check_run(
        times, configurations, robot.nq, fps, slow_motion
    )
    picks = _decimation(times, fps)
    qs3 = np.array([_drawn_q(robot, configurations[i], f"configurations[{i}]") for i in picks])
    model3d, visual = visual_model(robot)
    # Already decimated: hand over one sample per frame, on the frame grid.
    frame_times = times[0] + np.arange(len(picks)) / fps
    return scene_animation_html(
        model3d,
        visual,
        frame_times,
        qs3,
        path,
        fps=fps,
        slow_motion=slow_motion,
        title=title or f"{robot.name} run",
        terrain=terrain,
    )


# ---------------------------------------------------------------------------------- generic


def scene_html(
    model: pin.Model,
    visual_model: pin.GeometryModel,
    configurations: Configurations,
    path: str | Path,
    *,
    layout: str = "one_page",
    title: str | None = None,
    ground: bool = True,
) -> Path:
    """Write a static meshcat page of any Pinocchio model at chosen configurations.

    Supports the geometry Pinocchio reads from URDF/SRDF/MJCF: boxes, cylinders, spheres,
    capsules, cones, ellipsoids, and meshes (``.stl``, ``.obj``, ``.dae`` files, or a coal
    BVH mesh). Colours come from each geometry object's ``meshColor``.

    Args:
        model: the kinematic model.
        visual_model: its geometry (for example from ``pin.buildGeomFromUrdf``).
        configurations: a mapping label -> q, or a sequence / 2-D array of q (``model.nq``
            entries each).
        path: the HTML file to write (atomically).
        layout: ``"one_page"`` or ``"overlay"`` (see :data:`LAYOUTS`).
        title: the page title.
        ground: draw a ground slab whose top is the world plane z = 0.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        StateError: a configuration is malformed, or there is none.
        UnknownNameError: unknown ``layout``.
        ModelError: a geometry cannot be drawn.

    """
    if layout not in LAYOUTS:
        raise UnknownNameError("layout", layout, LAYOUTS)
    labels, qs = _split_configurations(configurations)
    qs = [_check_q(model, q, f"configurations[{lab!r}]") for lab, q in zip(labels, qs, strict=True)]
    parts = [_parts(obj) for obj in visual_model.geometryObjects]
    data, gdata = model.createData(), visual_model.createData()

    placements = [_placements(model, data, visual_model, gdata, q) for q in qs]
    boxes = [_bounds(visual_model, poses) for poses in placements]
    spacing = _row_spacing(boxes)
    if layout == "one_page":
        offsets = _row_offsets(boxes, spacing)
        label_width = 0.95 * spacing
    else:
        offsets = [np.zeros(3)] * len(qs)
        label_width = math.inf
    lo = np.min([b[0] + o for b, o in zip(boxes, offsets, strict=True)], axis=0)
    hi = np.max([b[1] + o for b, o in zip(boxes, offsets, strict=True)], axis=0)
    size = max(float(np.max(b[1] - b[0])) for b in boxes)
    label_height = 0.1 * max(size, 0.3)
    frame_hi = hi + np.array([0.0, 0.0, 1.4 * label_height])

    with _visualizer() as vis:
        _setup_scene(vis, lo, frame_hi, ground=ground)
        for k, (label, poses, box, offset) in enumerate(
            zip(labels, placements, boxes, offsets, strict=True)
        ):
            prefix = f"scene/instants/{k:03d}_{_safe(label)}"
            shift = _translation(offset)
            groups = _load_robot(vis, prefix, visual_model, parts)
            for group, pose in zip(groups, poses, strict=True):
                vis[group].set_transform(shift @ pose)
            centre = 0.5 * (box[0] + box[1]) + offset
            anchor = np.array([centre[0], centre[1], box[1][2] + 0.8 * label_height])
            _add_label(vis, f"scene/labels/{k:03d}", label, anchor, label_height, label_width)
        page = vis.static_html()
    return write_text_atomic(path, _finish_page(page, title or "Pinocchio poses", labels))


def scene_animation_html(
    model: pin.Model,
    visual_model: pin.GeometryModel,
    times: np.ndarray,
    configurations: np.ndarray,
    path: str | Path,
    *,
    fps: float | None = None,
    slow_motion: float = 1.0,
    title: str | None = None,
    ground: bool = True,
    terrain: Terrain | None = None,
) -> Path:
    """Write a meshcat page with an animation of any Pinocchio model that plays offline.

    Args:
        model: the kinematic model.
        visual_model: its geometry.
        times: sample times, shape ``(N,)``, non-decreasing (s).
        configurations: shape ``(N, model.nq)``.
        path: the HTML file to write (atomically).
        fps: frames per simulated second; the run is decimated to it (latest sample at or
            before each frame time); default :data:`PLAYBACK_FPS` x ``slow_motion``.
        slow_motion: playback this many times slower than real time (``fps / slow_motion``
            frames per second of the viewer's clock); in the title when not 1.
        title: the page title.
        ground: draw a ground slab whose top is the world plane z = 0.
        terrain: boxes and gaps to draw with it (a box as a block up to its top, a gap as a
            dark pit), clipped to the ground slab (the run's extent and 0.5 m around).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        StateError: wrong shapes, NaN, non-increasing times, non-unit quaternions, or
            ``fps`` or ``slow_motion`` not positive.
        ModelError: a geometry cannot be drawn.

    """
    times, configurations, fps, slow_motion = _check_run(
        times, configurations, model.nq, fps, slow_motion
    )
    picks = _decimation(times, fps)
    qs = [_check_q(model, configurations[i], f"configurations[{i}]") for i in picks]
    parts = [_parts(obj) for obj in visual_model.geometryObjects]
    data, gdata = model.createData(), visual_model.createData()
    placements = [_placements(model, data, visual_model, gdata, q) for q in qs]
    boxes = [_bounds(visual_model, poses) for poses in placements]
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)

    with _visualizer() as vis:
        _setup_scene(vis, lo, hi, ground=ground, terrain=terrain)
        groups = _load_robot(vis, "scene/robot", visual_model, parts)
        for group, pose in zip(groups, placements[0], strict=True):
            vis[group].set_transform(pose)
        animation = meshcat.animation.Animation(default_framerate=fps / slow_motion)
        for frame, poses in enumerate(placements):
            with animation.at_frame(vis, frame) as frame_vis:
                for group, pose in zip(groups, poses, strict=True):
                    frame_vis[group].set_transform(pose)
        vis.set_animation(animation, play=True, repetitions=1)
        page = vis.static_html()
    duration = (len(picks) - 1) / fps
    pace = (
        "real time"
        if math.isclose(slow_motion, 1.0, rel_tol=1e-6)
        else f"x{slow_motion:.3g} slow motion"
        if slow_motion > 1.0
        else f"x{1.0 / slow_motion:.3g} fast motion"
    )
    caption = [
        f"{len(picks)} frames, {fps:g} per simulated second, {duration:.3f} s simulated, "
        f"played in {pace} ({duration * slow_motion:.2f} s)"
    ]
    name = title or "Pinocchio run"
    if pace != "real time":
        name = f"{name} ({pace})"
    return write_text_atomic(path, _finish_page(page, name, caption))


# ---------------------------------------------------------------------------------- checks


def _split_configurations(configurations: Configurations) -> tuple[list[str], list[np.ndarray]]:
    """Labels and vectors of the instants (no shape check yet)."""
    if isinstance(configurations, Mapping):
        labels = [str(k) for k in configurations]
        qs = list(configurations.values())
    elif isinstance(configurations, np.ndarray) and configurations.ndim == 1:
        raise StateError(
            "configurations", "is one vector; pass a list [q] or a 2-D array (one row per q)"
        )
    elif isinstance(configurations, np.ndarray | Sequence) and not isinstance(
        configurations, str | bytes
    ):
        qs = list(configurations)
        labels = [f"#{i}" for i in range(len(qs))]
    else:
        raise StateError(
            "configurations",
            f"is a {type(configurations).__name__}; expected a mapping label -> q, a list "
            "of q, or a 2-D array",
        )
    if not qs:
        raise StateError("configurations", "is empty; give at least one configuration")
    return labels, qs


def _check_q(model: pin.Model, q: np.ndarray, name: str) -> np.ndarray:
    """Shape (nq,), finite, normalized (unit quaternions, unit complex numbers)."""
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StateError(name, f"is not a numeric vector: {exc}") from exc
    if arr.shape != (model.nq,):
        raise StateError(name, f"has shape {arr.shape}, expected ({model.nq},)")
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr)).tolist()
        raise StateError(name, f"contains NaN or inf at indices {bad}")
    if not pin.isNormalized(model, arr, 1e-6):
        raise StateError(name, "is not normalized (a quaternion or cos/sin pair has norm != 1)")
    return arr


def _check_run(
    times: np.ndarray,
    configurations: np.ndarray,
    nq: int,
    fps: float | None,
    slow_motion: float,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Validate a run's time stamps and configuration rows, the frame rate and the pace.

    Returns (times, configurations, fps, slow_motion) as arrays and floats (the default fps
    filled in).
    """
    numbers = []
    for name, value, what in (
        ("slow_motion", slow_motion, "factor (1 = real time, 10 = ten times slower)"),
        ("fps", PLAYBACK_FPS if fps is None else fps, "frames per simulated second"),
    ):
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if not (math.isfinite(number) and number > 0):
            raise StateError(name, f"is {value!r}; must be a positive number: the {what}")
        numbers.append(number)
    pace, rate = numbers
    if fps is None:  # 50 per second of playback, but never more frames than samples
        rate *= pace
        steps = np.diff(np.asarray(times, dtype=float).reshape(-1))
        steps = steps[steps > 0]
        if steps.size:
            rate = min(rate, 1.0 / float(np.median(steps)))
    fps = rate
    try:
        t = np.asarray(times, dtype=float)
        qs = np.asarray(configurations, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StateError("configurations", f"is not a numeric array: {exc}") from exc
    if t.ndim != 1 or t.size == 0:
        raise StateError("times", f"has shape {t.shape}, expected (N,) with N >= 1")
    if qs.shape != (t.size, nq):
        raise StateError("configurations", f"has shape {qs.shape}, expected ({t.size}, {nq})")
    if not np.all(np.isfinite(t)):
        raise StateError("times", "contains NaN or inf")
    if np.any(np.diff(t) < 0):
        i = int(np.flatnonzero(np.diff(t) < 0)[0])
        raise StateError("times", f"decreases at index {i + 1} ({t[i]:.6g} -> {t[i + 1]:.6g})")
    return t, qs, fps, pace


def _decimation(times: np.ndarray, fps: float) -> np.ndarray:
    """Sample index shown at each frame: the latest sample at or before the frame time."""
    n_frames = int(math.floor((times[-1] - times[0]) * fps + 1e-9)) + 1
    frame_times = times[0] + np.arange(n_frames) / fps
    return np.searchsorted(times, frame_times + 1e-12, side="right") - 1


# ---------------------------------------------------------------------------------- geometry


def _rgb_int(rgba: np.ndarray) -> int:
    r, g, b = (int(round(float(np.clip(c, 0.0, 1.0)) * 255)) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _material(rgba: np.ndarray) -> mg.MeshLambertMaterial:
    return mg.MeshLambertMaterial(color=_rgb_int(rgba), opacity=float(np.clip(rgba[3], 0, 1)))


def _parts(obj: pin.GeometryObject) -> list[_Part]:
    """Meshcat objects drawing one Pinocchio geometry object, in its own frame."""
    geom = obj.geometry
    scale = np.diag(np.append(np.asarray(obj.meshScale, dtype=float), 1.0))
    material = _material(np.asarray(obj.meshColor, dtype=float))
    if isinstance(geom, coal.Box):
        return [_Part(mg.Box((2.0 * np.asarray(geom.halfSide)).tolist()), material, scale)]
    if isinstance(geom, coal.Sphere):
        return [_Part(mg.Sphere(float(geom.radius)), material, scale)]
    if isinstance(geom, coal.Ellipsoid):
        return [_Part(mg.Ellipsoid(np.asarray(geom.radii, dtype=float)), material, scale)]
    if isinstance(geom, coal.Capsule):
        r, h = float(geom.radius), float(geom.halfLength)
        return [
            _Part(mg.Cylinder(2.0 * h, r), material, scale @ _CYLINDER_TO_Z),
            _Part(mg.Sphere(r), material, scale @ _translation([0.0, 0.0, h])),
            _Part(mg.Sphere(r), material, scale @ _translation([0.0, 0.0, -h])),
        ]
    if isinstance(geom, coal.Cone):  # apex at +z
        cone = mg.Cylinder(
            2.0 * float(geom.halfLength), radiusTop=0.0, radiusBottom=float(geom.radius)
        )
        return [_Part(cone, material, scale @ _CYLINDER_TO_Z)]
    if isinstance(geom, coal.Cylinder):
        cylinder = mg.Cylinder(2.0 * float(geom.halfLength), float(geom.radius))
        return [_Part(cylinder, material, scale @ _CYLINDER_TO_Z)]
    suffix = Path(obj.meshPath).suffix.lower() if obj.meshPath else ""
    if suffix in _MESH_FORMATS and Path(obj.meshPath).is_file():
        return [_Part(_MESH_FORMATS[suffix].from_file(obj.meshPath), material, scale)]
    if isinstance(geom, coal.BVHModelBase) and geom.num_tris > 0:
        vertices = np.asarray(geom.vertices(), dtype=float)
        faces = np.array([[t[0], t[1], t[2]] for t in map(geom.tri_indices, range(geom.num_tris))])
        return [_Part(mg.TriangularMeshGeometry(vertices, faces), material, scale)]
    raise ModelError(
        f"cannot draw geometry {obj.name!r} ({type(geom).__name__}, mesh {obj.meshPath!r}); "
        "supported: box, sphere, ellipsoid, capsule, cone, cylinder, .stl/.obj/.dae meshes, "
        "BVH meshes"
    )


def _local_corners(obj: pin.GeometryObject) -> np.ndarray:
    """Corners (8 x 3) of the object's local bounding box, meshScale applied."""
    geom = obj.geometry
    try:
        geom.computeLocalAABB()
        lo = np.asarray(geom.aabb_local.min_, dtype=float)
        hi = np.asarray(geom.aabb_local.max_, dtype=float)
    except Exception:  # geometry kinds without an AABB: treat as a point
        lo = hi = np.zeros(3)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        lo = hi = np.zeros(3)
    scale = np.asarray(obj.meshScale, dtype=float)
    grid = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
    return (lo + grid * (hi - lo)) * scale


def _placements(
    model: pin.Model,
    data: pin.Data,
    visual_model: pin.GeometryModel,
    gdata: pin.GeometryData,
    q: np.ndarray,
) -> list[np.ndarray]:
    """World placement (4x4) of every geometry object at ``q``."""
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, visual_model, gdata)
    return [np.array(gdata.oMg[i].homogeneous) for i in range(visual_model.ngeoms)]


def _bounds(
    visual_model: pin.GeometryModel, poses: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned bounds (lo, hi) of the posed geometry."""
    points = [
        _local_corners(obj) @ pose[:3, :3].T + pose[:3, 3]
        for obj, pose in zip(visual_model.geometryObjects, poses, strict=True)
    ]
    cloud = np.vstack(points) if points else np.zeros((1, 3))
    return cloud.min(axis=0), cloud.max(axis=0)


def _row_spacing(boxes: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Distance (m) between neighbouring slots of the row: the widest copy plus a quarter."""
    return max(1.25 * max(float(hi[0] - lo[0]) for lo, hi in boxes), 0.3)


def _row_offsets(boxes: list[tuple[np.ndarray, np.ndarray]], spacing: float) -> list[np.ndarray]:
    """Offsets putting each instant in its own slot of a row along +x (z kept)."""
    offsets = []
    for k, (lo, hi) in enumerate(boxes):
        centre = 0.5 * (lo + hi)
        offsets.append(np.array([k * spacing - centre[0], -centre[1], 0.0]))
    return offsets


def _translation(offset: Sequence[float] | np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = offset
    return out


def _safe(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label)[:40] or "_"


# ---------------------------------------------------------------------------------- meshcat


@contextlib.contextmanager
def _visualizer() -> Iterator[meshcat.Visualizer]:
    """Start a fresh ``meshcat.Visualizer``; its server process is always stopped afterwards."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # it prints its URL
            vis = meshcat.Visualizer()
    except Exception as exc:  # meshcat raises RuntimeError, zmq its own errors
        raise RavenError(f"cannot start the meshcat server: {exc}") from exc
    try:
        yield vis
    finally:
        _stop(vis)


def _stop(vis: meshcat.Visualizer) -> None:
    """Close the zmq socket and kill the server (meshcat 0.3.2's ``close()`` is broken)."""
    window = vis.window
    socket = getattr(window, "zmq_socket", None)
    if socket is not None:
        socket.close(linger=0)
    proc = getattr(window, "server_proc", None)
    if proc is None:
        return
    if proc.poll() is None:
        proc.kill()
    with contextlib.suppress(Exception):
        proc.wait(timeout=10)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


def _load_robot(
    vis: meshcat.Visualizer,
    prefix: str,
    visual_model: pin.GeometryModel,
    parts: list[list[_Part]],
) -> list[str]:
    """Create one copy of the robot under ``prefix``; return each geometry's group path.

    A group node carries the geometry's world placement (set or animated); its children carry
    the shapes with their fixed local transforms. Animations must target nodes that never get
    ``set_object``: meshcat replaces a node's three.js object on ``set_object``, and the
    static page replays the animation before the objects.
    """
    groups = []
    for i, (obj, obj_parts) in enumerate(zip(visual_model.geometryObjects, parts, strict=True)):
        group = f"{prefix}/{i:03d}_{_safe(obj.name)}"
        for j, part in enumerate(obj_parts):
            node = vis[f"{group}/shape{j}"]
            node.set_object(part.geometry, part.material)
            node.set_transform(part.local)
        groups.append(group)
    return groups


def _setup_scene(
    vis: meshcat.Visualizer,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    ground: bool,
    terrain: Terrain | None = None,
) -> None:
    """Centre the scene on the box (lo, hi), aim the camera at it, add the ground.

    ``terrain``'s pieces are drawn over the ground slab's rectangle (the box and 0.5 m
    around it): a box as a block from the base ground up to its top, a gap as a dark block
    from its floor up to just above the ground (a pit seen from above).

    meshcat 0.3.2's orbit controls always look at the world origin, so the scene (under
    ``/meshcat/scene``) is shifted to put the box's centre there; the grid is shifted with
    it so that it stays on the world plane z = 0.
    """
    centre = 0.5 * (lo + hi)
    shift = _translation(-centre)
    vis["scene"].set_transform(shift)
    vis["/Grid"].set_transform(shift)  # composes with the grid's own turn into the x-y plane
    vis["/Axes"].set_property("visible", False)
    vis["/Background"].set_property("top_color", list(_SKY_TOP))
    vis["/Background"].set_property("bottom_color", list(_SKY_BOTTOM))
    if ground:
        size = np.maximum(hi[:2] - lo[:2], 0.0) + 1.0
        slab = mg.Box([float(size[0]), float(size[1]), _GROUND_THICKNESS])
        vis["scene/ground"].set_object(slab, _material(np.array(_GROUND_RGBA)))
        top = -0.002  # just below z = 0 so the grid lines and the feet stay visible
        vis["scene/ground"].set_transform(
            _translation([centre[0], centre[1], top - 0.5 * _GROUND_THICKNESS])
        )
    if terrain is not None:
        _draw_terrain(vis, terrain, lo[:2] - 0.5, hi[:2] + 0.5)
    eye = _camera_offset(hi - lo)
    # The camera sits in "/Cameras/default/rotated", a y-up frame: world (x, y, z) is (x, z, -y).
    camera = vis["/Cameras/default/rotated/<object>"]
    camera.set_property("fov", _VERTICAL_FOV_DEG)
    camera.set_property("near", _CAMERA_NEAR)  # meshcat's 0.01 m hides the grid in the ground
    camera.set_property("position", [float(eye[0]), float(eye[2]), float(-eye[1])])


def _draw_terrain(
    vis: meshcat.Visualizer, terrain: Terrain, lo: np.ndarray, hi: np.ndarray
) -> None:
    """Draw each piece of ``terrain`` clipped to the rectangle (lo, hi) of the x-y plane (m)."""
    base = terrain.base_height
    for piece in terrain.pieces:
        x0, x1 = max(piece.x_range[0], lo[0]), min(piece.x_range[1], hi[0])
        y0, y1 = max(piece.y_range[0], lo[1]), min(piece.y_range[1], hi[1])
        if x0 >= x1 or y0 >= y1:
            continue  # outside what the run shows
        if piece.kind == "box":
            bottom, top, rgba = base - _GROUND_THICKNESS, piece.height, _BOX_RGBA
        else:
            bottom, top, rgba = piece.height, base + 0.001, _GAP_RGBA
        block = mg.Box([x1 - x0, y1 - y0, top - bottom])
        node = vis[f"scene/terrain/{_safe(piece.name)}"]
        node.set_object(block, _material(np.array(rgba)))
        node.set_transform(_translation([0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (top + bottom)]))


def _camera_offset(extent: np.ndarray) -> np.ndarray:
    """Camera position relative to the box centre that frames a box of size ``extent``."""
    back = _VIEW_DIRECTION / np.linalg.norm(_VIEW_DIRECTION)  # centre -> camera
    right = np.cross(-back, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -back)
    tan_v = math.tan(0.5 * _VERTICAL_FOV)
    tan_h = tan_v * _ASSUMED_ASPECT
    half = 0.5 * np.maximum(extent, 0.05)
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    distance = 0.0
    for corner in signs * half:
        depth = float(corner @ back)  # towards the camera
        distance = max(
            distance,
            depth + abs(float(corner @ right)) / tan_h,
            depth + abs(float(corner @ up)) / tan_v,
        )
    return 1.02 * distance * back


def _label_png(text: str) -> tuple[bytes, float]:
    """PNG of ``text`` (dark on transparent) and its width / height ratio."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ratio = float(min(max(0.62 * len(text) + 0.8, 2.0), 16.0))
    fig = Figure(figsize=(ratio, 1.0), dpi=128)
    FigureCanvasAgg(fig)
    fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=44, color="#202020")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", transparent=True)
    return buffer.getvalue(), ratio


def _add_label(
    vis: meshcat.Visualizer,
    path: str,
    text: str,
    anchor: np.ndarray,
    height: float,
    max_width: float,
) -> None:
    """Add a text plate standing in the x-z plane at ``anchor``, facing -y.

    The plate is ``height`` (m) high unless that would make it wider than ``max_width`` (m).
    """
    png, ratio = _label_png(text)
    height = min(height, max_width / ratio)
    texture = mg.ImageTexture(image=mg.PngImage(png))
    # alphaTest: the clear parts of the plate must not hide what is behind them.
    material = mg.MeshBasicMaterial(map=texture, transparent=True, opacity=1.0, alphaTest=0.2)
    # A plane's texture faces +z with u along +x: turn it to stand up facing -y.
    vis[path].set_object(_Plane(ratio * height, height), material)
    vis[path].set_transform(_translation(anchor) @ _CYLINDER_TO_Z)  # the same turn, y to z


class _Plane(mg.Geometry):
    """A three.js PlaneGeometry (width along x, height along y, facing +z)."""

    def __init__(self, width: float, height: float) -> None:
        super().__init__()
        self.width = width
        self.height = height

    def lower(self, object_data: object) -> dict[str, object]:
        return {
            "uuid": self.uuid,
            "type": "PlaneGeometry",
            "width": self.width,
            "height": self.height,
            "widthSegments": 1,
            "heightSegments": 1,
        }


def _finish_page(page: str, title: str, captions: Sequence[str]) -> str:
    """Set the page title and add a small caption over the viewer."""
    if "MeshCat.Viewer" not in page:
        raise RavenError("meshcat returned a page without its viewer")
    safe_title = html.escape(title)
    caption = html.escape(" | ".join(captions))
    page = page.replace("<title>MeshCat</title>", f"<title>{safe_title}</title>", 1)
    overlay = (
        '<div id="raven-wbc-caption" style="position:absolute;left:8px;top:6px;'
        "font:13px sans-serif;color:#222;background:rgba(255,255,255,0.7);padding:2px 6px;"
        f'pointer-events:none">{safe_title}: {caption}</div>\n'
    )
    page = page.replace("<head>", '<head> <meta name="generator" content="raven_wbc.viz">', 1)
    marker = "</body>"
    index = page.rfind(marker)
    return page[:index] + overlay + page[index:] if index >= 0 else page + overlay

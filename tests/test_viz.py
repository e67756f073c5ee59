"""Meshcat pages: content of the exported scene, input checks, server clean-up, and a real
render of the pages in headless Chromium."""

from __future__ import annotations

import base64
import math
import os
import re
import subprocess
from pathlib import Path

import matplotlib.image
import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from raven_wbc import viz
from raven_wbc.core.terrain import Terrain, TerrainPiece
from raven_wbc.exceptions import ModelError, RavenError, StateError, UnknownNameError
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.visuals import raven_visual_model

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=800,600",
]
# Tried in turn until the page is not blank (WebGL needs a software GL in headless mode).
WEBGL_FLAG_SETS = [[], ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"]]
COMMAND = re.compile(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)")


# ---------------------------------------------------------------------------------- helpers


def commands(page: str) -> list[dict]:
    """The meshcat commands embedded in a static page, decoded."""
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in COMMAND.findall(page)]


def transforms(cmds: list[dict]) -> dict[str, np.ndarray]:
    """Path -> 4x4 matrix of every set_transform command (the last one wins)."""
    out = {}
    for cmd in cmds:
        if cmd["type"] == "set_transform":
            out[cmd["path"]] = np.array(cmd["matrix"], dtype=float).reshape(4, 4).T
    return out


def meshcat_children() -> list[int]:
    """Pids of meshcat server processes that are children of this process (Linux /proc)."""
    me, found = os.getpid(), []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            status = (entry / "status").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        match = re.search(r"^PPid:\s+(\d+)", status, re.MULTILINE)
        if match and int(match.group(1)) == me and b"meshcat.servers.zmqserver" in cmdline:
            found.append(int(entry.name))
    return found


needs_proc = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc")


@pytest.fixture(scope="module")
def planar():
    return load_raven("planar")


@pytest.fixture(scope="module")
def robot3d():
    return load_raven("3d")


def planar_poses(robot) -> dict[str, np.ndarray]:
    q0 = robot.q0
    return {
        "initial": q0,
        "push-off": robot.configuration(0.05, 0.16, 0.0, 1.7, 2.9, 0.0),
        "flight": robot.configuration(0.15, 0.35, -0.1, 1.2, 1.2, 0.0),
    }


def planar_run(robot, duration: float = 1.0, rate: float = 1000.0):
    """A smooth made-up take-off: forward, up, pitching down, legs stretching (1 kHz)."""
    q0 = robot.q0
    times = np.linspace(0.0, duration, int(round(duration * rate)) + 1)
    s = times / duration
    qs = np.array(
        [
            robot.configuration(
                0.4 * si,
                q0[1] + 0.3 * si,
                q0[2] - 0.2 * si,
                q0[3] - 0.6 * si,
                q0[4] + 0.5 * si,
                q0[5] * (1 - si),
            )
            for si in s
        ]
    )
    return times, qs


@pytest.fixture(scope="module")
def pose_page(planar, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("viz") / "poses.html"
    assert viz.pose_html(planar, planar_poses(planar), path) == path
    return path


@pytest.fixture(scope="module")
def animation_page(planar, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("viz") / "run.html"
    times, qs = planar_run(planar)
    assert viz.animation_html(planar, times, qs, path, fps=50) == path
    return path


# ---------------------------------------------------------------------------------- content


def test_pose_page_holds_the_scene(pose_page, planar):
    page = pose_page.read_text()
    assert pose_page.stat().st_size > 100_000
    assert "MeshCat.Viewer" in page and "raven_wbc.viz" in page
    assert "<title>raven poses</title>" in page
    cmds = commands(page)
    objects = [c["path"] for c in cmds if c["type"] == "set_object"]
    _, visual = raven_visual_model(planar)
    for k, label in enumerate(["initial", "push-off", "flight"]):
        prefix = f"/meshcat/scene/instants/{k:03d}_{label}/"
        assert sum(p.startswith(prefix) for p in objects) == visual.ngeoms == 14
    assert "/meshcat/scene/ground" in objects
    assert sum(p.startswith("/meshcat/scene/labels/") for p in objects) == 3
    camera = [c for c in cmds if c["path"] == "/Cameras/default/rotated/<object>"]
    assert {c["property"] for c in camera} >= {"position", "fov"}


def test_pose_page_places_the_geometry_by_forward_kinematics(pose_page, planar):
    model3d, visual = raven_visual_model(planar)
    data, gdata = model3d.createData(), visual.createData()
    poses = transforms(commands(pose_page.read_text()))
    base_x = []
    for k, (label, q) in enumerate(planar_poses(planar).items()):
        pin.forwardKinematics(model3d, data, planar.to_3d(q)[0])
        pin.updateGeometryPlacements(model3d, data, visual, gdata)
        shown = [
            poses[f"/meshcat/scene/instants/{k:03d}_{label}/{i:03d}_{obj.name}"]
            for i, obj in enumerate(visual.geometryObjects)
        ]
        # Each copy is shifted by a pure translation: rotations and relative positions are FK's.
        shift = shown[0][:3, 3] - gdata.oMg[0].translation
        for i, matrix in enumerate(shown):
            np.testing.assert_allclose(matrix[:3, :3], gdata.oMg[i].rotation, atol=1e-9)
            np.testing.assert_allclose(matrix[:3, 3] - shift, gdata.oMg[i].translation, atol=1e-9)
        assert shift[2] == pytest.approx(0.0, abs=1e-12)  # heights are kept: z = 0 is the ground
        base_x.append(shown[0][0, 3])
    assert np.all(np.diff(base_x) > 0.3)  # side by side along +x, not overlapping


def test_planar_and_3d_robots_draw_the_same_scene(planar, robot3d, tmp_path):
    q_planar = planar_poses(planar)["push-off"]
    a = viz.pose_html(planar, [q_planar], tmp_path / "planar.html")
    b = viz.pose_html(robot3d, [planar.to_3d(q_planar)[0]], tmp_path / "3d.html")
    ta, tb = transforms(commands(a.read_text())), transforms(commands(b.read_text()))
    assert ta.keys() == tb.keys()
    for key in ta:
        np.testing.assert_allclose(ta[key], tb[key], atol=1e-12)


def test_overlay_layout_keeps_world_positions(planar, tmp_path):
    poses = planar_poses(planar)
    page = viz.pose_html(planar, poses, tmp_path / "overlay.html", layout="overlay")
    shown = transforms(commands(page.read_text()))
    model3d, visual = raven_visual_model(planar)
    data, gdata = model3d.createData(), visual.createData()
    pin.forwardKinematics(model3d, data, planar.to_3d(poses["flight"])[0])
    pin.updateGeometryPlacements(model3d, data, visual, gdata)
    base = shown[f"/meshcat/scene/instants/002_flight/000_{visual.geometryObjects[0].name}"]
    np.testing.assert_allclose(base, gdata.oMg[0].homogeneous, atol=1e-12)


def test_animation_page_holds_the_whole_run(animation_page, planar):
    page = animation_page.read_text()
    assert animation_page.stat().st_size > 100_000
    assert "MeshCat.Viewer" in page and "<title>raven run</title>" in page
    cmds = commands(page)
    animations = [c for c in cmds if c["type"] == "set_animation"]
    assert len(animations) == 1 and animations[0]["options"]["play"] is True
    clips = animations[0]["animations"]
    _, visual = raven_visual_model(planar)
    assert len(clips) == visual.ngeoms
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    for clip in clips:
        assert clip["clip"]["fps"] == 50
        # An animated node must never receive set_object: meshcat would replace its object.
        assert clip["path"] not in objects
        assert any(p.startswith(clip["path"] + "/") for p in objects)
        for track in clip["clip"]["tracks"]:
            assert track["name"] in (".position", ".quaternion")
            times = [key["time"] for key in track["keys"]]
            assert times == list(range(51))  # 1 s at 50 fps, both ends included


def test_animation_samples_50_frames_per_second_of_playback_and_plays_slowed(planar, tmp_path):
    """By default a run is drawn at 50 x ``slow_motion`` frames per simulated second, played
    at 50 frames per second of the viewer's clock; the pace is in the title and caption."""
    times = np.linspace(0.0, 0.24, 481)  # a take-off's 0.24 s at the simulator's 0.5 ms
    qs = np.tile(planar.q0, (len(times), 1))
    page = viz.animation_html(planar, times, qs, tmp_path / "slow.html", slow_motion=10).read_text()
    (animation,) = [c for c in commands(page) if c["type"] == "set_animation"]
    for clip in animation["animations"]:
        assert clip["clip"]["fps"] == pytest.approx(50.0)  # 500 / 10
        for track in clip["clip"]["tracks"]:
            assert len(track["keys"]) == 121  # 0.24 s x 500 + 1
    assert "<title>raven run (x10 slow motion)</title>" in page
    assert "121 frames, 500 per simulated second" in page
    assert "played in x10 slow motion (2.40 s)" in page
    real = viz.animation_html(planar, times, qs, tmp_path / "real.html").read_text()
    assert "<title>raven run</title>" in real and "played in real time (0.24 s)" in real
    assert "13 frames, 50 per simulated second" in real
    fast = viz.animation_html(planar, times, qs, tmp_path / "fast.html", slow_motion=0.5)
    assert "(x2 fast motion)</title>" in fast.read_text()
    numeric = viz.animation_html(planar, times, qs, tmp_path / "n.html", slow_motion="10", fps=100)
    assert "x10 slow motion" in numeric.read_text()  # numbers given as text are converted
    # never more frames than samples: x400 of a 2 kHz log is drawn at 2000 fps, not 20000
    slowest = viz.animation_html(planar, times, qs, tmp_path / "s.html", slow_motion=400)
    assert "481 frames, 2000 per simulated second" in slowest.read_text()
    third = viz.animation_html(planar, times, qs, tmp_path / "t.html", slow_motion=0.3)
    assert "(x3.33 fast motion)</title>" in third.read_text()


@pytest.mark.parametrize("bad", [0, -2, float("nan"), float("inf"), "slow"])
def test_animation_refuses_a_bad_slow_motion_factor(planar, tmp_path, bad):
    times = np.array([0.0, 0.1])
    qs = np.tile(planar.q0, (2, 1))
    with pytest.raises(StateError, match="slow_motion"):
        viz.animation_html(planar, times, qs, tmp_path / "x.html", slow_motion=bad)


def test_animation_decimates_to_the_latest_sample_before_each_frame(planar, tmp_path):
    q0 = planar.q0
    times = np.array([0.0, 0.05, 0.1, 0.1, 0.25, 0.3])
    qs = np.array([q0 + np.array([0.01 * i, 0, 0, 0, 0, 0]) for i in range(len(times))])
    page = viz.animation_html(planar, times, qs, tmp_path / "d.html", fps=10)
    (animation,) = [c for c in commands(page.read_text()) if c["type"] == "set_animation"]
    base = next(c for c in animation["animations"] if c["path"].endswith("/000_base_0"))
    (position,) = [t for t in base["clip"]["tracks"] if t["name"] == ".position"]
    x = np.array([key["value"][0] for key in position["keys"]])
    # Frames at 0, 0.1, 0.2, 0.3 s show samples 0, 3 (the later of the two at 0.1 s), 3, 5.
    np.testing.assert_allclose(x - x[0], [0.0, 0.03, 0.03, 0.05], atol=1e-12)


def test_single_sample_run(planar, tmp_path):
    page = viz.animation_html(planar, np.array([0.0]), planar.q0[None, :], tmp_path / "one.html")
    (animation,) = [c for c in commands(page.read_text()) if c["type"] == "set_animation"]
    assert all(len(t["keys"]) == 1 for c in animation["animations"] for t in c["clip"]["tracks"])


def test_generic_model_with_primitives(tmp_path):
    model = pin.buildSampleModelManipulator()
    visual = pin.buildSampleGeometryModelManipulator(model)
    qs = [pin.neutral(model), pin.randomConfiguration(model)]
    page = viz.scene_html(model, visual, qs, tmp_path / "arm.html")
    objects = [c["path"] for c in commands(page.read_text()) if c["type"] == "set_object"]
    capsules = sum(type(o.geometry).__name__ == "Capsule" for o in visual.geometryObjects)
    per_copy = visual.ngeoms + 2 * capsules  # a capsule is a cylinder and two spheres
    assert sum(p.startswith("/meshcat/scene/instants/000_") for p in objects) == per_copy
    times = np.linspace(0.0, 0.5, 11)
    run = np.array([pin.interpolate(model, qs[0], qs[1], s) for s in times / 0.5])
    page = viz.scene_animation_html(model, visual, times, run, tmp_path / "arm_run.html", fps=20)
    assert "set_animation" in {c["type"] for c in commands(page.read_text())}


def test_generic_model_with_meshes(tmp_path):
    example_robot_data = pytest.importorskip("example_robot_data")
    solo = example_robot_data.load("solo12")
    page = viz.scene_html(solo.model, solo.visual_model, {"q0": solo.q0}, tmp_path / "solo.html")
    cmds = commands(page.read_text())
    meshes = [
        c
        for c in cmds
        if c["type"] == "set_object" and c["object"]["geometries"][0]["type"] == "_meshfile"
    ]
    assert len(meshes) == solo.visual_model.ngeoms


# ---------------------------------------------------------------------------------- errors


def _bad_pose_calls(planar, robot3d):
    q0 = planar.q0
    unnormalized = robot3d.q0.copy()
    unnormalized[3:7] *= 2.0
    nan = q0.copy()
    nan[2] = np.nan
    return {
        "short q": lambda p: viz.pose_html(planar, [np.zeros(5)], p),
        "2-D entry": lambda p: viz.pose_html(planar, {"a": np.zeros((2, 6))}, p),
        "3d q to planar": lambda p: viz.pose_html(planar, [robot3d.q0], p),
        "empty": lambda p: viz.pose_html(planar, [], p),
        "one vector": lambda p: viz.pose_html(planar, q0, p),
        "not a container": lambda p: viz.pose_html(planar, 3.0, p),
        "nan": lambda p: viz.pose_html(planar, [nan], p),
        "quaternion": lambda p: viz.pose_html(robot3d, [unnormalized], p),
        "layout": lambda p: viz.pose_html(planar, [q0], p, layout="grid"),
    }


def _bad_run_calls(planar):
    times, qs = planar_run(planar, duration=0.05)
    return {
        "rows": lambda p: viz.animation_html(planar, times, qs[:-1], p),
        "columns": lambda p: viz.animation_html(planar, times, np.zeros((len(times), 13)), p),
        "2-D times": lambda p: viz.animation_html(planar, times[:, None], qs, p),
        "no samples": lambda p: viz.animation_html(planar, times[:0], qs[:0], p),
        "decreasing": lambda p: viz.animation_html(planar, times[::-1], qs, p),
        "nan time": lambda p: viz.animation_html(
            planar, np.where(times > 0.02, np.nan, times), qs, p
        ),
        "fps 0": lambda p: viz.animation_html(planar, times, qs, p, fps=0),
        "fps -1": lambda p: viz.animation_html(planar, times, qs, p, fps=-1),
        "fps nan": lambda p: viz.animation_html(planar, times, qs, p, fps=float("nan")),
        "fps text": lambda p: viz.animation_html(planar, times, qs, p, fps="fast"),
    }


@needs_proc
def test_wrong_inputs_raise_raven_errors_and_write_nothing(planar, robot3d, tmp_path):
    calls = {**_bad_pose_calls(planar, robot3d), **_bad_run_calls(planar)}
    for name, call in calls.items():
        path = tmp_path / f"{name}.html"
        with pytest.raises(RavenError) as info:
            call(path)
        assert isinstance(info.value, StateError | UnknownNameError), name
        assert not path.exists(), name
    assert list(tmp_path.iterdir()) == []
    assert meshcat_children() == []


def test_unsupported_geometry_is_a_model_error(tmp_path):
    coal = pytest.importorskip("coal")
    model = pin.buildSampleModelManipulator()
    visual = pin.GeometryModel()
    floor = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    visual.addGeometryObject(pin.GeometryObject("floor", 0, pin.SE3.Identity(), floor))
    with pytest.raises(ModelError, match="floor"):
        viz.scene_html(model, visual, [pin.neutral(model)], tmp_path / "x.html")


@needs_proc
def test_server_is_stopped_and_old_file_kept_when_a_call_fails(planar, tmp_path, monkeypatch):
    path = tmp_path / "poses.html"
    path.write_text("old")

    def broken(*args, **kwargs):
        assert meshcat_children(), "the server should be running inside the session"
        raise RuntimeError("boom")

    monkeypatch.setattr(viz, "_load_robot", broken)
    with pytest.raises(RuntimeError, match="boom"):
        viz.pose_html(planar, [planar.q0], path)
    assert path.read_text() == "old"
    assert meshcat_children() == []
    assert [p.name for p in tmp_path.iterdir()] == ["poses.html"]


@needs_proc
def test_server_is_stopped_after_success(pose_page, animation_page):
    assert pose_page.exists() and animation_page.exists()
    assert meshcat_children() == []


# ---------------------------------------------------------------------------------- browser


def require_chromium() -> None:
    if CHROMIUM.exists():
        return
    if os.environ.get("CI"):
        pytest.fail(f"CI is set but {CHROMIUM} is missing (.ci/run installs Debian's chromium)")
    pytest.skip(f"{CHROMIUM} not installed")


def pixel_classes(image: np.ndarray) -> dict[str, np.ndarray]:
    """Masks of RAVEN's colours under meshcat's lights (the caption strip is left out)."""
    rgb = image[30:, :, :3].astype(float)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return {
        "limb": (r > 0.45) & (g > 0.15 * r) & (g < 0.75 * r) & (b < 0.4 * r),  # 0.9 0.45 0.1
        "body": (r < 0.35) & (g < 0.35) & (b < 0.4) & (np.abs(r - g) < 0.08),  # 0.25 0.25 0.28
        "foot": (b > 0.45) & (r < 0.5 * b) & (g > 0.3 * b) & (g < 0.85 * b),  # 0.2 0.5 0.8
    }


def distinct_colours(image: np.ndarray) -> int:
    q = np.round(image[..., :3] * 255).astype(np.int64)
    return int(np.unique(q[..., 0] * 65536 + q[..., 1] * 256 + q[..., 2]).size)


def screenshot(page: Path, png: Path, profile: Path, budget_ms: int) -> np.ndarray:
    """Render ``page`` in headless Chromium; retry with SwiftShader flags if it is blank."""
    image = None
    for extra in WEBGL_FLAG_SETS:
        png.unlink(missing_ok=True)
        args = [
            str(CHROMIUM),
            *CHROMIUM_FLAGS,
            *extra,
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={budget_ms}",
            f"--screenshot={png}",
            page.as_uri(),
        ]
        result = subprocess.run(args, capture_output=True, text=True, timeout=120, check=False)
        assert png.exists(), f"chromium wrote no screenshot: {result.stderr[-2000:]}"
        image = matplotlib.image.imread(png)
        if distinct_colours(image) > 100:
            break
    assert image is not None
    return image


def test_pose_page_renders_the_robots(pose_page, tmp_path):
    require_chromium()
    image = screenshot(pose_page, tmp_path / "poses.png", tmp_path / "profile", 8000)
    assert image.shape[:2] == (600, 800)
    assert distinct_colours(image) > 500, "the WebGL canvas is blank"
    masks = pixel_classes(image)
    assert masks["limb"].sum() > 200  # two orange legs on each of three copies
    assert masks["body"].sum() > 4000  # dark fuselages and motors
    assert masks["foot"].sum() > 50  # blue feet
    # Three copies side by side: the legs are spread over the width of the view...
    columns = np.flatnonzero(masks["limb"].any(axis=0))
    assert columns.max() - columns.min() > 0.4 * image.shape[1]
    # ...and framed: no leg or foot touches the image borders (the grid's dark lines do, so
    # the body colour is no use here).
    rows, cols = np.nonzero(masks["limb"] | masks["foot"])
    assert cols.min() > 5 and cols.max() < image.shape[1] - 5
    assert rows.min() > 5 and rows.max() < image.shape[0] - 40


def test_animation_page_plays_offline(animation_page, tmp_path):
    require_chromium()

    def legs_centroid(image):
        limb = pixel_classes(image)["limb"]
        assert limb.sum() > 100 and pixel_classes(image)["body"].sum() > 1000
        rows, cols = np.nonzero(limb)
        return np.array([cols.mean(), rows.mean()])

    late = legs_centroid(screenshot(animation_page, tmp_path / "late.png", tmp_path / "p0", 8000))
    # meshcat's animation clock is real time: under CPU load an "early" frame can be taken
    # later into the 1 s run. Take up to three and keep the earliest (leftmost legs).
    early = None
    for attempt in range(3):
        png = tmp_path / f"early{attempt}.png"
        centroid = legs_centroid(screenshot(animation_page, png, tmp_path / f"p{attempt + 1}", 100))
        early = centroid if early is None or centroid[0] < early[0] else early
        if late[0] - early[0] > 40:
            break
    # The run moves the robot 0.4 m forward and 0.3 m up: the legs move right and up.
    motion = late - early
    assert motion[0] > 40 and motion[1] < -20, motion


# ------------------------------------------------------------------- other robots' pages


@pytest.fixture(scope="module")
def talos_pages(tmp_path_factory):
    """Pose and animation pages of talos_legs from raven_wbc.robots (ERD meshes)."""
    from raven_wbc.robots.erd import load_robot

    robot = load_robot("talos_legs")
    out = tmp_path_factory.mktemp("talos")
    crouch = robot.q0.copy()
    crouch[2] -= 0.05
    poses = viz.pose_html(robot, {"q0": robot.q0, "lower": crouch}, out / "poses.html")
    times = np.linspace(0.0, 0.4, 41)
    run = np.array([robot.q0 + (s / 0.4) * (crouch - robot.q0) for s in times])
    animation = viz.animation_html(robot, times, run, out / "animation.html")
    return robot, poses, animation


def test_robot_pages_hold_every_mesh(talos_pages):
    robot, poses, animation = talos_pages
    for page, copies in ((poses, 2), (animation, 1)):
        cmds = commands(page.read_text())
        meshes = [
            c
            for c in cmds
            if c["type"] == "set_object" and c["object"]["geometries"][0]["type"] == "_meshfile"
        ]
        assert len(meshes) == copies * robot.visual_model.ngeoms
    assert "set_animation" in {c["type"] for c in commands(animation.read_text())}


def test_robot_without_visuals_is_a_model_error(tmp_path):
    from raven_wbc.robots.erd import load_robot

    robot = load_robot("solo12", visuals=False)
    with pytest.raises(ModelError, match="no visual model"):
        viz.pose_html(robot, {"q0": robot.q0}, tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()


def test_robot_pose_page_renders_its_meshes(talos_pages, tmp_path):
    """talos_legs' ERD meshes reach the WebGL canvas: dark legs and light feet and pelvis."""
    require_chromium()
    _, poses, _ = talos_pages
    image = screenshot(poses, tmp_path / "talos.png", tmp_path / "profile", 8000)
    assert distinct_colours(image) > 500, "the WebGL canvas is blank"
    rgb = image[30:, :, :3]
    dark = (rgb.max(axis=2) < 0.25).sum()  # the legs' black shells
    assert dark > 0.02 * rgb.shape[0] * rgb.shape[1]


def test_animation_draws_the_terrain_where_it_is(planar, tmp_path):
    """A box and a gap: a block from the ground up to the box's top, a dark block from the
    gap's floor to the ground, each over its rectangle (clipped to the scene's ground)."""

    terrain = Terrain(
        (
            TerrainPiece("pit", "gap", (0.05, 0.165), (-math.inf, math.inf), -0.3),
            TerrainPiece("box", "box", (0.3, 0.6), (-0.2, 0.2), 0.26),
        )
    )
    times, qs = planar_run(planar, duration=0.2)
    page = viz.animation_html(planar, times, qs, tmp_path / "t.html", terrain=terrain)
    cmds = commands(page.read_text())
    boxes = {
        c["path"]: c["object"]["geometries"][0]
        for c in cmds
        if c["type"] == "set_object" and c["path"].startswith("/meshcat/scene/terrain/")
    }
    assert sorted(boxes) == ["/meshcat/scene/terrain/box", "/meshcat/scene/terrain/pit"]
    where = transforms(cmds)
    box, pit = boxes["/meshcat/scene/terrain/box"], boxes["/meshcat/scene/terrain/pit"]
    assert box["width"] == pytest.approx(0.3) and box["height"] == pytest.approx(0.4)
    top = where["/meshcat/scene/terrain/box"][2, 3] + 0.5 * box["depth"]
    assert top == pytest.approx(0.26)
    assert pit["width"] == pytest.approx(0.115)
    floor = where["/meshcat/scene/terrain/pit"][2, 3] - 0.5 * pit["depth"]
    assert floor == pytest.approx(-0.3)
    assert where["/meshcat/scene/terrain/pit"][0, 3] == pytest.approx(0.1075)
    # Unbounded in y: clipped to the ground slab (the run's extent and 0.5 m around it).
    assert 1.0 < pit["height"] < 3.0

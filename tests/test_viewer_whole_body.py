"""The browser viewer with whole-body trajectories (a floating base, the legs) and its mesh cache.

The scene is checked through the server's own scene nodes: the robot's root frame and the chain of link
frames viser sends to the browser, composed, against Pinocchio's forward kinematics of the trajectory; and
in headless Chromium (tests/test_viewer.py's browser and pixel helpers; ``KR_WRITE_SCREENSHOTS=1`` writes
docs/figures/viewer/viewer_whole_body.png).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

# the browser helpers of the other viewer tests (pytest puts tests/ on the path: no package to import from)
from test_viewer import _drawn, _save, _settled, _wait_for, chromium

import kinretarget as kr
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.cli import main
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.trajectory import Demonstration, JointTrajectory
from kinretarget.viewer import build_scene
from kinretarget.viewer.model import BONES

FRAMES = (400, 500)  # 100 frames of the bundled clip: the demonstrator walks and turns
needs_viser = pytest.mark.skipif(
    importlib.util.find_spec("viser") is None,
    reason="the viewer's back end is the view extra: pip install 'kinretarget[view]'",
)


@pytest.fixture(scope="module")
def g1() -> kr.Robot:
    return kr.load_robot("g1")


@pytest.fixture(scope="module")
def clip() -> Demonstration:
    return read_demonstration(bundled_clip()).slice(*FRAMES)


@pytest.fixture(scope="module")
def saved(g1: kr.Robot, clip: Demonstration, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A whole-body trajectory of g1, saved the way `kinretarget retarget --body whole` saves it."""
    trajectory, _ = WholeBodyRetargeter(Retargeter(g1)).retarget(clip)
    return trajectory.save(tmp_path_factory.mktemp("whole") / "cmu_13_26_g1_whole.npz")


def _scene_pose(nodes: object, link: str) -> pin.SE3:
    """``link``'s pose in the scene as the server's nodes hold it: the root frame, then every link frame
    from the URDF's root down to ``link``."""
    visual, frames, root = nodes.visual, nodes.frames, nodes.root  # type: ignore[attr-defined]
    chain = []
    while link != visual.root_link:
        k = visual.children.index(link)
        chain.append(frames[k])
        link = visual.parents[k]
    pose = pin.SE3(pin.Quaternion(*root.wxyz).matrix(), np.array(root.position))
    for handle in reversed(chain):
        pose = pose * pin.SE3(pin.Quaternion(*handle.wxyz).matrix(), np.array(handle.position))
    return pose


@needs_viser
def test_the_robot_s_base_and_feet_follow_a_saved_whole_body_trajectory(
    g1: kr.Robot, clip: Demonstration, saved: Path
) -> None:
    from kinretarget.viewer import ViewerSettings, view

    trajectory = JointTrajectory.load(saved)
    assert trajectory.base is not None
    Q = trajectory.configurations(g1)
    data = g1.model.createData()
    first, last = 5, trajectory.n_frames - 5
    assert np.linalg.norm(trajectory.base[last, :3] - trajectory.base[first, :3]) > 0.02, "the base moves"
    with view(trajectory, demo=clip, settings=ViewerSettings(port=0, closest_pairs=0)) as viewer:
        nodes = viewer.robots[0]
        for k in (first, last):
            viewer.set_frame(k)
            np.testing.assert_allclose(nodes.root.position, trajectory.base[k, :3], atol=1e-6)
            np.testing.assert_array_equal(viewer.state()["tracks"]["g1"]["root_position"], nodes.root.position)
            x, y, z, w = trajectory.base[k, 3:]
            assert abs(np.dot(nodes.root.wxyz, [w, x, y, z])) == pytest.approx(1.0, abs=1e-9), "its heading too"
            pin.framesForwardKinematics(g1.model, data, Q[k])
            for side in ("left", "right"):
                foot = g1.spec.legs[side].foot_frame
                expected = data.oMf[g1.model.getFrameId(foot)]
                in_scene = _scene_pose(nodes, foot)
                np.testing.assert_allclose(in_scene.translation, expected.translation, atol=1e-4)
                np.testing.assert_allclose(in_scene.rotation, expected.rotation, atol=1e-6)
            shown = viewer.state()["tracks"]["g1"]["configuration"]
            for joint in g1.spec.legs["left"].joints:  # the legs' joints, as the page's configuration has them
                assert shown[nodes.visual.actuated.index(joint)] == pytest.approx(trajectory[joint][k], abs=1e-12)
        skeleton = viewer.scene.skeleton
        assert skeleton is not None
        bones = {(skeleton.names[i], skeleton.names[j]) for i, j in skeleton.bones}
        assert {("left_knee", "left_ankle"), ("right_ankle", "right_toe")} <= bones <= set(BONES)
        feet = [skeleton.names.index(n) for n in ("left_ankle", "left_toe", "right_ankle", "right_toe")]
        assert skeleton.points[:, feet, 2].min() == pytest.approx(viewer.scene.ground_z, abs=1e-9), "on the ground"
        state = viewer.state()
        shown_points = state["skeleton"]  # viser sends points as float16: a millimetre at a metre
        np.testing.assert_allclose(shown_points, skeleton.points[viewer.scene.skeleton_frame(last)], atol=2e-3)


@needs_viser
def test_the_command_shows_a_whole_body_file_and_retargets_a_clip_s_whole_body(
    saved: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["view", str(saved), "--port", "0", "--no-block"]) == 0
    assert "1 trajectories, 100 frames" in capsys.readouterr().out
    assert main(["view", str(saved), "--body", "whole", "--no-block"]) == 2
    assert "--body are for a demonstration" in capsys.readouterr().err
    argv = ["view", str(bundled_clip()), "--robot", "g1", "--body", "whole", "--frames", "400", "430"]
    assert main([*argv, "--port", "0", "--no-block"]) == 0
    out = capsys.readouterr().out
    assert "whole body in" in out and "1 trajectories, 30 frames" in out, "retargeted as `retarget --body whole` does"


@needs_viser
def test_a_demonstration_is_retargeted_with_the_whole_body_on_the_fly(g1: kr.Robot, clip: Demonstration) -> None:
    from kinretarget.viewer import ViewerSettings, view

    short = clip.slice(0, 30)
    with view(short, "g1", body="whole", settings=ViewerSettings(port=0, closest_pairs=0)) as viewer:
        track = viewer.scene.tracks[0]
        assert track.trajectory.base is not None and track.trajectory.n_frames == short.n_frames
        knee = track.trajectory["left_knee_joint"]
        assert np.ptp(knee) > 1e-3, "the legs move"
        viewer.set_frame(20)
        np.testing.assert_allclose(viewer.robots[0].root.position, track.trajectory.base[20, :3], atol=1e-6)
    with pytest.raises(kr.errors.UnknownNameError, match="body"):
        view(short, "g1", body="legs")  # type: ignore[arg-type]


@needs_viser
def test_the_execution_of_a_whole_body_trajectory_is_drawn_on_its_base(g1: kr.Robot, saved: Path) -> None:
    from kinretarget.viewer import Viewer, ViewerSettings, executed_motion

    trajectory = JointTrajectory.load(saved)
    realised = executed_motion(trajectory, g1)  # PyBullet, the base driven along the plan
    assert realised.base is not None
    scene = build_scene([(trajectory, g1)], executed=[realised])
    with Viewer(scene, ViewerSettings(port=0, closest_pairs=0)) as viewer:
        viewer.set_frame(60)
        ghost = viewer.executed[0]
        (k,) = scene.overlay_frames(60)
        np.testing.assert_allclose(ghost.root.position, realised.base[k, :3], atol=1e-6)
        error = np.abs(ghost.track.Q[k, 7:] - scene.tracks[0].Q[60, 7:]).max()
        assert 1e-6 < error < 0.5, f"PyBullet tracks the plan's joints closely but not exactly ({error:.3f} rad)"


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    yield from chromium()


@needs_viser
def test_a_whole_body_scene_renders_and_follows_the_slider_in_chromium(
    browser: Any, clip: Demonstration, saved: Path
) -> None:
    """g1's meshes, legs and moving base drawn in a real page; the page's slider moves the picture and the root."""
    from kinretarget.viewer import ViewerSettings, view

    trajectory = JointTrajectory.load(saved)
    assert trajectory.base is not None
    # software WebGL: no image lighting; no closest pairs (g1's collision models would take seconds)
    plain = ViewerSettings(port=0, environment_map=False, shadows=False, closest_pairs=0)
    with view(trajectory, demo=clip, settings=plain) as viewer:
        page = browser.new_page()
        try:
            page.goto(viewer.url)
            _wait_for(lambda: viewer.server.get_clients(), 60, "the page to connect to the viewer")
            first = _settled(page, 60)
            note = page.locator(".mantine-Notification-closeButton")  # viser's note on software WebGL
            if note.count():  # closed: it covers the robot's head in the 800 x 500 page
                note.first.click()
                first = _settled(page, 20)
            assert _drawn(first) > 0.03 and first[160:, :500].std() > 10, "the canvas shows the scene, not a blank page"
            root = viewer.state()["tracks"]["g1"]["root_position"]
            np.testing.assert_allclose(root, trajectory.base[0, :3], atol=1e-6)

            target = trajectory.n_frames - 1  # the page's frame slider, moved to its end with the keyboard
            thumb = page.get_by_role("slider").nth(1)  # the speed slider comes first
            assert thumb.get_attribute("aria-valuemax") == str(target)
            thumb.focus()
            thumb.press("End")
            _wait_for(lambda: viewer.frame == target, 10, "the server to get the slider's frame")
            moved_root = viewer.state()["tracks"]["g1"]["root_position"]
            np.testing.assert_allclose(moved_root, trajectory.base[target, :3], atol=1e-6)
            assert np.linalg.norm(moved_root - root) > 0.05, "the floating base moved (8.6 cm in these frames)"
            moved = _settled(page, 60)
            changed = (np.abs(moved.astype(int) - first).sum(axis=2) > 30)[160:, :500].mean()
            assert changed > 0.01, f"the picture changed where the bodies are ({changed:.4f} of the view)"
            _save(moved, "viewer_whole_body.png")
        finally:
            page.close()


def test_an_arms_only_skeleton_is_unchanged_beside_a_whole_body_robot(g1: kr.Robot, clip: Demonstration) -> None:
    """Without a base the skeleton's pelvis stands at the robot's base height, scaled by the arms (as before)."""
    arms = JointTrajectory.from_configurations(g1, clip.time, np.tile(g1.q_neutral, (clip.n_frames, 1)))
    scene = build_scene([(arms, g1)], clip, spacing=0.9)
    assert scene.skeleton is not None
    np.testing.assert_allclose(scene.skeleton.points[0, scene.skeleton.names.index("pelvis")], [0.0, 0.9, 0.0])


# -- the mesh cache -------------------------------------------------------------------------------------
@needs_viser
def test_the_mesh_cache_survives_deletion_and_damage(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from kinretarget.viewer import meshes

    hoap = kr.load_robot("hoap")
    monkeypatch.setenv("KINRETARGET_CACHE", str(tmp_path))
    monkeypatch.setattr(meshes, "_memory", {})
    built = meshes.visual_scene(hoap)
    path = meshes.cache_path(hoap, meshes.scene_key(hoap))
    assert path.is_file() and path.parent == tmp_path / "viewer"

    def again() -> meshes.VisualScene:
        monkeypatch.setattr(meshes, "_memory", {})
        return meshes.visual_scene(hoap)

    loaded = again()
    assert [m.glb for m in loaded.meshes] == [m.glb for m in built.meshes] and loaded.nodes == built.nodes
    for damage in (b"", b"PK\x03\x04 garbage", path.read_bytes()[:-200]):
        path.write_bytes(damage)
        assert [m.glb for m in again().meshes] == [m.glb for m in built.meshes]
        assert meshes.load_visual_scene(path, meshes.scene_key(hoap)).nodes == built.nodes, "written again, whole"
    path.unlink()
    assert again().actuated == built.actuated and path.is_file()
    with pytest.raises(kr.errors.MotionFileError, match="another key"):
        meshes.load_visual_scene(path, "0" * 64)


@needs_viser
def test_a_viewer_of_a_saved_trajectory_loads_no_mesh_library_nor_collision_model(
    g1: kr.Robot, saved: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Cached meshes: the command neither imports trimesh, yourdfpy, scipy's spatial module nor coal's models
    (checked in a fresh process, which shares this one's cache)."""
    from kinretarget.viewer import meshes

    monkeypatch.setattr(meshes, "_memory", {})
    meshes.visual_scene(g1)  # the cache filled (read from it, or built and written)
    assert meshes.cache_path(g1, meshes.scene_key(g1)).is_file()
    code = (
        "import sys; from kinretarget.cli import main; "
        f"assert main(['view', {str(saved)!r}, '--port', '0', '--no-block']) == 0; "
        "print(sorted(m for m in ('trimesh', 'yourdfpy', 'scipy.spatial', 'networkx', 'pybullet', 'matplotlib', "
        "'kinretarget.collision', 'kinretarget.grids') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "[]", done.stdout


@needs_viser
def test_closest_pairs_wait_for_a_browser_to_connect() -> None:
    """The start builds no collision model; the first browser to connect gets the pairs of the frame shown."""
    import time

    import msgspec
    import viser
    from viser._messages import ViewerCameraMessage
    from websockets.sync.client import connect

    from kinretarget.viewer import Viewer, ViewerSettings

    hoap = kr.load_robot("hoap")
    still = JointTrajectory.from_configurations(hoap, [0.0, 0.1], np.tile(hoap.q_neutral, (2, 1)))
    with Viewer(build_scene([(still, hoap)]), ViewerSettings(port=0)) as viewer:
        assert viewer._pairs[0]._checker is None and viewer.controls.pairs.content == ""
        url, protocol = f"ws://127.0.0.1:{viewer.port}", f"viser-v{viser.__version__}"
        with connect(url, subprotocols=[protocol]) as browser:  # type: ignore[list-item]
            # what a page sends first: viser counts a client as connected from its first camera message
            camera = ViewerCameraMessage(
                (1.0, 0.0, 0.0, 0.0), (2.0, 0.0, 1.0), 1.0, 0.01, 100.0, 500, 800, (0, 0, 0), (0, 0, 1)
            )
            browser.send(msgspec.msgpack.encode(camera.as_serializable_dict()))
            end = time.perf_counter() + 30.0
            while not viewer.controls.pairs.content and time.perf_counter() < end:
                time.sleep(0.05)
        (link_a, link_b, distance), *_ = viewer.closest_pairs()["hoap"]
        assert f"{link_a} - {link_b}: {1000.0 * distance:.1f} mm" in viewer.controls.pairs.content

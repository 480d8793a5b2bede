"""The browser viewer (kinretarget.viewer): its scene model without a browser, then in real headless Chromium.

The browser tests need viser (the ``view`` extra), playwright (Python) and a Chromium (Debian's
``chromium`` package, as ``.ci/run`` installs it); each skips with the reason when one is missing.
``KR_WRITE_SCREENSHOTS=1`` writes the screenshots of docs/viewer.md into docs/figures/viewer/.
"""

from __future__ import annotations

import base64
import importlib.util
import io
import os
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.cli import main
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError
from kinretarget.executable import make_executable
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.status import PoseStatus
from kinretarget.trajectory import Demonstration, JointTrajectory
from kinretarget.viewer import ClosestPairs, ViewerMissingError, badge, build_scene, require_viser, source_frames
from kinretarget.viewer.backend import HEADLESS_CHROMIUM_ARGS
from kinretarget.viewer.model import BONES

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures" / "viewer"
CHROMIUM = os.environ.get("KR_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = list(HEADLESS_CHROMIUM_ARGS)
FRAMES = (380, 500)  # 1 s of the bundled clip at 120 fps, where hoap takes alternative poses (frames 54-61)


@pytest.fixture(scope="module")
def hoap() -> kr.Robot:
    return kr.load_robot("hoap")


@pytest.fixture(scope="module")
def demo() -> Demonstration:
    return read_demonstration(bundled_clip()).slice(*FRAMES)


@pytest.fixture(scope="module")
def trajectory(hoap: kr.Robot, demo: Demonstration) -> JointTrajectory:
    planned, _ = Retargeter(hoap).retarget(demo)
    return make_executable(planned, hoap)[0]


def _with_detour(trajectory: JointTrajectory, after: int, count: int) -> JointTrajectory:
    """``trajectory`` with ``count`` copies of frame ``after`` inserted after it, flagged DETOUR on the left arm."""
    k = np.r_[np.arange(after + 1), np.full(count, after), np.arange(after + 1, trajectory.n_frames)]
    status = trajectory.status[k].copy()
    status[after + 1 : after + 1 + count, 0] |= int(PoseStatus.DETOUR)
    dt = float(np.median(np.diff(trajectory.time)))
    return JointTrajectory(
        np.arange(k.size) * dt,
        trajectory.joint_names,
        trajectory.positions[k],
        trajectory.robot,
        trajectory.arms,
        status,
    )


# -- the scene model, without a browser ---------------------------------------------------------------
def test_frames_map_to_the_robot_configuration_and_arm_points(hoap: kr.Robot, trajectory: JointTrajectory) -> None:
    scene = build_scene([(trajectory, hoap)])
    track = scene.tracks[0]
    for k in (0, trajectory.n_frames // 2, trajectory.n_frames - 1):
        for name, value in track.joint_values(k).items():
            jm = hoap.model.joints[hoap.model.getJointId(name)]
            assert track.Q[k, jm.idx_q] == pytest.approx(value, abs=1e-12)
        for side, arm in hoap.arms.items():
            wrist, elbow = arm.forward(track.Q[k, arm.q_index])
            np.testing.assert_allclose(track.arm_points[side][k, 2], wrist, atol=1e-6)
            np.testing.assert_allclose(track.arm_points[side][k, 1], elbow, atol=1e-6)
    assert scene.ground_z < -0.1, "hoap's feet are well below its base"


def test_the_urdf_configuration_follows_the_trajectory_by_joint_name(
    hoap: kr.Robot, trajectory: JointTrajectory
) -> None:
    from kinretarget.viewer.backend import load_visual_urdf
    from kinretarget.viewer.nodes import configuration_table

    urdf = load_visual_urdf(hoap)
    names = list(urdf.actuated_joint_names)[::-1]  # any order: matched by name
    table = configuration_table(build_scene([(trajectory, hoap)]).tracks[0], names)
    moved = [n for n in names if n in trajectory.joint_names]
    assert len(moved) >= 8, "both arms' joints are in the URDF"
    for name in moved:
        np.testing.assert_array_equal(table[:, names.index(name)], trajectory[name])


def test_pinocchio_poses_of_the_urdf_links_are_yourdfpy_s(hoap: kr.Robot, trajectory: JointTrajectory) -> None:
    """The viewer moves viser's URDF frames with Pinocchio's forward kinematics: the same poses as yourdfpy's."""
    import pinocchio as pin

    from kinretarget.viewer.backend import load_visual_urdf
    from kinretarget.viewer.nodes import configuration_table, joint_frame_poses, urdf_link_pairs

    urdf = load_visual_urdf(hoap)
    track = build_scene([(trajectory, hoap)]).tracks[0]
    table = configuration_table(track, list(urdf.actuated_joint_names))
    links = urdf_link_pairs(hoap.model, urdf)
    for k in (0, trajectory.n_frames - 1):
        poses = joint_frame_poses(hoap.model, hoap.model.createData(), links, track.Q[k])
        urdf.update_cfg(table[k])
        for (w, x, y, z, *p), joint in zip(poses, urdf.joint_map.values(), strict=True):
            T = urdf.get_transform(joint.child, joint.parent)
            np.testing.assert_allclose(p, T[:3, 3], atol=1e-9)
            np.testing.assert_allclose(pin.Quaternion(w, x, y, z).matrix(), T[:3, :3], atol=1e-9)


def test_the_skeleton_is_scaled_to_the_robot_and_stands_beside_it(
    hoap: kr.Robot, trajectory: JointTrajectory, demo: Demonstration
) -> None:
    scene = build_scene([(trajectory, hoap)], demo, spacing=0.7)
    skeleton = scene.skeleton
    assert skeleton is not None
    pelvis = skeleton.points[0, skeleton.names.index("pelvis")]
    np.testing.assert_allclose(pelvis, [0.0, 0.7, 0.0], atol=1e-12)
    robot_arm = np.mean([a.upper_arm_length + a.forearm_length for a in hoap.arms.values()])
    for side in ("left", "right"):
        p = {
            part: skeleton.points[:, skeleton.names.index(f"{side}_{part}")] for part in ("shoulder", "elbow", "wrist")
        }
        length = np.median(
            np.linalg.norm(p["elbow"] - p["shoulder"], axis=1) + np.linalg.norm(p["wrist"] - p["elbow"], axis=1)
        )
        assert length == pytest.approx(robot_arm, rel=0.05), "scaled arms as long as the robot's (both arms' mean)"
    assert {(skeleton.names[i], skeleton.names[j]) for i, j in skeleton.bones} == {
        b for b in BONES if set(b) <= set(demo.names)
    }
    assert skeleton.segments(5).shape == (len(skeleton.bones), 2, 3)


def test_inserted_frames_hold_the_skeleton_and_the_other_tracks(
    hoap: kr.Robot, trajectory: JointTrajectory, demo: Demonstration
) -> None:
    detoured = _with_detour(trajectory, after=40, count=5)
    np.testing.assert_array_equal(source_frames(detoured)[38:48], [38, 39, 40, 40, 40, 40, 40, 40, 41, 42])
    scene = build_scene([(detoured, hoap), (trajectory, hoap)], demo, labels=["detoured", "plain"])
    assert scene.tracks[1].offset[1] < scene.tracks[0].offset[1] < scene.skeleton.points[0, 0, 1]  # type: ignore[union-attr]
    for k in range(41, 46):  # the inserted frames: the skeleton and the second track wait on frame 40
        assert scene.skeleton_frame(k) == 40
        assert scene.frame(k)[1].frame == 40
        assert "DETOUR" in scene.frame(k)[0].badges["left"].text
    assert scene.frame(46)[1].frame == 41 and scene.skeleton_frame(46) == 41
    with pytest.raises(InvalidInputError, match="outside the timeline"):
        scene.frame(detoured.n_frames)


def test_an_execution_is_drawn_over_its_plan_and_follows_it_by_time(
    hoap: kr.Robot, trajectory: JointTrajectory
) -> None:
    from kinretarget.viewer import executed_motion

    realised = executed_motion(trajectory, hoap)
    scene = build_scene([(trajectory, hoap), (trajectory, hoap)], executed=[None, realised])
    ((index, ghost),) = scene.overlays
    assert index == 1 and ghost.label == "hoap 1 executed"
    np.testing.assert_array_equal(ghost.offset, scene.tracks[1].offset)
    for k in (0, trajectory.n_frames // 2, trajectory.n_frames - 1):
        (shown,) = scene.overlay_frames(k)
        assert abs(realised.time[shown] - trajectory.time[scene.frame(k)[1].frame]) < 1e-9
    error = np.abs(ghost.Q - scene.tracks[1].Q).max()
    assert 1e-6 < error < 0.5, f"PyBullet tracks the plan closely but not exactly ({error:.3f} rad)"
    with pytest.raises(InvalidInputError, match="1 executions for 2 trajectories"):
        build_scene([(trajectory, hoap), (trajectory, hoap)], executed=[realised])


def test_badges_name_every_flag_and_colour_the_most_telling() -> None:
    ok, held = badge(0), badge(int(PoseStatus.ALTERNATIVE | PoseStatus.HELD))
    assert ok.text == "OK" and ok.colour == (40, 170, 80)
    assert held.text == "ALTERNATIVE, HELD" and held.colour == badge(int(PoseStatus.HELD)).colour
    colours = {
        badge(int(f)).colour for f in (PoseStatus.ALTERNATIVE, PoseStatus.HELD, PoseStatus.CLAMPED, PoseStatus.DETOUR)
    }
    assert len(colours | {ok.colour}) == 5, "the four flags and OK look different"
    assert badge(int(PoseStatus.PLANNED)).colour == ok.colour and badge(int(PoseStatus.PLANNED)).text == "PLANNED"


def test_closest_pairs_are_the_checker_s_smallest_distances(hoap: kr.Robot, trajectory: JointTrajectory) -> None:
    q = trajectory.configurations(hoap)[trajectory.n_frames // 2]
    pairs = ClosestPairs(hoap).at(q, n=4)
    distances = [p.distance for p in pairs]
    assert len(pairs) == 4 and distances == sorted(distances)
    assert distances[0] == pytest.approx(SelfCollision.build(hoap).min_distance(q), abs=1e-9)
    assert len({(p.link_a, p.link_b) for p in pairs}) == 4
    assert pairs[0].text().endswith(" mm")
    with pytest.raises(InvalidInputError, match="at least 1"):
        ClosestPairs(hoap).at(q, n=0)


def test_reachable_cells_stand_around_the_robot_s_shoulders(hoap: kr.Robot, trajectory: JointTrajectory) -> None:
    track = build_scene([(trajectory, hoap), (trajectory, hoap)], spacing=0.8).tracks[1]
    for side, arm in hoap.arms.items():
        cells = track.reachable_cells(side, max_points=500)
        assert 100 < len(cells) <= 500
        distance = np.linalg.norm(cells - (arm.shoulder + np.array([0.0, -0.8, 0.0])), axis=1)
        assert distance.max() <= arm.reach[1] + 0.035, "cells (2 cm) within the arm's reach of its shoulder"
        assert (np.sign(cells[:, 1] + 0.8) == (1 if side == "left" else -1)).mean() > 0.6, "mostly on the arm's side"


def test_a_trajectory_for_another_robot_is_refused(trajectory: JointTrajectory) -> None:
    with pytest.raises(InvalidInputError, match="for robot 'hoap', not 'cog'"):
        build_scene([(trajectory, kr.load_robot("cog"))])


def test_without_viser_the_error_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "viser", None)  # what Python does when a module cannot be imported
    with pytest.raises(ViewerMissingError, match=r"pip install 'kinretarget\[view\]'"):
        require_viser()


# -- the server and the command -------------------------------------------------------------------------
needs_viser = pytest.mark.skipif(
    importlib.util.find_spec("viser") is None,
    reason="the viewer's back end is the view extra: pip install 'kinretarget[view]'",
)


@needs_viser
def test_the_command_refuses_bad_input(
    tmp_path: Path, trajectory: JointTrajectory, capsys: pytest.CaptureFixture[str]
) -> None:
    saved = trajectory.save(tmp_path / "wave_hoap.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    (tmp_path / "notes.txt").write_text("hello")
    cases = [
        ([str(tmp_path / "junk.npz")], "neither a joint trajectory"),
        ([str(tmp_path / "notes.txt")], "not a .txt file"),
        ([str(saved), "--robot", "talos"], "is for robot 'hoap', not 'talos': give --robot hoap"),
        ([str(saved), "--port", "70000"], "port must be 0-65535"),
        ([str(saved), "--mapping", "usm"], "--mapping, --frames and --body are for a demonstration"),
    ]
    for argv, message in cases:
        assert main(["view", *argv, "--no-block"]) == 2
        assert message in capsys.readouterr().err


@needs_viser
def test_the_command_shows_a_clip_retargeted_on_the_fly_and_exports_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    html = tmp_path / "out" / "scene.html"
    argv = ["view", str(bundled_clip()), "--frames", "380", "440", "--mapping", "usm", "--mapping", "nusm"]
    assert main([*argv, "--port", "0", "--no-block", "--export", str(html)]) == 0
    out = capsys.readouterr().out
    assert "viewer ready" in out and "2 trajectories" in out and "open http://localhost:" in out
    assert "with USM" in out and "with NUSM" in out, "each mapping retargeted the way `kinretarget retarget` does"
    text = html.read_text()
    assert "window.__VISER_EMBED_DATA__=" in text and len(text) > 500_000, "viser's client with the recording inlined"


@needs_viser
def test_playback_keeps_the_clip_s_pace(hoap: kr.Robot, trajectory: JointTrajectory) -> None:
    from kinretarget.viewer import Viewer, ViewerSettings

    with Viewer(build_scene([(trajectory, hoap)]), ViewerSettings(port=0, loop=False)) as viewer:
        viewer.controls.speed.value = 0.5
        t0 = time.perf_counter()
        viewer.play()
        time.sleep(1.0)
        wall, shown = time.perf_counter() - t0, viewer.frame
        viewer.pause()
        clip = float(trajectory.time[shown] - trajectory.time[0])
        assert clip == pytest.approx(0.5 * wall, abs=0.15), "half speed: the clip's clock at half the wall clock"
        assert 10 <= viewer.pushed <= 60 * wall + 1, "frames pushed, at most the cap of 60 per second"
        assert not viewer.playing and viewer.state()["frame"] == shown


@needs_viser
def test_a_port_in_use_is_replaced_by_a_free_one_and_said(hoap: kr.Robot, trajectory: JointTrajectory) -> None:
    from kinretarget.viewer import Viewer, ViewerSettings

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with Viewer(build_scene([(trajectory, hoap)]), ViewerSettings(port=port)) as viewer:
            assert viewer.port != port and f"port {port} is in use" in viewer.note
            assert viewer.url.endswith(f":{viewer.port}")
            track = viewer.scene.tracks[0]
            assert viewer.show_cells() == sum(len(track.reachable_cells(side)) for side in hoap.arms) > 200


# -- in a real browser ------------------------------------------------------------------------------------
def chromium() -> Iterator[Any]:
    """A headless Chromium's browser context, 800 x 500 (skips the test when playwright or Chromium is missing;
    tests/test_viewer_whole_body.py's browser test uses it too)."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="the browser tests drive Chromium with playwright")
    if not (Path(CHROMIUM).is_file() or shutil.which("chromium")):
        pytest.skip(f"no Chromium at {CHROMIUM}: apt-get install chromium (what .ci/run does) to run the browser tests")
    with sync_api.sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        context = p.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM if Path(CHROMIUM).is_file() else shutil.which("chromium"),
            args=CHROMIUM_ARGS,
            headless=True,
            viewport={"width": 800, "height": 500},
        )
        yield context
        context.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    yield from chromium()


def _screenshot(page: Any) -> np.ndarray:
    """The page as RGB pixels (through DevTools: playwright's own screenshot waits for web fonts, which a
    closed network never delivers)."""
    from PIL import Image

    data = page.context.new_cdp_session(page).send("Page.captureScreenshot", {"format": "png"})["data"]
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))


def _drawn(pixels: np.ndarray) -> float:
    """The share of the 3-D view (left of the control panel, below viser's note on software rendering)
    that is not the white background."""
    view = pixels[160:, : int(0.62 * pixels.shape[1])].astype(int)
    return float((np.abs(view - 255).sum(axis=2) > 30).mean())


def _wait_for(condition: Callable[[], Any], timeout: float, what: str) -> Any:
    """Poll ``condition`` until it returns something true (every 0.1 s, ``timeout`` [s] at most)."""
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        value = condition()
        if value is not None and value is not False and (not hasattr(value, "__len__") or len(value)):
            return value
        time.sleep(0.1)
    raise AssertionError(f"waited {timeout:.0f} s for {what}")


def _settled(page: Any, timeout: float) -> np.ndarray:
    """The page once two screenshots 1 s apart agree (the scene has faded in and stopped moving)."""
    last = _screenshot(page)

    def still() -> np.ndarray | None:
        nonlocal last
        time.sleep(0.9)
        now = _screenshot(page)
        same, last = np.abs(now.astype(int) - last).max() <= 2, now
        return now if same and _drawn(now) > 0.02 else None

    result: np.ndarray = _wait_for(still, timeout, "the scene to render and settle")
    return result


def _drawn_page(page: Any, share: float) -> np.ndarray | None:
    """The page's pixels when at least ``share`` of its 3-D view is drawn, else ``None``."""
    pixels = _screenshot(page)
    return pixels if _drawn(pixels) >= share else None


def _save(pixels: np.ndarray, name: str) -> None:
    if os.environ.get("KR_WRITE_SCREENSHOTS") == "1":
        from PIL import Image

        FIGURES.mkdir(parents=True, exist_ok=True)
        Image.fromarray(pixels).save(FIGURES / name)


@needs_viser
def test_the_viewer_renders_and_follows_the_slider_in_chromium(
    browser: Any, hoap: kr.Robot, trajectory: JointTrajectory, demo: Demonstration, tmp_path: Path
) -> None:
    from kinretarget.viewer import Viewer, ViewerSettings, export_html

    plain = ViewerSettings(port=0, environment_map=False, shadows=False)  # software WebGL: no image lighting
    viewer = Viewer(build_scene([(trajectory, hoap)], demo), plain)
    page = browser.new_page()
    try:
        page.goto(viewer.url)
        _wait_for(lambda: viewer.server.get_clients(), 60, "the page to connect to the viewer")
        first = _settled(page, 60)
        live = _drawn(first)
        assert live > 0.03 and first[160:, :500].std() > 10, "the canvas shows the scene, not a blank page"
        _save(first, "viewer_frame_0.png")
        shown = viewer.state()["tracks"]["hoap"]["configuration"]

        target = trajectory.n_frames - 1  # through the page's own control: the frame slider, moved to its end
        thumb = page.get_by_role("slider").nth(1)  # the speed slider comes first
        assert thumb.get_attribute("aria-valuemax") == str(target)
        thumb.focus()
        thumb.press("End")
        _wait_for(lambda: viewer.frame == target, 10, "the server to get the slider's frame")
        state = viewer.state()
        assert np.abs(state["tracks"]["hoap"]["configuration"] - shown).max() > 0.05, "the robot's joints moved"
        assert state["skeleton_frame"] == viewer.scene.skeleton_frame(target) > 0
        moved = _settled(page, 60)
        changed = (np.abs(moved.astype(int) - first).sum(axis=2) > 30)[160:, :500].mean()
        assert changed > 0.002, f"the picture changed where the bodies are ({changed:.4f} of the view)"
        _save(moved, "viewer_frame_late.png")
        alternative = np.flatnonzero((trajectory.status & int(PoseStatus.ALTERNATIVE)).any(axis=1))
        if alternative.size:  # the badge of a frame with an alternative pose, on the server and in the page
            viewer.set_frame(int(alternative[0]))
            assert "ALTERNATIVE" in " ".join(viewer.state()["tracks"]["hoap"]["badges"].values())
            _wait_for(lambda: "ALTERNATIVE" in page.inner_text("body"), 10, "the page to show the badge")
            if os.environ.get("KR_WRITE_SCREENSHOTS") == "1":
                _save(_settled(page, 20), "viewer_alternative.png")
        html = export_html(viewer, tmp_path / "scene.html", rate=10.0)
    finally:
        page.close()
        viewer.close()
    assert not viewer._thread.is_alive()
    with socket.socket() as again:  # nothing listens on the port once the viewer is closed
        again.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # closed connections may linger in TIME_WAIT
        again.bind(("127.0.0.1", viewer.port))
        again.listen()

    offline = browser.new_page()  # the export plays from a file, with no server
    try:
        offline.goto(html.as_uri())  # it plays its recording in a loop: wait for a drawn scene, not a still one
        # as much drawn as in the live view (the meshes decoded, not only the lines)
        played = _wait_for(lambda: _drawn_page(offline, 0.7 * live), 60, "the export to render the scene")
        _save(played, "viewer_export.png")
    finally:
        offline.close()

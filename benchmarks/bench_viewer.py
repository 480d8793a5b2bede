"""The browser viewer's speed (issue 20 §3): its start time with the grids cached, and whether playback keeps
the frame rate of a 3,000-frame clip.

1. Start: ``kinretarget view TRAJECTORY.npz --no-block`` as a new process (Python, imports, the robot,
   its URDF meshes, the server; what a user waits for), and in-process ``view(trajectory)`` and
   ``view(demonstration)`` (a 2 s slice retargeted on the fly: grids loaded from the cache, kernels warm).
2. Playback: the whole bundled clip (3,028 frames at 120 fps) retargeted onto hoap, one headless Chromium
   connected (when there is one), played for ``--seconds`` at speed 1: frames pushed per second against the
   clip's rate, with the default cap (60 pushes/s: frames in between are skipped, the pace is kept) and
   uncapped (what the machine can push); the frames the page drew per second meanwhile (its
   ``requestAnimationFrame`` callbacks: viser's three.js client renders in them, so a slow software
   renderer lowers their rate; idle, with nothing moving, they run at the page's refresh); and the time one
   frame's update takes on the server.

Run: ``python benchmarks/bench_viewer.py [--seconds 8]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from bench_ik import machine

import kinretarget as kr
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.trajectory import JointTrajectory
from kinretarget.viewer import Viewer, ViewerSettings, build_scene, view
from kinretarget.viewer.backend import HEADLESS_CHROMIUM_ARGS

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = list(HEADLESS_CHROMIUM_ARGS)
PLAIN = {"port": 0, "environment_map": False, "shadows": False}


def start_times(trajectory: JointTrajectory, folder: Path) -> None:
    """The three start times [s]."""
    path = trajectory.save(folder / "clip_hoap.npz")
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "kinretarget.cli", "view", str(path), "--port", "0", "--no-block"],
        capture_output=True,
        text=True,
        check=True,
    )
    process = time.perf_counter() - t0
    ready = next(line for line in done.stdout.splitlines() if line.startswith("viewer ready"))
    print(f"start, new process `kinretarget view TRAJ.npz --no-block`: {process:.2f} s in all ({ready})")
    t0 = time.perf_counter()
    view(trajectory, settings=ViewerSettings(**PLAIN)).close()  # type: ignore[arg-type]
    print(f"start, in-process view(trajectory) (robot, URDF meshes, server): {time.perf_counter() - t0:.2f} s")
    demo = read_demonstration(bundled_clip()).slice(200, 440)
    t0 = time.perf_counter()
    view(demo, "hoap", settings=ViewerSettings(**PLAIN)).close()  # type: ignore[arg-type]
    print(
        f"start, in-process view(demonstration) (240 frames retargeted, grids cached): {time.perf_counter() - t0:.2f} s"
    )


# counts the page's animation frames (the frames it drew) from when it is evaluated on
COUNT_FRAMES = "() => { window.krFrames = 0; const tick = () => { window.krFrames++; requestAnimationFrame(tick); };"
COUNT_FRAMES += " tick(); }"


def _browser(stack: ExitStack, url: str, viewer: Viewer) -> Any:
    """Connect one headless Chromium to ``url``; its page, or None when there is no browser."""
    if not Path(CHROMIUM).is_file():
        return None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    p = stack.enter_context(sync_playwright())
    profile = stack.enter_context(tempfile.TemporaryDirectory())
    context = p.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
    stack.callback(context.close)
    page = context.new_page()
    page.goto(url)
    end = time.perf_counter() + 60.0
    while not viewer.server.get_clients() and time.perf_counter() < end:
        time.sleep(0.1)
    time.sleep(3.0)  # the page receives the scene (meshes) before playback is timed
    if not viewer.server.get_clients():
        return None
    page.evaluate(COUNT_FRAMES)
    return page


def playback(trajectory: JointTrajectory, robot: kr.Robot, seconds: float, cap: float) -> dict[str, Any]:
    """Play ``trajectory`` for ``seconds`` with a browser connected: pushes per second, the page's frames
    drawn per second (and idle, before playback), one frame's update on the server [s]."""
    scene = build_scene([(trajectory, robot)])
    with ExitStack() as stack:
        viewer = stack.enter_context(Viewer(scene, ViewerSettings(max_push_rate=cap, **PLAIN)))  # type: ignore[arg-type]
        page = _browser(stack, viewer.url, viewer)
        idle, drawn0 = 0.0, 0
        if page is not None:  # the page's frame rate while nothing moves (viser's client draws on demand)
            idle0 = page.evaluate("() => window.krFrames")
            time.sleep(2.0)
            drawn0 = page.evaluate("() => window.krFrames")
            idle = (drawn0 - idle0) / 2.0
        viewer.play()
        t0, pushed0 = time.perf_counter(), viewer.pushed
        time.sleep(seconds)
        elapsed, pushed = time.perf_counter() - t0, viewer.pushed - pushed0
        drawn = page.evaluate("() => window.krFrames") - drawn0 if page is not None else 0
        viewer.pause()
        t0 = time.perf_counter()
        n = 300
        for k in range(n):
            viewer.set_frame(k, pairs=False)
        per_frame = (time.perf_counter() - t0) / n
    return {
        "connected": page is not None,
        "rate": pushed / elapsed,
        "drawn": drawn / elapsed,
        "idle": idle,
        "per_frame": per_frame,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=8.0, help="playback time measured [s]")
    args = parser.parse_args()
    print(f"machine: {machine()}; load average {os.getloadavg()[0]:.1f}")
    robot = kr.load_robot("hoap")
    demo = read_demonstration(bundled_clip())
    t0 = time.perf_counter()
    trajectory, _ = Retargeter(robot).retarget(demo)  # the plan at the clip's own time stamps
    seconds = time.perf_counter() - t0
    print(f"{trajectory.n_frames} frames at {trajectory.frame_rate:.0f} fps retargeted in {seconds:.1f} s")
    with tempfile.TemporaryDirectory() as folder:
        start_times(trajectory, Path(folder))
    for cap in (60.0, 1000.0):
        r = playback(trajectory, robot, args.seconds, cap)
        client = (
            f"1 Chromium connected (it drew {r['drawn']:.1f} frames/s; {r['idle']:.0f} animation frames/s idle)"
            if r["connected"]
            else "no browser"
        )
        print(
            f"playback, cap {cap:.0f} pushes/s, {client}: {r['rate']:.1f} frames pushed/s against the clip's "
            f"{trajectory.frame_rate:.0f} fps ({r['rate'] / trajectory.frame_rate:.2f} x; the pace is kept by skipping "
            f"frames); one frame's update on the server {1000 * r['per_frame']:.1f} ms"
        )


if __name__ == "__main__":
    main()

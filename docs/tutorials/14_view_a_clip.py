"""Watch a retargeted clip in the browser (docs/viewer.md): the demonstrator beside the robot.

One second of the bundled CMU clip is retargeted onto hoap with the normal pipeline and shown in the
viewer: the skeleton (scaled to hoap's arms) beside hoap's meshes, both hands' paths, the ground, a frame
slider and play / pause, each arm's status badge and the closest link pairs of the chosen frame. This
script does not wait for a person: it starts the viewer, moves it to the last frame, reads what the server
shows, writes the scene as one HTML file that plays offline, and closes; then a third of a second of
walking retargeted onto g1 with the whole body (legs, floating base). The same from the shell::

    kinretarget view kinretarget/data/cmu_13_26.bvh --robot hoap --frames 200 320
    kinretarget view kinretarget/data/cmu_13_26.bvh --robot g1 --body whole --frames 400 440

Run it with an output folder (needs the view extra: ``pip install 'kinretarget[view]'``):

    python docs/tutorials/14_view_a_clip.py [OUT_DIR]
"""

from __future__ import annotations

import importlib.util
import sys
import tempfile
from pathlib import Path

import numpy as np

from kinretarget.io import bundled_clip, read_demonstration


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="kinretarget-"))
    if importlib.util.find_spec("viser") is None:
        print("the viewer needs viser: pip install 'kinretarget[view]' (nothing to show without it)")
        return
    from kinretarget.viewer import ViewerSettings, export_html, view

    demo = read_demonstration(bundled_clip()).slice(200, 320)  # a wave, 1 s at 120 fps
    print(f"1. {demo.n_frames} frames of {Path(demo.source).name}, retargeted onto hoap (grids cached) ...")
    # port 0: any free port; no image-based lighting, which a browser without a GPU is slow to prepare
    with view(demo, "hoap", settings=ViewerSettings(port=0, environment_map=False)) as viewer:
        print(f"2. the viewer serves {viewer.url} (open it in a browser while it runs)")
        first = viewer.state()["tracks"]["hoap"]["configuration"]
        viewer.set_frame(viewer.scene.n_frames - 1)
        state = viewer.state()
        moved = float(np.abs(state["tracks"]["hoap"]["configuration"] - first).max())
        print(f"3. last frame {state['frame']}: the joints moved by up to {moved:.2f} rad since frame 0; badges")
        print(
            f"   {state['tracks']['hoap']['badges']}; the skeleton shows demonstration frame {state['skeleton_frame']}"
        )
        for a, b, d in viewer.closest_pairs()["hoap"]:
            print(f"   closest pair {a} - {b}: {1000 * d:.1f} mm")
        html = export_html(viewer, out / "wave_hoap.html", rate=15.0)
        print(
            f"4. wrote {html} ({html.stat().st_size / 1e6:.1f} MB): open it in a browser, no Python or network needed"
        )
        assert moved > 0.05 and state["skeleton_frame"] == demo.n_frames - 1
    print("5. closed: the server has stopped")
    walk = read_demonstration(bundled_clip()).slice(400, 440)  # the whole body: legs and a floating base
    with view(walk, "g1", body="whole", settings=ViewerSettings(port=0, environment_map=False)) as viewer:
        base = viewer.scene.tracks[0].trajectory.base
        assert base is not None
        viewer.set_frame(viewer.scene.n_frames - 1)
        root = viewer.state()["tracks"]["g1"]["root_position"]
        print(f"6. g1's whole body: its root link at {np.round(root, 3)} m in the last frame, its base's position")
        assert np.allclose(root, base[-1, :3], atol=1e-9)


if __name__ == "__main__":
    main()

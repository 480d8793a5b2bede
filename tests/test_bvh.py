"""The BVH reader: known values on real files, exact forward kinematics on a small one, broken files refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED
from hypothesis import given, settings
from hypothesis import strategies as st

from kinretarget.errors import MotionFileError, UnknownNameError
from kinretarget.io.bvh import read_bvh

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 0 0 0 0 0 0
0 0 0 90 0 0 0 0 90
"""

CMU = SHARED / "data" / "mocap" / "cmu" / "13_26.bvh"
BANDAI = SHARED / "data" / "mocap" / "bandai"


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "m.bvh"
    p.write_text(text)
    return p


def test_small_file_forward_kinematics(tmp_path: Path) -> None:
    m = read_bvh(_write(tmp_path, SMALL))
    assert m.names == ("Hips", "Arm", "Arm_end") and m.parents == (-1, 0, 1)
    assert m.frame_time == 0.5 and m.n_frames == 2
    np.testing.assert_allclose(m.times, [0.0, 0.5])
    P = m.positions()
    # frame 0: root translated by (1, 2, 3), no rotation
    np.testing.assert_allclose(P[0], [[1, 2, 3], [11, 2, 3], [11, 7, 3]], atol=1e-12)
    # frame 1: root turned 90 deg about z: the arm offset (10, 0, 0) becomes (0, 10, 0); the arm's own
    # 90 deg about y leaves its end offset (0, 5, 0) along y, which the root turns to (-5, 0, 0)
    np.testing.assert_allclose(P[1], [[0, 0, 0], [0, 10, 0], [-5, 10, 0]], atol=1e-12)
    with pytest.raises(UnknownNameError, match="'Arm'"):
        m.index("Leg")


@pytest.mark.parametrize(
    ("broken", "why"),
    [
        ("", "HIERARCHY"),
        (SMALL.replace("Frames: 2", "Frames: 3"), "3 frames"),
        (SMALL.replace("OFFSET 10 0 0", "OFFSET 10 zero 0"), "number"),
        (SMALL.replace("Zrotation Xrotation Yrotation\n", "Zrotation Xrotation Wrotation\n"), "channels"),
        (SMALL.replace("  }\n}\nMOTION", "  }\nMOTION"), "braces"),
        (SMALL.replace("0 0 0 90 0 0 0 0 90", "0 0 0 90 0 0 0 0 nan"), "NaN"),
    ],
)
def test_broken_files_raise(tmp_path: Path, broken: str, why: str) -> None:
    with pytest.raises(MotionFileError, match=why):
        read_bvh(_write(tmp_path, broken))


def test_missing_file_raises(tmp_path: Path) -> None:
    with pytest.raises(MotionFileError, match="cannot read"):
        read_bvh(tmp_path / "none.bvh")


@settings(max_examples=200, deadline=None)
@given(cut=st.integers(0, len(SMALL)), junk=st.text(max_size=20))
def test_truncated_or_corrupted_files_never_crash(
    tmp_path_factory: pytest.TempPathFactory, cut: int, junk: str
) -> None:
    p = tmp_path_factory.mktemp("fuzz") / "m.bvh"
    p.write_text(SMALL[:cut] + junk)
    try:
        m = read_bvh(p)
    except MotionFileError:
        return
    assert np.isfinite(m.positions()).all()


@pytest.mark.skipif(not CMU.is_file(), reason="../shared/data (the CMU clip) is not beside this checkout")
def test_cmu_clip_known_values() -> None:
    m = read_bvh(CMU)
    assert m.n_frames == 3029 and m.frame_time == pytest.approx(1 / 120, rel=1e-4)
    P = m.positions()
    upper = np.linalg.norm(P[:, m.index("LeftForeArm")] - P[:, m.index("LeftArm")], axis=1)
    # rigid bones: the same length in every frame; about 0.30 m at CMU's 0.056 m per unit
    assert np.ptp(upper) < 1e-9 and 0.25 < upper[0] * 0.056 < 0.35


@pytest.mark.skipif(not BANDAI.is_dir(), reason="../shared/data (the Bandai gestures) is not beside this checkout")
def test_bandai_files_parse() -> None:
    files = sorted(BANDAI.glob("dataset-*/*.bvh"))[::25]
    assert files
    for f in files:
        m = read_bvh(f)
        assert m.frame_time == pytest.approx(1 / 30, rel=1e-4)
        P = m.positions()
        head_y = P[:, m.index("Head"), 1]
        assert 100.0 < np.median(head_y) < 220.0  # centimetres, y up

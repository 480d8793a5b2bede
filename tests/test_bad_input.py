"""Bad input to the demonstration readers: a kinretarget error naming the value and the fix.

Never a silent wrong answer, a hang on a named pipe, an endless read of a device or an allocation sized by
a corrupt header. Every file is written into ``tmp_path``.
"""

from __future__ import annotations

import io
import os
import re
import signal
import struct
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import ezc3d
import numpy as np
import pytest
from test_bvh import SMALL  # the two-joint BVH of the reader's tests

from kinretarget import files as files_module
from kinretarget.errors import InvalidInputError, KinRetargetError, MotionFileError
from kinretarget.io import (
    Demonstration,
    read_bvh,
    read_c3d_markers,
    read_demonstration,
    read_demonstration_csv,
    read_demonstration_npz,
    read_joint_trajectory,
)
from kinretarget.io.arrays import MAX_COORDINATE
from kinretarget.io.bvh import MAX_FRAME_TIME, MIN_FRAME_TIME

FRAMES_LINE = SMALL.splitlines().index("Frames: 2") + 1
FRAME_TIME_LINE = SMALL.splitlines().index("Frame Time: 0.5") + 1


def _bvh(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "m.bvh"
    path.write_text(text)
    return path


@contextmanager
def _within(seconds: int) -> Iterator[None]:
    """Fail instead of hanging: a reader that blocks (on a named pipe) is interrupted after ``seconds``."""

    def interrupt(signum: int, frame: Any) -> None:
        raise TimeoutError(f"the reader was still blocked after {seconds} s")

    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _demo(n: int = 5, step: float = 0.1) -> Demonstration:
    """A small upright demonstration [m] at ``1 / step`` Hz."""
    base = {
        "pelvis": (0.0, 0.0, 1.0),
        "neck": (0.0, 0.0, 1.5),
        "left_shoulder": (0.0, 0.2, 1.45),
        "left_elbow": (0.0, 0.45, 1.45),
        "left_wrist": (0.0, 0.7, 1.45),
        "right_shoulder": (0.0, -0.2, 1.45),
        "right_elbow": (0.0, -0.45, 1.45),
        "right_wrist": (0.0, -0.7, 1.45),
    }
    drift = np.linspace(0.0, 0.1, n)[:, None] * np.array([1.0, 0.0, 0.0])
    keypoints = {k: np.asarray(v) + drift for k, v in base.items()}
    return Demonstration.from_arrays(np.arange(n) * step, keypoints, source="small")


# -- 1. BVH frame time ------------------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["1e-300", "5e-5", "1e9", "11", "120"])
def test_implausible_bvh_frame_time_is_refused(tmp_path: Path, value: str) -> None:
    path = _bvh(tmp_path, SMALL.replace("Frame Time: 0.5", f"Frame Time: {value}"))
    with pytest.raises(MotionFileError, match=rf"line {FRAME_TIME_LINE}: implausible BVH frame time") as info:
        read_bvh(path)
    message = str(info.value)
    assert f"'Frame Time: {value}'" in message and str(path) in message
    assert "between 0.0001 s (10000 fps) and 10 s (0.1 fps)" in message and "seconds per frame" in message


@pytest.mark.parametrize("value", [MIN_FRAME_TIME, 0.0083333, MAX_FRAME_TIME])
def test_plausible_bvh_frame_times_are_read(tmp_path: Path, value: float) -> None:
    motion = read_bvh(_bvh(tmp_path, SMALL.replace("Frame Time: 0.5", f"Frame Time: {value!r}")))
    assert motion.frame_time == value and motion.n_frames == 2


# -- 2. BVH frame count ------------------------------------------------------------------------------------
def test_bvh_with_fewer_frames_than_declared_says_both_counts(tmp_path: Path) -> None:
    pattern = rf"'Frames: 5' \(line {FRAMES_LINE}\) declares 5 frames of 9 channels \(45 values\), found 2 frames "
    with pytest.raises(MotionFileError, match=pattern):
        read_bvh(_bvh(tmp_path, SMALL.replace("Frames: 2", "Frames: 5")))
    cut = SMALL.rstrip("\n")[: -len("0 0 90")]  # the last frame cut short: 6 of its 9 values are left
    with pytest.raises(MotionFileError, match=r"declares 2 frames .*found 1 frame and 6 values of one more.*again"):
        read_bvh(_bvh(tmp_path, cut))


# -- 3. truncated C3D ---------------------------------------------------------------------------------------
def _c3d(path: Path, n_frames: int = 200) -> Path:
    rng = np.random.default_rng(3)
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ("A", "B", "C")
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    points = np.ones((4, 3, n_frames))
    points[:3] = rng.normal(scale=300.0, size=(3, 3, n_frames))
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"] = {
        "residuals": np.zeros((1, 3, n_frames)),
        "camera_masks": np.zeros((7, 3, n_frames), dtype=bool),
    }
    c3d.write(str(path))
    return path


def test_truncated_c3d_is_refused_with_both_counts(tmp_path: Path) -> None:
    whole = _c3d(tmp_path / "whole.c3d")
    assert read_c3d_markers(whole).n_frames == 200
    data = whole.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(data[: len(data) // 2])
    pattern = r"cut\.c3d: truncated C3D file: its header declares 200 frames \(1 to 200\), the file holds \d+ whole"
    with pytest.raises(MotionFileError, match=pattern):
        read_c3d_markers(cut)
    with pytest.raises(MotionFileError, match=pattern):
        read_demonstration(cut)
    # the padding after the last frame is no data: a file without it is whole
    unpadded = tmp_path / "unpadded.c3d"
    unpadded.write_bytes(data[:-10])
    assert read_c3d_markers(unpadded).n_frames == 200


# -- 4. array files ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".npz", ".csv"])
@pytest.mark.parametrize("value", [2e6, -1e300])
def test_positions_beyond_the_bound_are_refused(tmp_path: Path, suffix: str, value: float) -> None:
    demo = _demo()
    keypoints = dict(demo.keypoints)
    wrist = keypoints["left_wrist"].copy()
    wrist[3, 1] = value
    keypoints["left_wrist"] = wrist
    path = Demonstration.from_arrays(demo.time, keypoints).save(tmp_path / f"far{suffix}")
    pattern = re.escape(
        f"far{suffix}: keypoint 'left_wrist' is beyond 1e+06 m in 1 of 5 frames (first: frame 3, t = 0.3 s, "
        f"y = {value!r} m); a demonstration file holds positions in metres"
    )
    with pytest.raises(MotionFileError, match=pattern):
        read_demonstration(path)
    reader = read_demonstration_npz if suffix == ".npz" else read_demonstration_csv
    with pytest.raises(MotionFileError, match="keypoint 'left_wrist' is beyond"):
        reader(path)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_positions_at_the_bound_are_read(tmp_path: Path, suffix: str) -> None:
    demo = _demo()
    keypoints = {k: v.copy() for k, v in demo.keypoints.items()}
    keypoints["head"] = np.full((5, 3), -MAX_COORDINATE)
    back = read_demonstration(Demonstration.from_arrays(demo.time, keypoints).save(tmp_path / f"edge{suffix}"))
    np.testing.assert_array_equal(back["head"], keypoints["head"])


def _npz(path: Path, arrays: dict[str, np.ndarray], raw: dict[str, bytes], compression: int) -> Path:
    """A ``.npz`` of ``arrays`` plus members written byte for byte (``raw``: member name -> bytes)."""
    with zipfile.ZipFile(path, "w", compression=compression) as z:
        for key, value in arrays.items():
            with z.open(f"{key}.npy", "w") as f:
                np.lib.format.write_array(f, value, allow_pickle=False)
        for name, data in raw.items():
            z.writestr(name, data)
    return path


def _npy_header(shape: tuple[int, ...]) -> bytes:
    """The ``.npy`` header (format 1.0) of a float64 array of ``shape``, without its data."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buf.getvalue()


@pytest.mark.parametrize("compression", [zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED], ids=["stored", "deflated"])
def test_npz_member_declaring_a_huge_shape_is_refused_before_allocating(tmp_path: Path, compression: int) -> None:
    demo = _demo()
    arrays: dict[str, np.ndarray] = {"time": demo.time, **{k: v for k, v in demo.keypoints.items() if k != "neck"}}
    huge = {"neck.npy": _npy_header((10**12, 3)) + bytes(48)}
    path = _npz(tmp_path / "huge.npz", arrays, huge, compression)
    pattern = (
        r"huge\.npz: member 'neck\.npy' declares a float64 array of shape \(1000000000000, 3\) "
        r"\(24000000000000 bytes\) but holds 48 bytes of data: the file is truncated or corrupt"
    )
    with pytest.raises(MotionFileError, match=pattern):
        read_demonstration(path)
    # a joint trajectory goes through the same loader
    trajectory = {"time": demo.time, "robot": np.array("hoap"), "status": np.zeros((5, 1), dtype=np.int32)}
    big = {"positions.npy": _npy_header((10**12, 4)) + bytes(16)}
    with pytest.raises(MotionFileError, match=r"member 'positions\.npy' declares .*\(1000000000000, 4\)"):
        read_joint_trajectory(_npz(tmp_path / "traj.npz", trajectory, big, compression))


def test_npz_directory_claiming_more_than_deflate_can_give_is_refused(tmp_path: Path) -> None:
    demo = _demo()
    header = _npy_header((5 * 10**7, 3))  # 1.2 GB: under MAX_ARRAY_BYTES
    path = _npz(tmp_path / "bomb.npz", {"time": demo.time}, {"neck.npy": header}, zipfile.ZIP_DEFLATED)
    # the zip directory now says the member holds the whole array uncompressed
    data = bytearray(path.read_bytes())
    entry = data.index(b"PK\x01\x02")  # the central directory's entries; the file name is at byte 46
    while data[entry + 46 : entry + 46 + 8] != b"neck.npy":
        entry = data.index(b"PK\x01\x02", entry + 4)
    struct.pack_into("<I", data, entry + 24, len(header) + 5 * 10**7 * 3 * 8)
    path.write_bytes(bytes(data))
    with pytest.raises(MotionFileError, match=r"'neck\.npy' \d+ bytes uncompressed from \d+ compressed .*\(1032:1\)"):
        read_demonstration(path)


def test_npz_member_over_the_size_cap_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = _demo(50).save(tmp_path / "d.npz")
    assert read_demonstration(path).n_frames == 50
    monkeypatch.setattr(files_module, "MAX_ARRAY_BYTES", 1000)  # a (50, 3) float64 array is 1200 bytes
    with pytest.raises(MotionFileError, match=r"shape \(50, 3\) .* a motion array may take; split the recording"):
        read_demonstration(path)


def test_npz_with_other_members_or_no_zip_is_refused(tmp_path: Path) -> None:
    demo = _demo()
    arrays: dict[str, np.ndarray] = {"time": demo.time, **demo.keypoints}
    path = _npz(tmp_path / "notes.npz", arrays, {"notes.txt": b"hello"}, zipfile.ZIP_STORED)
    with pytest.raises(MotionFileError, match=r"member 'notes\.txt' is not a \.npy array"):
        read_demonstration(path)
    plain = tmp_path / "plain.npz"
    with plain.open("wb") as f:
        np.save(f, demo.time)  # a .npy file under a .npz name
    with pytest.raises(MotionFileError, match=r"plain\.npz: not a readable \.npz"):
        read_demonstration(plain)


# -- 5. files that are not regular files -----------------------------------------------------------------------
READERS: list[tuple[str, Callable[[Path], object]]] = [
    (".bvh", read_bvh),
    (".c3d", read_c3d_markers),
    (".npz", read_demonstration_npz),
    (".csv", read_demonstration_csv),
    (".npz", read_joint_trajectory),
    (".bvh", read_demonstration),
    (".c3d", read_demonstration),
    (".npz", read_demonstration),
    (".csv", read_demonstration),
]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this system")
@pytest.mark.parametrize(("suffix", "reader"), READERS, ids=[f"{r.__name__}{s}" for s, r in READERS])
def test_a_named_pipe_is_refused_at_once(tmp_path: Path, suffix: str, reader: Callable[[Path], object]) -> None:
    fifo = tmp_path / f"pipe{suffix}"
    os.mkfifo(fifo)
    with _within(5), pytest.raises(MotionFileError, match=r"pipe\.\w+: it is a named pipe \(FIFO\), not a regular"):
        reader(fifo)


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero on this system")
@pytest.mark.parametrize(("suffix", "reader"), READERS, ids=[f"{r.__name__}{s}" for s, r in READERS])
def test_a_character_device_is_refused_at_once(tmp_path: Path, suffix: str, reader: Callable[[Path], object]) -> None:
    link = tmp_path / f"zero{suffix}"
    link.symlink_to("/dev/zero")  # the readers follow links
    with pytest.raises(MotionFileError, match=r"zero\.\w+: it is a character device, not a regular file"):
        reader(link)


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero on this system")
def test_a_device_without_a_suffix_is_refused_as_such() -> None:
    with pytest.raises(MotionFileError, match=r"/dev/zero: it is a character device, not a regular file"):
        read_demonstration("/dev/zero")


def test_a_directory_and_missing_files_are_named(tmp_path: Path) -> None:
    folder = tmp_path / "clip.bvh"
    folder.mkdir()
    with pytest.raises(MotionFileError, match=r"clip\.bvh: it is a directory, not a regular file"):
        read_demonstration(folder)
    for suffix in (".bvh", ".c3d", ".npz", ".csv"):
        with pytest.raises(MotionFileError, match=rf"cannot read .*missing\{suffix}: no such file"):
            read_demonstration(tmp_path / f"missing{suffix}")
    with pytest.raises(MotionFileError, match=r"unknown suffix '\.fbx'"):
        read_demonstration(tmp_path / "missing.fbx")  # the suffix is checked before the file


# -- 6. Demonstration.resample ---------------------------------------------------------------------------------
def test_resample_to_too_many_frames_is_refused_before_allocating() -> None:
    demo = _demo()  # 0.4 s at 10 Hz
    pattern = (
        r"resample rate 1e\+12 Hz would turn the 0\.4 s of 'small' \(5 frames at 10 Hz\) into 4e\+11 frames, more "
        r"than the 10,000,000 a demonstration may have; use at most 2\.5e\+07 Hz"
    )
    with pytest.raises(InvalidInputError, match=pattern):
        demo.resample(1e12)
    long = Demonstration.from_arrays([0.0, 1e10], {k: v[:2] for k, v in demo.keypoints.items()})
    with pytest.raises(InvalidInputError, match=r"into inf frames"):
        long.resample(1e300)  # the frame count overflows a float


@pytest.mark.parametrize("rate", [0.0, -30.0, float("nan"), float("inf"), True, "30"], ids=repr)
def test_resample_rates_that_are_not_positive_numbers_are_refused(rate: Any) -> None:
    with pytest.raises(InvalidInputError, match=r"resample rate must be a positive number .*\[Hz\], got"):
        _demo().resample(rate)


def test_resample_at_plausible_rates_still_works() -> None:
    demo = _demo()
    assert demo.resample(1000.0).n_frames == 401
    assert demo.resample(np.float32(2.5)).n_frames == 2
    assert demo.resample(10).n_frames == 5


def test_every_error_here_is_a_kinretarget_error() -> None:
    for cls in (InvalidInputError, MotionFileError):
        assert issubclass(cls, KinRetargetError)

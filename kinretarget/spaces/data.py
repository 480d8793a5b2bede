"""Real motion files as joint trajectories of a torso-arm chain, for building languages (004 §3.2).

The recipe the CLI, the tests and ``benchmarks/_spaces_data.py`` use: a clip (BVH/C3D/... readable by
:func:`kinretarget.io.read_demonstration`) becomes a trajectory of a robot with a 3-joint torso
(``torso_yaw, torso_pitch, torso_roll``) by

1. the demonstrator's **chest frame** per frame (:meth:`Demonstration.chest_frames
   <kinretarget.demonstration.Demonstration.chest_frames>`: z from the pelvis to the neck, y along the
   shoulder line made perpendicular to z): the arms' joints are relative to the torso, whose joints carry
   the lean (004 §3.2), so the arms move in the chest frame, not in the upright body frame of the
   :class:`~kinretarget.retarget.Retargeter` (whose robot's torso does not move);
2. the **arms**: the retargeter's recipe (:meth:`Demonstration.arm_path
   <kinretarget.demonstration.Demonstration.arm_path>`), each wrist relative to its shoulder in the chest
   frame, scaled so that the demonstrator's arm measures ``reach_share`` · (the robot's reach) (no grids:
   the robot's own reach instead of a demonstrator model's arm), placed at the robot's shoulder and
   tracked by :meth:`kinretarget.poses.PoseSelector.track` from the neutral posture;
3. the **torso** angles, the language's own part (:func:`torso_angles`): the chest frame in the **hips
   frame** (y along the hip line made horizontal, z up) as yaw, pitch, roll (z, y, x), clipped to the
   robot's torso limits;

and ``both_arms`` adds the clip mirrored through the sagittal plane (left ↔ right), so that the left arm's
motion drives the right-arm chain too. Trajectories are cached per file in the user's cache folder.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np
from scipy.spatial.transform import Rotation

from kinretarget.caches import CacheFolder, cache_folder
from kinretarget.demonstration import Demonstration
from kinretarget.errors import FileWriteError, InvalidInputError, MotionFileError
from kinretarget.options import SIDES, Side, choice
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.poses import PoseSelector
    from kinretarget.robots import Robot
    from kinretarget.spaces.language import GesturalLanguage

_log = logging.getLogger(__name__)

__all__ = [
    "PRESETS",
    "REACH_SHARE",
    "TORSO",
    "Preset",
    "bundled_language",
    "clip_trajectories",
    "clip_trajectory",
    "file_trajectories",
    "mirrored",
    "read_clip",
    "read_path",
    "robot_chain",
    "torso_angles",
]

TORSO = ("torso_yaw", "torso_pitch", "torso_roll")
REACH_SHARE = 0.95  # of the robot's reach: the demonstrator's stretched arm stays just inside it
#: The skeleton presets :func:`read_clip` adds the hips to.
Preset = Literal["cmu", "bandai"]
PRESETS: tuple[Preset, ...] = get_args(Preset)
_HIPS: dict[Preset, tuple[str, str]] = {"cmu": ("LeftUpLeg", "RightUpLeg"), "bandai": ("UpperLeg_L", "UpperLeg_R")}


def read_clip(path: str | Path, preset: Preset | None = None) -> Demonstration:
    """A clip with two extra keypoints, ``left_hip`` and ``right_hip``; preset ``cmu`` or ``bandai``.

    None guesses the preset from the skeleton's joint names. Leading calibration frames are dropped
    (:mod:`kinretarget.io.calibration`).

    Raises:
        MotionFileError: an unreadable file.
        UnknownNameError: a preset that is neither.
    """
    from kinretarget.io import get_skeleton, read_demonstration

    if preset is None:
        text = Path(path).read_text(errors="replace")[:20000] if Path(path).is_file() else ""
        preset = "bandai" if "UpperLeg_L" in text else "cmu"
    name = choice("preset", preset, PRESETS)
    skeleton = get_skeleton(name)
    keypoints = dict(skeleton.keypoints)
    keypoints["left_hip"], keypoints["right_hip"] = ((joint,) for joint in _HIPS[name])
    # a leading calibration pose (the T-pose frame 0 of the CMU clips) is dropped by the reader
    return read_demonstration(path, dataclasses.replace(skeleton, keypoints=keypoints))


def mirrored(demo: Demonstration) -> Demonstration:
    """The clip mirrored through the x-z plane: y -> -y and left <-> right keypoints."""
    flip = np.array([1.0, -1.0, 1.0])
    swap = {"left": "right", "right": "left"}
    keypoints = {}
    for name, p in demo.keypoints.items():
        side, _, part = name.partition("_")
        keypoints[f"{swap[side]}_{part}" if side in swap else name] = p * flip
    return Demonstration.from_arrays(demo.time, keypoints, source=f"{demo.source} (mirrored)", skeleton=demo.skeleton)


def torso_angles(demo: Demonstration, R_world_chest: np.ndarray) -> np.ndarray:
    """The chest ``R_world_chest (T, 3, 3)`` in the hips frame as yaw, pitch, roll ``(T, 3)`` [rad] (z, y, x).

    The hips frame: y along the hip line (``right_hip`` to ``left_hip``, the keypoints :func:`read_clip`
    adds) made horizontal, z up, x = y × z.

    Raises:
        UnknownNameError: a demonstration without hips.
    """
    y_hips = demo["left_hip"] - demo["right_hip"]
    y_hips[:, 2] = 0.0
    y_hips = y_hips / np.linalg.norm(y_hips, axis=-1, keepdims=True)
    z_hips = np.broadcast_to([0.0, 0.0, 1.0], y_hips.shape)
    R_world_hips = np.stack([np.cross(y_hips, z_hips), y_hips, z_hips], axis=-1)
    R_hips_chest = np.einsum("tji,tjk->tik", R_world_hips, R_world_chest)
    yaw_pitch_roll: np.ndarray = Rotation.from_matrix(R_hips_chest).as_euler("ZYX")
    return yaw_pitch_roll


def _with_torso(robot: Robot, Q: np.ndarray, yaw_pitch_roll: np.ndarray) -> np.ndarray:
    """``Q (T, nq)`` with the robot's :data:`TORSO` joints at the angles, clipped to their limits [rad]."""
    Q = Q.copy()
    model = robot.model
    for k, name in enumerate(TORSO):
        if not model.existJointName(name):
            continue  # a robot without this torso joint keeps its arms only
        i = model.joints[model.getJointId(name)].idx_q
        Q[:, i] = np.clip(yaw_pitch_roll[:, k], model.lowerPositionLimit[i], model.upperPositionLimit[i])
    return Q


def clip_trajectory(
    demo: Demonstration, robot: Robot, selector: PoseSelector, reach_share: float = REACH_SHARE
) -> JointTrajectory:
    """The robot trajectory of a clip read by :func:`read_clip` (see the module docstring)."""
    R_world_chest = demo.chest_frames()
    targets: dict[str, np.ndarray] = {}
    for name, arm in robot.arms.items():
        side = choice("arm", name, SIDES)  # an arm is named by its side
        targets[side] = arm.shoulder + demo.arm_path(side, R_world_chest, arm_length=reach_share * arm.reach[1])
    track = selector.track(targets, robot.q_neutral)
    Q = _with_torso(robot, track.q, torso_angles(demo, R_world_chest))
    return JointTrajectory.from_configurations(robot, demo.time, Q, track.status)


def clip_trajectories(
    path: str | Path,
    robot: Robot,
    selector: PoseSelector,
    *,
    preset: Preset | None = None,
    both_arms: bool = True,
    rate: float | None = 30.0,
    reach_share: float = REACH_SHARE,
) -> list[JointTrajectory]:
    """The trajectory of a clip for the right-arm chain, and with ``both_arms`` its mirror (the left arm)."""
    demo = read_clip(path, preset)
    if rate is not None:
        demo = demo.resample(rate)
    demos = [demo, mirrored(demo)] if both_arms else [demo]
    return [clip_trajectory(d, robot, selector, reach_share) for d in demos]


# the sources a cached artefact depends on (globs under the package): the retargeting of a clip, and
# with the spaces package the language built from it
_TRAJECTORY_RECIPE = (
    "spaces/data.py",
    "poses.py",
    "collision.py",
    "clearance.py",
    "arms.py",
    "robots.py",
    "trajectory.py",
    "demonstration.py",
    "timeseries.py",
    "status.py",
    "checks.py",
    "formats.py",
    "files.py",
    "options.py",
    "jit.py",
    "ik/*.py",
    "io/*.py",
)


def _recipe_code(globs: Sequence[str]) -> str:
    """A short hash of the package sources matched by ``globs``: a cached artefact's version."""
    package = Path(__file__).resolve().parents[1]
    h = hashlib.sha1()
    for f in sorted({f for g in globs for f in package.glob(g)}):
        h.update(f.relative_to(package).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:10]


def _clip_key(path: Path) -> str:
    """A short hash of a clip's resolved path and its bytes: its cached trajectories' key.

    The content, not the size or modification time: an edit in place that keeps both (or a copy with the
    old time stamp) must not return the old trajectories. A file that cannot be read gets a key from its
    path alone; reading it then fails with the reader's own message.
    """
    h = hashlib.sha1(str(path.resolve()).encode())
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError:
        h.update(b"|unreadable")
    return h.hexdigest()[:12]


def _cache_folder() -> CacheFolder:
    """``<cache>/language-data`` under the rule of every cache (:func:`kinretarget.caches.cache_folder`)."""
    return cache_folder("language-data")


def _save_quietly(save: Callable[[Path], object], path: Path) -> None:
    """``save(path)``, a failure logged instead of raised: a full or read-only disk must not stop the work."""
    try:
        save(path)
    except (OSError, FileWriteError, MotionFileError) as exc:  # the savers raise their own error types
        _log.warning("cannot write the language cache file %s: %s", path, exc)


def file_trajectories(
    files: Sequence[str | Path],
    robot: Robot,
    *,
    rate: float = 30.0,
    reach_share: float = REACH_SHARE,
    cache: bool = True,
) -> list[JointTrajectory]:
    """:func:`clip_trajectories` of every file (both arms), cached per file in the user's cache folder
    (``$KINRETARGET_CACHE`` when set).

    A ``.npz`` file is read as a saved :class:`JointTrajectory` as it is. The cache is keyed by the file's
    path and content (a SHA-1 of its bytes): a clip edited in place is retargeted again, whatever its size
    and modification time. A damaged cache file is rebuilt.

    Raises:
        MotionFileError: a missing or unreadable clip.
    """
    from kinretarget.poses import PoseSelector

    folder = _cache_folder() if cache else None
    code = _recipe_code(_TRAJECTORY_RECIPE)  # a changed recipe invalidates the cache
    selector: PoseSelector | None = None
    out: list[JointTrajectory] = []
    for path in files:
        p = Path(path)
        if p.suffix == ".npz":
            out.append(JointTrajectory.load(p))
            continue
        key = _clip_key(p)
        stem = f"{p.stem}-{key}-{robot.name}-{rate:g}-{reach_share:g}-{code}"
        names = [] if folder is None else [folder.path / f"{stem}-{i}.npz" for i in range(2)]
        if folder is not None and folder.readable and all(n.is_file() for n in names):
            try:
                out += [JointTrajectory.load(n) for n in names]
                continue
            except MotionFileError:
                pass  # a damaged cache file: retarget the clip again and overwrite it
        if selector is None:
            selector = PoseSelector(robot)
        trajectories = clip_trajectories(p, robot, selector, rate=rate, reach_share=reach_share)
        if folder is not None and folder.writable:
            for traj, name in zip(trajectories, names, strict=True):
                _save_quietly(traj.save, name)
        out += trajectories
    return out


def robot_chain(robot: Robot, side: Side = "right") -> tuple[tuple[str, ...], tuple[int, ...]]:
    """The torso-arm chain of ``robot`` for a language, and its grouping.

    cog's 8-joint chain of 004 §3.2 (:func:`~kinretarget.spaces.cog_chain`) where the robot has its joints;
    otherwise the torso joints of :data:`TORSO` the robot has, then the arm's four joints: groups (torso,
    shoulder 3, elbow 1).

    Raises:
        UnknownNameError: an arm the robot does not have.
    """
    from kinretarget.spaces.spaces import cog_chain

    chain, grouping = cog_chain(side)
    model = robot.model
    if all(model.existJointName(n) for n in chain):
        return chain, grouping
    arm = robot.arm(side)
    torso = tuple(n for n in TORSO if model.existJointName(n))
    return (*torso, *arm.joint_names), ((len(torso),) if torso else ()) + (3, 1)


def bundled_language(robot: Robot) -> GesturalLanguage:
    """The language of the bundled CMU clip on ``robot`` (both arms, ε = ζ = 0.02 rad, zero-acceleration
    strokes), built the first time (a few seconds) and then read from the user's cache."""
    from kinretarget.io import bundled_clip
    from kinretarget.spaces.language import GesturalLanguage, LanguageParams
    from kinretarget.spaces.segment import ZeroAcceleration

    folder = _cache_folder()
    code = _recipe_code((*_TRAJECTORY_RECIPE, "spaces/*.py"))  # the trajectories and the language's build
    path = folder.path / f"bundled-language-{robot.name}-{code}.npz"
    if folder.readable and path.is_file():
        try:
            return GesturalLanguage.load(path)
        except MotionFileError:  # what the loader raises for a damaged, foreign or truncated file
            pass  # a damaged cache file: build it again (the save below replaces it)
    chain, grouping = robot_chain(robot, "right")
    params = LanguageParams(epsilon=0.02, zeta=0.02, segmenter=ZeroAcceleration(epsilon=1.0))
    language = GesturalLanguage.build(
        file_trajectories([bundled_clip()], robot), chain, grouping=grouping, params=params, limits=robot
    )
    if folder.writable:
        _save_quietly(language.save, path)  # atomic: a concurrent reader sees the old file or the new one
    return language


def read_path(path: str | Path, hand: Side = "right") -> tuple[np.ndarray, np.ndarray | None]:
    """A perceived 2-D path from a file: ``(T, 2)`` points and ``(T,)`` time stamps [s] or None.

    - ``.npy``: an array ``(T, 2)`` (uniform time) or ``(T, 3)`` (t, y, z);
    - ``.csv`` with 2 or 3 numeric columns (an optional header line): the same;
    - any other file (or a ``.csv`` demonstration with keypoint columns): a motion file read by
      :func:`kinretarget.io.read_demonstration`; the ``hand`` wrist's path in the demonstrator's body frame
      (x forward, y left, z up), its (y, z) columns: the frontal plane of a viewer behind the performer,
      the convention of :func:`kinretarget.spaces.search.gaze_plane`.

    Raises:
        MotionFileError: an unreadable file.
        InvalidInputError: an array of the wrong shape.
        UnknownNameError: an unknown hand.
    """
    from kinretarget.io import read_demonstration

    hand = choice("hand", hand, SIDES)
    p = Path(path)
    if not p.is_file():
        raise MotionFileError(f"{p}: no such file")
    table: np.ndarray | None = None
    if p.suffix == ".npy":
        try:
            table = np.asarray(np.load(p, allow_pickle=False), dtype=float)
        except (OSError, ValueError) as exc:
            raise MotionFileError(f"{p}: not a numeric .npy array: {exc}") from exc
    elif p.suffix == ".csv":
        first = p.read_text(errors="replace").splitlines()[:1]
        columns = first[0].count(",") + 1 if first else 0
        if columns in (2, 3):
            try:
                table = np.loadtxt(p, delimiter=",", ndmin=2)
            except ValueError:
                try:
                    table = np.loadtxt(p, delimiter=",", ndmin=2, skiprows=1)
                except ValueError as exc:
                    raise MotionFileError(f"{p}: not a numeric 2-D path csv: {exc}") from exc
    if table is not None:
        if table.ndim != 2 or table.shape[1] not in (2, 3):
            raise InvalidInputError(f"{p}: a path must be (T, 2) or (T, 3) = (t, y, z), got {table.shape}")
        if table.shape[1] == 3:
            return table[:, 1:].copy(), table[:, 0].copy()
        return table, None
    demo = read_demonstration(p)
    return demo.in_body_frame(f"{hand}_wrist")[:, 1:].copy(), np.asarray(demo.time)

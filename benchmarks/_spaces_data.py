"""Real joint trajectories of the ``cog`` torso-arm chain for the kinematic-space tests and benchmark.

Not library code: a stand-in for :class:`kinretarget.retarget.Retargeter` until that moves the torso too.
A clip (CMU 13_26 bundled, Bandai-Namco from ``../shared/data``, read-only) becomes a cog trajectory by

1. the demonstrator's **chest frame** per frame: z from the pelvis to the neck, y along the shoulder line
   made perpendicular to z, x = y × z; its **hips frame**: y along the hip line made horizontal, z up;
2. the **torso** angles: the chest frame in the hips frame as yaw, pitch, roll about z, y, x in that order
   (cog's torso_yaw, torso_pitch, torso_roll chain), clipped to cog's torso limits;
3. the **arms**: each wrist relative to its shoulder, in the chest frame, scaled by 0.95 · (cog's reach) /
   (the demonstrator's arm length) and placed at cog's shoulder (the arms follow the chest, so the arm
   angles relative to the chest are the human's), tracked by :meth:`PoseSelector.track` from the neutral
   pose (limits, collisions, alternatives on the elbow circle);
4. the first wrist joint (the last of the 8-joint chain) stays at 0: the Bandai rig has no hand segment,
   so nothing measures it.

``mirror=True`` first mirrors the clip through the sagittal plane (y -> -y, left <-> right): the left
arm's motion then drives the right-arm chain (004 §3.2: "the bilateral symmetry of the robot allows the
gestural language to apply equally to both arms").
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import kinretarget as kr
from kinretarget.io import bundled_clip, get_skeleton, read_demonstration
from kinretarget.poses import PoseSelector
from kinretarget.spaces import cog_chain
from kinretarget.trajectory import Demonstration, JointTrajectory

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
BANDAI = SHARED / "data" / "mocap" / "bandai"
TORSO = ("torso_yaw", "torso_pitch", "torso_roll")
HIPS = {"cmu": ("LeftUpLeg", "RightUpLeg"), "bandai": ("UpperLeg_L", "UpperLeg_R")}
REACH_SHARE = 0.95  # of cog's reach: the demonstrator's stretched arm stays just inside it
CHAIN, GROUPING = cog_chain("right")


def read_clip(path: str | Path, preset: str) -> Demonstration:
    """A clip with two extra keypoints, ``left_hip`` and ``right_hip`` (the hip joint centres)."""
    skeleton = get_skeleton(preset)
    keypoints = dict(skeleton.keypoints)
    keypoints["left_hip"], keypoints["right_hip"] = ((name,) for name in HIPS[preset])
    demo = read_demonstration(path, dataclasses.replace(skeleton, keypoints=keypoints))
    if preset == "cmu":  # frame 0 of the CMU clips is a T-pose
        demo = demo.slice(1).face_forward()
    return demo


def mirrored(demo: Demonstration) -> Demonstration:
    """The clip mirrored through the x-z plane: y -> -y and left <-> right keypoints."""
    flip = np.array([1.0, -1.0, 1.0])
    swap = {"left": "right", "right": "left"}
    keypoints = {}
    for name, p in demo.keypoints.items():
        side, _, part = name.partition("_")
        keypoints[f"{swap[side]}_{part}" if side in swap else name] = p * flip
    return Demonstration.from_arrays(demo.time, keypoints, source=f"{demo.source} (mirrored)", skeleton=demo.skeleton)


def _unit(v: np.ndarray) -> np.ndarray:
    out: np.ndarray = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return out


def cog_trajectory(
    demo: Demonstration, robot: kr.Robot, selector: PoseSelector, reach_share: float = REACH_SHARE
) -> JointTrajectory:
    """The cog trajectory of a clip (see the module docstring); the clip needs ``left_hip``/``right_hip``.

    ``reach_share``: the demonstrator's stretched arm becomes this share of cog's reach.
    """
    z_chest = _unit(demo["neck"] - demo["pelvis"])
    y_chest = demo["left_shoulder"] - demo["right_shoulder"]
    y_chest = _unit(y_chest - np.sum(y_chest * z_chest, axis=1, keepdims=True) * z_chest)
    R_world_chest = np.stack([np.cross(y_chest, z_chest), y_chest, z_chest], axis=-1)
    y_hips = demo["left_hip"] - demo["right_hip"]
    y_hips[:, 2] = 0.0
    y_hips = _unit(y_hips)
    z_hips = np.broadcast_to([0.0, 0.0, 1.0], y_hips.shape)
    R_world_hips = np.stack([np.cross(y_hips, z_hips), y_hips, z_hips], axis=-1)
    R_hips_chest = np.einsum("tji,tjk->tik", R_world_hips, R_world_chest)
    yaw_pitch_roll = Rotation.from_matrix(R_hips_chest).as_euler("ZYX")
    paths = {}
    for side, arm in robot.arms.items():
        p_chest = np.einsum("tji,tj->ti", R_world_chest, demo[f"{side}_wrist"] - demo[f"{side}_shoulder"])
        upper, fore = demo.arm_lengths(side)
        paths[side] = arm.shoulder + p_chest * (reach_share * arm.reach[1] / (upper + fore))
    track = selector.track(paths, robot.q_neutral)
    Q = track.q.copy()
    model = robot.model
    for k, name in enumerate(TORSO):
        i = model.joints[model.getJointId(name)].idx_q
        Q[:, i] = np.clip(yaw_pitch_roll[:, k], model.lowerPositionLimit[i], model.upperPositionLimit[i])
    return JointTrajectory.from_configurations(robot, demo.time, Q, track.status)


def bandai_files(pattern: str = "*.bvh") -> list[Path]:
    """The Bandai clips of both data sets matching ``pattern``, sorted (empty when the folder is absent)."""
    return sorted([*BANDAI.glob(f"dataset-1/{pattern}"), *BANDAI.glob(f"dataset-2/{pattern}")])


def clip_trajectories(
    path: str | Path,
    preset: str,
    robot: kr.Robot,
    selector: PoseSelector,
    *,
    both_arms: bool = True,
    rate: float | None = None,
    reach_share: float = REACH_SHARE,
) -> list[JointTrajectory]:
    """The trajectory of a clip for the right-arm chain, and with ``both_arms`` its mirror (the left arm)."""
    demo = read_clip(path, preset)
    if rate is not None:
        demo = demo.resample(rate)
    demos = [demo, mirrored(demo)] if both_arms else [demo]
    return [cog_trajectory(d, robot, selector, reach_share) for d in demos]


def cache_dir() -> Path:
    """The user's cache folder for generated trajectories (never in git)."""
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "kinretarget" / "spaces-data"


def cached_trajectories(
    files: Sequence[tuple[Path, str]],
    robot: kr.Robot,
    *,
    rate: float = 30.0,
    reach_share: float = REACH_SHARE,
    verbose: bool = False,
) -> list[JointTrajectory]:
    """:func:`clip_trajectories` of every ``(path, preset)`` (both arms), cached per clip in :func:`cache_dir`."""
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    selector: PoseSelector | None = None
    code = hashlib.sha1(Path(__file__).read_bytes()).hexdigest()[:10]  # a changed recipe invalidates the cache
    out: list[JointTrajectory] = []
    for k, (path, preset) in enumerate(files):
        stem = f"{Path(path).stem}-{rate:g}-{reach_share:g}-{code}"
        names = [folder / f"{stem}-{i}.npz" for i in range(2)]
        if all(n.is_file() for n in names):
            out += [JointTrajectory.load(n) for n in names]
            continue
        if selector is None:
            selector = PoseSelector(robot)
        if verbose:
            print(f"  retargeting {k + 1}/{len(files)}: {Path(path).name}", flush=True)
        trajectories = clip_trajectories(path, preset, robot, selector, rate=rate, reach_share=reach_share)
        for traj, name in zip(trajectories, names, strict=True):
            traj.save(name)
        out += trajectories
    return out


def cmu_file() -> tuple[Path, str]:
    """The bundled CMU clip 13_26 and its preset."""
    return bundled_clip(), "cmu"

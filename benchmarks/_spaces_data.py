"""Real joint trajectories of the ``cog`` torso-arm chain for the kinematic-space tests and benchmarks.

The recipe is the library's (:func:`kinretarget.spaces.data.clip_trajectory`: the arms in the
demonstrator's chest frame, ``Demonstration.arm_path`` scaled to cog's reach and tracked by
:class:`~kinretarget.poses.PoseSelector`, the chest in the hips frame as cog's torso angles, the left arm
mirrored onto the right chain); this module only adds the clip lists of the benchmarks (the bundled CMU
clip, the Bandai-Namco clips of ``../shared/data``, read-only) and keeps their names.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import kinretarget as kr
from kinretarget.caches import cache_folder
from kinretarget.io import bundled_clip
from kinretarget.poses import PoseSelector
from kinretarget.spaces import cog_chain
from kinretarget.spaces.data import REACH_SHARE, TORSO, file_trajectories, mirrored, read_clip
from kinretarget.spaces.data import clip_trajectories as _clip_trajectories
from kinretarget.spaces.data import clip_trajectory as cog_trajectory
from kinretarget.trajectory import JointTrajectory

__all__ = [
    "BANDAI",
    "CHAIN",
    "GROUPING",
    "REACH_SHARE",
    "ROOT",
    "SHARED",
    "TORSO",
    "bandai_files",
    "cache_dir",
    "cached_trajectories",
    "clip_trajectories",
    "cmu_file",
    "cog_trajectory",
    "mirrored",
    "read_clip",
]

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
BANDAI = SHARED / "data" / "mocap" / "bandai"
CHAIN, GROUPING = cog_chain("right")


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
    """The library's :func:`~kinretarget.spaces.data.clip_trajectories` with the preset named first."""
    return _clip_trajectories(
        path, robot, selector, preset=preset, both_arms=both_arms, rate=rate, reach_share=reach_share
    )


def cached_trajectories(
    files: Sequence[tuple[Path, str]],
    robot: kr.Robot,
    *,
    rate: float = 30.0,
    reach_share: float = REACH_SHARE,
    verbose: bool = False,
) -> list[JointTrajectory]:
    """Both arms' trajectories of every ``(path, preset)``, cached (the library's ``file_trajectories``)."""
    if verbose:
        print(f"  {len(files)} clips (retargeted once, then cached)", flush=True)
    return file_trajectories([p for p, _ in files], robot, rate=rate, reach_share=reach_share)


def cache_dir() -> Path:
    """The folder :func:`cached_trajectories` keeps the trajectories in (the library's language-data cache)."""
    return cache_folder("language-data").path


def cmu_file() -> tuple[Path, str]:
    """The bundled CMU clip 13_26 and its preset."""
    return bundled_clip(), "cmu"

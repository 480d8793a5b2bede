"""The Bandai-Namco gestures as the benchmark's performances, retargeted once and cached.

The clips (CC BY-NC) stay where they are (``root/dataset-N/dataset-N_<gesture>_<style>_<take>.bvh``);
:func:`bandai_performances` retargets each onto a bundled robot and keeps, per clip, what the learners
read: the wrist paths in the shoulder frames (``"paths"``, the 003 recognizer's input) and the robot's
joint values at every frame (``"joints"``, the input of the joint-space learners such as seed 000's
:class:`~kinretarget.sequences.MovementSequences`). The development / evaluation split is
:attr:`GesturePerformance.part`.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np

from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.options import choice
from kinretarget.recognition.repertoire import Repertoire

__all__ = [
    "D2_GESTURES",
    "EVAL_D1_STYLES",
    "GESTURES",
    "LOOK_ALIKES",
    "PERFORMANCE_KINDS",
    "GesturePerformance",
    "PerformanceKind",
    "bandai_performances",
    "find_bandai_clips",
]

_log = logging.getLogger(__name__)
GESTURES: tuple[str, ...] = ("bow", "bye", "byebye", "guide", "call", "respond", "punch", "slash", "wave-left-hand")
GESTURES += ("wave-right-hand", "wave-both-hands", "raise-up-left-hand", "raise-up-right-hand", "raise-up-both-hands")
D2_GESTURES = GESTURES[8:]  # dataset 2: 7 styles x 3 takes each; dataset 1: 15 styles x 1 take, or normal only
D1_STYLES: tuple[str, ...] = ("active", "angry", "childish", "chimpira", "feminine", "giant", "happy", "masculinity")
D1_STYLES += ("musical", "not-confident", "old", "proud", "sad", "tired")
# the study's draw (angry, childish, feminine, masculinity, sad), kept so that its eval part stays unseen
EVAL_D1_STYLES = tuple(sorted(np.random.default_rng(2024).choice(D1_STYLES, 5, replace=False).tolist()))
#: Pairs of one dataset-1 and one dataset-2 gesture that look alike, by other actors: the same motion under two
#: names (the first three), or one inside the other (a right hand raised, and waved: ``bye``). Chosen on the
#: development part: a withheld gesture of the pair is taken for the other in most of its performances (11,
#: 13, 9 and 8 of 13 on hoap). The benchmark's novelty protocol also withholds them together.
LOOK_ALIKES: tuple[tuple[str, str], ...] = (
    ("bye", "wave-right-hand"),
    ("byebye", "wave-both-hands"),
    ("respond", "raise-up-left-hand"),
    ("bye", "raise-up-right-hand"),
)
_SOLE_TAKES = ("call", "punch", "slash", "respond")  # dataset-1 gestures performed in the normal style only
# v2: the joint values of every frame beside the wrist paths (v1 files are rebuilt)
_CACHE_FORMAT, _CACHE_VERSION = "kinretarget-recognition-benchmark", 2

#: What a performance's ``sequence`` holds: wrist paths ``(T, A, 3)`` [m] or joint values ``(T, n)`` [rad].
PerformanceKind = Literal["paths", "joints"]
PERFORMANCE_KINDS: tuple[PerformanceKind, ...] = get_args(PerformanceKind)
Entry = tuple[list[int], np.ndarray, np.ndarray]  # a cached clip: [size, mtime_ns], paths, joints


@dataclass(frozen=True, eq=False)
class GesturePerformance:
    """One performance: ``gesture``, ``style``, ``take`` (``"001"``...), Bandai ``dataset`` (1 or 2) and its
    ``sequence`` at 30 Hz: ``(T, A, 3)`` wrist paths [m] in the shoulder frames, or ``(T, n)`` joint values
    [rad] (a joint trajectory's columns)."""

    gesture: str
    style: str
    take: str
    dataset: int
    sequence: np.ndarray

    def __post_init__(self) -> None:
        s = self.sequence
        shaped = isinstance(s, np.ndarray) and (s.ndim == 2 or (s.ndim == 3 and s.shape[2] == 3))
        ok = shaped and s.shape[0] >= 2 and np.isfinite(s).all()
        if self.dataset not in (1, 2) or not ok:
            what = f"{self.gesture}/{self.style}_{self.take}: dataset {self.dataset}, {getattr(s, 'shape', type(s))}"
            raise InvalidInputError(
                f"{what}: give dataset 1 or 2 and a finite sequence of T >= 2 frames, (T, A, 3) [m] or (T, n) [rad]"
            )

    @property
    def exemplar(self) -> bool:
        """Whether it is its gesture's exemplar (style ``normal``, take ``001``): the P1 training."""
        return self.style == "normal" and self.take == "001"

    @property
    def part(self) -> str:
        """``"dev"`` or ``"eval"`` by the study's rule: exemplars are dev; dataset 2: take 003 is eval, the
        others dev; dataset 1: call, punch, slash, respond (normal style only) are eval, the others are eval
        when their style is one of :data:`EVAL_D1_STYLES` (5 of the 14 non-normal styles, seed 2024)."""
        if self.exemplar:
            return "dev"
        if self.dataset == 2:
            return "eval" if self.take == "003" else "dev"
        return "eval" if self.gesture in _SOLE_TAKES or self.style in EVAL_D1_STYLES else "dev"


def find_bandai_clips(
    root: str | Path, gestures: Sequence[str] | None = None, limit: int | None = None
) -> list[tuple[Path, str, str, str, int]]:
    """The clips ``(path, gesture, style, take, dataset)`` of the 14 gestures (or ``gestures``), parsed from
    ``root/dataset-N/dataset-N_<gesture>_<style>_<take>.bvh``; ``limit``: the first ones of each gesture. Raises
    :class:`~kinretarget.errors.MotionFileError` when a gesture has no clip there (UnknownNameError: no gesture)."""
    root = Path(root)
    if not all((root / f"dataset-{d}").is_dir() for d in (1, 2)):
        raise MotionFileError(f"no Bandai-Namco data at {root}: pass the folder of dataset-1/ and dataset-2/ (*.bvh)")
    clips = []
    for g in gestures or GESTURES:
        if g not in GESTURES:
            raise UnknownNameError("gesture", g, GESTURES)
        dataset = 2 if g in D2_GESTURES else 1
        prefix = f"dataset-{dataset}_{g}_"
        paths = sorted((root / f"dataset-{dataset}").glob(f"{prefix}*_*.bvh"))[:limit]
        if not paths:
            raise MotionFileError(f"{root / f'dataset-{dataset}'} has no clip {prefix}<style>_<take>.bvh of {g!r}")
        for path in paths:
            style, take = path.stem.removeprefix(prefix).rsplit("_", 1)
            clips.append((path, g, style, take, dataset))
    return clips


def _read_cache(path: Path, expect: Mapping[str, Any], arms: int, joints: int) -> dict[str, Entry]:
    """The clips of a cache file made with ``expect``; none when it is absent, damaged or stale."""
    from kinretarget.files import read_versioned_npz

    try:
        meta, arrays = read_versioned_npz(path, _CACHE_FORMAT, _CACHE_VERSION, "recognition benchmark cache")
        if any(meta.get(k) != v for k, v in expect.items()):
            _log.info("%s was made with other settings: rebuilt", path)
            return {}
        out = {}
        for k, e in enumerate(meta["clips"]):
            s, q = arrays[f"s{k:04d}"], arrays[f"q{k:04d}"]
            shapes = s.shape == (e["frames"], arms, 3) and q.shape == (e["joint_frames"], joints)
            if s.dtype == q.dtype == np.float64 and shapes and np.isfinite(s).all() and np.isfinite(q).all():
                out[str(e["file"])] = ([int(v) for v in e["stamp"]], s, q)
        return out
    except (MotionFileError, KeyError, TypeError, ValueError) as exc:
        if path.exists():
            _log.warning("recognition benchmark cache %s is unreadable (%s): rebuilt", path, exc)
        return {}


def _write_cache(path: Path, meta: Mapping[str, Any], entries: Mapping[str, Entry]) -> None:
    from kinretarget.atomic import atomic_savez
    from kinretarget.files import with_metadata

    names = sorted(entries)
    clips = [
        {"file": n, "stamp": entries[n][0], "frames": len(entries[n][1]), "joint_frames": len(entries[n][2])}
        for n in names
    ]
    arrays = {f"s{k:04d}": np.ascontiguousarray(entries[n][1], dtype=np.float64) for k, n in enumerate(names)}
    arrays |= {f"q{k:04d}": np.ascontiguousarray(entries[n][2], dtype=np.float64) for k, n in enumerate(names)}
    atomic_savez(path, with_metadata(_CACHE_FORMAT, _CACHE_VERSION, {**meta, "clips": clips}, arrays))


def bandai_performances(
    root: str | Path, robot: str, cache_dir: str | Path | None = None, *, gestures: Sequence[str] | None = None,
    limit: int | None = None, kind: PerformanceKind = "paths",
) -> tuple[list[GesturePerformance], Repertoire]:  # fmt: skip
    """The clips of :func:`find_bandai_clips` retargeted onto the bundled ``robot``
    (:class:`~kinretarget.recognition.FrontEnd`, paths encoding), and the empty repertoire of wrist paths they
    fit (robot, arms, reach: the benchmark's template, which also names the robot for a joint-space learner).

    ``kind``: what each performance's sequence holds, ``"paths"`` (wrist paths ``(T, A, 3)`` [m]) or
    ``"joints"`` (the robot's 1-dof joint values ``(T, n)`` [rad] at every frame, in Pinocchio order: a
    :class:`~kinretarget.trajectory.JointTrajectory`'s columns, at 30 Hz).

    Each clip is retargeted once: both kinds are cached in ``<cache_dir or the kinretarget cache>/recognition-
    benchmark/<robot>-<grids>.npz`` with its file's size and modification time; a changed clip or a damaged
    file is rebuilt, never trusted.

    Raises:
        MotionFileError: no data at ``root``, a clip unreadable.
        UnknownNameError: a robot, gesture or kind that does not exist.
    """
    from kinretarget import __version__
    from kinretarget.caches import cache_folder
    from kinretarget.recognition.frontend import FrontEnd
    from kinretarget.retarget import Retargeter
    from kinretarget.robots import load_robot
    from kinretarget.trajectory import robot_joints

    choice("performance kind", kind, PERFORMANCE_KINDS)
    clips = find_bandai_clips(root, gestures, limit)
    model = load_robot(robot)
    front = FrontEnd(Retargeter(model), "paths")
    joints = [name for name, _, _ in robot_joints(model)]
    folder = cache_folder("recognition-benchmark", root=cache_dir)
    path = folder.path / f"{front.robot}-{re.sub(r'[^A-Za-z0-9]+', '-', front.grid).strip('-')}.npz"
    meta = {"robot": front.robot, "grid": front.grid, "rate": front.rate, "kinretarget": __version__, "joints": joints}
    entries = _read_cache(path, meta, len(front.arms), len(joints)) if folder.readable else {}
    out, fresh = [], 0
    for k, (clip, gesture, style, take, dataset) in enumerate(clips):
        stamp = [(st := clip.stat()).st_size, st.st_mtime_ns]
        if clip.name not in entries or entries[clip.name][0] != stamp:
            seen = front.observe(clip, gesture)
            assert seen.trajectory is not None  # observe() retargets: it always has one
            q = seen.trajectory.positions[:, [seen.trajectory.joint_names.index(j) for j in joints]]
            entries[clip.name] = (stamp, seen.behaviour.sequence, np.asarray(q, dtype=np.float64))
            fresh += 1
            _log.info("%s: retargeted %d/%d %s", front.robot, k + 1, len(clips), clip.name)
        _, paths, q = entries[clip.name]
        out.append(GesturePerformance(gesture, style, take, dataset, paths if kind == "paths" else q))
    if fresh and folder.writable:
        _write_cache(path, meta, entries)
    return out, front.repertoire()

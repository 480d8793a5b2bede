"""Real motion for the paired models: Bandai-Namco dataset-2 arm gestures as one demonstration (issue 18 §3).

Each clip (``root/dataset-2/dataset-2_<gesture>_<style>_<take>.bvh``, 30 fps, CC BY-NC: read where it is,
never copied) is retargeted onto the robot by the normal pipeline
(:class:`~kinretarget.retarget.Retargeter`, default settings), so that every target state is a valid
pose of the robot (inside its limits, free of self-collision as the retargeter checks it); the chosen
joints' values are resampled linearly to the training rate (``1 / dt``: 10 Hz by default) and scaled to
``[0, 1]`` by the joints' ranges (:class:`~kinretarget.mpma.plant.JointScale`).

The clips are concatenated gesture by gesture (each gesture's takes in order), each joined to the one
before by a minimum-jerk move of ``blend_steps`` (the clips start and end near rest, but not at the same
pose), which belongs to the next clip; the last clip ends with a move back to the first clip's start, so
the sequence repeats epoch after epoch as the YMCA does. The context signal is the gesture's one-hot
vector; each gesture is one contiguous span (the :class:`~kinretarget.mpma.ymca.Dance`'s "letters").

The defaults are the development part of the recognition benchmark's split
(:attr:`kinretarget.recognition.bandai.GesturePerformance.part`): takes 001 and 002; take 003 is its
evaluation part and is refused unless ``evaluation=True``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.mpma.plant import joint_scale
from kinretarget.mpma.ymca import Dance, arm_joints
from kinretarget.timing import min_jerk

if TYPE_CHECKING:
    from kinretarget.retarget import Retargeter
    from kinretarget.robots import Robot

__all__ = [
    "DATA_ENV",
    "DEFAULT_GESTURES",
    "DEV_TAKES",
    "GESTURES",
    "STYLES",
    "bandai",
    "bandai_clips",
    "bandai_root",
    "join_segments",
    "resample",
]

#: Dataset 2's arm gestures.
GESTURES = (
    "wave-left-hand",
    "wave-right-hand",
    "wave-both-hands",
    "raise-up-left-hand",
    "raise-up-right-hand",
    "raise-up-both-hands",
)
#: Four gestures for four modules (as the YMCA's four letters), each moving the arms differently: one arm
#: waving, the other, both waving, both raised and held.
DEFAULT_GESTURES = ("wave-left-hand", "wave-right-hand", "wave-both-hands", "raise-up-both-hands")
#: Dataset 2's performing styles (a style is a different demonstrator).
STYLES = ("active", "elderly", "exhausted", "feminine", "masculine", "normal", "youthful")
#: The development takes (003 is the recognition benchmark's evaluation part).
DEV_TAKES = ("001", "002")
#: The environment variable naming the Bandai folder (as ``kinretarget benchmark recognition``'s).
DATA_ENV = "KINRETARGET_BANDAI"


def bandai_root(root: str | Path | None = None) -> Path:
    """The Bandai folder (of ``dataset-2/``): ``root``, else ``$KINRETARGET_BANDAI``, else
    ``../shared/data/mocap/bandai`` from the current folder."""
    if root is not None:
        return Path(root)
    env = os.environ.get(DATA_ENV)
    return Path(env) if env else Path.cwd().parent / "shared" / "data" / "mocap" / "bandai"


def bandai_clips(
    root: str | Path | None,
    gestures: Sequence[str] = DEFAULT_GESTURES,
    style: str = "normal",
    takes: Sequence[str] = DEV_TAKES,
    *,
    evaluation: bool = False,
) -> list[tuple[str, str, Path]]:
    """The clips ``(gesture, take, path)``, gesture by gesture, each gesture's takes in the order given.

    Raises:
        UnknownNameError: a gesture or style that dataset 2 does not have (the message lists them).
        InvalidInputError: no gesture or take, one given twice, a take other than 001-003, or take 003
            without ``evaluation=True``.
        MotionFileError: no ``dataset-2/`` folder at the root, or a clip missing (the message names it).
    """
    for g in gestures:
        if g not in GESTURES:
            raise UnknownNameError("gesture", g, GESTURES, hint="a Bandai dataset-2 arm gesture")
    if style not in STYLES:
        raise UnknownNameError("style", style, STYLES, hint="a Bandai dataset-2 style")
    if not gestures or not takes or len(set(gestures)) != len(gestures) or len(set(takes)) != len(takes):
        raise InvalidInputError(f"give distinct gestures and takes, at least one each: {list(gestures)}, {list(takes)}")
    bad = [t for t in takes if t not in ("001", "002", "003")]
    if bad:
        raise InvalidInputError(f"dataset 2 has takes 001, 002, 003, not {bad}")
    if "003" in takes and not evaluation:
        raise InvalidInputError(
            "take 003 is the evaluation part of the recognition benchmark's split: train on takes 001-002 "
            "(the default), or pass evaluation=True to use it knowingly"
        )
    folder = bandai_root(root) / "dataset-2"
    if not folder.is_dir():
        raise MotionFileError(
            f"no Bandai-Namco dataset-2 at {folder}: give the folder of dataset-2/ (root=..., --bandai-root, "
            f"or ${DATA_ENV})"
        )
    out = []
    for g in gestures:
        for take in takes:
            path = folder / f"dataset-2_{g}_{style}_{take}.bvh"
            if not path.is_file():
                raise MotionFileError(f"{path} is missing: the Bandai clip of {g!r}, style {style!r}, take {take}")
            out.append((g, take, path))
    return out


def resample(times: np.ndarray, values: np.ndarray, dt: float) -> np.ndarray:
    """``values`` ``(T, J)`` at ``times`` ``(T,)`` [s] linearly resampled every ``dt`` [s] from the first
    time, ``(floor(duration / dt) + 1, J)``.

    Raises:
        InvalidInputError: times that do not increase, or shapes that do not fit.
    """
    times, values = np.asarray(times, dtype=float), np.asarray(values, dtype=float)
    if values.ndim != 2 or times.shape != (values.shape[0],) or times.size < 2 or not (np.diff(times) > 0).all():
        raise InvalidInputError(
            f"resample needs increasing times (T,) and values (T, J) with T >= 2, got {times.shape}, {values.shape}"
        )
    if not dt > 0.0:
        raise InvalidInputError(f"dt must be > 0 [s], got {dt}")
    grid = times[0] + dt * np.arange(int(np.floor((times[-1] - times[0]) / dt + 1e-9)) + 1)
    return np.stack([np.interp(grid, times, values[:, j]) for j in range(values.shape[1])], axis=1)


def _blend(start: np.ndarray, end: np.ndarray, n: int) -> np.ndarray:
    """``n`` states of a minimum-jerk move from ``start`` (excluded) to ``end`` (included)."""
    s = min_jerk(np.arange(1, n + 1) / n)[0][:, None]
    out: np.ndarray = start + s * (end - start)
    return out


def join_segments(
    segments: Sequence[np.ndarray], labels: Sequence[str], *, blend_steps: int = 5
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...], tuple[int, ...]]:
    """Segments ``(T_k, J)`` (scaled states) with their labels, joined into one repeating sequence.

    Each segment after the first is reached by a minimum-jerk move of ``blend_steps`` from the end of the
    one before (the move is labelled as the segment it leads to), and the last one ends with a move back to
    the first state. A label's segments must be contiguous.

    Returns:
        ``states`` ``(T + 1, J)``, ``context`` ``(T, C)`` (one-hot of the label of the step's target),
        the ``C`` labels in order of appearance, and the step where each starts.

    Raises:
        InvalidInputError: no segment, segments of different widths or shorter than 2, a label's segments
            not contiguous, or ``blend_steps`` < 1.
    """
    if not segments or len(segments) != len(labels) or blend_steps < 1:
        raise InvalidInputError("give one label per segment, at least one segment, and blend_steps >= 1")
    J = segments[0].shape[1] if segments[0].ndim == 2 else -1
    if any(s.ndim != 2 or s.shape[1] != J or s.shape[0] < 2 for s in segments):
        raise InvalidInputError(f"segments must be (T_k >= 2, J) of one width, got {[s.shape for s in segments]}")
    names = tuple(dict.fromkeys(labels))
    runs = [a for k, a in enumerate(labels) if k == 0 or labels[k - 1] != a]
    if len(runs) != len(names):
        raise InvalidInputError(f"each label's segments must follow each other: {list(labels)}")
    parts, owner = [segments[0][:1]], []
    for k, seg in enumerate(segments):
        body = seg[1:] if k == 0 else np.concatenate((_blend(parts[-1][-1], seg[0], blend_steps), seg[1:]))
        parts.append(body)
        owner += [names.index(labels[k])] * len(body)
    back = _blend(parts[-1][-1], segments[0][0], blend_steps)
    parts.append(back)
    owner += [names.index(labels[-1])] * len(back)
    states = np.concatenate(parts)
    context = np.zeros((len(owner), len(names)))
    context[np.arange(len(owner)), owner] = 1.0
    starts = tuple(int(owner.index(i)) for i in range(len(names)))
    return states, context, names, starts


def bandai(
    robot: Robot,
    root: str | Path | None = None,
    *,
    gestures: Sequence[str] = DEFAULT_GESTURES,
    style: str = "normal",
    takes: Sequence[str] = DEV_TAKES,
    joints: Sequence[str] | str | None = None,
    dt: float = 0.1,
    blend_steps: int = 5,
    evaluation: bool = False,
    retargeter: Retargeter | None = None,
) -> Dance:
    """The Bandai gestures on ``robot``'s ``joints`` (:func:`~kinretarget.mpma.ymca.arm_joints`: default the
    four of the YMCA, ``"full"`` both whole arms), retargeted, resampled every ``dt`` [s] (the training
    time step: ``MpmaParams.dt``), joined into one repeating sequence with a one-hot context per gesture.

    Args:
        robot: the imitator.
        root: the folder of ``dataset-2/`` (default :func:`bandai_root`).
        gestures: dataset-2 gestures, in the sequence's order (default :data:`DEFAULT_GESTURES`).
        style: one of :data:`STYLES` (default ``"normal"``).
        takes: each gesture's takes (default :data:`DEV_TAKES`: the development part).
        joints: the joints the plant drives.
        dt: the time step [s] of the states.
        blend_steps: time steps of the move joining two clips.
        evaluation: allow take 003 (the benchmark's evaluation part).
        retargeter: a :class:`~kinretarget.retarget.Retargeter` of ``robot`` to reuse (default: one with the
            default settings, grids loaded from the cache).

    Raises:
        MotionFileError: the data missing or unreadable (the message names the folder or the clip).
        UnknownNameError: a gesture, style or joint that does not exist (the message lists the valid ones).
        InvalidInputError: bad takes, a retargeter of another robot.
    """
    from kinretarget.io import read_demonstration
    from kinretarget.retarget import Retargeter

    clips = bandai_clips(root, gestures, style, takes, evaluation=evaluation)
    scale = joint_scale(robot, arm_joints(robot, joints))
    if retargeter is None:
        retargeter = Retargeter(robot, progress=False)
    elif retargeter.imitator.name != robot.name:
        raise InvalidInputError(f"the retargeter is {retargeter.imitator.name!r}'s, not {robot.name!r}'s")
    segments = []
    for _, _, path in clips:
        trajectory, _ = retargeter.retarget(read_demonstration(path))
        q = trajectory.positions[:, [trajectory.joint_names.index(n) for n in scale.names]]
        segments.append(np.clip(scale.scaled(resample(trajectory.time, q, dt)), 0.0, 1.0))
    states, context, names, starts = join_segments(segments, [g for g, _, _ in clips], blend_steps=blend_steps)
    return Dance(states, context, names, starts, scale)

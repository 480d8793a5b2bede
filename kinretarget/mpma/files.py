"""Trained architectures as files: a versioned ``.npz``, written atomically, read back with every check.

The file holds the parameters, the three banks' weights, and the demonstration it learnt (states,
context, letters, joints and their ranges), so that it can be played on the robot without the data that
made it. Layout: :func:`kinretarget.files.with_metadata` (a JSON ``metadata`` member: format
``kinretarget-mpma``, :data:`VERSION`, the robot, the joints, the letters, how the training ended).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kinretarget.errors import InvalidInputError, MotionFileError
from kinretarget.mpma.architecture import Mpma
from kinretarget.mpma.params import MpmaParams
from kinretarget.mpma.plant import JointScale
from kinretarget.mpma.ymca import Dance

__all__ = ["FORMAT", "VERSION", "ModelFile", "read_model", "write_model"]

FORMAT = "kinretarget-mpma"
VERSION = 1
_BANKS = ("inverse", "forward", "predictor")


@dataclass(frozen=True)
class ModelFile:
    """What a model file holds.

    Attributes:
        mpma: the trained architecture.
        dance: the demonstration it learnt.
        info: how it was trained (condition, plant, seed, epochs, converged), as written.
    """

    mpma: Mpma
    dance: Dance
    info: dict[str, Any]


def write_model(path: str | Path, mpma: Mpma, dance: Dance, info: dict[str, Any] | None = None) -> Path:
    """Write ``mpma`` and the ``dance`` it learnt to ``path`` (``.npz``) atomically.

    Raises:
        InvalidInputError: another suffix than ``.npz``.
        FileWriteError: the file cannot be written.
    """
    from kinretarget.atomic import atomic_savez
    from kinretarget.files import with_metadata

    p = Path(path)
    if p.suffix != ".npz":
        raise InvalidInputError(f"a model file is a .npz, not {p.suffix!r} ({p})")
    arrays: dict[str, np.ndarray] = {}
    for name in _BANKS:
        arrays |= getattr(mpma, name).weights(f"{name}_")
    arrays |= {
        "states": dance.states,
        "context": dance.context,
        "lower": dance.scale.lower,
        "upper": dance.scale.upper,
    }
    meta = {
        "params": mpma.params.as_dict(),
        "robot": dance.scale.robot,
        "joints": list(dance.scale.names),
        "letters": list(dance.letters),
        "starts": list(dance.starts),
        "info": dict(info or {}),
    }
    return atomic_savez(p, with_metadata(FORMAT, VERSION, meta, arrays))


def read_model(path: str | Path) -> ModelFile:
    """The model in ``path``.

    Raises:
        MotionFileError: missing, not a kinretarget MPMA model, another version, or members missing, of the
            wrong shape or not finite (the message names the file and what is wrong).
    """
    from kinretarget.files import read_versioned_npz

    p = Path(path)
    meta, arrays = read_versioned_npz(p, FORMAT, VERSION, "MPMA model")
    try:
        params = MpmaParams.from_dict(dict(meta["params"]))
        joints = [str(n) for n in meta["joints"]]
        scale = JointScale(str(meta["robot"]), tuple(joints), _member(arrays, "lower"), _member(arrays, "upper"))
        if scale.lower.shape != (len(joints),) or not (scale.upper > scale.lower).all():
            raise InvalidInputError(f"joint ranges must be (J,) = ({len(joints)},) with upper > lower")
        letters = tuple(str(n) for n in meta["letters"])
        starts = tuple(int(s) for s in meta["starts"])
        dance = Dance(_member(arrays, "states"), _member(arrays, "context"), letters, starts, scale)
        if len(letters) != dance.context.shape[1] or len(starts) != len(letters):
            raise InvalidInputError("one letter and one start step per context column are needed")
        mpma = Mpma(params, len(joints), dance.context.shape[1], np.random.default_rng(0))
        for name in _BANKS:
            getattr(mpma, name).set_weights(arrays, f"{name}_")
    except (InvalidInputError, KeyError, TypeError, ValueError) as exc:
        raise MotionFileError(f"{p} is not a valid MPMA model: {exc}") from exc
    return ModelFile(mpma, dance, dict(meta.get("info", {})))


def _member(arrays: dict[str, np.ndarray], key: str) -> np.ndarray:
    if key not in arrays:
        raise InvalidInputError(f"member {key!r} is missing")
    value = np.asarray(arrays[key], dtype=float)
    if not np.isfinite(value).all():
        raise InvalidInputError(f"member {key!r} is not finite")
    return value

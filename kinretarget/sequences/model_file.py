"""The ``.npz`` file of a learnt movement-sequence hierarchy, as plain parts.

:func:`write_hierarchy` and :func:`read_hierarchy` know the file's members; the hierarchy
(:class:`~kinretarget.sequences.hierarchy.MovementSequences`) is built from and turned into
:class:`HierarchyParts`, so that this module does not import it (the file format is below the hierarchy).

The file (``np.load(path, allow_pickle=False)`` reads it; no pickles) holds:

- ``metadata``: a 0-d unicode array with one JSON object: ``format`` (:data:`FORMAT`), ``version``
  (:data:`FORMAT_VERSION`), ``robot``, ``joint_names``, ``rate`` [Hz], ``params``
  (:meth:`~kinretarget.sequences.params.HierarchyParams.to_dict`), ``primitives`` (``name``, ``joints``),
  ``behaviours`` (``name``, ``learner``, ``source``, in the order learnt), ``overflows`` (per primitive)
  and ``rng`` (the state of the random generator, so that learning goes on as if never saved);
- per primitive ``p`` (two digits): ``centres_p (S, D)`` float64, ``assigned_p (S,)`` bool,
  ``activations_p (S,)`` int64, ``durations_p (S,)`` float64 [s] (version 2; a version-1 file is
  refused with the advice to learn the model again);
- the :class:`~kinretarget.sequences.memory.PlaybackMemory` (version 2): ``first_frames (H, n)`` [rad],
  ``first_counts (H,)``, ``delay_sums (M + 1, M)`` [s], ``delay_counts (M + 1, M)``, all float64;
- the sequence learners' counts: ``stats_start (H, N)``, ``stats_transitions (H, N, N)``,
  ``stats_emissions (H, N, M)``, the same three ``prior_*``, all float64, and ``wins (H,)`` int64.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from kinretarget.atomic import atomic_savez
from kinretarget.errors import InvalidInputError, MotionFileError
from kinretarget.files import read_versioned_npz, with_metadata
from kinretarget.sequences.competition import SequenceLearners
from kinretarget.sequences.inputs import FrameLayout
from kinretarget.sequences.memory import PlaybackMemory
from kinretarget.sequences.params import HierarchyParams
from kinretarget.sequences.primitives import BasePrimitive, make_primitive
from kinretarget.sequences.specializers import SpecializerPool

__all__ = ["FORMAT", "FORMAT_VERSION", "HierarchyParts", "read_hierarchy", "write_hierarchy"]

FORMAT = "kinretarget-movement-sequences"
FORMAT_VERSION = 2  # 2: the specializers' durations, the playback memory
_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")


class HierarchyParts(NamedTuple):
    """What a :class:`~kinretarget.sequences.hierarchy.MovementSequences` is made of."""

    layout: FrameLayout
    params: HierarchyParams
    primitives: tuple[BasePrimitive, ...]
    pools: tuple[SpecializerPool, ...]
    learners: SequenceLearners
    behaviours: tuple[tuple[str, int, str], ...]  #: (name, learner, source), in the order learnt
    rng: np.random.Generator
    memory: PlaybackMemory | None = None  #: the timing kept for playback (None: nothing learnt yet)


def _to_json(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _to_json(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return {"array": x.tolist(), "dtype": str(x.dtype)}
    if isinstance(x, np.integer):
        return int(x)
    return x


def _from_json(x: Any) -> Any:
    if isinstance(x, dict):
        if set(x) == {"array", "dtype"}:
            return np.array(x["array"], dtype=x["dtype"])
        return {k: _from_json(v) for k, v in x.items()}
    return x


def _generator(state: Any) -> np.random.Generator:
    name = state.get("bit_generator") if isinstance(state, dict) else None
    if name not in _GENERATORS:
        raise MotionFileError(f"the random generator's state names bit generator {name!r}, not one of {_GENERATORS}")
    rng = np.random.Generator(getattr(np.random, name)())
    rng.bit_generator.state = _from_json(state)
    return rng


def write_hierarchy(path: str | Path, parts: HierarchyParts) -> Path:
    """Write a hierarchy to ``path`` (``.npz``, the module docstring's members), atomically.

    Raises:
        FileWriteError: the file cannot be written.
    """
    meta = {
        "robot": parts.layout.robot,
        "joint_names": list(parts.layout.joint_names),
        "rate": parts.layout.rate,
        "params": parts.params.to_dict(),
        "primitives": [{"name": p.name, "joints": list(p.joints)} for p in parts.primitives],
        "behaviours": [{"name": n, "learner": h, "source": s} for n, h, s in parts.behaviours],
        "overflows": [pool.overflows for pool in parts.pools],
        "rng": _to_json(parts.rng.bit_generator.state),
    }
    arrays: dict[str, np.ndarray] = dict(parts.learners.arrays())
    for p, pool in enumerate(parts.pools):
        arrays[f"centres_{p:02d}"] = pool.centres
        arrays[f"assigned_{p:02d}"] = pool.assigned
        arrays[f"activations_{p:02d}"] = pool.activations
        arrays[f"durations_{p:02d}"] = pool.durations
    if parts.memory is not None:
        arrays |= parts.memory.arrays()
    return atomic_savez(Path(path), with_metadata(FORMAT, FORMAT_VERSION, meta, arrays))


def read_hierarchy(path: str | Path) -> HierarchyParts:
    """The parts of a hierarchy file written by :func:`write_hierarchy`.

    Raises:
        MotionFileError: a missing, corrupt or foreign file, another format version, or inconsistent members.
    """
    p = Path(path)
    meta, arrays = read_versioned_npz(p, FORMAT, FORMAT_VERSION, "movement-sequence model")
    if meta.get("version") != FORMAT_VERSION:
        raise MotionFileError(
            f"{p} is a movement-sequence model of version {meta.get('version')}, without the specializers' "
            f"timing and first frames that version {FORMAT_VERSION} keeps: learn it again (kinretarget sequences "
            "learn)"
        )
    try:
        return _parts(meta, arrays)
    except MotionFileError as exc:
        raise MotionFileError(f"{p}: {exc}") from exc
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, InvalidInputError) as exc:
        raise MotionFileError(f"{p}: inconsistent movement-sequence model file: {type(exc).__name__}: {exc}") from exc


def _parts(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> HierarchyParts:
    params = HierarchyParams.from_dict(meta["params"])
    joint_names = tuple(str(j) for j in meta["joint_names"])
    layout = FrameLayout(str(meta["robot"]), joint_names, float(meta["rate"]), params.primitive.min_frames)
    primitives = tuple(make_primitive(d["name"], d["joints"], joint_names, layout.robot) for d in meta["primitives"])
    overflows = [int(v) for v in meta["overflows"]]
    if len(overflows) != len(primitives):
        raise MotionFileError(f"{len(overflows)} overflow counts for {len(primitives)} primitives")
    pools = []
    for k, prim in enumerate(primitives):
        centres = arrays[f"centres_{k:02d}"]
        if centres.ndim != 2 or centres.shape[1] != 3 * prim.n_joints:
            raise MotionFileError(f"centres_{k:02d} must have {3 * prim.n_joints} columns, got shape {centres.shape}")
        pools.append(
            SpecializerPool.from_arrays(
                params.specializer,
                centres,
                arrays[f"assigned_{k:02d}"],
                arrays[f"activations_{k:02d}"],
                overflows[k],
                arrays[f"durations_{k:02d}"],
            )
        )
    n_symbols = sum(pool.size for pool in pools) + 1
    learners = SequenceLearners.from_arrays(n_symbols, params.learner, arrays)
    behaviours = tuple((str(b["name"]), int(b["learner"]), str(b["source"])) for b in meta["behaviours"])
    if any(not 0 <= h < learners.n_learners for _, h, _ in behaviours):
        raise MotionFileError(f"a behaviour refers to a learner outside 0..{learners.n_learners - 1}")
    memory = PlaybackMemory.from_arrays(learners.n_learners, len(joint_names), n_symbols, arrays)
    rng = _generator(meta["rng"])
    return HierarchyParts(layout, params, primitives, tuple(pools), learners, behaviours, rng, memory)

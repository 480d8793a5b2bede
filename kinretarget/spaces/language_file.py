"""The ``.npz`` file of a gestural language (:meth:`GesturalLanguage.save` and ``load``), as plain parts.

:func:`write_language` and :func:`read_language` know the file's members; the language itself
(:class:`~kinretarget.spaces.language.GesturalLanguage`) is built from and turned into
:class:`LanguageParts`, so that this module does not import it (the file format is below the language).
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np

from kinretarget.errors import InvalidInputError, MotionFileError
from kinretarget.files import read_versioned_npz, with_metadata
from kinretarget.formats import atomic_write
from kinretarget.spaces.forest import Forest
from kinretarget.spaces.graphs import Links, TransitionGraph
from kinretarget.spaces.params import LanguageParams
from kinretarget.spaces.segment import Strokes
from kinretarget.spaces.spaces import SpaceHierarchy

__all__ = ["FORMAT", "FORMAT_VERSION", "LanguageParts", "read_language", "write_language"]

FORMAT = "kinretarget-gestural-language"
FORMAT_VERSION = 1


class LanguageParts(NamedTuple):
    """The fields of a :class:`~kinretarget.spaces.language.GesturalLanguage`, in its order."""

    hierarchy: SpaceHierarchy
    params: LanguageParams
    lower: np.ndarray
    upper: np.ndarray
    data: np.ndarray
    strokes: Strokes
    forests: tuple[Forest, ...]
    assignment: np.ndarray
    links: tuple[Links | None, ...]
    link_of: np.ndarray
    graphs: tuple[TransitionGraph, ...]
    rejected: dict[str, int]
    n_rejected: int
    robots: tuple[str, ...]


def _metadata(parts: LanguageParts) -> dict[str, Any]:
    return {
        **parts.hierarchy.to_dict(),
        "params": parts.params.to_dict(),
        "spaces": list(parts.hierarchy.names),
        "robots": list(parts.robots),
        "rejected": parts.rejected,
        "n_rejected": parts.n_rejected,
        "strokes": {
            "n_short": parts.strokes.n_short,
            "n_long": parts.strokes.n_long,
            "continuity_tol": parts.strokes.continuity_tol,
        },
    }


def _arrays(parts: LanguageParts) -> dict[str, np.ndarray]:
    strokes = parts.strokes
    arrays: dict[str, np.ndarray] = {
        "data": parts.data,
        "lower": parts.lower,
        "upper": parts.upper,
        "stroke_source": strokes.source,
        "stroke_start": strokes.start,
        "stroke_stop": strokes.stop,
        "stroke_duration": strokes.duration,
        "stroke_continues": strokes.continues,
        "assignment": parts.assignment,
        "link_of": parts.link_of,
    }
    for s, f, lk, g in zip(parts.hierarchy, parts.forests, parts.links, parts.graphs, strict=True):
        arrays[f"merges_{s.index:02d}"] = f.children[f.n_leaves :]
        if lk is not None:
            arrays[f"links_{s.index:02d}"] = np.stack([lk.left, lk.right, lk.count], axis=1)
        arrays[f"edges_{s.index:02d}"] = np.stack([g.source, g.target, g.count], axis=1)
    return arrays


def write_language(path: str | Path, parts: LanguageParts) -> Path:
    """Write a language to ``path`` (``.npz``), atomically.

    The file (read with ``np.load(path, allow_pickle=False)``; no pickles) holds:

    - ``metadata``: a 0-d unicode array with one JSON object: ``format``
      (``"kinretarget-gestural-language"``), ``version`` (1), ``chain``, ``groups``, ``params``
      (:meth:`LanguageParams.to_dict`), ``spaces`` (names, in order), ``robots``, ``rejected``,
      ``n_rejected``, ``strokes`` ({``n_short``, ``n_long``, ``continuity_tol``});
    - ``data (N, J * n_via)`` float64: the encoded strokes; ``lower``, ``upper`` ``(J,)`` float64;
    - ``stroke_source``, ``stroke_start``, ``stroke_stop`` ``(N,)`` int64, ``stroke_duration`` float64,
      ``stroke_continues`` bool;
    - ``assignment``, ``link_of`` ``(N, S)`` int64;
    - per space ``k`` (two digits): ``merges_k (M, 2)`` int64, the children of nodes ``N..N+M-1``
      (node values are recomputed from ``data`` by the same operations: bit-identical);
      ``links_k (L, 3)`` int64 (left, right, count; absent for single joints);
      ``edges_k (E, 3)`` int64 (source, target, count).

    Raises:
        MotionFileError: the file cannot be written.
    """
    stored = with_metadata(FORMAT, FORMAT_VERSION, _metadata(parts), _arrays(parts))

    def write(f: IO[bytes]) -> None:
        np.savez_compressed(f, **stored)  # type: ignore[arg-type]

    return atomic_write(Path(path), write)


def read_language(path: str | Path) -> LanguageParts:
    """The parts of a language file written by :func:`write_language`.

    Raises:
        MotionFileError: a missing, corrupt or foreign file, a newer format version, inconsistent arrays.
    """
    p = Path(path)
    meta, arrays = read_versioned_npz(p, FORMAT, FORMAT_VERSION, "gestural language")
    try:
        return _parts(meta, arrays)
    except MotionFileError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, InvalidInputError) as exc:
        raise MotionFileError(f"{p}: inconsistent gestural language file: {type(exc).__name__}: {exc}") from exc


def _strokes(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> Strokes:
    sm = meta["strokes"]
    return Strokes(
        arrays["stroke_source"],
        arrays["stroke_start"],
        arrays["stroke_stop"],
        arrays["stroke_duration"],
        arrays["stroke_continues"],
        int(sm["n_short"]),
        int(sm["n_long"]),
        float(sm["continuity_tol"]),
    )


def _space_parts(
    hierarchy: SpaceHierarchy, params: LanguageParams, M: np.ndarray, assignment: np.ndarray, arrays: dict[str, Any]
) -> tuple[tuple[Forest, ...], tuple[Links | None, ...], tuple[TransitionGraph, ...]]:
    """Per space, its forest (node values recomputed from ``M``: bit-identical), links and graph."""
    n = params.n_via
    forests: list[Forest] = []
    links: list[Links | None] = []
    graphs: list[TransitionGraph] = []
    for s in hierarchy:
        merges = arrays[f"merges_{s.index:02d}"].astype(np.int64).reshape(-1, 2)
        d = s.dimension(n)
        forest = Forest.from_merges(
            M[:, s.columns(n)], merges, params.epsilon * d, params.clusterer.name, params.clusterer.weighted
        )
        if (assignment[:, s.index] < 0).any() or (assignment[:, s.index] >= forest.n_nodes).any():
            raise MotionFileError(f"assignment of {s.name} refers to nodes outside its forest")
        forests.append(forest)
        e = arrays[f"edges_{s.index:02d}"].astype(np.int64).reshape(-1, 3)
        graphs.append(TransitionGraph(s.index, e[:, 0].copy(), e[:, 1].copy(), e[:, 2].copy()))
        if s.children is None:
            links.append(None)
            continue
        lk = arrays[f"links_{s.index:02d}"].astype(np.int64).reshape(-1, 3)
        links.append(Links(s.index, s.children, lk[:, 0].copy(), lk[:, 1].copy(), lk[:, 2].copy()))
    return tuple(forests), tuple(links), tuple(graphs)


def _parts(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> LanguageParts:
    hierarchy = SpaceHierarchy.from_dict(meta)
    params = LanguageParams.from_dict(meta["params"])
    if list(hierarchy.names) != list(meta["spaces"]):
        raise MotionFileError(f"the file's spaces {meta['spaces']} are not those of its chain and groups")
    M = arrays["data"]
    N, S, n = M.shape[0], len(hierarchy), params.n_via
    if M.dtype != np.float64 or M.shape != (N, len(hierarchy.chain) * n):
        raise MotionFileError(f"data must be float64 (N, {len(hierarchy.chain) * n}), got {M.dtype} {M.shape}")
    strokes = _strokes(meta, arrays)
    assignment, link_of = arrays["assignment"].astype(np.int64), arrays["link_of"].astype(np.int64)
    if len(strokes) != N or assignment.shape != (N, S) or link_of.shape != (N, S):
        raise MotionFileError(f"strokes, assignment and link_of must have {N} rows and {S} spaces")
    forests, links, graphs = _space_parts(hierarchy, params, M, assignment, arrays)
    return LanguageParts(
        hierarchy,
        params,
        arrays["lower"].astype(float),
        arrays["upper"].astype(float),
        M,
        strokes,
        forests,
        assignment,
        links,
        link_of,
        graphs,
        {str(k): int(v) for k, v in meta["rejected"].items()},
        int(meta["n_rejected"]),
        tuple(meta["robots"]),
    )

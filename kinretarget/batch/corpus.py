"""A corpus of clips: a folder walked for motion files, or a manifest (TOML) that lists them with options.

A manifest (``corpus.toml``; paths relative to its folder)::

    [defaults]              # optional: options of every clip that does not set its own
    skeleton = "cmu"

    [[clip]]
    path = "cmu/13_26.bvh"
    frames = [0, 600]       # optional: [start, stop) after the calibration frames are dropped
    name = "13_26_wave"     # optional: the outputs' name (default: the file's stem, plus the range)

    [[clip]]
    path = "bandai/dataset-1/walk.bvh"
    skeleton = "bandai"     # optional: the skeleton preset (default: detected from the joint names)
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kinretarget.errors import InvalidInputError, MotionFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["CORPUS_SUFFIXES", "Clip", "discover"]

#: The motion files a corpus folder is walked for.
CORPUS_SUFFIXES: tuple[str, ...] = (".bvh", ".c3d", ".npz")
_CLIP_KEYS = ("path", "skeleton", "frames", "name")


@dataclass(frozen=True)
class Clip:
    """One clip of a corpus and its options."""

    path: Path
    """The motion file."""
    name: str
    """Its outputs' relative name: ``<name>_<robot>.npz`` and so on (``/`` separates sub-folders)."""
    skeleton: str | None = None
    """The skeleton preset (``None``: detected from the file's names)."""
    frames: tuple[int, int | None] | None = None
    """``(start, stop)`` kept after the calibration frames are dropped; ``None``: every frame."""


def discover(source: str | Path) -> list[Clip]:
    """The clips of a corpus folder (walked for :data:`CORPUS_SUFFIXES`, sorted) or of a manifest (``.toml``).

    Raises:
        MotionFileError: the folder or manifest does not exist or cannot be read.
        InvalidInputError: a manifest entry is malformed (the message names it), or two clips share a name.
    """
    root = Path(source)
    if root.is_dir():
        files = sorted(p for p in root.rglob("*") if p.suffix.lower() in CORPUS_SUFFIXES and p.is_file())
        clips = [Clip(p, p.relative_to(root).with_suffix("").as_posix()) for p in files]
    elif root.suffix.lower() == ".toml" and root.is_file():
        clips = _read_manifest(root)
    else:
        raise MotionFileError(
            f"{root}: not a folder of motion files ({', '.join(CORPUS_SUFFIXES)}) nor a manifest (.toml); "
            "see docs/batch.md for the manifest format"
        )
    seen: dict[str, Path] = {}
    for clip in clips:
        if clip.name in seen:
            raise InvalidInputError(
                f"{root}: clips {seen[clip.name]} and {clip.path} would write the same outputs {clip.name!r}; "
                "give one of them a `name` in the manifest"
            )
        seen[clip.name] = clip.path
    return clips


def _read_manifest(path: Path) -> list[Clip]:
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise MotionFileError(f"cannot read the corpus manifest {path}: {exc}") from exc
    defaults = doc.get("defaults", {})
    entries = doc.get("clip", [])
    if not isinstance(defaults, dict) or not isinstance(entries, list) or not entries:
        raise InvalidInputError(
            f"{path}: a corpus manifest holds [[clip]] tables (path, and optionally skeleton, frames, name) and an "
            "optional [defaults] table; see docs/batch.md"
        )
    return [_clip(path, i, {**defaults, **entry}) for i, entry in enumerate(entries)]


def _clip(manifest: Path, index: int, entry: Any) -> Clip:
    """Clip ``index`` of the manifest, its options checked."""
    where = f"{manifest}: clip {index + 1}"
    if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
        raise InvalidInputError(f"{where}: each [[clip]] needs a `path` (a string, relative to the manifest)")
    unknown = sorted(set(entry) - set(_CLIP_KEYS))
    if unknown:
        raise InvalidInputError(f"{where}: unknown key(s) {unknown}; valid keys: {', '.join(_CLIP_KEYS)}")
    file = (manifest.parent / entry["path"]).resolve()
    skeleton = entry.get("skeleton")
    if skeleton is not None and not isinstance(skeleton, str):
        raise InvalidInputError(f"{where}: `skeleton` must be a preset's name, got {skeleton!r}")
    frames = _frames(where, entry.get("frames"))
    name = entry.get("name")
    if name is None:
        given = Path(entry["path"])
        name = given.stem if given.is_absolute() else given.with_suffix("").as_posix()
        if frames is not None:
            name += f"_{frames[0]}-{'end' if frames[1] is None else frames[1]}"
    if not isinstance(name, str) or not name or name.startswith(("/", ".")) or ".." in name.split("/"):
        raise InvalidInputError(f"{where}: `name` must be a relative name without '..', got {name!r}")
    return Clip(file, name, skeleton, frames)


def _frames(where: str, value: object) -> tuple[int, int | None] | None:
    """A manifest's ``frames = [start, stop]`` (``stop`` may be -1 for the end) as a range."""
    if value is None:
        return None
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        and value[0] >= 0
        and (value[1] == -1 or value[1] > value[0])
    )
    if not ok:
        raise InvalidInputError(
            f"{where}: `frames` must be [start, stop] with 0 <= start < stop (stop -1: to the end), got {value!r}"
        )
    assert isinstance(value, list)  # checked above; narrows the type
    return int(value[0]), None if value[1] == -1 else int(value[1])

"""Output sets: the files one command writes for one input, written as a whole.

Each file kinretarget writes is atomic (:mod:`kinretarget.atomic`), but a command writes several (the
trajectory as npz and csv, its report, its plots), and a run killed between two of them would leave this
run's trajectory beside the previous run's report. An :class:`OutputSet` stages every file in a private
folder beside the targets, moves them into place only when all were written, and writes a manifest last:
``<stem>_manifest.json`` with the SHA-256 of every file of the set. :func:`verify_output_set` tells a
complete set from a mixture. A run that fails leaves the previous set as it was; staging folders and
temporary files that killed runs left behind are removed by the next run (when older than
:data:`STALE_AFTER`, so that a run in progress is never disturbed).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from types import TracebackType

from kinretarget.atomic import STALE_AFTER, atomic_write_text
from kinretarget.errors import FileWriteError, InvalidInputError

__all__ = ["STALE_AFTER", "OutputSet", "verify_output_set"]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class OutputSet:
    """Stage the files of one output set and put them in place together (see the module docstring).

    Use it as a context manager: ``with OutputSet(folder, stem) as out: write(out.path("_report.json"))``.

    Args:
        folder: the output folder (created if missing).
        stem: the files' common name start, e.g. ``13_26_hoap``.
    """

    def __init__(self, folder: str | Path, stem: str) -> None:
        if not stem or "/" in stem or stem.startswith("."):
            raise InvalidInputError(f"an output set's stem must be a plain file name start, got {stem!r}")
        self.folder = Path(folder)
        self.stem = stem
        self._staging: Path | None = None
        self._names: list[str] = []

    def __enter__(self) -> OutputSet:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._clean_stale()
            self._staging = Path(tempfile.mkdtemp(dir=self.folder, prefix=f".{self.stem}.run-"))
        except OSError as exc:
            raise FileWriteError(f"cannot write into {self.folder}: {exc}") from exc
        return self

    def path(self, suffix: str) -> Path:
        """Where to write the set's file ``<stem><suffix>`` now (in the staging folder)."""
        if self._staging is None:
            raise InvalidInputError("OutputSet.path is for use inside its with-block")
        name = self.stem + suffix
        if "/" in name or name in self._names:
            raise InvalidInputError(f"output file {name!r} is not a new plain file name of this set")
        self._names.append(name)
        return self._staging / name

    def final(self, suffix: str) -> Path:
        """Where the set's file ``<stem><suffix>`` lies once the set is in place."""
        return self.folder / (self.stem + suffix)

    @property
    def manifest(self) -> Path:
        """The set's manifest file (written last)."""
        return self.folder / f"{self.stem}_manifest.json"

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        staging, self._staging = self._staging, None
        assert staging is not None  # set by __enter__
        try:
            if kind is not None:
                return  # the previous set stays as it was
            written = [n for n in self._names if (staging / n).is_file()]
            digests = {n: _sha256(staging / n) for n in written}
            with contextlib.suppress(FileNotFoundError):
                self.manifest.unlink()  # from here until the new manifest, no manifest vouches for a mixture
            for name in written:
                os.replace(staging / name, self.folder / name)
            atomic_write_text(self.manifest, json.dumps({"stem": self.stem, "files": digests}, indent=2) + "\n")
        except OSError as exc:
            raise FileWriteError(f"cannot put the output set {self.stem!r} in place in {self.folder}: {exc}") from exc
        finally:
            shutil.rmtree(staging, ignore_errors=True)

    def _clean_stale(self) -> None:
        """Remove what killed runs of this stem left: staging folders and atomic writes' temporary files."""
        now = time.time()
        for p in [*self.folder.glob(f".{self.stem}.run-*"), *self.folder.glob(f".{self.stem}*.tmp")]:
            with contextlib.suppress(OSError):
                if now - p.lstat().st_mtime > STALE_AFTER:
                    if p.is_dir() and not p.is_symlink():
                        shutil.rmtree(p, ignore_errors=True)
                    else:
                        p.unlink()


def verify_output_set(folder: str | Path, stem: str) -> list[str]:
    """What is wrong with the output set ``stem`` in ``folder``: an empty list for a complete set.

    Returns:
        One line per problem: no manifest (the set was never completed, or a run is putting it in place), a
        file of the manifest missing, or a file whose content is not the one the manifest lists (a mixture
        of two runs).
    """
    root = Path(folder)
    manifest = root / f"{stem}_manifest.json"
    try:
        files = json.loads(manifest.read_text(encoding="utf-8"))["files"]
    except FileNotFoundError:
        return [f"{manifest.name} is missing: the set was not completed"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return [f"{manifest.name} is unreadable: {exc}"]
    problems = []
    for name, digest in files.items():
        p = root / name
        if not p.is_file():
            problems.append(f"{name} is missing")
        elif _sha256(p) != digest:
            problems.append(f"{name} is not the file of this set (another run wrote it)")
    return problems

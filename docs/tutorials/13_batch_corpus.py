"""Retarget a whole corpus with one call, on a local Dask cluster (docs/batch.md).

A tiny corpus: two 1-second pieces of the bundled CMU clip (a BVH and an npz) and a truncated BVH. The
batch retargets each onto hoap on 2 worker processes with the same pipeline as ``kinretarget retarget``,
fails the broken file alone, writes the corpus summary, and on a second run skips every clip whose outputs
are complete and whose inputs are unchanged. The same from the shell::

    kinretarget retarget-batch CORPUS_DIR --robot hoap --out OUT_DIR --workers 2

Run it with an output folder (needs the batch extra: ``pip install 'kinretarget[batch]'``):

    python docs/tutorials/13_batch_corpus.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from kinretarget.batch import BatchSettings, JobOptions, retarget_corpus
from kinretarget.io import bundled_clip, read_demonstration


def make_corpus(folder: Path) -> Path:
    """Two pieces of the bundled clip and a truncated BVH in ``folder/corpus``."""
    corpus = folder / "corpus"
    corpus.mkdir(parents=True, exist_ok=True)
    lines = bundled_clip().read_text().splitlines()
    motion = lines.index("MOTION")
    # a BVH piece: the header, a new frame count, the frame time, then 120 frames (1 s at 120 fps)
    piece = [*lines[: motion + 1], "Frames: 120", lines[motion + 2], *lines[motion + 3 + 200 : motion + 3 + 320]]
    (corpus / "wave.bvh").write_text("\n".join(piece) + "\n")
    read_demonstration(bundled_clip()).slice(1500, 1620).save(corpus / "turn.npz")
    (corpus / "truncated.bvh").write_text("\n".join(lines[: motion - 30]))  # cut inside the hierarchy
    return corpus


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="kinretarget-"))
    corpus = make_corpus(out)
    # plots off: they take most of a short clip's time; the trajectories and reports are written as usual
    settings = BatchSettings(robots=("hoap",), options=JobOptions(plots=False), workers=2)

    print("1. first run: 3 clips onto hoap on 2 worker processes")
    summary = retarget_corpus(corpus, out / "batch", settings)
    first = (out / "summary_first_run.md").resolve()
    first.write_text((out / "batch" / "summary.md").read_text())
    t = summary.totals()
    print(f"   done {t['done']}, failed {t['failed']}, {t['frames']} frames, invalid frames {t['invalid_frames']}")
    for outcome in summary.outcomes:
        print(f"   {outcome.key}: {outcome.status} {outcome.reason}")
    assert (t["done"], t["failed"], t["invalid_frames"]) == (2, 1, 0)

    # a failed clip is tried again by the next run; this one cannot be repaired, so it leaves the corpus
    (corpus / "truncated.bvh").unlink()
    print("2. second run: the finished clips are skipped (outputs complete, inputs unchanged), no cluster started")
    again = retarget_corpus(corpus, out / "batch", settings, report=None)
    print(f"   skipped {again.count('skipped')}, done {again.count('done')}, failed {again.count('failed')}")
    assert again.count("skipped") == 2 and again.count("done") == 0 and again.jobs == 2
    print(f"3. summary of the first run, as written then: {first}")
    print(first.read_text().split("## Jobs")[0].strip())


if __name__ == "__main__":  # the workers are new processes that import this file: the batch runs once
    main()

"""Batch retargeting of a motion-capture corpus (``kinretarget retarget-batch``, docs/batch.md).

- :mod:`~kinretarget.batch.corpus`: the clips of a folder or a manifest (TOML) with per-clip options;
- :mod:`~kinretarget.batch.jobs`: a job per clip and robot, its input hash, its outcome, the resume rule;
- :mod:`~kinretarget.batch.pipeline`: the per-clip pipeline ``kinretarget retarget`` runs too;
- :mod:`~kinretarget.batch.worker`: one job where it lands, with the robots' retargeters kept;
- :mod:`~kinretarget.batch.engine` / :mod:`~kinretarget.batch.dask_engine`: Dask distributed, an optional
  extra (``pip install 'kinretarget[batch]'``), imported only when a batch runs;
- :mod:`~kinretarget.batch.summary`: the corpus summary and the progress line;
- :mod:`~kinretarget.batch.run`: :func:`retarget_corpus`, the library call.

Importing this package loads neither Dask nor the heavy libraries.
"""

from __future__ import annotations

from kinretarget.batch.corpus import CORPUS_SUFFIXES, Clip, discover
from kinretarget.batch.engine import EngineMissingError
from kinretarget.batch.jobs import Job, JobOptions, Outcome, job_hash
from kinretarget.batch.run import BatchSettings, make_jobs, retarget_corpus
from kinretarget.batch.summary import CorpusSummary

__all__ = [
    "CORPUS_SUFFIXES",
    "BatchSettings",
    "Clip",
    "CorpusSummary",
    "EngineMissingError",
    "Job",
    "JobOptions",
    "Outcome",
    "discover",
    "job_hash",
    "make_jobs",
    "retarget_corpus",
]

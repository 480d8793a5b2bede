"""The batch's engine, loaded when a batch runs: Dask distributed is an optional extra, never needed to
import kinretarget."""

from __future__ import annotations

from types import ModuleType

from kinretarget.errors import KinRetargetError

__all__ = ["EngineMissingError", "dask_engine"]


class EngineMissingError(KinRetargetError, ImportError):
    """The batch's engine (Dask distributed) is not installed."""


def dask_engine() -> ModuleType:
    """:mod:`kinretarget.batch.dask_engine`, with Dask imported.

    Raises:
        EngineMissingError: Dask distributed is not installed (the message says how to install it).
    """
    try:
        from kinretarget.batch import dask_engine
    except ImportError as exc:
        if exc.name not in ("dask", "distributed") and not str(exc.name or "").startswith(("dask.", "distributed.")):
            raise
        raise EngineMissingError(
            "batch retargeting runs on Dask distributed, which is not installed: "
            "pip install 'kinretarget[batch]' (or pip install distributed)"
        ) from exc
    return dask_engine

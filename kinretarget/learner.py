"""The interface every behaviour learner of kinretarget implements, and what it answers.

A *behaviour learner* turns demonstrations into behaviours it knows by name and, while a new performance
unfolds, says how confident it is that the performance is each of them, and whether it is one of them at
all (*novel*). The 003 recognizer (:class:`kinretarget.recognition.Recognizer`: online DTW against a
repertoire) is the first; the sequence learners of seed 000, the parametric actions of 001 and the paired
models of 002 implement the same protocol, so that one benchmark (issue 15's harness) and one command can
drive any of them.

A performance is a sequence of frames. What a frame holds is the learner's input kind
(:data:`INPUT_KINDS`): the imitator's grid cells or wrist paths, ``(A, 3)`` [m] per frame for ``A``
arms (what :class:`kinretarget.recognition.FrontEnd` produces from a retargeted demonstration), or the
robot's joint values ``(n,)`` [rad] per frame (a :class:`~kinretarget.trajectory.JointTrajectory`'s
``positions``), for the learners that work in joint space, or an object's position ``(3,)`` [m] per frame
(the parametric actions of 001 recognise an action by what it does to an object:
:class:`kinretarget.actions.ActionBehaviours`).

The protocol, for a learner ``L``:

- ``L.fit(performances, names, performers=None)`` learns from demonstrations: labelled (one name per
  performance; a name given more than once is one behaviour with several exemplars where the learner
  keeps exemplars, else the learner's own rule) or unlabelled (``names=None``: the learner decides what
  is new, as 003 §5.4 does, and names what it learns ``behaviour-<k>``); ``performers`` says who
  performed each (a person or a style), which a learner may use (the 003 recognizer calibrates its
  novelty rule across performers) or ignore;
- ``L.reset()``, then ``L.update(frame)`` frame by frame: the confidences ``(B,)`` in ``[0, 1]`` of the
  ``B`` behaviours ``L.names`` after that frame;
- ``L.result(complete=...)``: the :class:`Verdict` on what was seen since the reset (``complete``: the
  performance has ended, so its end must match a behaviour's end too);
- ``L.recognize(performance)``: the verdict on a whole performance, the online state untouched;
- ``L.learn(name)``: what was seen since the reset becomes behaviour ``name`` (it must be novel unless
  ``force=True``).

Bad input raises a :class:`~kinretarget.errors.KinRetargetError` subclass naming what was wrong.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, Protocol, get_args, runtime_checkable

import numpy as np

from kinretarget.errors import UnknownNameError

__all__ = [
    "INPUT_KINDS",
    "BehaviourLearner",
    "InputKind",
    "Verdict",
    "confidence_of",
    "ranked_confidences",
    "unlabelled_name",
]

#: What a frame of a performance holds: grid cells or wrist paths ``(A, 3)`` [m], joint values ``(n,)`` [rad],
#: or an object's position ``(3,)`` [m].
InputKind = Literal["cells", "paths", "joints", "objects"]
INPUT_KINDS: tuple[InputKind, ...] = get_args(InputKind)


def unlabelled_name(k: int) -> str:
    """The name a learner gives the ``k``-th behaviour it learns from unlabelled demonstrations."""
    return f"behaviour-{k}"


def confidence_of(names: Sequence[str], confidences: np.ndarray, name: str) -> float:
    """The confidence of behaviour ``name`` in a verdict's ``names`` / ``confidences``.

    Raises:
        UnknownNameError: no such behaviour (the message lists the names).
    """
    if name not in names:
        raise UnknownNameError("behaviour", name, names)
    return float(confidences[list(names).index(name)])


def ranked_confidences(names: Sequence[str], confidences: np.ndarray) -> str:
    """``"a=0.91, b=0.40, ..."``: the behaviours by decreasing confidence (ties in name order)."""
    order = np.argsort(-np.asarray(confidences), kind="stable")
    return ", ".join(f"{names[i]}={confidences[i]:.2f}" for i in order)


@runtime_checkable
class Verdict(Protocol):
    """A learner's answer on one performance (:class:`kinretarget.recognition.Recognition` is one)."""

    # read-only members, so that a frozen dataclass (as :class:`~kinretarget.recognition.Recognition`) is one
    @property
    def names(self) -> tuple[str, ...]:
        """The behaviours the learner knows, in the order of :attr:`confidences`."""
        ...

    @property
    def confidences(self) -> np.ndarray:
        """``(B,)`` in ``[0, 1]``: how confident the learner is that the performance is each behaviour."""
        ...

    @property
    def best(self) -> str | None:
        """The most confident behaviour (``None`` when the learner knows none)."""
        ...

    @property
    def novel(self) -> bool:
        """Whether the performance is none of the behaviours."""
        ...

    @property
    def complete(self) -> bool:
        """Whether the performance had ended (its end was matched too)."""
        ...

    @property
    def recognised(self) -> str | None:
        """The behaviour recognised, or ``None`` when the performance is novel."""
        ...


@runtime_checkable
class BehaviourLearner(Protocol):
    """What every behaviour learner does (the module docstring gives the protocol)."""

    @property
    def names(self) -> tuple[str, ...]:
        """The behaviours learnt so far."""
        ...

    @property
    def input_kind(self) -> InputKind:
        """What a frame holds (:data:`INPUT_KINDS`)."""
        ...

    def fit(
        self,
        performances: Sequence[Any],
        names: Sequence[str] | None = None,
        *,
        performers: Sequence[str] | None = None,
    ) -> tuple[str, ...]:
        """Learn from demonstrations, labelled by ``names`` or not, performed by ``performers`` (or unknown);
        returns the names learnt, in order."""
        ...

    def reset(self) -> None:
        """Start a new performance."""
        ...

    def update(self, frame: Any) -> np.ndarray:
        """Take one frame of the performance; returns the confidences ``(B,)`` after it."""
        ...

    def result(self, *, complete: bool = True) -> Verdict:
        """The verdict on what was seen since :meth:`reset`."""
        ...

    def recognize(self, performance: Any) -> Verdict:
        """The verdict on a whole performance; the online state is untouched."""
        ...

    def learn(self, name: str, source: str = "learnt online", *, force: bool = False) -> object:
        """Make what was seen since :meth:`reset` the behaviour ``name``."""
        ...

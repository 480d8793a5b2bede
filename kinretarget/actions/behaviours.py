"""The parametric-action learner behind the common learner interface (:mod:`kinretarget.learner`).

:class:`ActionBehaviours` is a :class:`~kinretarget.learner.BehaviourLearner` of object motion (input kind
``"objects"``: a frame is the object's position ``(3,)`` [m], frames evenly spaced at ``rate``): a
performance is an :class:`~kinretarget.actions.demo.ObjectDemo` (or ``(T, 3)`` positions at ``rate``),
and a behaviour is one of the classes that :class:`~kinretarget.actions.learner.ActionLearner` finds.

Where 001 and the protocol differ, and what was chosen:

- **Names.** 001 does not name its classes: unlabelled, class ``k`` is ``behaviour-k``
  (:func:`~kinretarget.learner.unlabelled_name`); labelled, a class takes the name given most often to its
  demonstrations (ties: the first given), and names stay with their class while it lives.
- **Confidences** are the shares of the performance's state path each class owns (the states' vote of
  :meth:`~kinretarget.actions.learner.ActionLearner.classify`; a state two classes share counts for both).
- **Novelty.** The Viterbi path goes through the nearest states whatever the motion (a push to the right
  on a model of left pushes is decoded as a left push), so a performance is *novel* when fewer than
  :data:`EXPLAINED_SHARE` of its frames lie inside their states' ellipsoids
  (:attr:`~kinretarget.actions.learner.Classification.explained`), or when no class owns its states.
- **Learning online** (:meth:`ActionBehaviours.learn`) presents what was seen since the reset: 001 learns
  every demonstration, so a known action joins its class; that is refused unless ``force=True``, as the
  protocol asks, so that a name is not given to a class that has one.
- The parameter of a performance (the distance the object moved [m]) is on the verdict too.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from kinretarget.actions.demo import ObjectDemo
from kinretarget.actions.learner import ActionLearner, Classification
from kinretarget.actions.params import ActionParams
from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError
from kinretarget.learner import InputKind, unlabelled_name

__all__ = ["EXPLAINED_SHARE", "ActionBehaviours", "ActionVerdict"]

#: a performance most of whose frames its states do not explain is novel
EXPLAINED_SHARE = 0.5


@dataclass(frozen=True)
class ActionVerdict:
    """The verdict on one object motion (a :class:`~kinretarget.learner.Verdict`).

    Attributes:
        names: the classes' names, in label order.
        confidences: ``(B,)`` the share of the state path each class owns.
        best: the most confident class (``None``: no class yet).
        novel: no class owns any of its states.
        complete: whether the performance had ended.
        parameter: the distance the object moved [m] (NaN: it had not moved yet).
    """

    names: tuple[str, ...]
    confidences: np.ndarray
    best: str | None
    novel: bool
    complete: bool
    parameter: float

    @property
    def recognised(self) -> str | None:
        """The class recognised, or ``None`` when the motion is novel."""
        return None if self.novel else self.best


class ActionBehaviours:
    """Parametric actions (001) as a :class:`~kinretarget.learner.BehaviourLearner` of object motion.

    Args:
        rate: frames per second of the frames given to :meth:`update` and of ``(T, 3)`` performances [Hz].
        params: the action learner's parameters (default :class:`~kinretarget.actions.params.ActionParams`).
    """

    def __init__(self, rate: float, params: ActionParams | None = None) -> None:
        self.rate = positive("ActionBehaviours: rate", rate, "Hz")
        self.learner = ActionLearner(params)
        self._given: list[str | None] = []  # the name given with each demonstration (None: unlabelled)
        self._names: dict[int, str] = {}  # class label -> name, kept while the class lives
        self.reset()

    @property
    def input_kind(self) -> InputKind:
        """``"objects"``: a frame is the object's position ``(3,)`` [m]."""
        return "objects"

    @property
    def names(self) -> tuple[str, ...]:
        """The classes' names, in label order."""
        return tuple(self._names[k] for k in self.learner.classes)

    def _demo(self, performance: Any) -> ObjectDemo:
        if isinstance(performance, ObjectDemo):
            return performance
        return ObjectDemo.at_rate(np.asarray(performance, dtype=float), self.rate)

    def fit(
        self,
        performances: Sequence[Any],
        names: Sequence[str] | None = None,
        *,
        performers: Sequence[str] | None = None,
    ) -> tuple[str, ...]:
        """Present every performance in turn (``performers`` is not used: a push is a push whoever makes it);
        returns the names of the classes there are after it."""
        if names is not None and len(names) != len(performances):
            raise InvalidInputError(f"fit: {len(performances)} performances but {len(names)} names")
        demos = [self._demo(p) for p in performances]  # all checked before anything is learnt
        for k, demo in enumerate(demos):
            self._present(demo, None if names is None else str(names[k]))
        return self.names

    def _present(self, demo: ObjectDemo, name: str | None) -> Classification:
        verdict = self.learner.present(demo)
        self._given.append(name)
        self._rename()
        return verdict

    def _rename(self) -> None:
        """Each class keeps its name; a new class takes its members' most given name, or ``behaviour-k``."""
        live = set(self.learner.classes)
        self._names = {k: n for k, n in self._names.items() if k in live}
        for label in self.learner.classes:
            if label in self._names:
                continue
            given = [n for i in self.learner.members(label) if (n := self._given[i]) is not None]
            taken = set(self._names.values())
            ranked = [n for n, _ in Counter(given).most_common() if n not in taken]
            self._names[label] = ranked[0] if ranked else unlabelled_name(label)

    # -- online ----------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start a new performance."""
        self._frames: list[np.ndarray] = []
        self.learner.reset()
        self._last: Classification | None = None

    def update(self, frame: Any) -> np.ndarray:
        """Take the object's position ``(3,)`` [m] at the next frame; the confidences ``(B,)`` after it."""
        t = len(self._frames) / self.rate
        self._last = self.learner.update(frame, t)
        self._frames.append(np.asarray(frame, dtype=float).reshape(3))
        return self._verdict(self._last, complete=False).confidences

    def _verdict(self, c: Classification | None, *, complete: bool) -> ActionVerdict:
        names = self.names
        shares = np.zeros(len(names))
        if c is not None and names:
            votes = Counter(k for s in c.states for k in self.learner.state_classes(s))
            labels = self.learner.classes
            shares = np.array([votes.get(k, 0) for k in labels], dtype=float) / len(c.states)
        best = names[int(np.argmax(shares))] if names and shares.max() > 0 else None
        novel = best is None or c is None or c.explained < EXPLAINED_SHARE
        return ActionVerdict(names, shares, best, novel, complete, math.nan if c is None else c.parameter)

    def result(self, *, complete: bool = True) -> ActionVerdict:
        """The verdict on what was seen since :meth:`reset`."""
        return self._verdict(self._last, complete=complete)

    def recognize(self, performance: Any) -> ActionVerdict:
        """The verdict on a whole performance (an :class:`ObjectDemo` or ``(T, 3)`` positions at ``rate``)."""
        try:
            c: Classification | None = self.learner.classify(self._demo(performance))
        except InvalidInputError:
            if not self.learner.segments:
                raise
            c = None  # the object did not move: nothing to classify
        return self._verdict(c, complete=True)

    def learn(self, name: str, source: str = "learnt online", *, force: bool = False) -> Classification:
        """Present what was seen since :meth:`reset` and name its class ``name``.

        Raises:
            InvalidInputError: nothing seen that moved, a known action (its class has a name) without
                ``force``, or a name another class has.
        """
        if not self._frames:
            raise InvalidInputError("learn: nothing seen since reset (update with the object's positions first)")
        if not force and not self.result().novel and self._last is not None and self._last.label is not None:
            known = self._names.get(self._last.label, "?")
            raise InvalidInputError(f"learn: the motion is the known action {known!r}; pass force=True to add it")
        if name in self.names and not force:
            raise InvalidInputError(f"learn: another action is called {name!r}; known: {', '.join(self.names)}")
        # a new class takes the name; a known one (force) keeps its own
        return self._present(ObjectDemo.at_rate(np.array(self._frames), self.rate), name)

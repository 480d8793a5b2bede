"""The three layers together (000 Fig. 1): a :class:`~kinretarget.learner.BehaviourLearner` of movement sequences.

A demonstration (frames ``(T, n)`` [rad]) flows up: each base primitive cuts its joints' movement into
linear velocity models (:mod:`~kinretarget.sequences.segments`); each segment in which the joints move
activates a specializer of the primitive's pool (:mod:`~kinretarget.sequences.specializers`); the
activated specializers, ordered by the frame their segment ended (then by primitive), are the symbols
the sequence learners score (:mod:`~kinretarget.sequences.competition`). While learning, the
specializers learn online, segment by segment, and the HMM that best explains the whole demonstration
(or the one of its label) learns it at the end (000 §4.3). While recognising, nothing learns; a frame at
a time (:meth:`MovementSequences.update`) the confidences follow each closed segment. Confidences and
novelty: :mod:`~kinretarget.sequences.verdict`.

A behaviour is an HMM that has learnt: unlabelled demonstrations (``fit(performances)``) name the
behaviours ``behaviour-<k>`` in the order their HMMs first win, labelled ones give each name its own HMM.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.learner import InputKind, unlabelled_name
from kinretarget.sequences.competition import SequenceLearners
from kinretarget.sequences.inputs import FrameLayout
from kinretarget.sequences.memory import PlaybackMemory
from kinretarget.sequences.model_file import HierarchyParts, read_hierarchy, write_hierarchy
from kinretarget.sequences.ordering import Event, OnlineOrder, grouped
from kinretarget.sequences.params import HierarchyParams
from kinretarget.sequences.primitives import frame_joints, make_primitive, shoulder_primitives
from kinretarget.sequences.segments import GramTable, OnlineSegmenter, Segment, segment_movement
from kinretarget.sequences.specializers import SpecializerPool
from kinretarget.sequences.verdict import Presentation, SequenceVerdict, posterior, verdict_of

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = ["MovementSequences"]

Events = list[Event]  # (primitive, segment) of the moving segments, in symbol order
_log = logging.getLogger(__name__)


def _delays(events: Events) -> np.ndarray:
    """``(L,)`` each event's delay [s]: from the end of the one before (the first: frame 0) to its end. Events
    ordered within the simultaneity window may end before the one before them: 0 then (made together)."""
    stops = np.array([segment.stop for _, segment in events], dtype=float)
    dt = events[0][1].frame_time if events else 0.0
    out: np.ndarray = np.maximum(0.0, np.diff(stops, prepend=0.0)) * dt
    return out


class MovementSequences:
    """Base primitives, specializer pools and sequence learners over the frames of one robot.

    Build one with :meth:`for_robot` (or :meth:`load`); the constructor takes the parts.

    Args:
        parts: the layout, parameters, primitives, pools, learners, behaviours and random generator.
    """

    def __init__(self, parts: HierarchyParts) -> None:
        self.layout = parts.layout
        self.params = parts.params
        self.primitives = parts.primitives
        self.pools = parts.pools
        self.learners = parts.learners
        self.rng = parts.rng
        sizes = [pool.size for pool in self.pools]
        self._offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)
        self.n_symbols = int(sum(sizes)) + 1
        if self.learners.n_symbols != self.n_symbols:
            raise InvalidInputError(f"the learners have {self.learners.n_symbols} symbols, the pools {self.n_symbols}")
        #: the demonstrations' first frames and the delays between their movements, for playback
        self.memory = parts.memory or PlaybackMemory(self.learners.n_learners, self.layout.n_joints, self.n_symbols)
        self._learner_of = {name: h for name, h, _ in parts.behaviours}
        self.sources = {name: source for name, _, source in parts.behaviours}
        self._table = GramTable(1.0 / self.layout.rate)
        self._window = round(self.params.simultaneity * self.layout.rate)  # [frames]
        self._segmenters = [OnlineSegmenter(p.n_joints, self._table, self.params.primitive) for p in self.primitives]
        self.reset()

    @classmethod
    def for_robot(
        cls,
        robot: Robot,
        *,
        rng: np.random.Generator,
        rate: float = 100.0,
        params: HierarchyParams | None = None,
        primitives: Mapping[str, Sequence[str]] | None = None,
    ) -> MovementSequences:
        """A hierarchy that has learnt nothing, for frames of ``robot``'s 1-dof joints (a joint trajectory's).

        Args:
            robot: the robot.
            rng: the random generator (specializer assignment, HMM priors); seed it to repeat a run.
            rate: frames per second [Hz].
            params: the layers' parameters (default :class:`HierarchyParams`).
            primitives: primitive name -> the joints it owns; default one per arm, its 3 shoulder joints.

        Raises:
            UnknownNameError: a primitive joint the robot lacks (the message lists its 1-dof joints).
            InvalidInputError: a bad rate, generator or primitive.
        """
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError(f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), got {rng!r}")
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 1.0 <= float(rate) <= 10_000.0:
            raise InvalidInputError(f"rate must be a frame rate in [1, 10000] Hz, got {rate!r}")
        params = params if params is not None else HierarchyParams()
        if not isinstance(params, HierarchyParams):
            raise InvalidInputError(f"params must be a HierarchyParams, got {params!r}")
        joints = frame_joints(robot)
        if primitives is None:
            prims = shoulder_primitives(robot, joints)
        else:
            prims = tuple(make_primitive(name, js, joints, robot.name) for name, js in primitives.items())
        if not prims:
            raise InvalidInputError("a hierarchy needs at least one base primitive")
        pools = tuple(SpecializerPool(3 * p.n_joints, params.specializer) for p in prims)
        learners = SequenceLearners(sum(pool.size for pool in pools) + 1, params.learner, rng)
        layout = FrameLayout(robot.name, joints, float(rate), params.primitive.min_frames)
        return cls(HierarchyParts(layout, params, prims, pools, learners, (), rng, None))

    # -- the protocol's names -------------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """The behaviours learnt, in the order learnt."""
        return tuple(self._learner_of)

    @property
    def input_kind(self) -> InputKind:
        """A frame holds the robot's joint values ``(n,)`` [rad]."""
        return "joints"

    @property
    def symbol_offsets(self) -> np.ndarray:
        """``(P,)`` the first symbol of each primitive's pool (its specializer ``i`` is symbol ``offset + i``)."""
        return self._offsets.copy()

    @property
    def unknown_symbol(self) -> int:
        """The symbol of a movement no specializer represents (``M - 1``)."""
        return self.n_symbols - 1

    def learner_of(self, name: str) -> int:
        """The HMM of behaviour ``name``.

        Raises:
            UnknownNameError: no such behaviour.
        """
        if name not in self._learner_of:
            raise UnknownNameError("behaviour", name, self.names)
        return self._learner_of[name]

    # -- layer 1 and 2: segments and symbols --------------------------------------------------------------
    def segments(self, performance: Any) -> tuple[tuple[Segment, ...], ...]:
        """Each primitive's segments of a whole performance (frames ``(T, n)`` [rad] or a joint trajectory)."""
        X = self.layout.performance(performance)
        return tuple(segment_movement(p.configurations(X), self._table, self.params.primitive) for p in self.primitives)

    def _events(self, X: np.ndarray) -> Events:
        per = [segment_movement(p.configurations(X), self._table, self.params.primitive) for p in self.primitives]
        return grouped([(k, s) for k, segs in enumerate(per) for s in segs if s.moving], self._window)

    def _symbol(self, k: int, segment: Segment) -> int:
        i = self.pools[k].classify(segment.parameters)
        return self.unknown_symbol if i < 0 else int(self._offsets[k]) + i

    def _learn_symbols(self, events: Events) -> tuple[np.ndarray, int, int]:
        """The specializers learn the segments in order; their symbols, the assigned and the overflows."""
        symbols = np.empty(len(events), dtype=np.intp)
        assigned = overflows = 0
        for j, (k, segment) in enumerate(events):
            act = self.pools[k].present(segment.parameters, self.rng, segment.duration)
            assigned += act.event == "assigned"
            overflows += act.event == "overflow"
            symbols[j] = int(self._offsets[k]) + act.index
        return symbols, assigned, overflows

    # -- layer 3: learning ----------------------------------------------------------------------------------
    def _free_learners(self) -> list[int]:
        taken = set(self._learner_of.values())
        return [h for h in range(self.learners.n_learners) if h not in taken]

    def _present(self, events: Events, name: str | None, source: str, first: np.ndarray) -> Presentation:
        if name is not None and name not in self._learner_of and not self._free_learners():
            raise InvalidInputError(
                f"all {self.learners.n_learners} sequence learners have learnt a behaviour: none is free for {name!r}; "
                "make the hierarchy with more (LearnerParams.n_learners)"
            )
        symbols, assigned, overflows = self._learn_symbols(events)
        ll = self.learners.log_likelihoods(symbols)
        if name is None:
            h = int(np.argmax(ll))
        elif name in self._learner_of:
            h = self._learner_of[name]
        else:
            free = self._free_learners()
            h = free[int(np.argmax(ll[free]))]
        known = {v: n for n, v in self._learner_of.items()}
        new = h not in known
        if new:
            behaviour = name if name is not None else self._next_name()
            self._learner_of[behaviour] = h
            self.sources[behaviour] = source
        else:
            behaviour = known[h]
        self.learners.update(h, symbols)
        self.memory.record(h, first, symbols, _delays(events))
        return Presentation(h, behaviour, new, tuple(int(s) for s in symbols), ll, assigned, overflows)

    def _next_name(self) -> str:
        k = len(self._learner_of)
        while unlabelled_name(k) in self._learner_of:
            k += 1
        return unlabelled_name(k)

    def _moving_events(self, X: np.ndarray, what: str) -> Events:
        events = self._events(X)
        if not events:
            raise InvalidInputError(
                f"{what}: no primitive moved its joints by min_travel ({self.params.primitive.min_travel:g} rad) in "
                "any segment: there is no movement to learn"
            )
        return events

    def _fit_events(self, frames: list[np.ndarray], labels: list[str | None]) -> list[Events]:
        """Each performance's events; a labelled one in which nothing moved is passed over (with a warning)
        when another of its behaviour moved, so that a gesture made mostly with the body still fits."""
        events = [self._events(X) for X in frames]
        moved = {label for ev, label in zip(events, labels, strict=True) if ev}
        for k, (ev, label) in enumerate(zip(events, labels, strict=True)):
            if not ev and (label is None or label not in moved):
                self._moving_events(frames[k], f"performance {k}" + (f" ({label!r})" if label else ""))
            if not ev:
                _log.warning("performance %d (%r): nothing moved by min_travel: passed over", k, label)
        return events

    def present(self, performance: Any, name: str | None = None, source: str = "presented") -> Presentation:
        """Learn one demonstration (000 §4.3): the specializers learn online, then the winning HMM (or ``name``'s).

        Resets the online state.

        Raises:
            InvalidInputError: a bad performance, one in which nothing moved, or a new name with no free HMM.
        """
        X = self.layout.performance(performance)
        events = self._moving_events(X, "the performance")
        out = self._present(events, self._checked_name(name) if name is not None else None, source, X[0])
        self.reset()
        return out

    @staticmethod
    def _checked_name(name: object) -> str:
        if not isinstance(name, str) or not name.strip():
            raise InvalidInputError(f"a behaviour needs a non-empty name, got {name!r}")
        return name

    def fit(
        self,
        performances: Sequence[Any],
        names: Sequence[str] | None = None,
        *,
        performers: Sequence[str] | None = None,
    ) -> tuple[str, ...]:
        """Learn demonstrations in order (the :class:`~kinretarget.learner.BehaviourLearner` protocol); resets.

        Unlabelled (``names=None``): winner-takes-all; returns the behaviours that were new, in order.
        Labelled: each name's demonstrations are learnt by its own HMM; returns ``names``. Every
        performance is checked before anything is learnt; a labelled one in which no primitive moved is
        passed over (logged) when another demonstration of its behaviour moved. ``performers`` is accepted
        for the protocol and not used (the hierarchy has no per-performer calibration).

        Raises:
            InvalidInputError: names of another length or empty, more new names than free HMMs, a bad
                performance, an unlabelled one in which nothing moved, or a behaviour none of whose
                demonstrations moved.
        """
        frames = [self.layout.performance(x, f"performance {k}") for k, x in enumerate(performances)]
        labels: list[str | None] = [None] * len(frames)
        if names is not None:
            labels = [self._checked_name(n) for n in names]
            if len(labels) != len(frames):
                raise InvalidInputError(f"{len(labels)} names for {len(frames)} performances: give one name each")
            new = {n for n in labels if n not in self._learner_of}
            if len(new) > len(self._free_learners()):
                raise InvalidInputError(
                    f"{len(new)} new behaviours but {len(self._free_learners())} free sequence learners; make the "
                    "hierarchy with more (LearnerParams.n_learners)"
                )
        events = self._fit_events(frames, labels)
        learnt = []
        for X, ev, label in zip(frames, events, labels, strict=True):
            if not ev:
                continue  # a still demonstration of a behaviour that has moving ones (_fit_events warned)
            shown = self._present(ev, label, "fit" if names is not None else "fit (unlabelled)", X[0])
            if names is None and shown.new:
                learnt.append(shown.name)
        self.reset()
        return tuple(str(n) for n in labels) if names is not None else tuple(learnt)

    # -- recognition ----------------------------------------------------------------------------------------
    def _named(self) -> np.ndarray:
        return np.array(list(self._learner_of.values()), dtype=np.intp)

    def reset(self) -> None:
        """Start a new performance (the HMMs' parameters are taken as they are now)."""
        for s in self._segmenters:
            s.reset()
        self._order = OnlineOrder(self._window)
        self._forward = self.learners.online()
        self._observed: list[np.ndarray] = []
        self._symbols: list[int] = []

    def update(self, frame: Any) -> np.ndarray:
        """Take one frame ``(n,)`` [rad]; returns the confidences ``(B,)`` after it (names order).

        Raises:
            InvalidInputError: a frame of the wrong shape or with NaN / infinite values.
        """
        x = self.layout.frame(frame, len(self._observed))
        self._observed.append(x)
        for k, (prim, seg) in enumerate(zip(self.primitives, self._segmenters, strict=True)):
            closed = seg.push(prim.configurations(x))
            if closed is not None and closed.moving:
                self._order.push((k, closed))
        for k, segment in self._order.ready(len(self._observed) - 1):
            self._symbols.append(self._symbol(k, segment))
            self._forward.step(self._symbols[-1])
        return posterior(self._forward.log_likelihood[self._named()])

    @property
    def t(self) -> int:
        """Frames observed since :meth:`reset`."""
        return len(self._observed)

    def result(self, *, complete: bool = True) -> SequenceVerdict:
        """The verdict on what was observed since :meth:`reset` (``complete``: its open segments count too).

        Raises:
            InvalidInputError: nothing observed yet.
        """
        if not self._observed:
            raise InvalidInputError("no frame observed since reset(): call update(frame) first")
        forward, symbols = self._forward, list(self._symbols)
        if complete:
            forward = forward.copy()
            ends = [(k, s) for k, seg in enumerate(self._segmenters) if (s := seg.finish()) is not None and s.moving]
            for k, segment in self._order.copy().finish(ends):
                symbols.append(self._symbol(k, segment))
                forward.step(symbols[-1])
        ll = forward.log_likelihood[self._named()]
        return verdict_of(self.names, ll, tuple(symbols), self.n_symbols, self.params.novelty_margin, complete)

    def recognize(self, performance: Any) -> SequenceVerdict:
        """The verdict on a whole performance; nothing learns and the online state is untouched.

        Raises:
            InvalidInputError: nothing learnt yet (fit or learn first), or a bad performance.
        """
        X = self.layout.performance(performance)
        if not self.names:
            raise InvalidInputError("the hierarchy knows no movement sequence yet: fit or learn some first")
        symbols = tuple(self._symbol(k, s) for k, s in self._events(X))
        ll = self.learners.log_likelihoods(np.array(symbols, dtype=np.intp))[self._named()]
        return verdict_of(self.names, ll, symbols, self.n_symbols, self.params.novelty_margin, True)

    def learn(self, name: str, source: str = "learnt online", *, force: bool = False) -> Presentation:
        """Learn what was observed since :meth:`reset` as behaviour ``name`` (novel unless ``force``), then reset.

        Raises:
            InvalidInputError: nothing or too little observed, nothing moved, an empty name, no free HMM for a
                new name, or a performance recognised as a known behaviour (and not ``force``).
        """
        name = self._checked_name(name)
        verdict = self.result(complete=True)
        if not verdict.novel and not force:
            raise InvalidInputError(
                f"the performance was recognised as {verdict.best!r} ({verdict}): it is not novel. Pass force=True "
                "to learn it anyway"
            )
        X = self.layout.performance(np.stack(self._observed), "the performance observed since reset()")
        shown = self._present(self._moving_events(X, "the performance observed since reset()"), name, source, X[0])
        self.reset()
        return shown

    # -- files ----------------------------------------------------------------------------------------------
    def parts(self) -> HierarchyParts:
        """What the hierarchy is made of (shared, not copied)."""
        behaviours = tuple((n, h, self.sources.get(n, "")) for n, h in self._learner_of.items())
        return HierarchyParts(
            self.layout, self.params, self.primitives, self.pools, self.learners, behaviours, self.rng, self.memory
        )

    def save(self, path: str | Path) -> Path:
        """Write the learnt hierarchy to ``path`` (``.npz``, :mod:`~kinretarget.sequences.model_file`), atomically."""
        return write_hierarchy(path, self.parts())

    @classmethod
    def load(cls, path: str | Path, robot: str | Robot | None = None) -> MovementSequences:
        """A hierarchy saved by :meth:`save`, for ``robot`` (a name or a robot; ``None`` accepts the recorded one).

        The random generator goes on from its saved state.

        Raises:
            MotionFileError: a missing, corrupt or foreign file, or another format version.
            InvalidInputError: a model of another robot, or a robot whose 1-dof joints are not the model's.
        """
        parts = read_hierarchy(path)
        if robot is not None:
            name = robot if isinstance(robot, str) else robot.name
            if name != parts.layout.robot:
                raise InvalidInputError(
                    f"{path} is a movement-sequence model of robot {parts.layout.robot!r}, not {name!r}: load it for "
                    f"{parts.layout.robot!r} or learn the sequences again on {name!r}"
                )
            if not isinstance(robot, str) and frame_joints(robot) != parts.layout.joint_names:
                raise InvalidInputError(
                    f"{path} was learnt on frames of joints {parts.layout.joint_names}, robot {name!r} has "
                    f"{frame_joints(robot)}: learn the sequences again"
                )
        return cls(parts)

"""The responsibilities as a recogniser: which module explains an observed movement (issue 18 §4).

A trained architecture controls a movement through the module whose forward model predicts it best. Shown
a movement it does not control, it can still say which module would have: each module's inverse model
answers the observed transition ``x_t -> x_{t+1}`` with its command ``u_i``, its forward model predicts
``x̂_i`` from ``(x_t, u_i)`` (the pairing of training), and the Gaussian likelihoods
``l_i = exp(-|x_{t+1} - x̂_i|² / 2σ²)`` are multiplied over the steps seen: the module posterior is the
responsibility ``λ`` with the previous posterior as the prior (no context signal is observed, so the
predictors are not used, and no winner bias is applied).

:class:`MpmaRecognizer` offers this through :class:`kinretarget.learner.BehaviourLearner`: the behaviours
are the demonstration's gestures (or letters), each owned by the module that controlled most of its time
steps when the trained model played it; a behaviour's confidence is its owner's posterior. Where it does
not fit the protocol (``docs/mpma.md``):

- two behaviours owned by one module are not told apart (equal confidences; the verdict's ``best`` is
  the first of them): with fewer modules than behaviours, or in a self-organised run where one module
  took the whole dance, the recogniser can only say which module, not which behaviour;
- ``fit`` and ``learn`` train the whole architecture on the demonstrations (``max_epochs`` epochs of the
  whole concatenated sequence): minutes, not the milliseconds of an exemplar-keeping recogniser, which
  makes the recognition benchmark's per-style refits and novelty protocol impractically slow;
- unlabelled demonstrations (``names=None``) are refused: a module's region is not a behaviour's name.
"""

from __future__ import annotations

import copy
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.learner import InputKind
from kinretarget.mpma.architecture import Mpma
from kinretarget.mpma.bandai import join_segments
from kinretarget.mpma.params import MpmaParams
from kinretarget.mpma.plant import KinematicPlant, joint_scale
from kinretarget.mpma.training import Condition, train
from kinretarget.mpma.ymca import Dance, arm_joints

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = ["ModuleVerdict", "MpmaRecognizer", "harness_factory", "letter_owners"]


@dataclass(frozen=True)
class ModuleVerdict:
    """The recogniser's answer on one performance (a :class:`~kinretarget.learner.Verdict`).

    Attributes:
        names: the behaviours, in the order of :attr:`confidences`.
        confidences: ``(B,)`` in ``[0, 1]``: the posterior of each behaviour's owner module.
        best: the most confident behaviour (the first of equals; ``None`` when none is known).
        novel: the best module's mean squared prediction error per step exceeded :attr:`threshold`.
        complete: whether the performance had ended.
        modules: ``(M,)`` the module posterior.
        owners: ``(B,)`` each behaviour's module (0-based).
        error: the best module's mean squared prediction error per step [scaled units²].
        threshold: the error above which a performance is novel.
    """

    names: tuple[str, ...]
    confidences: np.ndarray
    best: str | None
    novel: bool
    complete: bool
    modules: np.ndarray
    owners: tuple[int, ...]
    error: float
    threshold: float

    @property
    def recognised(self) -> str | None:
        """The behaviour recognised, or ``None`` when the performance is novel."""
        return None if self.novel else self.best

    @property
    def module(self) -> int:
        """The module that explains the movement best (0-based)."""
        return int(np.argmax(self.modules))


def letter_owners(mpma: Mpma, dance: Dance) -> tuple[int, ...]:
    """The module (0-based) in control for most of each letter's time steps when ``mpma`` plays ``dance``
    on a kinematic plant (no noise, no learning)."""
    plant = KinematicPlant(len(dance.scale.names), mpma.params.dt)
    controller = mpma.run(plant, dance.states[1:], dance.context, dance.states[0], learn=False).controller
    bounds = [*dance.starts, dance.n_steps]
    return tuple(int(np.bincount(controller[a:b]).argmax()) for a, b in itertools.pairwise(bounds))


@dataclass
class _Observer:
    """The online state: copies of the inverse and forward banks, the last state, the sums so far."""

    inverse: Any
    forward: Any
    log_like: np.ndarray
    sq_sum: np.ndarray
    previous: np.ndarray | None = None
    frames: int = 0
    steps: int = 0
    seen: list[np.ndarray] = field(default_factory=list)


class MpmaRecognizer:
    """A :class:`~kinretarget.learner.BehaviourLearner` on a trained architecture's modules (module docstring).

    Frames are the robot's 1-dof joint values ``(n,)`` [rad] (a joint trajectory's columns, the
    ``"joints"`` input kind) at ``frame_rate``; every ``frame_rate · dt``-th frame is a time step.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        joints: Sequence[str] | str | None = None,
        params: MpmaParams | None = None,
        condition: Condition = "context",
        seed: int = 0,
        frame_rate: float | None = None,
        novelty_factor: float = 3.0,
    ) -> None:
        """An empty recogniser that :meth:`fit` trains.

        Args:
            robot: the robot whose joint values the frames hold.
            joints: the joints the modules model (:func:`~kinretarget.mpma.ymca.arm_joints`).
            params: the architecture's settings (default :class:`MpmaParams`; ``max_epochs`` bounds ``fit``).
            condition: how ``fit`` trains (default ``"context"``: one predictor per behaviour first, which
                gives the behaviours distinct modules more often than self-organisation).
            seed: the seed of the weights and the training noise.
            frame_rate: the frames' rate [Hz] (default ``1 / dt``: one frame per time step).
            novelty_factor: a performance is novel when its best module's mean squared prediction error
                is above this times the largest of the behaviours' own (measured when fitted).

        Raises:
            InvalidInputError: a frame rate that is not a whole multiple of ``1 / dt``, a factor <= 0.
            UnknownNameError: a joint the robot lacks.
        """
        from kinretarget.trajectory import robot_joints

        self.robot = robot
        self.params = MpmaParams() if params is None else params
        self.scale = joint_scale(robot, arm_joints(robot, joints))
        self.condition: Condition = condition
        self.seed = int(seed)
        rate = 1.0 / self.params.dt if frame_rate is None else float(frame_rate)
        stride = round(rate * self.params.dt)
        if stride < 1 or abs(rate * self.params.dt - stride) > 1e-6 * max(1.0, rate):
            raise InvalidInputError(
                f"frame_rate {rate:g} Hz must be a whole multiple of the time step's rate {1 / self.params.dt:g} Hz"
            )
        if not novelty_factor > 0.0:
            raise InvalidInputError(f"novelty_factor must be > 0, got {novelty_factor}")
        self.frame_rate, self.stride, self.novelty_factor = rate, int(stride), float(novelty_factor)
        frame_names = [name for name, _, _ in robot_joints(robot)]
        self._columns = np.array([frame_names.index(n) for n in self.scale.names])
        self._n_frame = len(frame_names)
        self.mpma: Mpma | None = None
        self.dance: Dance | None = None
        self._names: tuple[str, ...] = ()
        self.owners: tuple[int, ...] = ()
        self.threshold = np.inf
        self._segments: list[tuple[np.ndarray, str]] = []
        self.reset()

    # -- building -------------------------------------------------------------------------------------------
    @classmethod
    def from_training(
        cls, robot: Robot, mpma: Mpma, dance: Dance, *, frame_rate: float | None = None, novelty_factor: float = 3.0
    ) -> MpmaRecognizer:
        """The recogniser of an architecture trained on ``dance``: its letters are the behaviours.

        Raises:
            InvalidInputError: the dance is not of ``robot`` or not of the architecture's size.
        """
        if dance.scale.robot != robot.name or len(dance.scale.names) != mpma.n_joints:
            raise InvalidInputError(
                f"the dance ({dance.scale.robot!r}, {len(dance.scale.names)} joints) does not fit robot "
                f"{robot.name!r} and the architecture's {mpma.n_joints} joints"
            )
        out = cls(robot, joints=dance.scale.names, params=mpma.params, frame_rate=frame_rate)
        out.novelty_factor = float(novelty_factor)
        bounds = [*dance.starts, dance.n_steps]
        spans = [dance.states[a : b + 1] for a, b in itertools.pairwise(bounds)]
        out._adopt(mpma, dance, [(s, n) for s, n in zip(spans, dance.letters, strict=True)])
        return out

    def _adopt(self, mpma: Mpma, dance: Dance, segments: list[tuple[np.ndarray, str]]) -> None:
        self.mpma, self.dance, self._segments = mpma, dance, segments
        self._names = tuple(dance.letters)
        self.owners = letter_owners(mpma, dance)
        self.threshold = np.inf
        own = []
        for states, label in segments:  # each demonstration, by its behaviour's owner
            observer = self._observe(states)
            owner = self.owners[self._names.index(label)]
            own.append(float(observer.sq_sum[owner]) / max(observer.steps, 1))
        self.threshold = self.novelty_factor * max(own)
        self.reset()

    def _states(self, performance: Any, what: str) -> np.ndarray:
        """The scaled states ``(T', J)`` of a performance's frames ``(T, n)`` [rad], one per time step."""
        X = np.asarray(getattr(performance, "positions", performance), dtype=float)
        if X.ndim != 2 or X.shape[1] != self._n_frame or X.shape[0] < 2 or not np.isfinite(X).all():
            raise InvalidInputError(
                f"{what} must be finite frames (T >= 2, {self._n_frame}) of {self.robot.name}'s joint values [rad], "
                f"got shape {X.shape}"
            )
        out: np.ndarray = np.clip(self.scale.scaled(X[:: self.stride, self._columns]), 0.0, 1.0)
        return out

    def fit(
        self,
        performances: Sequence[Any],
        names: Sequence[str] | None = None,
        *,
        performers: Sequence[str] | None = None,
    ) -> tuple[str, ...]:
        """Train a fresh architecture on the performances joined by behaviour (one-hot context per name),
        ``params.max_epochs`` epochs or to the stopping rule; ``performers`` are not used.

        Raises:
            InvalidInputError: no names (unlabelled demonstrations are not supported), lists that do not fit,
                or bad frames.
        """
        if names is None:
            raise InvalidInputError(
                "MpmaRecognizer needs labelled demonstrations (names): a module's region is not a behaviour's name"
            )
        if len(names) != len(performances) or not performances:
            raise InvalidInputError(f"give one name per performance, at least one: {len(performances)}, {len(names)}")
        segments = [
            (self._states(p, f"performance {k}"), str(n))
            for k, (p, n) in enumerate(zip(performances, names, strict=True))
        ]
        self._train(segments)
        return self._names

    def _train(self, segments: list[tuple[np.ndarray, str]]) -> None:
        order = list(dict.fromkeys(n for _, n in segments))
        grouped = sorted(segments, key=lambda s: order.index(s[1]))  # each behaviour's segments together
        states, context, letters, starts = join_segments([s for s, _ in grouped], [n for _, n in grouped])
        dance = Dance(states, context, letters, starts, self.scale)
        rng = np.random.default_rng(self.seed)
        mpma = Mpma(self.params, len(self.scale.names), len(letters), rng)
        train(mpma, KinematicPlant(len(self.scale.names), self.params.dt), dance, rng, condition=self.condition)
        self._adopt(mpma, dance, grouped)

    # -- the protocol ---------------------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """The behaviours learnt."""
        return self._names

    @property
    def input_kind(self) -> InputKind:
        """A frame holds the robot's joint values ``(n,)`` [rad]."""
        return "joints"

    def _fresh(self) -> _Observer:
        M = self.params.n_modules
        if self.mpma is None:
            return _Observer(None, None, np.zeros(M), np.zeros(M))
        inverse, forward = copy.deepcopy(self.mpma.inverse), copy.deepcopy(self.mpma.forward)
        inverse.reset_state()
        forward.reset_state()
        return _Observer(inverse, forward, np.zeros(M), np.zeros(M))

    def reset(self) -> None:
        """Start a new performance."""
        self._online = self._fresh()

    def _step(self, observer: _Observer, x: np.ndarray) -> None:
        """One time step: the modules' predictions of ``x`` from the previous state."""
        if observer.previous is not None and observer.inverse is not None:
            u = observer.inverse.step(np.concatenate((observer.previous, x)), keep=False)
            predicted = observer.forward.step(observer.previous, u, keep=False)
            sq = ((x - predicted) ** 2).sum(axis=1)
            observer.sq_sum += sq
            observer.log_like -= sq / (2.0 * self.params.sigma**2)
            observer.steps += 1
        observer.previous = x

    def _observe(self, states: np.ndarray) -> _Observer:
        observer = self._fresh()
        for x in states:
            self._step(observer, x)
        return observer

    def update(self, frame: Any) -> np.ndarray:
        """Take one frame ``(n,)`` [rad]; the confidences ``(B,)`` after it.

        Raises:
            InvalidInputError: a frame of another size, or not finite.
        """
        f = np.asarray(frame, dtype=float)
        if f.shape != (self._n_frame,) or not np.isfinite(f).all():
            raise InvalidInputError(f"a frame is {self._n_frame} finite joint values [rad], got shape {f.shape}")
        o = self._online
        o.seen.append(f)
        if o.frames % self.stride == 0:
            self._step(o, np.clip(self.scale.scaled(f[self._columns]), 0.0, 1.0))
        o.frames += 1
        return self._verdict(o, complete=False).confidences

    def _verdict(self, o: _Observer, *, complete: bool) -> ModuleVerdict:
        w = np.exp(o.log_like - o.log_like.max())
        modules = w / w.sum()
        conf = np.array([modules[k] for k in self.owners])
        best_module = int(np.argmax(modules))
        error = float(o.sq_sum[best_module]) / max(o.steps, 1)
        best = self._names[int(np.argmax(conf))] if self._names else None
        return ModuleVerdict(
            self._names, conf, best, error > self.threshold, complete, modules, self.owners, error, self.threshold
        )

    def result(self, *, complete: bool = True) -> ModuleVerdict:
        """The verdict on what was seen since :meth:`reset`.

        Raises:
            InvalidInputError: nothing learnt, or fewer than two time steps seen.
        """
        if self.mpma is None:
            raise InvalidInputError("the recogniser has learnt nothing: fit it or make it with from_training")
        if self._online.steps < 1:
            raise InvalidInputError(f"seen {self._online.frames} frames: at least {self.stride + 1} are needed")
        return self._verdict(self._online, complete=complete)

    def recognize(self, performance: Any) -> ModuleVerdict:
        """The verdict on a whole performance (frames ``(T, n)`` [rad] or a joint trajectory); the online
        state is untouched.

        Raises:
            InvalidInputError: nothing learnt, or bad frames.
        """
        if self.mpma is None:
            raise InvalidInputError("the recogniser has learnt nothing: fit it or make it with from_training")
        return self._verdict(self._observe(self._states(performance, "the performance")), complete=True)

    def recognize_states(self, states: np.ndarray) -> ModuleVerdict:
        """The verdict on scaled states ``(T, J)`` (a dance's rows, one per time step)."""
        if self.mpma is None:
            raise InvalidInputError("the recogniser has learnt nothing: fit it or make it with from_training")
        s = np.asarray(states, dtype=float)
        if s.ndim != 2 or s.shape[1] != len(self.scale.names) or s.shape[0] < 2 or not np.isfinite(s).all():
            raise InvalidInputError(f"states must be finite (T >= 2, {len(self.scale.names)}), got shape {s.shape}")
        return self._verdict(self._observe(s), complete=True)

    def frames_of(self, states: np.ndarray) -> np.ndarray:
        """The robot's frames ``(T, n)`` [rad] of scaled states ``(T, J)``: the modelled joints at the states'
        angles, the others at neutral (to present a dance's rows as a performance)."""
        from kinretarget.trajectory import robot_joints

        neutral = np.array([self.robot.q_neutral[i] for _, i, _ in robot_joints(self.robot)])
        out = np.tile(neutral, (len(states), 1))
        out[:, self._columns] = self.scale.angles(states)
        return out

    def learn(self, name: str, source: str = "learnt online", *, force: bool = False) -> ModuleVerdict:
        """Make what was seen since :meth:`reset` the behaviour ``name``: the architecture is trained again
        on every segment known and this one (``source`` is not kept); returns the verdict before learning.

        Raises:
            InvalidInputError: an empty name, too little seen, or a performance that is not novel (unless
                ``force``).
        """
        if not isinstance(name, str) or not name.strip():
            raise InvalidInputError(f"a behaviour's name must be a non-empty string, got {name!r}")
        seen = self._online.seen
        if len(seen) < 2:
            raise InvalidInputError(f"seen {len(seen)} frames: nothing to learn")
        verdict = self.result() if self.mpma is not None else None
        if verdict is not None and not verdict.novel and not force:
            raise InvalidInputError(
                f"the performance is {verdict.best!r} (error {verdict.error:.4g} <= {verdict.threshold:.4g}); "
                "pass force=True to learn it anyway"
            )
        self._train([*self._segments, (self._states(np.stack(seen), "the performance"), name)])
        assert verdict is not None or self.mpma is not None
        return verdict if verdict is not None else self.recognize(np.stack(seen))


def harness_factory(
    params: MpmaParams | None = None, *, condition: Condition = "context", seed: int = 0, frame_rate: float = 30.0
) -> Callable[[Any], MpmaRecognizer]:
    """A learner factory for the recognition benchmark (``kinretarget.recognition.benchmark.evaluate(...,
    factory=harness_factory())``): the repertoire only names the robot; the performances must be its joint
    values (``bandai_performances(..., kind="joints")``, 30 Hz). Every fit trains the architecture anew
    (see the module docstring for why the whole benchmark is impractically slow with it)."""
    from kinretarget.robots import load_robot

    def make(repertoire: Any) -> MpmaRecognizer:
        robot = load_robot(str(repertoire.robot))
        return MpmaRecognizer(robot, params=params, condition=condition, seed=seed, frame_rate=frame_rate)

    return make

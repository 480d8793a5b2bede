"""Feature search and motor mimicry (004 §3.4.7, §4.3, Fig. 4-1): a 2-D path answered by a primitive.

The pieces, each usable alone:

- **Activation** (:func:`activate`): in a kinematic space, the strokes whose start configuration is within
  ``activation`` (RMS over the space's joints [rad]) of the robot's current one activate their primitives
  (the reconstruction's ``assignment``); activation trickles up the trees (every ancestor of an active
  primitive is active) and spreads across spaces through the links (a link of a compound space is active
  when both of its primitives are active in the two halves). ``source="transitions"`` instead takes the
  targets of the transition-graph edges leaving the state-activated primitives.
- **Projection** (Fig. 4-1, :class:`ChainKinematics`, :func:`gaze_plane`): a primitive of J(x:y) is lifted
  to the whole chain with the other joints held at the current state, decoded at ``n_samples`` unit
  times and put through the forward kinematics of the chain up to the arm's wrist frame (the kinematic
  parameters of the robot's Pinocchio model; Rodrigues rotations of the point from the wrist up the
  chain, compiled: decoding, kinematics, projection and normalisation of every candidate in one pass over
  both cores, equal to Pinocchio to 1e-12 m). The 3-D path is projected onto the **frontal plane of the
  gaze**: the y-z plane of the frame the shoulders hang from (cog: the ``chest`` link, after torso roll), taken at the
  current state; 2-D coordinates (y: the robot's left, z: up) [m].
- **Normalisation** (:func:`normalise`): time normalised to unit time (a cubic spline through the input,
  ``n_samples`` even samples), the mean removed, scaled so that the farthest sample lies on the unit
  circle. The scale factor is **α = 1 / (largest distance from the mean)** [1/m].
- **Metric** (:func:`metric`): **F = sqrt(mean_t ‖a(t) − z(t)‖²)**, the RMS distance between the normalised
  input and projected curves at the same unit times (dimensionless, 0 ≤ F ≤ 2; invariant to translation
  and scaling of either curve).
- **Heuristics of §4.3** (:class:`SearchParams`): (1) bias to larger spaces: the search ranks by
  score = F · (1 + ``bias`` · (1 − J_s / J)) with J_s the space's joints, J the chain's; (2) α filter:
  primitives whose projected path is smaller than ``min_extent`` [m] (α > 1 / min_extent) are dropped;
  (3) limits on the spaces searched: by default the whole chain and its two halves (cog: full body J(1:8),
  full torso J(1:3), full arm J(4:8)); ``max_candidates`` per space and side keeps the nearest starts.
- **Bilateral symmetry** (:func:`mirror_signs`): a language learnt on one arm's chain drives the other arm
  too: each joint is matched with its mirror (a side word or prefix swapped in its name, torso joints
  with themselves) and its angle negated when the mirror (y → −y) maps its axis onto the mirror joint's axis,
  kept when it maps it onto the opposite axis.

:func:`mimic` puts them together and returns a :class:`MimicResponse` whose ``trajectory`` (interpolation
from the state to the primitive's start, the primitive, no faster than the joints' velocity limits,
return to neutral) plays in PyBullet through :func:`kinretarget.sim.execute`; with a collision checker
(:class:`FeatureSearch`) it is free of self-collision at every sample. Paths of several movements:
:mod:`kinretarget.spaces.sequence`.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError
from kinretarget.options import Side
from kinretarget.spaces._kernels import rms_distance
from kinretarget.spaces.activation import Projected, SearchParams, SpaceCandidates, projected
from kinretarget.spaces.chains import SideChain, check_state, gaze_plane
from kinretarget.spaces.curves import check_path, normalise, time_normalise
from kinretarget.spaces.encode import decode
from kinretarget.spaces.language import GesturalLanguage
from kinretarget.spaces.responses import CHECKED_MATCHES, Match, MimicResponse, SearchResult, transition
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot
    from kinretarget.spaces.spaces import KinematicSpace

__all__ = ["FeatureSearch", "Match", "MimicResponse", "SearchResult", "mimic", "search", "transition"]

_DENSE = 201  # unit-time samples for a primitive's peak joint speed


def _searched(language: GesturalLanguage, p: SearchParams) -> list[int]:
    h = language.hierarchy
    if p.spaces is None:
        root = h.root
        return [root.index, *(root.children or ())]
    return [h[name].index for name in p.spaces]


class FeatureSearch:
    """Feature search and motor mimicry for one language and robot (004 §3.4.7, §4.3, Fig. 4-1).

    Build it once and search many times: it keeps each arm's kinematics and, for the last
    ``cache_size`` states searched from, the projected candidates of every space (the projection depends on
    the state only through the held joints and the gaze plane, so a robot that searches again from the
    same configuration, e.g. neutral between gestures, reuses it). The module functions :func:`search` and
    :func:`mimic` build a fresh one per call.
    """

    def __init__(
        self,
        language: GesturalLanguage,
        robot: Robot,
        cache_size: int = 64,
        collision: SelfCollision | None = None,
    ) -> None:
        """A search of ``language`` on ``robot``.

        Args:
            language: the gestural language.
            robot: the robot that executes the answers.
            cache_size: states whose projections are kept.
            collision: a self-collision checker of ``robot``; when given, responses
                (:meth:`mimic`, :func:`~kinretarget.spaces.mimic_sequence`) are only motions free of
                self-collision at every sample (the primitive and the moves to, between and after them).

        Raises:
            InvalidInputError: a bad ``cache_size``; a checker of another robot.
        """
        if isinstance(cache_size, bool) or not isinstance(cache_size, int) or cache_size < 0:
            raise InvalidInputError(f"cache_size must be an integer >= 0, got {cache_size!r}")
        if collision is not None and (collision.robot.name, collision.robot.model.nq) != (robot.name, robot.model.nq):
            raise InvalidInputError(
                f"collision checks robot {collision.robot.name!r}, not {robot.name!r}: build it with "
                f"SelfCollision.build(robot)"
            )
        self.language = language
        self.robot = robot
        self.cache_size = cache_size
        self.collision = collision
        self._sides: dict[str, SideChain] = {}
        self._cache: OrderedDict[tuple[Any, ...], Projected] = OrderedDict()

    def _arm(self, side: Side) -> SideChain:
        if side not in self._sides:
            self._sides[side] = SideChain(self.language, self.robot, side)
        return self._sides[side]

    def _project(self, arm: SideChain, space: int, q: np.ndarray, plane: np.ndarray, p: SearchParams) -> Projected:
        key = (arm.side, space, q.tobytes(), p.activation, p.source, p.links, p.max_candidates, p.n_samples)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        out = projected(self.language, self.robot, arm, space, q, plane, p)
        if self.cache_size:
            self._cache[key] = out
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return out

    def candidates(self, state: np.ndarray, params: SearchParams | None = None) -> list[SpaceCandidates]:
        """What a search from ``state`` compares the input with, per arm and space searched.

        Returns:
            A :class:`~kinretarget.spaces.activation.SpaceCandidates` ``(side, space name, candidates,
            curves (C, n_samples, 2), alpha (C,))`` per arm and space, in
            search order: the activated primitives (after the mirrored arm's limit check), their normalised
            projected paths and scale factors [1/m] (before the α filter).

        Raises:
            InvalidInputError: a bad state.
        """
        p = SearchParams() if params is None else params
        q = check_state(self.robot, state)
        out: list[SpaceCandidates] = []
        for side in p.sides:
            arm = self._arm(side)
            plane = gaze_plane(self.robot, q, side)
            for si in _searched(self.language, p):
                c, curves, alpha = self._project(arm, si, q, plane, p)
                out.append(SpaceCandidates(side, self.language.hierarchy[si].name, c, curves, alpha))
        return out

    def search(
        self,
        trajectory_2d: np.ndarray,
        state: np.ndarray,
        params: SearchParams | None = None,
        *,
        time: np.ndarray | None = None,
        top: int = 5,
    ) -> SearchResult:
        """Feature search: the best ``top`` primitives for a 2-D path, ranked by biased F.

        Args:
            trajectory_2d: ``(T, 2)`` the perceived path in the gaze plane's (y, z) convention (any unit).
            state: ``(nq,)`` the robot's current configuration.
            params: activation, heuristics (default :class:`SearchParams`).
            time: ``(T,)`` the input's time stamps [s]; None: uniform.
            top: how many matches to return.

        Returns:
            A :class:`SearchResult`: the matches (best first), the normalised input curve ``(n_samples, 2)``,
            the gaze plane per side.

        Raises:
            InvalidInputError: a bad path or state; no primitive activated or left by the α filter.
        """
        language, robot = self.language, self.robot
        p = SearchParams() if params is None else params
        P = check_path(trajectory_2d)
        q = check_state(robot, state)
        target, _ = normalise(time_normalise(P, p.n_samples, time))
        J = len(language.hierarchy.chain)
        best: list[tuple[float, int, Match]] = []
        planes = {side: gaze_plane(robot, q, side) for side in p.sides}
        for counter, (side, name, c, curves, alpha) in enumerate(self.candidates(q, p)):
            s = language.space(name)
            keep = alpha <= 1.0 / max(p.min_extent, 1e-300)
            if not keep.any():
                continue
            F = np.empty(curves.shape[0])
            rms_distance(target, curves, F)
            score = np.where(keep, F * (1.0 + p.bias * (1.0 - s.n_joints / J)), np.inf)
            for rank, k in enumerate(np.argsort(score, kind="stable")[:top]):
                if not np.isfinite(score[k]):
                    break
                m = Match(
                    s.name,
                    "node" if c.kind[k] == 0 else "link",
                    int(c.index[k]),
                    side,
                    float(F[k]),
                    float(score[k]),
                    float(alpha[k]),
                    c.vectors[k].copy(),
                    curves[k],
                )
                best.append((m.score, counter * top + rank, m))  # ties: the earlier arm, space and rank
        if not best:
            raise InvalidInputError(
                "no primitive was activated near the current state or passed the α filter; raise "
                "SearchParams.activation or lower min_extent"
            )
        best.sort(key=lambda x: (x[0], x[1]))
        return SearchResult([m for _, _, m in best[:top]], target, planes)

    # -- response ---------------------------------------------------------------------------------------
    def is_free(self, configurations: np.ndarray) -> bool:
        """Whether every configuration ``(N, nq)`` is free of self-collision (True without a checker)."""
        if self.collision is None:
            return True
        return not bool(self.collision.in_collision_batch(np.asarray(configurations, dtype=float)).any())

    def _arm_of(self, match: Match) -> tuple[SideChain, KinematicSpace]:
        """The arm that plays ``match`` and its space; a match of another language is refused."""
        s = self.language.space(match.space)
        if match.vector.shape != (s.dimension(self.language.params.n_via),):
            raise InvalidInputError(f"match {match.space} {match.kind} {match.index} is not of this language")
        return self._arm(match.side), s

    def _decoded(self, match: Match, u: np.ndarray | int) -> np.ndarray:
        """The primitive's space's joints at unit times ``u`` in the playing arm's coordinates ``(len(u), J_s)``."""
        arm, s = self._arm_of(match)
        return decode(match.vector, self.language.params.n_via, u) * arm.signs[s.first : s.last + 1]

    def motion(self, match: Match, state: np.ndarray, rate: float = 50.0) -> np.ndarray:
        """The configurations ``(steps + 1, nq)`` that play a primitive of this search from ``state``.

        The primitive's space's joints follow its decoded motion over the mean duration of the strokes
        under it, or longer where a joint would pass its velocity limit (slowed uniformly, so the path keeps
        its shape), sampled at ``rate`` [Hz] (at least 4 steps); every other joint stays at ``state``.

        Raises:
            InvalidInputError: a bad state or rate; a match of another language.
        """
        positive("rate", rate, "Hz")
        q0 = check_state(self.robot, state)
        arm, s = self._arm_of(match)
        forest = self.language.forests[s.index]
        if match.kind == "node":
            leaves = forest.leaves(match.index)
        else:
            leaves = np.concatenate(self.language.members(s.index, match.index))
        block = slice(s.first, s.last + 1)
        # the strokes' mean duration, stretched (uniformly: the path keeps its shape) where a joint would
        # pass its velocity limit
        dense = self._decoded(match, _DENSE)  # (_DENSE, J_s) on unit time
        peak = np.abs(np.diff(dense, axis=0)).max(axis=0) * (_DENSE - 1)  # [rad per unit time]
        natural = float(np.mean(self.language.strokes.duration[leaves]))  # [s]
        slowest = float(np.max(peak / arm.velocity[block]))  # [s] the shortest duration the limits allow
        steps = max(round(natural * rate), math.ceil(slowest * rate - 1e-9), 4)
        Q = np.tile(q0, (steps + 1, 1))
        Q[:, arm.q_index[block]] = self._decoded(match, np.linspace(0.0, 1.0, steps + 1))
        return Q

    def hand_path(self, match: Match, state: np.ndarray, n_samples: int) -> np.ndarray:
        """World positions ``(n_samples, 3)`` [m] of the executing arm's wrist along a primitive from ``state``.

        The primitive is decoded at ``n_samples`` even unit times (as the search projects it); every joint
        outside its space stays at ``state``.

        Raises:
            InvalidInputError: a bad state or ``n_samples`` < 2; a match of another language.
        """
        if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 2:
            raise InvalidInputError(f"n_samples must be an integer >= 2, got {n_samples!r}")
        q = check_state(self.robot, state)
        arm, s = self._arm_of(match)
        angles = np.tile(q[arm.q_index], (int(n_samples), 1))
        angles[:, s.first : s.last + 1] = self._decoded(match, int(n_samples))
        return arm.kin.positions(q, angles)

    def mimic(
        self,
        trajectory_2d: np.ndarray,
        state: np.ndarray,
        params: SearchParams | None = None,
        *,
        time: np.ndarray | None = None,
        rate: float = 50.0,
        speed: float = 1.0,
        top: int = 5,
    ) -> MimicResponse:
        """Answer a 2-D path with the best primitive and the joint trajectory that executes it (004 §5.4.1).

        The trajectory starts at ``state``, moves (minimum jerk, at most ``speed`` rad/s on average, at least
        0.5 s) to the primitive's start (its space's joints; the other chain joints stay at the state),
        plays the primitive over the mean duration of the strokes under it, and returns to the robot's
        neutral posture the same way. Sampled at ``rate`` [Hz].

        With a collision checker (:class:`FeatureSearch`), the answer is the best-ranked match whose whole
        motion is free of self-collision, and ``matches`` the best such ones.

        Raises:
            InvalidInputError: see :meth:`search`; a non-positive rate or speed; with a checker, every one of
                the best 50 matches collides.
        """
        positive("rate", rate, "Hz")
        positive("speed", speed, "rad/s")
        robot = self.robot
        q0 = check_state(robot, state)
        neutral = np.asarray(robot.q_neutral, dtype=float)
        # with a checker, more of the ranking is searched: answers whose motion collides are passed over
        ranked, target, planes = self.search(
            trajectory_2d, state, params, time=time, top=top if self.collision is None else CHECKED_MATCHES
        )
        kept: list[tuple[Match, np.ndarray, int, int]] = []  # the match, its motion, approach and primitive steps
        skipped = 0
        for m in ranked:
            Q_prim = self.motion(m, q0, rate)
            approach = transition(q0, Q_prim[0], rate, speed)
            back = transition(Q_prim[-1], neutral, rate, speed)
            Q = np.concatenate([q0[None], approach, Q_prim[1:], back])
            if not self.is_free(Q):
                skipped += 1
                continue
            kept.append((m, Q, approach.shape[0], Q_prim.shape[0] - 1))
            if len(kept) == top:
                break
        if not kept:
            raise InvalidInputError(
                f"all {len(ranked)} best primitives collide with the robot on the way (self-collision at some "
                "sample of the approach, the primitive or the return); raise SearchParams.activation, or search "
                "other spaces"
            )
        m, Q, n_approach, steps = kept[0]
        matches = [k[0] for k in kept]
        t = np.arange(Q.shape[0]) / rate
        t0 = n_approach / rate
        traj = JointTrajectory.from_configurations(robot, t, Q)
        return MimicResponse(m, tuple(matches), traj, (t0, t0 + steps / rate), target, planes[m.side], skipped)


def search(
    trajectory_2d: np.ndarray,
    language: GesturalLanguage,
    robot: Robot,
    state: np.ndarray,
    params: SearchParams | None = None,
    *,
    time: np.ndarray | None = None,
    top: int = 5,
) -> SearchResult:
    """:meth:`FeatureSearch.search` on a fresh :class:`FeatureSearch` (nothing is kept between calls)."""
    return FeatureSearch(language, robot, cache_size=0).search(trajectory_2d, state, params, time=time, top=top)


def mimic(
    trajectory_2d: np.ndarray,
    language: GesturalLanguage,
    robot: Robot,
    state: np.ndarray,
    params: SearchParams | None = None,
    *,
    time: np.ndarray | None = None,
    rate: float = 50.0,
    speed: float = 1.0,
    top: int = 5,
    collision: SelfCollision | None = None,
) -> MimicResponse:
    """:meth:`FeatureSearch.mimic` on a fresh :class:`FeatureSearch` (nothing is kept between calls).

    ``collision``: a :class:`~kinretarget.collision.SelfCollision` of ``robot``: answer only with motions
    free of self-collision (see :class:`FeatureSearch`).
    """
    return FeatureSearch(language, robot, cache_size=0, collision=collision).mimic(
        trajectory_2d, state, params, time=time, rate=rate, speed=speed, top=top
    )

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
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.interpolate import CubicSpline

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.spaces._kernels import chain_points, mark_active, project_candidates, rms_distance
from kinretarget.spaces.encode import decode, spline_range
from kinretarget.spaces.language import LIMIT_TOL, GesturalLanguage
from kinretarget.trajectory import JointTrajectory, robot_joints

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot
    from kinretarget.spaces.spaces import KinematicSpace

__all__ = [
    "Candidates",
    "ChainKinematics",
    "FeatureSearch",
    "Match",
    "MimicResponse",
    "SearchParams",
    "activate",
    "chain_side",
    "gaze_plane",
    "metric",
    "mimic",
    "mirror_signs",
    "normalise",
    "project_path",
    "search",
    "time_normalise",
    "transition",
]

_MIN_EXTENT = 1e-9  # [input units] a path smaller than this has no shape
_DENSE = 201  # unit-time samples for a primitive's peak joint speed
_CHECKED = 50  # matches ranked for a response when collisions are checked


@dataclass(frozen=True)
class SearchParams:
    """How the feature search activates, limits and ranks primitives (004 §3.4.7, §4.3).

    Attributes:
        activation: a stroke activates its primitives when its start is within this RMS distance over the
            space's joints of the current state [rad] (004 §5.4.1 found it had to be high).
        source: ``"state"`` (activation by the state) or ``"transitions"`` (the transition-graph
            successors of the state-activated primitives).
        spaces: names of the spaces searched; None: the whole chain and its two halves.
        sides: the arms used (a language learnt on one arm also drives the other).
        bias: larger-space bias; score = F · (1 + bias · (1 − J_s / J)).
        min_extent: α filter: projected paths whose largest distance from their mean is below this are
            dropped [m] (α ≤ 1 / min_extent).
        n_samples: samples of the time-normalised curves.
        max_candidates: per space and side, at most this many primitives (the nearest starts first).
        links: also search the links of compound spaces (new combinations of their halves' primitives).
    """

    activation: float = 0.6
    source: str = "state"
    spaces: tuple[str, ...] | None = None
    sides: tuple[str, ...] = ("right", "left")
    bias: float = 0.25
    min_extent: float = 0.03
    n_samples: int = 32
    max_candidates: int = 1500
    links: bool = True

    def __post_init__(self) -> None:
        for name in ("activation", "bias", "min_extent"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InvalidInputError(f"{name} must be a non-negative finite number, got {v!r}")
        if self.source not in ("state", "transitions"):
            raise UnknownNameError("activation source", str(self.source), ("state", "transitions"))
        for name, lo in (("n_samples", 4), ("max_candidates", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise InvalidInputError(f"{name} must be an integer >= {lo}, got {v!r}")
        if not self.sides or any(s not in ("left", "right") for s in self.sides):
            raise InvalidInputError(f"sides must be a non-empty subset of ('left', 'right'), got {self.sides!r}")


# -- curves -----------------------------------------------------------------------------------------
def _check_path(path: object, what: str = "trajectory_2d") -> np.ndarray:
    try:
        P = np.asarray(path, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be an array of numbers (T, 2): {exc}") from exc
    if P.ndim != 2 or P.shape[1] != 2 or P.shape[0] < 4:
        raise InvalidInputError(f"{what} must have shape (T >= 4, 2), got {P.shape}")
    if not np.isfinite(P).all():
        raise InvalidInputError(f"{what} contains NaN or infinite values")
    if np.max(np.linalg.norm(P - P.mean(axis=0), axis=1)) < _MIN_EXTENT:
        raise InvalidInputError(f"{what} does not move: a point has no shape to mimic")
    return P


def time_normalise(path: np.ndarray, n_samples: int = 32, time: np.ndarray | None = None) -> np.ndarray:
    """A path ``(T, k)`` on unit time: a cubic spline through its samples, at ``n_samples`` even times.

    Args:
        path: the samples.
        n_samples: samples out.
        time: ``(T,)`` strictly increasing time stamps [s]; None: uniformly sampled.

    Raises:
        InvalidInputError: time stamps of the wrong shape or not increasing.
    """
    P = np.asarray(path, dtype=float)
    if time is None:
        u = np.linspace(0.0, 1.0, P.shape[0])
    else:
        t = np.asarray(time, dtype=float)
        if t.shape != (P.shape[0],) or not (np.diff(t) > 0).all():
            raise InvalidInputError(f"time must be ({P.shape[0]},) strictly increasing, got shape {t.shape}")
        u = (t - t[0]) / (t[-1] - t[0])
    out: np.ndarray = CubicSpline(u, P, axis=0)(np.linspace(0.0, 1.0, n_samples))
    return out


def normalise(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean removed and scaled into the unit circle: curves ``(..., T, 2)`` and their factors α ``(...)``.

    α = 1 / (largest distance of a sample from the curve's mean) [1 / the curve's unit]; a curve that does
    not move gets α = inf and stays at the origin.
    """
    C = np.asarray(curves, dtype=float)
    centred = C - C.mean(axis=-2, keepdims=True)
    radius = np.linalg.norm(centred, axis=-1).max(axis=-1)
    with np.errstate(divide="ignore"):
        alpha = np.where(radius > 0.0, 1.0 / np.maximum(radius, 1e-300), np.inf)
    scaled: np.ndarray = centred * np.where(np.isfinite(alpha), alpha, 0.0)[..., None, None]
    return scaled, alpha


def metric(a: np.ndarray, z: np.ndarray) -> np.ndarray:
    """F: the RMS distance between normalised curves ``(..., T, 2)`` at the same unit times (broadcast)."""
    d2 = np.sum((np.asarray(a) - np.asarray(z)) ** 2, axis=-1)
    out: np.ndarray = np.sqrt(d2.mean(axis=-1))
    return out


def project_path(points: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """3-D points ``(..., 3)`` [m] in the plane's 2-D coordinates ``(..., 2)``: ``points @ plane``."""
    out: np.ndarray = np.asarray(points, dtype=float) @ plane
    return out


# -- kinematics -------------------------------------------------------------------------------------
def _local_axis(model: Any, j: int) -> np.ndarray:
    jm = model.joints[j]
    short = jm.shortname()
    for tag, axis in (("RX", (1.0, 0.0, 0.0)), ("RY", (0.0, 1.0, 0.0)), ("RZ", (0.0, 0.0, 1.0))):
        if short.endswith(tag) or short.endswith("RUB" + tag[1]):
            return np.array(axis)
    if "RevoluteUnaligned" in short:
        return np.asarray(jm.extract().axis, dtype=float).copy()
    raise InvalidInputError(f"joint {model.names[j]!r} ({short}) is not a revolute joint")


def chain_side(robot: Robot, chain: Sequence[str]) -> str:
    """The arm whose joints the chain holds (``"left"`` or ``"right"``).

    Raises:
        InvalidInputError: the chain holds no arm joint of ``robot``.
    """
    for side, arm in robot.arms.items():
        if arm.joint_names[0] in chain:
            return side
    raise InvalidInputError(f"the chain {list(chain)} holds none of {robot.name!r}'s arm joints")


_SIDE_WORDS = (("left", "right"), ("Left", "Right"), ("LEFT", "RIGHT"))
_SIDE_PREFIXES = (("l_", "r_"), ("L", "R"))


def _mirror_name(name: str, names: Sequence[str]) -> str:
    """The joint of ``names`` that mirrors ``name``: a side word swapped anywhere (``arm_left_1`` ↔
    ``arm_right_1``) or a side prefix (``l_`` ↔ ``r_``, ``LARM`` ↔ ``RARM``); ``name`` itself when no swap
    names a joint (a joint on the body's midline)."""
    found = []
    for a, b in _SIDE_WORDS:
        for x, y in ((a, b), (b, a)):
            if x in name:
                found.append(name.replace(x, y))
    for a, b in _SIDE_PREFIXES:
        for x, y in ((a, b), (b, a)):
            if name.startswith(x):
                found.append(y + name[len(x) :])
    hits = [n for n in dict.fromkeys(found) if n in names]
    return hits[0] if hits else name


def mirror_signs(robot: Robot, chain: Sequence[str]) -> tuple[tuple[str, ...], np.ndarray]:
    """The mirror chain of ``chain`` (``left`` ↔ ``right`` names) and the sign of each joint's angle ``(J,)``.

    A joint's mirror is the robot's joint whose name swaps a side word (``left``/``right`` in any case,
    anywhere) or a side prefix (``l_``/``r_``, ``L``/``R``); a joint without one is its own mirror.

    θ_mirror = sign · θ: through the sagittal mirror (y → −y, an improper map) a rotation about axis a
    by θ becomes one about M a by −θ, so the sign is −1 where the mirror joint's world axis (at the
    neutral posture) is M a and +1 where it is −M a.

    Raises:
        UnknownNameError: a mirror joint the robot lacks.
        InvalidInputError: a joint whose mirror has an unrelated axis (the robot is not symmetric).
    """
    import pinocchio as pin

    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, robot.q_neutral)
    names = [model.names[j] for j in range(model.njoints)]
    M = np.diag([1.0, -1.0, 1.0])
    mirror = tuple(_mirror_name(n, names) for n in chain)
    signs = np.empty(len(chain))
    for k, (a, b) in enumerate(zip(chain, mirror, strict=True)):
        for n in (a, b):
            if n not in names:
                raise UnknownNameError("joint", n, names[1:], hint=f"robot {robot.name!r}")
        ja, jb = names.index(a), names.index(b)
        axis_a = M @ (data.oMi[ja].rotation @ _local_axis(model, ja))
        axis_b = data.oMi[jb].rotation @ _local_axis(model, jb)
        dot = float(axis_a @ axis_b)
        if abs(abs(dot) - 1.0) > 1e-6:
            raise InvalidInputError(f"joints {a!r} and {b!r} are not mirror images (axes at {dot:+.3f})")
        signs[k] = -1.0 if dot > 0 else 1.0
    return mirror, signs


def gaze_plane(robot: Robot, state: np.ndarray, side: str = "right") -> np.ndarray:
    """The frontal plane of the gaze at ``state``: ``(3, 2)`` world directions of its y and z axes.

    The plane is the y-z plane of the frame the arm's shoulder hangs from (the parent joint frame of its
    first joint; cog: the chest, after torso roll): the robot looks along that frame's x axis.
    """
    import pinocchio as pin

    arm = robot.arm(side)
    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, np.asarray(state, dtype=float))
    R = data.oMi[int(model.parents[arm.joint_ids[0]])].rotation
    out: np.ndarray = np.array(R[:, 1:3])
    return out


class ChainKinematics:
    """Batch forward kinematics of one frame along a chain, from the robot's Pinocchio model.

    The chain's joints vary per sample; every other joint on the frame's path is held at a state. The
    frame's position is carried down the path tip to base: in joint j's frame v becomes
    ``R_j (Rot(a_j, θ_j) v) + p_j`` (``jointPlacements[j]`` and the joint axis a_j) for a chain joint and
    ``liMi[j] v`` at the state for a held one (a numba kernel, one point at a time). Only the stretch
    between the deepest and the top-most joint that moves is evaluated per sample: the frame starts in the
    deepest one's frame and ends through ``oMi`` at the state.
    Equal to ``pinocchio.updateFramePlacement`` to rounding (tested).
    """

    def __init__(self, robot: Robot, chain: Sequence[str], frame: str) -> None:
        """Kinematics of ``frame`` of ``robot`` as a function of the ``chain`` joints.

        Raises:
            UnknownNameError: a frame or joint the robot lacks.
            InvalidInputError: a chain joint that does not move the frame, or not revolute.
        """
        model = robot.model
        if not model.existFrame(frame):
            raise UnknownNameError("frame", frame, [f.name for f in model.frames], hint=f"robot {robot.name!r}")
        self.robot = robot
        self.frame_id = int(model.getFrameId(frame))
        path = []
        j = int(model.frames[self.frame_id].parentJoint)
        while j > 0:
            path.append(j)
            j = int(model.parents[j])
        path.reverse()
        names = [model.names[j] for j in path]
        missing = [n for n in chain if n not in names]
        if missing:
            raise InvalidInputError(f"chain joints {missing} do not move frame {frame!r}")
        first = min(names.index(n) for n in chain)
        self.path = path[first:]
        self.base_joint = int(model.parents[path[first]])
        self.column = [list(chain).index(model.names[j]) if model.names[j] in chain else -1 for j in self.path]
        self.axes = [
            _local_axis(model, j) if c >= 0 else np.zeros(3) for j, c in zip(self.path, self.column, strict=True)
        ]
        self.placements = [
            (np.array(model.jointPlacements[j].rotation), np.array(model.jointPlacements[j].translation))
            for j in self.path
        ]
        self.q_cols = np.array([model.joints[model.getJointId(n)].idx_q for n in chain])

    def positions(self, state: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """World positions ``(..., 3)`` [m] of the frame for chain angles ``(..., J)`` [rad], the rest at ``state``."""
        A = np.asarray(angles, dtype=float)
        shape = A.shape[:-1]
        A = A.reshape(-1, A.shape[-1])
        q = np.asarray(state, dtype=float)
        # only the joints between the deepest and the top-most one that moves need the batch: below, the
        # frame is fixed in the deepest moving joint's frame; above, Pinocchio's oMi at the state holds
        moving = np.flatnonzero(np.any(q[self.q_cols] != A, axis=0))
        steps = self.steps(q, moving)
        if steps is None:  # steps() left the robot's data at the state
            fixed = np.array(self.robot.data.oMf[self.frame_id].translation)
            return np.broadcast_to(fixed, (*shape, 3)).copy()
        v = np.empty((A.shape[0], 3))
        chain_points(np.ascontiguousarray(A), *steps, v)
        return v.reshape(*shape, 3)

    def steps(
        self, state: np.ndarray, moving: Sequence[int] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """The kinematics with the chain columns ``moving`` free and every other joint at ``state``.

        Returns:
            ``(cols, axes, Rs, ps, tip, Rb, pb)``, tip to base: per step the chain column of the joint's
            angle (``-1``: held at the state), its axis, its placement in its parent (for a held joint: at
            the state); the frame's position in the deepest moving joint's frame; the world pose of the
            top-most moving joint's parent. None when nothing moves. The robot's data is left at ``state``.
        """
        import pinocchio as pin

        model, data = self.robot.model, self.robot.data
        pin.forwardKinematics(model, data, np.asarray(state, dtype=float))
        pin.updateFramePlacement(model, data, self.frame_id)
        free = set(int(k) for k in moving)
        rows_moving = [i for i, c in enumerate(self.column) if c >= 0 and c in free]
        if not rows_moving:
            return None
        top, bottom = rows_moving[0], rows_moving[-1]
        tip = np.array(data.oMi[self.path[bottom]].actInv(data.oMf[self.frame_id]).translation)
        rows = range(bottom, top - 1, -1)  # tip to base
        free_col = [self.column[i] if self.column[i] in free else -1 for i in rows]
        cols = np.array(free_col, dtype=np.int64)
        axes = np.array([self.axes[i] for i in rows]).reshape(-1, 3)
        # a moving joint: its placement in its parent, then the rotation; a held one: liMi at the state
        Rs = np.array(
            [
                self.placements[i][0] if c >= 0 else data.liMi[self.path[i]].rotation
                for i, c in zip(rows, free_col, strict=True)
            ]
        ).reshape(-1, 3, 3)
        ps = np.array(
            [
                self.placements[i][1] if c >= 0 else data.liMi[self.path[i]].translation
                for i, c in zip(rows, free_col, strict=True)
            ]
        ).reshape(-1, 3)
        base = data.oMi[int(model.parents[self.path[top]])]
        return cols, axes, Rs, ps, tip, np.array(base.rotation), np.array(base.translation)


# -- activation -------------------------------------------------------------------------------------
def _starts(values: np.ndarray, n_via: int) -> np.ndarray:
    return values[:, ::n_via]  # via point 0 of every joint (joint-major blocks)


def _state_mask(language: GesturalLanguage, space: int, theta: np.ndarray, activation: float) -> np.ndarray:
    """``(n_nodes,)`` the state-activated primitives of a space and their ancestors, as a mask."""
    s = language.hierarchy[space]
    f = language.forests[s.index]
    mark = np.zeros(f.n_nodes, dtype=np.bool_)
    th = np.ascontiguousarray(theta[s.first : s.last + 1], dtype=float)
    mark_active(
        f.values,
        f.n_leaves,
        language.params.n_via,
        th,
        float(activation),
        language.assignment[:, s.index],
        f.parent,
        mark,
    )
    return mark


def _active_mask(
    language: GesturalLanguage, space: int, theta: np.ndarray, activation: float, source: str
) -> np.ndarray:
    mark = _state_mask(language, space, theta, activation)
    if source == "transitions":
        g = language.graphs[space]
        after = np.zeros_like(mark)
        after[g.target[mark[g.source]]] = True
        return after
    return mark


def activate(
    language: GesturalLanguage,
    space: int | str,
    theta: np.ndarray,
    activation: float,
    source: str = "state",
) -> np.ndarray:
    """The active primitives (nodes, sorted) of one space for the chain state ``theta (J,)`` [rad].

    Strokes starting within ``activation`` (RMS over the space's joints) of ``theta`` activate their
    primitive, and activation trickles up to every ancestor; ``source="transitions"``: the targets of the
    transition-graph edges leaving those primitives instead.
    """
    s = language.space(space)
    th = np.asarray(theta, dtype=float)
    if th.shape != (len(language.hierarchy.chain),):
        raise InvalidInputError(f"theta must be the chain's state ({len(language.hierarchy.chain)},), got {th.shape}")
    if source not in ("state", "transitions"):
        raise UnknownNameError("activation source", str(source), ("state", "transitions"))
    return np.flatnonzero(_active_mask(language, s.index, th, activation, source))


@dataclass(frozen=True)
class Candidates:
    """Primitives of one space as whole-chain angle vectors, ready to project.

    Attributes:
        space: the space's index; ``kind``: ``(C,)`` 0 for a node of its forest, 1 for a link.
        index: ``(C,)`` the node or the link's row; ``vectors``: ``(C, d)`` the space's block [rad].
    """

    space: int
    kind: np.ndarray
    index: np.ndarray
    vectors: np.ndarray


def _candidates(language: GesturalLanguage, space: int, theta: np.ndarray, p: SearchParams) -> Candidates:
    s = language.space(space)
    f = language.forests[s.index]
    nodes = np.flatnonzero(_active_mask(language, s.index, theta, p.activation, p.source))
    kinds = [np.zeros(nodes.size, dtype=np.int64)]
    index = [nodes]
    vectors = [f.values[nodes]]
    lk = language.links[s.index]
    if p.links and lk is not None and s.children is not None:
        a, b = s.children
        left = _active_mask(language, a, theta, p.activation, p.source)
        right = _active_mask(language, b, theta, p.activation, p.source)
        rows = np.flatnonzero(left[lk.left] & right[lk.right])
        kinds.append(np.ones(rows.size, dtype=np.int64))
        index.append(rows)
        vectors.append(
            np.concatenate([language.forests[a].values[lk.left[rows]], language.forests[b].values[lk.right[rows]]], 1)
        )
    V = np.concatenate(vectors)
    K, rows_all = np.concatenate(kinds), np.concatenate(index)
    if V.shape[0] > p.max_candidates:
        th = np.asarray(theta)[s.first : s.last + 1]
        keep = np.argsort(np.linalg.norm(_starts(V, language.params.n_via) - th, axis=1), kind="stable")
        keep = np.sort(keep[: p.max_candidates])
        V, K, rows_all = V[keep], K[keep], rows_all[keep]
    return Candidates(s.index, K, rows_all, V)


@cache
def _basis_matrix(n_via: int, n_samples: int) -> np.ndarray:
    out: np.ndarray = decode(np.eye(n_via), n_via, n_samples)[:, :, 0].T  # (n_samples, n_via)
    return out


def _projected(
    language: GesturalLanguage,
    robot: Robot,
    arm: _Side,
    space: int,
    q: np.ndarray,
    plane: np.ndarray,
    p: SearchParams,
) -> tuple[Candidates, np.ndarray, np.ndarray]:
    """The active candidates of a space on one arm, their normalised projected paths and α."""
    s = language.hierarchy[space]
    n, block = language.params.n_via, slice(s.first, s.last + 1)
    theta = q[arm.q_index] * arm.signs  # the state in the language's coordinates
    c = _candidates(language, space, theta, p)
    # every primitive keeps inside the limits the language was built with; the mirrored motion must keep
    # inside this arm's too, which needs a check (exact: spline extremes) only where they are narrower
    narrower = (arm.lower[block] > language.lower[block]) | (arm.upper[block] < language.upper[block])
    if c.vectors.shape[0] and narrower.any():
        lo, hi = spline_range(c.vectors, n)
        ok = (lo >= arm.lower[block] - LIMIT_TOL).all(1) & (hi <= arm.upper[block] + LIMIT_TOL).all(1)
        c = Candidates(space, c.kind[ok], c.index[ok], c.vectors[ok])
    C = c.vectors.shape[0]
    curves, alpha = np.zeros((C, p.n_samples, 2)), np.full(C, np.inf)
    steps = arm.kin.steps(q, range(s.first, s.last + 1)) if C else None
    if steps is not None:
        cols, *rest = steps
        cols = np.where(cols >= 0, cols - s.first, -1)  # columns of the space's block
        project_candidates(
            np.ascontiguousarray(c.vectors),
            _basis_matrix(n, p.n_samples),
            np.ascontiguousarray(arm.signs[block]),
            cols,
            *rest,
            np.ascontiguousarray(plane),
            curves,
            alpha,
        )
    return c, curves, alpha


# -- search -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Match:
    """One answer of the search.

    Attributes:
        space: the space's name; ``kind``: ``"node"`` or ``"link"``; ``index``: the node or link row.
        side: the arm that executes it.
        F: the metric (dimensionless); ``score``: F with the larger-space bias (the ranking).
        alpha: the projected path's scale factor [1/m].
        vector: ``(d,)`` the primitive in the language's chain coordinates [rad].
        curve: ``(n_samples, 2)`` its normalised projected path.
    """

    space: str
    kind: str
    index: int
    side: str
    F: float
    score: float
    alpha: float
    vector: np.ndarray = field(repr=False)
    curve: np.ndarray = field(repr=False)


class _Side:
    """One arm: its chain (mirrored when needed), signs, kinematics and limits."""

    def __init__(self, language: GesturalLanguage, robot: Robot, side: str) -> None:
        chain = language.hierarchy.chain
        native = chain_side(robot, chain)
        if side == native:
            self.chain, self.signs = tuple(chain), np.ones(len(chain))
        else:
            self.chain, self.signs = mirror_signs(robot, chain)
        self.side = side
        self.kin = ChainKinematics(robot, self.chain, robot.arm(side).wrist_frame)
        joints = {name: (i, n) for name, i, n in robot_joints(robot)}
        for name in self.chain:
            if name not in joints:
                raise UnknownNameError("joint", name, joints, hint=f"robot {robot.name!r}")
            if joints[name][1] != 1:
                raise InvalidInputError(f"chain joint {name!r} is continuous; mimicry needs bounded revolute joints")
        self.q_index = np.array([joints[n][0] for n in self.chain])
        lo = robot.model.lowerPositionLimit[self.q_index]
        hi = robot.model.upperPositionLimit[self.q_index]
        # limits in the language's (canonical) coordinates: a negated joint swaps its bounds
        self.lower = np.where(self.signs > 0, lo, -hi)
        self.upper = np.where(self.signs > 0, hi, -lo)
        model = robot.model
        v = np.array([model.velocityLimit[model.joints[model.getJointId(n)].idx_v] for n in self.chain])
        self.velocity = np.where(np.isfinite(v) & (v > 0), v, np.inf)  # [rad/s]; none given: no limit


def _check_positive(name: str, value: object) -> float:
    """``value`` as a positive finite float, else :class:`InvalidInputError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InvalidInputError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _state(robot: Robot, state: object) -> np.ndarray:
    try:
        q = np.asarray(state, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"state must be a configuration (nq,): {exc}") from exc
    if q.shape != (robot.model.nq,) or not np.isfinite(q).all():
        raise InvalidInputError(f"state must be a finite configuration ({robot.model.nq},) of {robot.name!r}")
    return q


def _searched(language: GesturalLanguage, p: SearchParams) -> list[int]:
    h = language.hierarchy
    if p.spaces is None:
        root = h.root
        return [root.index, *(root.children or ())]
    return [h[name].index for name in p.spaces]


@dataclass(frozen=True)
class MimicResponse:
    """The answer to a perceived 2-D path.

    Attributes:
        best: the primitive executed; ``matches``: the best ones (collision-free ones, with a checker),
            best first (``matches[0] is best``).
        trajectory: the whole motion (state → primitive start, the primitive, → neutral), every joint.
        interval: ``(t0, t1)`` [s] the primitive's part of ``trajectory``.
        input_curve: ``(n_samples, 2)`` the normalised input.
        plane: ``(3, 2)`` the gaze plane's world y and z directions of the executing arm's side.
        skipped: better-ranked matches passed over because their motion collides (with a checker).
    """

    best: Match
    matches: tuple[Match, ...]
    trajectory: JointTrajectory
    interval: tuple[float, float]
    input_curve: np.ndarray = field(repr=False)
    plane: np.ndarray = field(repr=False)
    skipped: int = 0

    def evaluate(self, time: np.ndarray, hand: np.ndarray) -> float:
        """F of a realised hand path ``hand (T, 3)`` [m] at ``time (T,)`` [s], over the primitive's interval.

        E.g. ``Execution.hand_realised[side]`` at ``Execution.planned.time`` of :func:`kinretarget.sim.execute`.

        Raises:
            InvalidInputError: fewer than 4 samples inside the interval.
        """
        t = np.asarray(time, dtype=float)
        H = np.asarray(hand, dtype=float)
        inside = (t >= self.interval[0] - 1e-9) & (t <= self.interval[1] + 1e-9)
        if inside.sum() < 4 or H.shape != (t.size, 3):
            raise InvalidInputError("hand must be (T, 3) with at least 4 samples inside the primitive's interval")
        curve, _ = normalise(time_normalise(project_path(H[inside], self.plane), self.input_curve.shape[0], t[inside]))
        return float(metric(self.input_curve, curve))


def transition(a: np.ndarray, b: np.ndarray, rate: float, speed: float) -> np.ndarray:
    """A minimum-jerk move from configuration ``a`` to ``b``, without ``a``: ``(k, nq)`` at ``rate`` [Hz].

    It lasts the largest joint displacement over ``speed`` [rad/s] (an average speed), at least 0.5 s.
    """
    k = max(round(max(float(np.max(np.abs(b - a))) / speed, 0.5) * rate), 2)
    tau = np.linspace(0.0, 1.0, k + 1)[1:, None]
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    out: np.ndarray = a + (b - a) * s
    return out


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
        self._sides: dict[str, _Side] = {}
        self._cache: OrderedDict[tuple[Any, ...], tuple[Candidates, np.ndarray, np.ndarray]] = OrderedDict()

    def _arm(self, side: str) -> _Side:
        if side not in self._sides:
            self._sides[side] = _Side(self.language, self.robot, side)
        return self._sides[side]

    def _project(
        self, arm: _Side, space: int, q: np.ndarray, plane: np.ndarray, p: SearchParams
    ) -> tuple[Candidates, np.ndarray, np.ndarray]:
        key = (arm.side, space, q.tobytes(), p.activation, p.source, p.links, p.max_candidates, p.n_samples)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        out = _projected(self.language, self.robot, arm, space, q, plane, p)
        if self.cache_size:
            self._cache[key] = out
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return out

    def candidates(
        self, state: np.ndarray, params: SearchParams | None = None
    ) -> list[tuple[str, str, Candidates, np.ndarray, np.ndarray]]:
        """What a search from ``state`` compares the input with, per arm and space searched.

        Returns:
            ``(side, space name, candidates, curves (C, n_samples, 2), alpha (C,))`` per arm and space, in
            search order: the activated primitives (after the mirrored arm's limit check), their normalised
            projected paths and scale factors [1/m] (before the α filter).

        Raises:
            InvalidInputError: a bad state.
        """
        p = SearchParams() if params is None else params
        q = _state(self.robot, state)
        out = []
        for side in p.sides:
            arm = self._arm(side)
            plane = gaze_plane(self.robot, q, side)
            for si in _searched(self.language, p):
                c, curves, alpha = self._project(arm, si, q, plane, p)
                out.append((side, self.language.hierarchy[si].name, c, curves, alpha))
        return out

    def search(
        self,
        trajectory_2d: np.ndarray,
        state: np.ndarray,
        params: SearchParams | None = None,
        *,
        time: np.ndarray | None = None,
        top: int = 5,
    ) -> tuple[list[Match], np.ndarray, dict[str, np.ndarray]]:
        """Feature search: the best ``top`` primitives for a 2-D path, ranked by biased F.

        Args:
            trajectory_2d: ``(T, 2)`` the perceived path in the gaze plane's (y, z) convention (any unit).
            state: ``(nq,)`` the robot's current configuration.
            params: activation, heuristics (default :class:`SearchParams`).
            time: ``(T,)`` the input's time stamps [s]; None: uniform.
            top: how many matches to return.

        Returns:
            The matches (best first), the normalised input curve ``(n_samples, 2)``, the gaze plane per side.

        Raises:
            InvalidInputError: a bad path or state; no primitive activated or left by the α filter.
        """
        language, robot = self.language, self.robot
        p = SearchParams() if params is None else params
        P = _check_path(trajectory_2d)
        q = _state(robot, state)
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
        return [m for _, _, m in best[:top]], target, planes

    # -- response ---------------------------------------------------------------------------------------
    def is_free(self, configurations: np.ndarray) -> bool:
        """Whether every configuration ``(N, nq)`` is free of self-collision (True without a checker)."""
        if self.collision is None:
            return True
        return not bool(self.collision.in_collision_batch(np.asarray(configurations, dtype=float)).any())

    def _arm_of(self, match: Match) -> tuple[_Side, KinematicSpace]:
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
        _check_positive("rate", rate)
        q0 = _state(self.robot, state)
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
        q = _state(self.robot, state)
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
        _check_positive("rate", rate)
        _check_positive("speed", speed)
        robot = self.robot
        q0 = _state(robot, state)
        neutral = np.asarray(robot.q_neutral, dtype=float)
        # with a checker, more of the ranking is searched: answers whose motion collides are passed over
        ranked, target, planes = self.search(
            trajectory_2d, state, params, time=time, top=top if self.collision is None else _CHECKED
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
) -> tuple[list[Match], np.ndarray, dict[str, np.ndarray]]:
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

"""Kinematic spaces (004 §3.4.2, Fig. 3-3): a binary hierarchy of consecutive sub-chains.

A kinematic space J(x:y) is the workspace of joints x..y of a chain (1-based in names, as the thesis
writes them); its encoded trajectories are a contiguous block of an encoded vector, of dimension
d = (y - x + 1) · n_via. The hierarchy is a full binary tree whose leaves are the single joints and whose
root is the whole chain, so a chain of J joints has 2J - 1 spaces (15 for the thesis's 8 joints).

**Grouping.** The chain is cut into consecutive groups that respect the morphology (cog's 8-joint chain:
3-joint torso, 3-joint shoulder, elbow + wrist, :func:`cog_chain`). Every group is a space of its own:

- a space spanning several groups splits at the group boundary that balances the two halves best
  (fewest joints difference; on a tie, the earlier boundary);
- a space inside one group splits into its first ceil(n/2) joints and the rest.

For the cog chain this gives J(1:8) = J(1:3) + J(4:8), J(4:8) = J(4:6) + J(7:8), J(1:3) = J(1:2) + J(3:3),
J(4:6) = J(4:5) + J(6:6), J(7:8) = J(7:7) + J(8:8): 8 single joints and 7 compound spaces, 15 in all.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.options import SIDES, Side, choice

__all__ = ["KinematicSpace", "SpaceHierarchy", "cog_chain"]


def cog_chain(side: Side = "right") -> tuple[tuple[str, ...], tuple[int, ...]]:
    """The 8-joint torso-arm chain of 004 §3.2 on the project's ``cog`` robot, and its grouping.

    Hips to wrist: torso_yaw, torso_pitch, torso_roll, S_shoulder_pitch, S_shoulder_roll,
    S_shoulder_yaw, S_elbow, S_wrist_pitch (S = ``side``; the last wrist joint, S_wrist_roll, is not
    used); groups (3, 3, 2): torso, shoulder, elbow + wrist.

    Raises:
        UnknownNameError: ``side`` is not ``"left"`` or ``"right"``.
    """
    side = choice("side", side, SIDES)
    arm = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_pitch")
    return ("torso_yaw", "torso_pitch", "torso_roll", *(f"{side}_{j}" for j in arm)), (3, 3, 2)


@dataclass(frozen=True)
class KinematicSpace:
    """One kinematic space J(first+1 : last+1) of a chain.

    Attributes:
        index: its position in :attr:`SpaceHierarchy.spaces`.
        first: chain index of its first joint (0-based); ``last``: of its last joint (inclusive).
        joints: the joint names.
        children: indices of its two sub-spaces (first half, second half), or None for a single joint.
        parent: index of the space it is half of, or None for the whole chain.
    """

    index: int
    first: int
    last: int
    joints: tuple[str, ...]
    children: tuple[int, int] | None
    parent: int | None

    @property
    def name(self) -> str:
        """``"J(x:y)"`` with 1-based joint numbers, as in the thesis."""
        return f"J({self.first + 1}:{self.last + 1})"

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self.last - self.first + 1

    @property
    def is_leaf(self) -> bool:
        """True for a single-joint space."""
        return self.children is None

    def dimension(self, n_via: int) -> int:
        """d = joints × via points."""
        return self.n_joints * n_via

    def columns(self, n_via: int) -> slice:
        """Its block of columns in an encoded vector of the whole chain."""
        return slice(self.first * n_via, (self.last + 1) * n_via)


def _groups(chain: tuple[str, ...], grouping: Sequence[int] | Sequence[Sequence[str]] | None) -> tuple[int, ...]:
    J = len(chain)
    if grouping is None:
        return (J,)
    if isinstance(grouping, (str, bytes)) or not isinstance(grouping, (Sequence, np.ndarray)) or not len(grouping):
        raise InvalidInputError(
            f"grouping must be a non-empty sequence of group sizes or of joint-name lists, got {grouping!r}"
        )
    items = list(grouping)
    if all(isinstance(g, (int, np.integer)) and not isinstance(g, bool) for g in items):
        sizes = tuple(int(g) for g in items)  # type: ignore[call-overload]
        if any(s < 1 for s in sizes) or sum(sizes) != J:
            raise InvalidInputError(f"group sizes {list(sizes)} must be positive and add up to the chain's {J} joints")
        return sizes
    sizes_list = []
    k = 0
    for g in items:
        if isinstance(g, str) or not isinstance(g, (Sequence, np.ndarray)) or not len(g):
            raise InvalidInputError(f"each group must be a non-empty list of joint names, got {g!r}")
        for name in g:
            if k >= J or chain[k] != name:
                expected = chain[k] if k < J else "nothing (the chain has ended)"
                raise InvalidInputError(
                    f"groups must cut the chain into consecutive runs in chain order: joint {name!r} is where "
                    f"{expected!r} is expected (chain: {', '.join(chain)})"
                )
            k += 1
        sizes_list.append(len(g))
    if k != J:
        raise InvalidInputError(f"the groups cover {k} of the chain's {J} joints; missing: {', '.join(chain[k:])}")
    return tuple(sizes_list)


@dataclass(frozen=True)
class SpaceHierarchy:
    """The kinematic spaces of a chain, children before parents (the root, the whole chain, last).

    Build with :meth:`build`.

    Attributes:
        chain: the joint names.
        groups: group sizes (consecutive joints), see the module docstring.
        spaces: every space; ``spaces[k].index == k``.
    """

    chain: tuple[str, ...]
    groups: tuple[int, ...]
    spaces: tuple[KinematicSpace, ...]

    @classmethod
    def build(
        cls, chain: Sequence[str], grouping: Sequence[int] | Sequence[Sequence[str]] | None = None
    ) -> SpaceHierarchy:
        """The hierarchy of ``chain`` cut into ``grouping`` (group sizes or lists of joint names; None: one group).

        Raises:
            InvalidInputError: an empty chain, repeated joints, groups that do not cut the chain in order.
        """
        if isinstance(chain, str) or not isinstance(chain, (Sequence, np.ndarray)) or not len(chain):
            raise InvalidInputError(f"chain must be a non-empty sequence of joint names, got {chain!r}")
        names = tuple(str(n) for n in chain)
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InvalidInputError(f"chain joints must be unique; repeated: {', '.join(dup)}")
        sizes = _groups(names, grouping)
        bounds = set(np.cumsum(sizes)[:-1].tolist())  # chain index where a new group starts
        spaces: list[KinematicSpace] = []

        def split(first: int, last: int) -> int:
            inner = sorted(b for b in bounds if first < b <= last)
            if inner:
                # the boundary that balances the halves best; min() keeps the earliest on a tie
                cut = min(inner, key=lambda b: abs((b - first) - (last + 1 - b)))
            else:
                cut = first + (last - first + 2) // 2
            children = None
            if last > first:
                children = (split(first, cut - 1), split(cut, last))
            spaces.append(KinematicSpace(len(spaces), first, last, names[first : last + 1], children, None))
            return len(spaces) - 1

        split(0, len(names) - 1)
        parents: dict[int, int] = {}
        for s in spaces:
            if s.children:
                parents.update({c: s.index for c in s.children})
        final = tuple(
            KinematicSpace(s.index, s.first, s.last, s.joints, s.children, parents.get(s.index)) for s in spaces
        )
        return cls(names, sizes, final)

    def __len__(self) -> int:
        return len(self.spaces)

    def __iter__(self) -> Iterator[KinematicSpace]:
        return iter(self.spaces)

    @property
    def root(self) -> KinematicSpace:
        """The whole chain."""
        return self.spaces[-1]

    @property
    def names(self) -> tuple[str, ...]:
        """The spaces' names, ``"J(x:y)"``."""
        return tuple(s.name for s in self.spaces)

    def __getitem__(self, key: int | str) -> KinematicSpace:
        """A space by index or by name (``"J(4:6)"``).

        Raises:
            UnknownNameError: no such space.
        """
        if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            if not -len(self.spaces) <= int(key) < len(self.spaces):
                raise UnknownNameError("kinematic space", str(key), self.names, hint=f"there are {len(self.spaces)}")
            return self.spaces[int(key)]
        for s in self.spaces:
            if s.name == key:
                return s
        raise UnknownNameError("kinematic space", str(key), self.names)

    def to_dict(self) -> dict[str, Any]:
        """Chain and groups (the spaces follow from them)."""
        return {"chain": list(self.chain), "groups": list(self.groups)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SpaceHierarchy:
        """The hierarchy :meth:`to_dict` described."""
        return cls.build(d["chain"], [int(g) for g in d["groups"]])

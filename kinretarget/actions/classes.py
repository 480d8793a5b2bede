"""From Viterbi state paths to primitives and classes (001 §II-A, after [16]).

Each sequence's Viterbi path on λM, its runs collapsed (``s1 s1 s2 s2 s2 s3 -> s1 s2 s3``), is a string
of states. The longest common substrings of every pair of strings are the *primitives* shared by
sequences; a stretch of a string that no primitive covers is a primitive of its own, unique to that
sequence. In the *primitive graph* the nodes are primitives and two are linked when they appear together
in a string (both are substrings of it: a push of 30 cm contains the primitive it shares with one of
20 cm and the longer one it shares with one of 40 cm, which overlap); the classes are the connected
components, and each string is a path of the graph.

One case 001 leaves open: its Fig. 3 starts every action with primitive 1, a few frames at the origin
before the direction shows, which links every class into one component. A primitive of *origin states*
(the learner's: states whose frames lie, on average, within the first θ of arc) that appears only at the
start of strings, and without which the strings it starts (those with other primitives) fall in two or
more components, is a *common start*: it is left out of the graph, and a string of common starts only
belongs to no class. Only origin states qualify: a push that leaves its class's path after a few states
is split from it by no rule here, it stays in the class whose states it shares.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["PrimitiveGraph", "find_primitives", "longest_common_substring", "occurrences", "primitive_graph",
           "state_changes"]  # fmt: skip

String = tuple[int, ...]


def state_changes(path: object) -> String:
    """The state path ``(n,)`` with its runs collapsed: one entry per change of state."""
    p = np.asarray(path, dtype=int).ravel()
    if p.size == 0:
        return ()
    keep = np.concatenate([[True], p[1:] != p[:-1]])
    return tuple(p[keep].tolist())


def longest_common_substring(a: Sequence[int], b: Sequence[int]) -> String:
    """The longest contiguous run of states that ``a`` and ``b`` share (dynamic programming, O(mn));
    of several as long, the first in ``a``. Empty when they share no state."""
    best, end = 0, 0
    previous = [0] * (len(b) + 1)
    for i, x in enumerate(a):
        current = [0] * (len(b) + 1)
        for j, y in enumerate(b):
            if x == y:
                current[j + 1] = previous[j] + 1
                if current[j + 1] > best:
                    best, end = current[j + 1], i + 1
        previous = current
    return tuple(a[end - best : end])


def find_primitives(
    strings: Sequence[String], lcs: Callable[[String, String], String] = longest_common_substring
) -> list[String]:
    """The common substrings of every pair of distinct strings, each once, longest first (ties in the
    order found); ``lcs`` computes one pair's longest (a cache can be passed).

    A pair gives its longest common substring, then, as [16], the longest of what is left of both once
    it is cut out, and so on until they share no state: a push of 30 cm whose path left the one of 20 cm
    for a state and came back shares both stretches with it, not only the longer.
    """
    unique = list(dict.fromkeys(strings))
    found: dict[String, None] = {}
    for i, a in enumerate(unique):
        for b in unique[i + 1 :]:
            for common in _common_pieces(a, b, lcs):
                found[common] = None
    return sorted(found, key=len, reverse=True)


def _common_pieces(a: String, b: String, lcs: Callable[[String, String], String]) -> list[String]:
    """The longest common substring of ``a`` and ``b``, then those of the pieces left, until none."""
    out: list[String] = []
    pieces_a, pieces_b = [a], [b]
    while True:
        best: tuple[String, int, int] = ((), -1, -1)
        for i, x in enumerate(pieces_a):
            for j, y in enumerate(pieces_b):
                common = lcs(x, y)
                if len(common) > len(best[0]):
                    best = (common, i, j)
        common, i, j = best
        if not common:
            return out
        out.append(common)
        pieces_a[i : i + 1] = _cut(pieces_a[i], common)
        pieces_b[j : j + 1] = _cut(pieces_b[j], common)


def _cut(string: String, piece: String) -> list[String]:
    """``string`` without the first occurrence of ``piece``: the non-empty parts before and after it."""
    k = _starts(string, piece)[0]
    return [part for part in (string[:k], string[k + len(piece) :]) if part]


def _starts(string: String, piece: String) -> list[int]:
    """Where ``piece`` occurs in ``string`` (start indices)."""
    n = len(piece)
    return [i for i in range(len(string) - n + 1) if string[i : i + n] == piece]


def occurrences(string: String, primitives: list[String]) -> dict[int, list[int]]:
    """Primitive -> where it occurs in ``string`` (start indices; indices into ``primitives``); each
    maximal stretch no primitive covers is appended to ``primitives`` as a new one (the list grows)."""
    found: dict[int, list[int]] = {}
    covered = [False] * len(string)
    for k, p in enumerate(primitives):
        where = _starts(string, p)
        if where:
            found[k] = where
            for i in where:
                covered[i : i + len(p)] = [True] * len(p)
    i = 0
    while i < len(string):
        if covered[i]:
            i += 1
            continue
        j = i
        while j < len(string) and not covered[j]:
            j += 1
        piece = string[i:j]
        k = primitives.index(piece) if piece in primitives else len(primitives)
        if k == len(primitives):
            primitives.append(piece)
        found.setdefault(k, []).append(i)
        i = j
    return found


def _components(n: int, groups: list[list[int]]) -> list[int]:
    """The connected component of each of ``n`` nodes, each group linking its members (union-find),
    numbered by their smallest node."""
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for group in groups:
        for a in group[1:]:
            ra, rb = root(group[0]), root(a)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    return [root(i) for i in range(n)]


@dataclass(frozen=True)
class PrimitiveGraph:
    """The primitives of a set of strings and the classes they form.

    Attributes:
        primitives: the primitives (strings of states): the pairs' longest common substrings, then the
            stretches unique to one string.
        members: the primitives that appear in each string (indices into :attr:`primitives`), in order
            of their first appearance.
        common_starts: the primitives left out as common starts (module docstring).
        components: the component of each primitive (``-1`` for a common start).
        classes: the component of each string (``-1``: only common starts).
    """

    primitives: tuple[String, ...]
    members: tuple[tuple[int, ...], ...]
    common_starts: frozenset[int]
    components: tuple[int, ...]
    classes: tuple[int, ...]

    @property
    def links(self) -> frozenset[tuple[int, int]]:
        """The graph's edges: pairs of primitives (smaller first) that appear together in a string."""
        return frozenset(
            (min(a, b), max(a, b)) for m in self.members for a in m for b in m
            if a != b and a not in self.common_starts and b not in self.common_starts
        )  # fmt: skip


def _common_starts(members: list[list[int]], where: list[dict[int, list[int]]], eligible: list[bool]) -> frozenset[int]:
    """The primitives that are common starts (module docstring); ``eligible``: made of origin states."""
    n = len(eligible)
    only_first = {k for w in where for k in w if eligible[k]}
    only_first -= {k for w in where for k, at in w.items() if any(i > 0 for i in at)}
    out = set()
    for p in only_first:
        groups = [[q for q in m if q != p] for m in members if p in m]
        groups = [g for g in groups if g]
        others = [[q for q in m if q != p] for m in members if p not in m]
        component = _components(n, groups + others)
        if len({component[g[0]] for g in groups}) >= 2:
            out.add(p)
    return frozenset(out)


def _in_order(where: dict[int, list[int]], primitives: list[String]) -> list[int]:
    """The primitives of ``where`` by their first position in the string, longest first at a position."""
    return sorted(where, key=lambda k: (min(where[k]), -len(primitives[k])))


def primitive_graph(
    strings: Sequence[String],
    lcs: Callable[[String, String], String] = longest_common_substring,
    origin_states: frozenset[int] | None = None,
) -> PrimitiveGraph:
    """The primitives, graph and classes of ``strings`` (non-empty strings of states; module docstring).

    Args:
        strings: the state strings.
        lcs: the longest common substring of two strings (a cache can be passed).
        origin_states: the states a common start may be made of (``None``: any).
    """
    primitives = find_primitives(strings, lcs)
    where = [occurrences(s, primitives) for s in strings]
    members = [_in_order(w, primitives) for w in where]
    n = len(primitives)
    eligible = [origin_states is None or set(p) <= origin_states for p in primitives]
    starts = _common_starts(members, where, eligible)
    component = _components(n, [[p for p in m if p not in starts] for m in members])
    components = tuple(-1 if p in starts else component[p] for p in range(n))
    classes = tuple(next((components[p] for p in m if p not in starts), -1) for m in members)
    return PrimitiveGraph(tuple(primitives), tuple(tuple(m) for m in members), starts, components, classes)

"""NUSM, the non-uniform scale mapping (003 §4.4): a transformation between the shapes of two reachable spaces.

In spherical coordinates about the shoulder: polar angle ``beta`` from a pole, azimuth ``alpha`` about it.
The pole is the direction both arms reach that lies deepest inside both sets of reached directions
(:func:`common_pole`), so that the sets are as star-shaped about it as they can be.

1. *Directions.* Per azimuth, how far from the pole each arm's reached directions extend,
   ``beta_d(alpha)`` and ``beta_i(alpha)`` (the run of reached table directions that starts at the pole,
   smoothed over azimuths). Where the imitator's extends less far (behind its back, across its chest),
   polar angles up to ``knee * beta_i`` are kept and ``[knee * beta_i, beta_d]`` is compressed linearly
   onto ``[knee * beta_i, beta_i]``; elsewhere the direction is kept. Motion towards where the imitator
   cannot go is squeezed into its reach rather than flattened onto its boundary.
2. *Distances.* Along the mapped direction ``u``, the demonstrator's reachable radial interval
   ``[r_in_d, r_out_d]`` (of its own direction) is mapped affinely onto the imitator's
   ``[r_in_i(u), r_out_i(u)]``, shrunk by ``shrink`` cells at each end. Both come from ray-marching the
   grids along a table of directions, lightly smoothed (ray marching quantises a reach to cells) and
   interpolated bilinearly; table directions a grid does not reach borrow from the nearest one it does.
3. *Exact fallback.* Where the reach is not smooth (the edge of the reached directions, holes along a
   ray) the smooth map can miss the reachable cells. Those points are placed at the same fraction of the
   reachable *length* along their exact ray (the affine map again when the ray's reachable set is one
   interval); a direction the imitator does not reach at all first moves to the edge of the reached
   directions (bisection towards the nearest reached table direction).
4. *Snap* to the nearest reachable imitator cell (:meth:`~kinretarget.grids.mappings.GridMapping.map`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from kinretarget.errors import InvalidInputError
from kinretarget.grids.mappings import GridMapping
from kinretarget.grids.reach import ReachGrid, as_points
from kinretarget.grids.spec import NusmParams

__all__ = [
    "DirectionTable",
    "NonUniformScaleMapping",
    "NusmDetail",
    "Spherical",
    "common_pole",
    "from_spherical",
    "pole_frame",
    "sphere_directions",
    "to_spherical",
]


class Spherical(NamedTuple):
    """Points in spherical coordinates about a pole (:func:`to_spherical`)."""

    r: np.ndarray
    """Radius ``(N,)`` [m]."""
    alpha: np.ndarray
    """Azimuth ``(N,)`` [rad]."""
    beta: np.ndarray
    """Polar angle from the pole ``(N,)`` [rad]."""


def to_spherical(p: np.ndarray, frame: np.ndarray) -> Spherical:
    """Radius [m], azimuth ``alpha`` and polar angle ``beta`` [rad] of points ``(N, 3)`` about a pole.

    Args:
        p: shoulder-frame points [m].
        frame: rows ``e1, e2, c``: the pole ``c`` and two unit vectors perpendicular to it
            (``alpha = atan2(p . e2, p . e1)``, ``beta`` the angle from ``c``).
    """
    local = p @ frame.T
    r = np.linalg.norm(p, axis=1)
    beta = np.arccos(np.clip(local[:, 2] / np.maximum(r, 1e-300), -1.0, 1.0))
    alpha = np.arctan2(local[:, 1], local[:, 0])
    return Spherical(r, alpha, beta)


def from_spherical(r: np.ndarray, alpha: np.ndarray, beta: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Shoulder-frame points ``(N, 3)`` [m] from :func:`to_spherical` coordinates."""
    sb = np.sin(beta)
    local = np.stack([sb * np.cos(alpha), sb * np.sin(alpha), np.cos(beta)], axis=1)
    out: np.ndarray = r[:, None] * (local @ frame)
    return out


def pole_frame(pole: np.ndarray) -> np.ndarray:
    """The frame ``(e1, e2, c)`` of a pole ``c``: ``e1`` is the world's up (or, for a vertical pole,
    forward) direction made perpendicular to ``c``."""
    c = np.asarray(pole, dtype=float) / np.linalg.norm(pole)
    ref = np.array([0.0, 0.0, 1.0]) if abs(c[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = ref - (ref @ c) * c
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(c, e1), c])


def sphere_directions(n: int) -> np.ndarray:
    """``n`` nearly uniform unit directions ``(n, 3)`` (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5.0**0.5) * k
    rho = np.sqrt(1.0 - z**2)
    out: np.ndarray = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
    return out


def common_pole(demo: ReachGrid, imit: ReachGrid, n: int = 3000) -> np.ndarray:
    """The direction both arms reach that lies deepest inside both sets of reached directions.

    Among ``n`` lattice directions reached by both grids, the one farthest (in angle) from every
    direction either grid does not reach; the lateral axis if both reach every direction.
    """
    u = sphere_directions(n)
    hit_d, hit_i = demo.reach_along(u).hit, imit.reach_along(u).hit
    both = hit_d & hit_i
    if not both.any():
        raise InvalidInputError(
            f"{demo!r} and {imit!r} reach no common direction from the shoulder; NUSM needs at least one"
        )
    if both.all():
        return np.array([0.0, 1.0 if demo.side == "left" else -1.0, 0.0])
    depth, _ = cKDTree(u[~both]).query(u[both])
    out: np.ndarray = u[both][np.argmax(depth)]
    return out


def _smooth(table: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """A 3 x 3 average over the valid neighbours of each entry of an ``(A, B)`` table, periodic in ``A``.

    Ray marching quantises a reach to the cells a ray crosses; the average removes that staircase so
    that the mapping moves smoothly with the direction.
    """
    num = np.zeros_like(table)
    den = np.zeros_like(table)
    v = valid.astype(float)
    padded_t = np.pad(table * v, ((0, 0), (1, 1)))
    padded_v = np.pad(v, ((0, 0), (1, 1)))
    for da in (-1, 0, 1):
        for db in (0, 1, 2):
            num += np.roll(padded_t, da, axis=0)[:, db : db + table.shape[1]]
            den += np.roll(padded_v, da, axis=0)[:, db : db + table.shape[1]]
    out: np.ndarray = np.where(valid, num / np.maximum(den, 1.0), table)
    return out


@dataclass(frozen=True)
class DirectionTable:
    """A grid's reach per tabulated direction about a pole, and per azimuth its polar extent.

    Directions are ``alpha_k = -pi + 2 pi k / A`` (periodic) by ``beta_j = pi j / (B - 1)`` in the
    coordinates of :func:`to_spherical` about ``frame``.

    Attributes:
        frame: rows ``e1, e2, c`` (pole ``c``) in the shoulder frame.
        alpha: azimuths ``(A,)`` [rad]; ``beta``: polar angles ``(B,)`` [rad].
        r_in, r_out: smallest and largest reachable distance per direction ``(A, B)`` [m], ray-marched
            (0 where ``hit`` is false).
        hit: whether the ray reaches any reachable cell ``(A, B)``.
        beta_edge: per azimuth, the polar angle where the run of reached directions that starts at the
            pole ends ``(A,)`` [rad] (lightly smoothed over azimuths).
    """

    frame: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    r_in: np.ndarray
    r_out: np.ndarray
    hit: np.ndarray
    beta_edge: np.ndarray

    @staticmethod
    def build(grid: ReachGrid, frame: np.ndarray, azimuth_steps: int, polar_steps: int) -> DirectionTable:
        """Ray-march ``grid`` along every table direction (steps of a quarter cell)."""
        alpha = -np.pi + 2.0 * np.pi * np.arange(azimuth_steps) / azimuth_steps
        beta = np.linspace(0.0, np.pi, polar_steps)
        A, B = np.meshgrid(alpha, beta, indexing="ij")
        reach = grid.reach_along(from_spherical(np.ones(A.size), A.ravel(), B.ravel(), frame))
        hit = reach.hit.reshape(A.shape)
        if not hit.any():
            raise InvalidInputError(f"{grid!r} reaches no direction: it has no usable reachable cells")
        # the run of reached directions from the pole outwards: where it stops, half a step before the miss
        run = np.cumprod(hit, axis=1).sum(axis=1)
        step = beta[1] - beta[0]
        edge = np.where(run >= polar_steps, np.pi, np.maximum(run - 0.5, 0.0) * step)
        # smoothed over +-5 azimuth steps: a cliff in the edge would make the warp jump with the azimuth
        weights = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0])
        edge = sum(w * np.roll(edge, k - 5) for k, w in enumerate(weights)) / weights.sum()
        return DirectionTable(frame, alpha, beta, reach.r_in.reshape(A.shape), reach.r_out.reshape(A.shape), hit, edge)

    @cached_property
    def _hit_directions(self) -> tuple[np.ndarray, cKDTree]:
        A, B = np.meshgrid(self.alpha, self.beta, indexing="ij")
        u = from_spherical(np.ones(int(self.hit.sum())), A[self.hit], B[self.hit], self.frame)
        return u, cKDTree(u)

    @cached_property
    def _filled(self) -> tuple[np.ndarray, np.ndarray]:
        """``r_in``, ``r_out`` smoothed, and borrowed from the nearest reached direction where not reached."""
        r_in, r_out = _smooth(self.r_in, self.hit), _smooth(self.r_out, self.hit)
        if not self.hit.all():
            A, B = np.meshgrid(self.alpha, self.beta, indexing="ij")
            miss = ~self.hit
            u = from_spherical(np.ones(int(miss.sum())), A[miss], B[miss], self.frame)
            _, k = self._hit_directions[1].query(u)
            r_in[miss], r_out[miss] = r_in[self.hit][k], r_out[self.hit][k]
        return r_in, r_out

    def nearest_reached(self, u: np.ndarray) -> np.ndarray:
        """The reached table direction nearest to each unit direction ``(M, 3)``."""
        dirs, tree = self._hit_directions
        _, k = tree.query(u)
        out: np.ndarray = dirs[k]
        return out

    def polar_edge(self, alpha: np.ndarray) -> np.ndarray:
        """:attr:`beta_edge` [rad] at azimuths ``alpha`` (linear, periodic interpolation)."""
        n = self.alpha.size
        f = (alpha - self.alpha[0]) / (2.0 * np.pi / n)
        i0 = np.floor(f).astype(np.int64)
        w = f - i0
        out: np.ndarray = (1.0 - w) * self.beta_edge[i0 % n] + w * self.beta_edge[(i0 + 1) % n]
        return out

    def radial(self, alpha: np.ndarray, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reachable radial interval ``(r_in, r_out)`` [m] along directions ``(alpha, beta)``.

        Bilinear in the smoothed, filled tables (periodic in ``alpha``).
        """
        n = self.alpha.size
        fa = (alpha - self.alpha[0]) / (2.0 * np.pi / n)
        a0 = np.floor(fa).astype(np.int64)
        wa = fa - a0
        i0, i1 = a0 % n, (a0 + 1) % n
        fb = beta / (self.beta[1] - self.beta[0])
        j0 = np.clip(np.floor(fb).astype(np.int64), 0, self.beta.size - 2)
        wb = np.clip(fb - j0, 0.0, 1.0)
        r_in, r_out = self._filled

        def bilinear(t: np.ndarray) -> np.ndarray:
            out: np.ndarray = (1.0 - wa) * ((1.0 - wb) * t[i0, j0] + wb * t[i0, j0 + 1]) + wa * (
                (1.0 - wb) * t[i1, j0] + wb * t[i1, j0 + 1]
            )
            return out

        return bilinear(r_in), bilinear(r_out)


@dataclass(frozen=True)
class NusmDetail:
    """The steps of NUSM for a batch (``(N,)`` each unless said).

    Attributes:
        p_mapped: the mapped points ``(N, 3)`` [m] (imitator shoulder frame).
        beta: polar angle of the demonstrator point about the pole [rad].
        beta_warped: polar angle after the direction warp [rad] (the azimuth is kept).
        fraction: the point's place in the demonstrator's radial reach along its direction (0 at
            ``r_in``, 1 at ``r_out``).
        exact: the smooth map missed the imitator's reachable cells and the point was placed by the exact
            ray profile instead.
        projected: the warped direction reaches nothing on the imitator: the point was moved to the edge
            of the reached directions (towards the nearest reached table direction).
    """

    p_mapped: np.ndarray
    beta: np.ndarray
    beta_warped: np.ndarray
    fraction: np.ndarray
    exact: np.ndarray
    projected: np.ndarray


_BATCH = 4096  # points per batch of ray profiles (memory: batch x samples per ray)
_BISECTIONS = 6  # steps of the search for the edge of the reached directions (the arc / 64)


class NonUniformScaleMapping(GridMapping):
    """NUSM (003 §4.4): direction-wise normalisation between the shapes of the two reachable spaces.

    See the module docstring for the transformation.

    Attributes:
        params: the NUSM parameters.
        frame: rows ``e1, e2, pole`` of the spherical coordinates (:func:`common_pole`).
        demo_table, imit_table: the grids' direction tables about the pole.
    """

    name = "nusm"

    def __init__(self, demo: ReachGrid, imit: ReachGrid, params: NusmParams | None = None) -> None:
        super().__init__(demo, imit)
        if params is not None and not isinstance(params, NusmParams):
            raise InvalidInputError(f"params must be NusmParams, got {type(params).__name__}")
        self.params = NusmParams() if params is None else params
        self.frame = pole_frame(common_pole(demo, imit))
        self.demo_table = DirectionTable.build(demo, self.frame, self.params.azimuth_steps, self.params.polar_steps)
        self.imit_table = DirectionTable.build(imit, self.frame, self.params.azimuth_steps, self.params.polar_steps)

    @property
    def pole(self) -> np.ndarray:
        """The pole of the spherical coordinates, a unit direction in the shoulder frame."""
        out: np.ndarray = self.frame[2]
        return out

    def warp_directions(self, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
        """Polar angles [rad] of the mapped directions (step 1); azimuths are kept."""
        b_d = self.demo_table.polar_edge(alpha)
        b_i = self.imit_table.polar_edge(alpha)
        knee = self.params.knee * b_i
        squeeze = (b_i < b_d) & (beta > knee)
        span = np.maximum(b_d - knee, 1e-9)
        squeezed = knee + (np.minimum(beta, b_d) - knee) * (b_i - knee) / span
        out: np.ndarray = np.where(squeeze, squeezed, beta)
        return out

    def transform(self, p_shoulder_demo: np.ndarray) -> np.ndarray:
        return self.detail(p_shoulder_demo).p_mapped

    def detail(self, p_shoulder_demo: Any) -> NusmDetail:
        """The transformation of demonstrator points ``(N, 3)`` [m], with its intermediate steps."""
        P, _ = as_points(p_shoulder_demo, "p_shoulder_demo")
        n = P.shape[0]
        out = NusmDetail(np.empty((n, 3)), np.empty(n), np.empty(n), np.empty(n), np.zeros(n, bool), np.zeros(n, bool))
        for s in range(0, n, _BATCH):
            self._detail_batch(P[s : s + _BATCH], out, slice(s, s + _BATCH))
        return out

    def _edge_directions(self, u: np.ndarray) -> np.ndarray:
        """Unit directions ``(M, 3)`` the imitator does not reach, moved to the edge of its reached ones.

        Bisection on the great-circle arc towards the nearest reached table direction: the first reached
        direction on the arc, to 1/64 of it.
        """
        target = self.imit_table.nearest_reached(u)
        lo = np.zeros(u.shape[0])  # not reached
        hi = np.ones(u.shape[0])  # reached
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            v = (1.0 - mid)[:, None] * u + mid[:, None] * target
            v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
            hit = self.imit.ray_profile(v)[1].any(axis=1)
            hi = np.where(hit, mid, hi)
            lo = np.where(hit, lo, mid)
        v = (1.0 - hi)[:, None] * u + hi[:, None] * target
        out: np.ndarray = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
        return out

    def _detail_batch(self, P: np.ndarray, out: NusmDetail, where: slice) -> None:
        r, alpha, beta = to_spherical(P, self.frame)
        beta_w = self.warp_directions(alpha, beta)
        u = from_spherical(np.ones(P.shape[0]), alpha, beta_w, self.frame)
        # 2. the affine radial map between the smoothed reach tables
        d_in, d_out = self.demo_table.radial(alpha, beta)
        i_in, i_out = self.imit_table.radial(alpha, beta_w)
        fraction = np.clip((r - d_in) / np.maximum(d_out - d_in, 1e-9), 0.0, 1.0)
        shrink = self.params.shrink * self.imit.resolution
        lo = i_in + shrink
        hi = np.maximum(i_out - shrink, lo)
        mapped = (lo + fraction * (hi - lo))[:, None] * u
        # 3. the tables are smooth where the reach is not (its edges, holes along a ray): points the smooth
        #    map leaves outside are placed at the same fraction of the reachable length along their ray
        miss = np.flatnonzero(~self.imit.contains(mapped))
        projected = np.zeros(P.shape[0], dtype=bool)
        if miss.size:
            v = u[miss]
            ri, hit = self.imit.ray_profile(v)
            none = ~hit.any(axis=1)
            if none.any():
                v[none] = self._edge_directions(v[none])
                hit[none] = self.imit.ray_profile(v[none])[1]
                projected[miss[none]] = True
            mapped[miss] = self._along_ray(fraction[miss], v, ri, hit)
        exact = np.zeros(P.shape[0], dtype=bool)
        exact[miss] = True
        out.p_mapped[where] = mapped
        out.beta[where] = beta
        out.beta_warped[where] = beta_w
        out.fraction[where] = fraction
        out.exact[where] = exact
        out.projected[where] = projected

    def _along_ray(self, fraction: np.ndarray, u: np.ndarray, r: np.ndarray, hit: np.ndarray) -> np.ndarray:
        """Points at ``fraction`` of the reachable length along rays ``u`` with profiles ``(r, hit)``.

        Each sample stands for a segment of one step centred on it; on a ray whose reachable set is one
        interval this is the affine map onto ``[r_in, r_out]``, shrunk by ``shrink`` cells at each end.
        """
        h = r[1] - r[0]
        cum = h * np.cumsum(hit, axis=1)
        total = cum[:, -1]
        margin = np.minimum(self.params.shrink * self.imit.resolution, 0.5 * total)
        length = np.clip(fraction * total, margin, total - margin)
        k = np.argmax(hit & (cum >= length[:, None] - 1e-12), axis=1)
        rows = np.arange(u.shape[0])
        radius = r[k] + 0.5 * h - (cum[rows, k] - length)
        mapped = radius[:, None] * u
        # a point between samples may cross into an unreachable neighbour cell: the sample itself is not
        off = ~self.imit.contains(mapped)
        mapped[off] = r[k[off], None] * u[off]
        out: np.ndarray = mapped
        return out

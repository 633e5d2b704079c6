"""Convex polytopes in halfspace form and zonotopes, on scipy (HiGHS LPs) and pycddlib.

Generic set machinery for invariant-set and tube MPC work (no vehicle knowledge here).

* :class:`Polytope` is ``{x : A x <= b}`` (H-representation).  Every optimisation is one
  ``scipy.optimize.linprog(method="highs")`` call: support function, redundancy removal,
  Chebyshev ball, containment, emptiness.  Vertex enumeration (for volumes, plots and vertex
  maps in tests) uses pycddlib (``cdd``, from ``pycddlib-standalone``: SURVEY §3) and is only
  meant for low dimension (say n <= 6) and bounded sets.
* :class:`Zonotope` is ``{c + G xi : |xi|_inf <= 1}``: boxes, segments, their linear images and
  Minkowski sums, with a closed-form support function ``h(d) = d'c + |G' d|_1``.  Disturbance
  sets are zonotopes here, because the tightenings of robust invariant sets and tubes need only
  support functions of linear maps of sums of them, which stay exact and cheap.

Why our own class and not the ``polytope`` package: SURVEY §3 found ``polytope`` 0.2.5 stops a
4-D invariant-set recursion one step early and returns a set that is **not invariant**; here the
stopping rule is an LP redundancy test with an explicit tolerance and the result is checked.

Tolerances: rows are normalised to unit 2-norm before any test, so ``tol`` is a distance in the
state's units.  HiGHS' primal feasibility tolerance is ~1e-9; tests below that are meaningless.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike
from scipy.spatial import ConvexHull, QhullError

__all__ = ["Polytope", "Zonotope", "SupportSet", "lp_max"]

#: Default tolerance (distance units after row normalisation) for redundancy / containment.
TOL: float = 1e-9


def lp_max(c: np.ndarray, A: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray | None, int]:
    """``max c'x s.t. A x <= b`` with HiGHS.

    Returns ``(value, argmax, status)``; status 0 optimal, 2 infeasible (value -inf), 3
    unbounded (value +inf), other codes as scipy's (value NaN).
    """
    res = scipy.optimize.linprog(
        -np.asarray(c, float), A_ub=A, b_ub=b, bounds=(None, None), method="highs"
    )
    if res.status == 0:
        return -float(res.fun or 0.0), np.asarray(res.x, float), 0
    if res.status == 2:
        return -math.inf, None, 2
    if res.status == 3:
        return math.inf, None, 3
    return math.nan, None, int(res.status)


class SupportSet:
    """Anything with a support function ``support(D) -> h`` (rows of D are directions)."""

    dim: int

    def support(self, D: ArrayLike) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class Zonotope(SupportSet):
    """``{c + G xi : |xi|_inf <= 1}``, center c (n,), generators G (n, p) (p may be 0)."""

    center: np.ndarray
    generators: np.ndarray

    def __post_init__(self) -> None:
        c = np.array(self.center, dtype=float, copy=True).reshape(-1)
        G = np.array(self.generators, dtype=float, copy=True)
        if G.ndim == 1:
            G = G.reshape(-1, 1)
        if G.size == 0:
            G = np.zeros((c.size, 0))
        if G.shape[0] != c.size:
            raise ValueError(f"generators must have {c.size} rows, got shape {G.shape}")
        if not (np.isfinite(c).all() and np.isfinite(G).all()):
            raise ValueError("zonotope center/generators contain NaN or inf")
        for name, arr in (("center", c), ("generators", G)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def box(cls, lo: ArrayLike, hi: ArrayLike) -> Zonotope:
        """Axis-aligned box ``lo <= x <= hi`` (degenerate sides, lo = hi, allowed)."""
        lo, hi = np.asarray(lo, float).reshape(-1), np.asarray(hi, float).reshape(-1)
        if lo.shape != hi.shape or np.any(lo > hi):
            raise ValueError("box needs lo <= hi of equal shape")
        half = 0.5 * (hi - lo)
        keep = half > 0
        return cls(0.5 * (lo + hi), np.diag(half)[:, keep])

    @classmethod
    def segment(cls, direction: ArrayLike, half_length: float = 1.0) -> Zonotope:
        """``{t d : |t| <= half_length}`` (a symmetric segment through the origin)."""
        d = np.asarray(direction, float).reshape(-1)
        return cls(np.zeros(d.size), (half_length * d).reshape(-1, 1))

    @property
    def dim(self) -> int:  # type: ignore[override]
        return self.center.size

    def support(self, D: ArrayLike) -> np.ndarray:
        D = np.atleast_2d(np.asarray(D, float))
        return D @ self.center + np.abs(D @ self.generators).sum(axis=1)

    def linear_map(self, M: ArrayLike) -> Zonotope:
        M = np.atleast_2d(np.asarray(M, float))
        return Zonotope(M @ self.center, M @ self.generators)

    def __add__(self, other: Zonotope) -> Zonotope:
        """Minkowski sum (exact for zonotopes: centers add, generators concatenate)."""
        if not isinstance(other, Zonotope):
            return NotImplemented
        return Zonotope(self.center + other.center, np.hstack([self.generators, other.generators]))

    def interval_hull(self) -> tuple[np.ndarray, np.ndarray]:
        """Tightest axis-aligned box ``(lo, hi)`` containing the zonotope."""
        r = np.abs(self.generators).sum(axis=1)
        return self.center - r, self.center + r

    def vertices(self) -> np.ndarray:
        """Vertices (low generator count only: enumerates the 2^p sign patterns)."""
        p = self.generators.shape[1]
        if p > 16:
            raise ValueError(f"too many generators ({p}) to enumerate sign patterns")
        signs = np.array(np.meshgrid(*([[-1.0, 1.0]] * p), indexing="ij")).reshape(p, -1).T
        pts = self.center + signs @ self.generators.T if p else self.center[None, :]
        if p == 0 or self.dim == 1:
            return np.unique(np.round(pts, 15), axis=0)
        try:
            hull = ConvexHull(pts)
            return pts[hull.vertices]
        except QhullError:  # degenerate (lower-dimensional) zonotope: keep all points
            return np.unique(np.round(pts, 15), axis=0)


@dataclass(frozen=True, eq=False)
class Polytope(SupportSet):
    """``{x in R^n : A x <= b}``; A (m, n), b (m,).  Arrays are copied and made read-only."""

    A: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=float, copy=True)
        b = np.array(self.b, dtype=float, copy=True).reshape(-1)
        if A.ndim != 2 or A.shape[0] != b.size:
            raise ValueError(f"A must be (m, n) with m = len(b); got {A.shape} and {b.shape}")
        if not (np.isfinite(A).all() and np.isfinite(b).all()):
            raise ValueError("A and b must be finite")
        for name, arr in (("A", A), ("b", b)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    # ------------------------------------------------------------------ construction
    @classmethod
    def box(cls, lo: ArrayLike, hi: ArrayLike) -> Polytope:
        """``lo <= x <= hi``; infinite sides get no row."""
        lo, hi = np.asarray(lo, float).reshape(-1), np.asarray(hi, float).reshape(-1)
        if lo.shape != hi.shape or np.any(lo > hi):
            raise ValueError("box needs lo <= hi of equal shape")
        n = lo.size
        eye = np.eye(n)
        up, dn = np.isfinite(hi), np.isfinite(lo)
        return cls(np.vstack([eye[up], -eye[dn]]), np.concatenate([hi[up], -lo[dn]]))

    @classmethod
    def from_vertices(cls, V: ArrayLike) -> Polytope:
        """Convex hull of points V (k, n), n >= 2, full-dimensional (scipy's Qhull)."""
        V = np.asarray(V, float)
        hull = ConvexHull(V)
        eq = hull.equations  # normal . x + offset <= 0
        return cls(eq[:, :-1], -eq[:, -1]).normalized().unique_rows()

    # ------------------------------------------------------------------ basic properties
    @property
    def dim(self) -> int:  # type: ignore[override]
        return self.A.shape[1]

    @property
    def n_facets(self) -> int:
        """Number of rows (equal to the number of facets once irredundant)."""
        return self.A.shape[0]

    def contains(self, x: ArrayLike, tol: float = TOL) -> bool | np.ndarray:
        """Membership of a point (n,) -> bool, or of points (k, n) -> (k,) bool array."""
        x = np.asarray(x, float)
        norms = np.linalg.norm(self.A, axis=1)
        norms[norms == 0] = 1.0
        r = (x @ self.A.T - self.b) / norms
        if x.ndim == 1:
            return bool(np.all(r <= tol))
        return np.all(r <= tol, axis=1)

    def max_violation(self, x: ArrayLike) -> np.ndarray | float:
        """Largest normalised row violation ``max_i (a_i x - b_i)/|a_i|`` (<= 0 inside)."""
        x = np.asarray(x, float)
        norms = np.linalg.norm(self.A, axis=1)
        norms[norms == 0] = 1.0
        r = (x @ self.A.T - self.b) / norms
        return float(r.max()) if x.ndim == 1 else r.max(axis=1)

    # ------------------------------------------------------------------ operations
    def normalized(self) -> Polytope:
        """Rows scaled to unit 2-norm; all-zero rows with b >= 0 dropped (always satisfied)."""
        norms = np.linalg.norm(self.A, axis=1)
        zero = norms <= 1e-14
        if np.any(zero & (self.b < 0)):
            # 0 <= b < 0: the empty set; keep one infeasible row so emptiness is visible
            return Polytope(np.zeros((1, self.dim)), np.array([-1.0]))
        keep = ~zero
        return Polytope(self.A[keep] / norms[keep, None], self.b[keep] / norms[keep])

    def unique_rows(self, decimals: int = 12) -> Polytope:
        """Drop duplicate normalised rows, keeping the tightest b of each direction."""
        P = self.normalized()
        if P.n_facets == 0:
            return P
        keyed = np.round(P.A, decimals)
        _, inv = np.unique(keyed, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        best: dict[int, int] = {}
        for i, g in enumerate(inv):
            j = best.get(int(g))
            if j is None or P.b[i] < P.b[j]:
                best[int(g)] = i
        idx = np.array(sorted(best.values()), dtype=int)
        return Polytope(P.A[idx], P.b[idx])

    def intersect(self, other: Polytope) -> Polytope:
        if other.dim != self.dim:
            raise ValueError("dimension mismatch")
        return Polytope(np.vstack([self.A, other.A]), np.concatenate([self.b, other.b]))

    def add_rows(self, A: ArrayLike, b: ArrayLike) -> Polytope:
        return self.intersect(Polytope(np.atleast_2d(A), np.atleast_1d(b)))

    def preimage(self, M: ArrayLike, c: ArrayLike | None = None) -> Polytope:
        """``{x : M x + c in P}`` (M (n, k)): rows ``A M x <= b - A c``."""
        M = np.atleast_2d(np.asarray(M, float))
        b = self.b if c is None else self.b - self.A @ np.asarray(c, float)
        return Polytope(self.A @ M, b)

    def translate(self, t: ArrayLike) -> Polytope:
        """``P + t``."""
        return Polytope(self.A, self.b + self.A @ np.asarray(t, float))

    def scale(self, s: float) -> Polytope:
        """``s P`` for s > 0."""
        if not s > 0:
            raise ValueError("scale factor must be positive")
        return Polytope(self.A, s * self.b)

    def pontryagin_difference(self, W: SupportSet) -> Polytope:
        """``P - W = {x : x + w in P for all w in W}``: exact, ``b_i - h_W(a_i)``."""
        return Polytope(self.A, self.b - W.support(self.A))

    def minkowski_sum(self, W: Polytope | Zonotope) -> Polytope:
        """``P + W`` by vertex sums and a convex hull (low dimension, bounded sets only)."""
        V1 = self.vertices()
        V2 = W.vertices()
        pts = (V1[:, None, :] + V2[None, :, :]).reshape(-1, self.dim)
        return Polytope.from_vertices(pts)

    # ------------------------------------------------------------------ LPs
    def support(self, D: ArrayLike) -> np.ndarray:
        """``h_P(d) = max_{x in P} d'x`` for each row d of D (+inf unbounded, -inf empty)."""
        D = np.atleast_2d(np.asarray(D, float))
        out = np.empty(D.shape[0])
        for i, d in enumerate(D):
            out[i] = lp_max(d, self.A, self.b)[0]
        return out

    def chebyshev(self) -> tuple[np.ndarray | None, float]:
        """Chebyshev centre and radius (largest inscribed ball); ``(None, -inf)`` if empty.

        Radius 0 means a lower-dimensional (flat) set; ``+inf`` an unbounded one with
        unbounded inscribed balls.
        """
        n = self.dim
        norms = np.linalg.norm(self.A, axis=1)
        A = np.hstack([self.A, norms[:, None]])
        c = np.zeros(n + 1)
        c[-1] = 1.0
        # r >= 0 is not imposed: a negative optimum certifies emptiness with margin.
        val, x, status = lp_max(c, A, self.b)
        if status == 2:
            return None, -math.inf
        if status == 3:
            return None, math.inf
        if x is None:
            raise RuntimeError(f"Chebyshev LP failed (status {status})")
        if val < 0:
            return None, -math.inf
        return x[:n], val

    def is_empty(self, tol: float = 0.0) -> bool:
        """True when the set has no interior ball of radius > tol (tol = 0: strict emptiness)."""
        _, r = self.chebyshev()
        return not r > tol if tol > 0 else r < 0

    def is_bounded(self) -> bool:
        """Bounded iff the support in every signed coordinate direction is finite."""
        eye = np.eye(self.dim)
        return bool(np.all(np.isfinite(self.support(np.vstack([eye, -eye])))))

    def redundant_rows(self, candidate_A: ArrayLike, candidate_b: ArrayLike, tol: float = TOL):
        """For candidate rows ``a x <= beta``: True where implied by this polytope (LP each)."""
        Ac = np.atleast_2d(np.asarray(candidate_A, float))
        bc = np.atleast_1d(np.asarray(candidate_b, float))
        norms = np.linalg.norm(Ac, axis=1)
        out = np.zeros(Ac.shape[0], dtype=bool)
        for i in range(Ac.shape[0]):
            if norms[i] <= 1e-14:
                out[i] = bc[i] >= -tol
                continue
            val = lp_max(Ac[i], self.A, self.b)[0]
            out[i] = val <= bc[i] + tol * norms[i]
        return out

    def remove_redundancy(self, tol: float = TOL, method: str = "highs") -> Polytope:
        """Irredundant H-representation.

        ``method="highs"`` (default): one HiGHS LP per row, the tested row relaxed by 1 so the
        LP stays bounded.  ``method="cdd"``: pycddlib's redundancy removal (C, ~30x faster,
        floating point with cdd's own tolerances; used for per-iteration figure data).  Rows
        are normalised and de-duplicated first.  An empty polytope is returned as is.
        """
        P = self.unique_rows()
        if P.n_facets <= 1 or P.is_empty():
            return P
        if method == "cdd":
            import cdd

            mat = cdd.matrix_from_array(
                np.hstack([P.b[:, None], -P.A]).tolist(), rep_type=cdd.RepType.INEQUALITY
            )
            cdd.matrix_redundancy_remove(mat)
            M = np.array(mat.array, dtype=float)
            return Polytope(-M[:, 1:], M[:, 0]).normalized()
        if method != "highs":
            raise ValueError(f"method must be 'highs' or 'cdd', got {method!r}")
        keep = np.ones(P.n_facets, dtype=bool)
        for i in range(P.n_facets):
            keep[i] = False
            idx = np.flatnonzero(keep)
            # relax row i by 1 so the LP stays bounded in its direction whenever P is
            A = np.vstack([P.A[idx], P.A[i]])
            b = np.concatenate([P.b[idx], [P.b[i] + 1.0]])
            val = lp_max(P.A[i], A, b)[0]
            if not val <= P.b[i] + tol:
                keep[i] = True
        return Polytope(P.A[keep], P.b[keep])

    def contains_polytope(self, other: Polytope, tol: float = TOL) -> bool:
        """``other ⊆ self`` (one LP over ``other`` per row of self)."""
        P = self.normalized()
        return bool(np.all(other.support(P.A) <= P.b + tol))

    # ------------------------------------------------------------------ vertices, volume, plots
    def vertices(self) -> np.ndarray:
        """Vertices (k, n) by pycddlib's double-description method (bounded sets only)."""
        import cdd

        P = self.unique_rows()
        if P.is_empty():
            return np.zeros((0, self.dim))
        mat = cdd.matrix_from_array(
            np.hstack([P.b[:, None], -P.A]).tolist(), rep_type=cdd.RepType.INEQUALITY
        )
        poly = cdd.polyhedron_from_matrix(mat)
        gen = np.array(cdd.copy_generators(poly).array, dtype=float)
        if gen.size == 0:
            return np.zeros((0, self.dim))
        if np.any(np.abs(gen[:, 0]) < 0.5):
            raise ValueError("polytope is unbounded (cdd returned rays)")
        return gen[:, 1:] / gen[:, :1]

    def volume(self) -> float:
        """n-volume via vertex enumeration and a Qhull hull (0 for empty or flat sets)."""
        if self.dim == 1:
            V = self.vertices()
            return float(V.max() - V.min()) if V.size else 0.0
        V = self.vertices()
        if V.shape[0] <= self.dim:
            return 0.0
        try:
            return float(ConvexHull(V).volume)
        except QhullError:
            return 0.0

    def project(self, dims: Sequence[int]) -> Polytope:
        """Projection onto the coordinates ``dims`` (exact, via the vertices)."""
        dims = list(dims)
        V = self.vertices()[:, dims]
        return Polytope.from_vertices(V)

    def polygon(self, dims: Sequence[int] = (0, 1)) -> np.ndarray:
        """Closed 2-D outline (k+1, 2) of the projection onto two coordinates, for plotting."""
        V = self.vertices()[:, list(dims)]
        hull = ConvexHull(V)
        pts = V[hull.vertices]
        return np.vstack([pts, pts[:1]])

    def slice(self, dims: Sequence[int], values: ArrayLike) -> Polytope:
        """``{y : x in P, x[dims_free] = y, x[dims] = values}``: fix some coordinates."""
        dims = list(dims)
        free = [i for i in range(self.dim) if i not in dims]
        v = np.asarray(values, float)
        return Polytope(self.A[:, free], self.b - self.A[:, dims] @ v)

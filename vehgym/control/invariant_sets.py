"""Maximal (robust) positively invariant sets of linear closed loops: Gilbert–Tan recursion.

For the autonomous closed loop ``x+ = A_K x + w``, ``w in W`` (a :class:`Zonotope` or any
:class:`SupportSet`; ``W = None`` is the nominal case) and constraints ``x in Y`` (a
:class:`Polytope`, typically ``X ∩ {x : K x in U}`` from :func:`admissible_set`), the maximal
robust positively invariant (MRPI) set is (Gilbert & Tan 1991; Kolmanovsky & Gilbert 1998)

    O_inf = { x : H A_K^k x <= h - sum_{j<k} h_W((H A_K^j)')  for all k >= 0 },   Y = {H x <= h}.

Iterate ``O_k`` keeps the rows for ``0..k``; it equals the paper's Algorithm 1 iterate with the
Pre set (24), ``O_{k+1} = Pre(O_k, W) ∩ O_k`` (same set, fewer LPs: only the ``|h|`` rows of step
``k+1`` are new).  **Stopping rule (exact finite determination):** if every new row of step
``k+1`` is redundant in ``O_k`` (one HiGHS LP each), then ``O_{k+1} = O_k`` and ``O_k`` is the
MRPI set.  The Chebyshev-centre/radius criterion of the paper is *recorded* (for Fig. 2) but
not used to stop: it is ill-posed for symmetric sets (spec A7) and SURVEY §3 saw a heuristic
stop return a non-invariant set.  If a tightened right-hand side becomes negative where the set
must contain the origin, or the Chebyshev LP is infeasible, the set is empty and reported so.

:func:`check_robust_invariance` is the independent check used in tests: for every facet
``a'x <= b`` of ``O``, ``max_{x in O} a' A_K x + h_W(a) <= b`` (one LP per facet).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .polytope import TOL, Polytope, SupportSet, lp_max

__all__ = [
    "IterationRecord",
    "InvariantSetResult",
    "admissible_set",
    "max_robust_invariant_set",
    "check_robust_invariance",
    "reachable_tube",
]


@dataclass(frozen=True)
class IterationRecord:
    """One iterate O_k of the recursion (the data of the paper's Fig. 2).

    Attributes:
        k: iteration index (O_0 = constraint set).
        n_facets: rows of O_k (irredundant count, by cdd, when volumes are recorded; else
            the rows kept: each was non-redundant when added).
        chebyshev_radius: radius of the largest inscribed ball (state units; -inf if empty).
        chebyshev_center: its centre (None if empty).
        center_shift: |c_k - c_{k-1}|_2 (NaN at k = 0); the paper's stopping quantity.
        volume: n-volume of O_k (NaN unless volumes were requested).
        new_rows: rows of step k that were not redundant.
        time_s: wall time spent on this iteration.
    """

    k: int
    n_facets: int
    chebyshev_radius: float
    chebyshev_center: np.ndarray | None
    center_shift: float
    volume: float
    new_rows: int
    time_s: float


@dataclass
class InvariantSetResult:
    """Result of :func:`max_robust_invariant_set`.

    Attributes:
        set: the MRPI set (irredundant), or the last iterate if not converged.
        converged: finite determination reached (``set`` is then exactly invariant, to tol).
        empty: the MRPI set is empty for this W.
        k_star: iterations to convergence (rows for steps 0..k_star).
        iterations: per-iteration records (Fig. 2).
        time_s: total wall time.
    """

    set: Polytope
    converged: bool
    empty: bool
    k_star: int
    iterations: list[IterationRecord] = field(default_factory=list)
    time_s: float = 0.0


def admissible_set(X: Polytope, K: np.ndarray | None = None, U: Polytope | None = None) -> Polytope:
    """``{x in X : K x in U}``: state constraints plus the input constraints of ``u = K x``."""
    if K is None or U is None:
        return X
    K = np.atleast_2d(np.asarray(K, float))
    return X.intersect(U.preimage(K))


def max_robust_invariant_set(
    A_cl: np.ndarray,
    constraints: Polytope,
    W: SupportSet | None = None,
    max_iter: int = 500,
    tol: float = TOL,
    record_volume: bool = False,
    volume_max_dim: int = 6,
) -> InvariantSetResult:
    """MRPI set of ``x+ = A_cl x + w``, ``w in W``, inside ``constraints`` (Gilbert–Tan).

    Args:
        A_cl: (n, n) closed-loop matrix (Schur stable for finite determination).
        constraints: admissible set Y (bounded, containing the origin for W symmetric).
        W: disturbance set in state space (e.g. ``Zonotope.segment(E_d, gamma_max)``), or None.
        max_iter: iteration cap; ``converged`` is False if it is hit.
        tol: redundancy tolerance (normalised row units).
        record_volume: compute the volume of every iterate (vertex enumeration; only for
            ``n <= volume_max_dim``).
    """
    t_start = time.perf_counter()
    A_cl = np.asarray(A_cl, float)
    n = A_cl.shape[0]
    if A_cl.shape != (n, n) or constraints.dim != n:
        raise ValueError("A_cl must be (n, n) with n the constraint dimension")
    Y = constraints.remove_redundancy(tol)
    H, h = Y.A.copy(), Y.b.copy()  # rows already unit-norm
    do_vol = record_volume and n <= volume_max_dim
    records: list[IterationRecord] = []

    def record(k: int, O: Polytope, new_rows: int, t0: float, prev_c: np.ndarray | None):
        c, r = O.chebyshev()
        shift = (
            float(np.linalg.norm(c - prev_c))
            if (c is not None and prev_c is not None)
            else math.nan
        )
        vol = O.volume() if (do_vol and c is not None) else math.nan
        # Irredundant facet count for the figure by cdd (fast, C); the set itself keeps every
        # row that was not redundant when added and is pruned by LP once at the end.
        n_fac = O.remove_redundancy(method="cdd").n_facets if do_vol else O.n_facets
        records.append(
            IterationRecord(
                k=k,
                n_facets=n_fac,
                chebyshev_radius=r,
                chebyshev_center=c,
                center_shift=shift,
                volume=vol,
                new_rows=new_rows,
                time_s=time.perf_counter() - t0,
            )
        )
        return c, r

    O = Y
    c_prev, r = record(0, O, O.n_facets, t_start, None)
    if r < 0:
        return InvariantSetResult(O, True, True, 0, records, time.perf_counter() - t_start)
    Hk = H.copy()  # H A^k
    tight = np.zeros(H.shape[0])  # sum_{j<k} h_W((H A^j)')
    for k in range(1, max_iter + 1):
        t0 = time.perf_counter()
        if W is not None:
            tight += W.support(Hk)
        Hk = Hk @ A_cl
        rhs = h - tight
        # Candidate rows of step k; a zero row with negative rhs means emptiness.
        norms = np.linalg.norm(Hk, axis=1)
        if np.any((norms <= 1e-14) & (rhs < -tol)):
            O_empty = Polytope(np.zeros((1, n)), np.array([-1.0]))
            record(k, O_empty, 0, t0, c_prev)
            return InvariantSetResult(
                O_empty, True, True, k, records, time.perf_counter() - t_start
            )
        new_A, new_b = [], []
        for i in range(Hk.shape[0]):
            if norms[i] <= 1e-14:
                continue
            a, beta = Hk[i] / norms[i], rhs[i] / norms[i]
            val, _, status = lp_max(a, O.A, O.b)
            if status == 2:
                break
            if not val <= beta + tol:
                new_A.append(a)
                new_b.append(beta)
        if not new_A:
            O = O.remove_redundancy(tol)
            res = InvariantSetResult(O, True, False, k - 1, records, time.perf_counter() - t_start)
            return res
        O = O.add_rows(np.array(new_A), np.array(new_b))
        c_now, r = record(k, O, len(new_A), t0, c_prev)
        c_prev = c_now
        if r < 0:
            return InvariantSetResult(O, True, True, k, records, time.perf_counter() - t_start)
    return InvariantSetResult(O, False, False, max_iter, records, time.perf_counter() - t_start)


def check_robust_invariance(
    O: Polytope, A_cl: np.ndarray, W: SupportSet | None = None, tol: float = 1e-8
) -> tuple[bool, float]:
    """Independent LP check of ``A_cl O + W ⊆ O``: returns (ok, worst normalised excess).

    For each facet ``a'x <= b`` (normalised): ``max_{x in O} a' A_cl x + h_W(a) - b``.
    """
    P = O.normalized()
    worst = -math.inf
    hw = W.support(P.A) if W is not None else np.zeros(P.n_facets)
    for i in range(P.n_facets):
        val = lp_max(P.A[i] @ A_cl, P.A, P.b)[0]
        worst = max(worst, val + hw[i] - P.b[i])
    return worst <= tol, worst


def reachable_tube(A_cl: np.ndarray, W, steps: int) -> list:
    """Sets ``R_k = sum_{j<k} A_cl^j W`` for k = 0..steps (zonotopes; R_0 = {0}).

    These are the constraint-tightening sets of tube / Chisci–Rossiter–Zappa MPC: the
    predicted nominal state at step k must lie in ``X - R_k``.
    """
    from .polytope import Zonotope

    n = A_cl.shape[0]
    out = [Zonotope(np.zeros(n), np.zeros((n, 0)))]
    M = np.eye(n)
    acc = out[0]
    for _ in range(steps):
        acc = acc + W.linear_map(M)
        out.append(acc)
        M = A_cl @ M
    return out

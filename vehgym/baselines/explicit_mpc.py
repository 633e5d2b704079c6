"""Explicit (piecewise-affine) MPC by partial enumeration of critical regions.

The condensed MPC QP of :class:`~vehgym.baselines.linear_mpc.LinearMPC` is a multi-parametric
QP in the parameter θ (state, previous input, reference and disturbance previews, per-step
input bounds):

    min_z ½ zᵀH z + f(θ)ᵀz   s.t.   G z ≤ w(θ),      f, w affine in θ.

For an active set 𝒜 with linearly independent rows, the KKT conditions give z*(θ) = Z θ + z₀ and
multipliers λ(θ) = Λ θ + λ₀, both affine; the *critical region* where 𝒜 is optimal is the
polyhedron {θ : G_ℐ z*(θ) ≤ w_ℐ(θ), λ(θ) ≥ 0} (Bemporad et al. 2002; the paper's Eqs. 31–35).
Inside a region the law is **exact**: it equals the QP's solution up to rounding.

Enumerating every region of the full design (H_p = 38 with LTR and yaw-rate rows, rate bounds,
an 85-dimensional θ) is hopeless (ppopt timed out past 30 constraints, SURVEY §2), so the law
is built by *partial enumeration*: the active sets met when solving the QP exactly on sampled
parameters (closed loop on the paper and randomized scenarios, plus perturbed copies) each give
one region, computed exactly.  Online, point location runs a compiled early-exit scan over the
regions in order of how often they were met, then one affine map; outside every stored region
the caller falls back to the implicit QP (counted).

The stored artefact is just the list of active sets (small, deterministic to rebuild the
regions from), keyed to a hash of everything the QP depends on.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from .linear_mpc import BIG_BOUND

__all__ = ["AffineQP", "ExplicitLaw", "affine_qp", "active_set_of"]


@dataclass(frozen=True)
class AffineQP:
    """min ½ zᵀHz + (F θ + f0)ᵀz  s.t.  G z ≤ W θ + w0 (one-sided rows)."""

    H: np.ndarray
    F: np.ndarray
    f0: np.ndarray
    G: np.ndarray
    W: np.ndarray
    w0: np.ndarray

    def at(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.F @ theta + self.f0, self.W @ theta + self.w0

    def fingerprint(self) -> str:
        h = hashlib.sha1()
        for a in (self.H, self.F, self.f0, self.G, self.W, self.w0):
            h.update(np.ascontiguousarray(np.round(a, 12)).tobytes())
        return h.hexdigest()[:16]


def affine_qp(
    qp_of_theta: Callable[[np.ndarray], tuple],
    center: np.ndarray,
    check_rng: np.random.Generator | None = None,
) -> AffineQP:
    """Recover the affine parametric QP from ``qp_of_theta(θ) -> (H, f, A, l, u)`` (OSQP form).

    Probes unit steps around ``center`` (a valid parameter: bounds consistent); f, l, u must be
    affine in θ (verified at random points near the centre); rows whose bound is ±BIG at every
    probe are dropped (they never bind).
    """
    center = np.asarray(center, float)
    dim = center.size
    H, fc, A, lc, uc = qp_of_theta(center)
    F = np.empty((fc.size, dim))
    L = np.empty((lc.size, dim))
    U = np.empty((uc.size, dim))
    for j in range(dim):
        e = center.copy()
        e[j] += 1.0
        _, f, _, l, u = qp_of_theta(e)
        F[:, j], L[:, j], U[:, j] = f - fc, l - lc, u - uc
    f0, l0, u0 = fc - F @ center, lc - L @ center, uc - U @ center
    big = 0.5 * BIG_BOUND
    up = (uc < big) | np.any(U != 0, axis=1)
    lo = (lc > -big) | np.any(L != 0, axis=1)
    G = np.vstack([A[up], -A[lo]])
    W = np.vstack([U[up], -L[lo]])
    w0 = np.concatenate([u0[up], -l0[lo]])
    qp = AffineQP(H=0.5 * (H + H.T), F=F, f0=f0, G=G, W=W, w0=w0)
    rng = check_rng or np.random.default_rng(0)
    for _ in range(3):
        th = center + 0.3 * rng.uniform(-1, 1, size=dim)
        _, f, _, l, u = qp_of_theta(th)
        fa, wa = qp.at(th)
        if not (
            np.allclose(f, fa, rtol=1e-9, atol=1e-7)
            and np.allclose(np.concatenate([u[up], -l[lo]]), wa, rtol=1e-9, atol=1e-6)
        ):
            raise ValueError("the QP data are not affine in theta")
    return qp


def solve_exact(qp: AffineQP, theta: np.ndarray) -> tuple[np.ndarray, int]:
    """High-accuracy solution of the QP at θ with DAQP (dual active set, exact to ~1e-12)."""
    import daqp

    f, w = qp.at(theta)
    x, _fval, flag, _info = daqp.solve(
        qp.H, f, qp.G, w, np.full(w.size, -1e30), np.zeros(w.size, dtype=np.int32)
    )
    return np.asarray(x, float), int(flag)


def active_set_of(
    qp: AffineQP, theta: np.ndarray, z: np.ndarray, tol: float = 1e-7
) -> tuple[int, ...]:
    """Rows of G active (to ``tol``, scaled) at the solution z."""
    _, w = qp.at(theta)
    r = qp.G @ z - w
    scale = 1.0 + np.abs(w)
    return tuple(np.flatnonzero(r >= -tol * scale).tolist())


@numba.njit(cache=True)
def _inside(theta, Hs, ks, start, stop, tol):
    dim = theta.shape[0]
    for r in range(start, stop):
        acc = 0.0
        for c in range(dim):
            acc += Hs[r, c] * theta[c]
        if acc - ks[r] > tol:
            return False
    return True


@numba.njit(cache=True)
def _locate(theta, Hs, ks, starts, tol, first, nb_start, nb_idx):
    """Index of a region whose inequalities θ satisfies, or -1.

    Tries ``first`` (the previous step's region: consecutive parameters are close), then its
    neighbours (active sets one constraint away: where a trajectory leaving a region usually
    goes next), then scans all regions in order (most visited first), leaving each at its first
    violated row.  Every region is exact, so the order only changes the time, not the answer.
    """
    nreg = starts.shape[0] - 1
    if 0 <= first < nreg:
        if _inside(theta, Hs, ks, starts[first], starts[first + 1], tol):
            return first
        for t in range(nb_start[first], nb_start[first + 1]):
            j = nb_idx[t]
            if _inside(theta, Hs, ks, starts[j], starts[j + 1], tol):
                return j
    for j in range(nreg):
        if j != first and _inside(theta, Hs, ks, starts[j], starts[j + 1], tol):
            return j
    return -1


@numba.njit(cache=True)
def _walk(
    theta0,
    theta1,
    Hs,
    ks,
    starts,
    row_nb,
    row_label,
    sw_start,
    sw_idx,
    sw_add,
    sw_rem,
    tol,
    j,
    max_steps,
):
    """Follow θ(t) = θ0 + t (θ1 − θ0), t ∈ [0, 1], from region j (which holds θ0) through the
    stored facet neighbours; returns (region holding θ1 or -1, region reached, facets crossed).

    Where the region across a facet is not the one-constraint neighbour (degenerate crossings:
    constraint c enters while another leaves, e.g. a rate bound handing over to an amplitude
    bound), the stored "swap" neighbours (c in, one out; or c out, one in) that hold the point
    just past the crossing are tried."""
    dim = theta0.shape[0]
    probe = np.empty(dim)
    t_cur = 0.0
    for step in range(max_steps + 1):
        t_min = 2.0
        r_min = -1
        for r in range(starts[j], starts[j + 1]):
            a0 = 0.0
            a1 = 0.0
            for c in range(dim):
                a0 += Hs[r, c] * theta0[c]
                a1 += Hs[r, c] * theta1[c]
            s1 = a1 - ks[r]
            if s1 > tol:
                s0 = a0 - ks[r]
                # crossing where s(t) = 0 along the segment; at or before the current t: now
                t = -s0 / (s1 - s0) if s1 - s0 > 0.0 else 0.0
                if t < t_cur:
                    t = t_cur
                if t < t_min:
                    t_min = t
                    r_min = r
        if r_min < 0:
            return j, j, step
        if step == max_steps:
            return -1, j, step
        nb = row_nb[r_min]
        if nb < 0:
            lab = row_label[r_min]
            c = abs(lab) - 1
            tp = min(t_min + 1e-6, 1.0)
            for q in range(dim):
                probe[q] = theta0[q] + tp * (theta1[q] - theta0[q])
            for t in range(sw_start[j], sw_start[j + 1]):
                if (lab > 0 and sw_add[t] == c) or (lab < 0 and sw_rem[t] == c):
                    cand = sw_idx[t]
                    if _inside(probe, Hs, ks, starts[cand], starts[cand + 1], 1e3 * tol):
                        nb = cand
                        break
            if nb < 0:
                return -1, j, step
        j = nb
        t_cur = t_min
    return -1, j, max_steps


def _swaps(active_sets: list[tuple[int, ...]]):
    """CSR lists of the regions whose active set has one constraint swapped (same size, one in,
    one out), with the constraint added and removed going from the row's region to it."""
    minus_one: dict[tuple[int, ...], list[tuple[int, int]]] = {}
    for i, a in enumerate(active_sets):
        for k in range(len(a)):
            minus_one.setdefault(a[:k] + a[k + 1 :], []).append((i, a[k]))
    rows: list[list[tuple[int, int, int]]] = [[] for _ in active_sets]
    for bucket in minus_one.values():
        for i, ci in bucket:
            for j, cj in bucket:
                if i != j:
                    rows[i].append((j, cj, ci))  # from i to j: cj added, ci removed
    start = np.zeros(len(rows) + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(r) for r in rows])
    flat = [e for r in rows for e in r]
    idx = np.array([e[0] for e in flat], dtype=np.int64)
    add = np.array([e[1] for e in flat], dtype=np.int64)
    rem = np.array([e[2] for e in flat], dtype=np.int64)
    return start, idx, add, rem


def _neighbours(active_sets: list[tuple[int, ...]]) -> tuple[np.ndarray, np.ndarray]:
    """CSR lists of the regions whose active set differs by exactly one constraint."""
    index = {a: i for i, a in enumerate(active_sets)}
    minus_one: dict[tuple[int, ...], list[int]] = {}
    for i, a in enumerate(active_sets):
        for k in range(len(a)):
            minus_one.setdefault(a[:k] + a[k + 1 :], []).append(i)
    rows = []
    for a in active_sets:
        nb = list(minus_one.get(a, []))  # one constraint added
        nb += [
            index[a[:k] + a[k + 1 :]] for k in range(len(a)) if a[:k] + a[k + 1 :] in index
        ]  # one dropped
        rows.append(nb)
    start = np.zeros(len(rows) + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(r) for r in rows])
    idx = np.array([j for r in rows for j in r], dtype=np.int64)
    return start, idx


class ExplicitLaw:
    """Critical regions of a parametric QP for a list of active sets; evaluates the PWA law."""

    def __init__(
        self,
        qp: AffineQP,
        active_sets: list[tuple[int, ...]],
        counts: list[int] | None = None,
        n_out: int | None = None,
        tol: float = 1e-8,
    ) -> None:
        self.qp = qp
        self.tol = tol
        counts = counts or [1] * len(active_sets)
        order = np.argsort(-np.asarray(counts), kind="stable")
        n = qp.H.shape[0]
        n_out = n if n_out is None else n_out
        self.n_out = n_out
        Hs, ks, starts, gains, offsets, kept, kept_counts = [], [], [0], [], [], [], []
        labels: list[np.ndarray] = []
        self.n_degenerate = 0
        Hinv = np.linalg.inv(qp.H)
        for idx in order:
            act = np.asarray(active_sets[idx], dtype=int)
            region = self._region(act, Hinv)
            if region is None:
                self.n_degenerate += 1
                continue
            Hr, kr, Z, z0, label = region
            labels.append(label)
            Hs.append(Hr)
            ks.append(kr)
            starts.append(starts[-1] + Hr.shape[0])
            gains.append(Z[:n_out])
            offsets.append(z0[:n_out])
            kept.append(tuple(act.tolist()))
            kept_counts.append(int(counts[idx]))
        dim = qp.F.shape[1]
        self.H_all = np.ascontiguousarray(np.vstack(Hs) if Hs else np.zeros((0, dim)))
        self.k_all = np.ascontiguousarray(np.concatenate(ks) if ks else np.zeros(0))
        self.starts = np.asarray(starts, dtype=np.int64)
        self.gains = np.asarray(gains) if gains else np.zeros((0, n_out, dim))
        self.offsets = np.asarray(offsets) if offsets else np.zeros((0, n_out))
        self.active_sets = kept
        self.counts = kept_counts
        self._last = -1
        self._theta_last: np.ndarray | None = None
        self._nb_start, self._nb_idx = _neighbours(self.active_sets)
        self.index = {a: i for i, a in enumerate(self.active_sets)}
        self.row_neighbour = self._facet_neighbours(labels)
        self.row_label = np.ascontiguousarray(
            np.concatenate(labels) if labels else np.zeros(0, np.int64)
        )
        self._sw_start, self._sw_idx, self._sw_add, self._sw_rem = _swaps(self.active_sets)
        # the scan's first candidates: one-constraint neighbours, then swap neighbours
        rows = [
            list(self._nb_idx[self._nb_start[j] : self._nb_start[j + 1]])
            + list(self._sw_idx[self._sw_start[j] : self._sw_start[j + 1]])
            for j in range(self.n_regions)
        ]
        self._nb_start = np.zeros(len(rows) + 1, dtype=np.int64)
        self._nb_start[1:] = np.cumsum([len(r) for r in rows])
        self._nb_idx = np.array([j for r in rows for j in r], dtype=np.int64)
        self.method = "walk"
        self.on_miss = "qp"
        self.max_walk = 16
        self.walk_steps: list[int] = []
        self.walk_misses = 0

    def _facet_neighbours(self, labels: list[np.ndarray]) -> np.ndarray:
        """Per row of ``H_all``: the stored region across that facet (-1: not stored)."""
        out = np.full(self.k_all.size, -1, dtype=np.int64)
        for j, (a, lab) in enumerate(zip(self.active_sets, labels, strict=True)):
            base = int(self.starts[j])
            aset = set(a)
            for r, code in enumerate(lab.tolist()):
                c = abs(code) - 1
                nb = tuple(sorted(aset | {c})) if code > 0 else tuple(sorted(aset - {c}))
                out[base + r] = self.index.get(nb, -1)
        return out

    def fresh(self) -> ExplicitLaw:
        """A copy sharing the (read-only) regions with its own point-location state: one per
        controller instance, so a process builds each law's regions once."""
        c = copy.copy(self)
        c._last, c._theta_last, c.walk_steps, c.walk_misses = -1, None, [], 0
        return c

    def anchor(self, theta: np.ndarray, active_set: tuple[int, ...]) -> int:
        """Start the next walk from ``theta`` in the region of ``active_set`` (e.g. the active set
        of an implicit QP solution after a fallback); returns the region or -1 if not stored."""
        j = self.index.get(tuple(active_set), -1)
        self._last = j
        self._theta_last = np.array(theta, dtype=np.float64) if j >= 0 else None
        return j

    @property
    def n_regions(self) -> int:
        return len(self.active_sets)

    def _region(self, act: np.ndarray, Hinv: np.ndarray):
        qp = self.qp
        m = qp.G.shape[0]
        inact = np.setdiff1d(np.arange(m), act)
        GA = qp.G[act]
        if act.size:
            S = GA @ Hinv @ GA.T
            if np.linalg.matrix_rank(GA) < act.size or np.linalg.cond(S) > 1e12:
                return None  # LICQ fails: a degenerate active set, no full-dimensional region
            Sinv = np.linalg.inv(S)
            # λ = -S⁻¹ (w_A + G_A H⁻¹ f),  z = -H⁻¹ (f + G_Aᵀ λ); f = Fθ + f0, w = Wθ + w0
            Lam = -Sinv @ (qp.W[act] + GA @ Hinv @ qp.F)
            lam0 = -Sinv @ (qp.w0[act] + GA @ Hinv @ qp.f0)
            Z = -Hinv @ (qp.F + GA.T @ Lam)
            z0 = -Hinv @ (qp.f0 + GA.T @ lam0)
        else:
            Lam = np.zeros((0, qp.F.shape[1]))
            lam0 = np.zeros(0)
            Z = -Hinv @ qp.F
            z0 = -Hinv @ qp.f0
        GI = qp.G[inact]
        # primal feasibility of the inactive rows, dual feasibility of the active ones
        Hr = np.vstack([GI @ Z - qp.W[inact], -Lam])
        kr = np.concatenate([qp.w0[inact] - GI @ z0, lam0])
        # Row labels: crossing a primal row i adds constraint i to the active set, crossing the
        # dual row of an active constraint a drops a (the region's neighbour across that facet).
        label = np.concatenate([inact + 1, -(act + 1)]).astype(np.int64)
        # rows with no θ-dependence are constant: drop the satisfied ones, reject the region otherwise
        const = np.all(np.abs(Hr) < 1e-14, axis=1)
        if np.any(kr[const] < -1e-9):
            return None
        Hr, kr, label = Hr[~const], kr[~const], label[~const]
        # scale rows so the tolerance is relative
        s = np.maximum(np.abs(Hr).max(axis=1), 1e-12)
        return Hr / s[:, None], kr / s, Z, z0, label

    def locate(self, theta: np.ndarray) -> int:
        """Region index (scan order) containing θ, or -1.

        ``method = "walk"`` (default): follow the segment from the last located parameter to θ
        through the region graph, crossing at each step the first facet the segment leaves by
        (the parametric active-set path, as an online active-set QP solver's homotopy), at most
        ``max_walk`` steps; -1 when the path leaves the stored regions, the walk is too long or
        there is no anchor yet.  Its worst case is bounded by ``max_walk`` region tests.
        On a walk miss ``on_miss = "qp"`` (default) answers -1, so the caller's implicit QP
        answers and :meth:`anchor` s the next walk (worst case: ``max_walk`` region tests plus
        one QP); ``"scan"`` scans instead.
        ``method = "scan"``: the previous region, its neighbours, then every region (unbounded
        worst case; kept for comparison).  Without an anchor (the first call, or after a miss
        until :meth:`anchor`) the scan runs once: at an episode's first step the parameter is
        at rest and lies in the first (most visited) region.
        """
        if self.n_regions == 0:
            return -1
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        if self.method == "walk" and self._last >= 0 and self._theta_last is not None:
            j, reached, steps = _walk(
                self._theta_last,
                theta,
                self.H_all,
                self.k_all,
                self.starts,
                self.row_neighbour,
                self.row_label,
                self._sw_start,
                self._sw_idx,
                self._sw_add,
                self._sw_rem,
                self.tol,
                self._last,
                self.max_walk,
            )
            self.walk_steps.append(int(steps))
            j = int(j)
            if j >= 0:
                self._last, self._theta_last = j, theta.copy()
                return j
            self.walk_misses += 1
            # The path left the stored one-constraint / swap neighbours (a crossing that changes
            # 3+ constraints at once).  on_miss "qp": answer -1, so the caller solves the QP
            # (bounded: one hot-started DAQP solve) and re-anchors; "scan": the scan below,
            # starting at the region the walk reached (exhaustive, unbounded).
            if self.on_miss == "qp":
                self._last, self._theta_last = -1, None
                return -1
            self._last = int(reached)
        # No anchor (an episode's first step), a walk miss, or method "scan": the scan below.
        j = int(
            _locate(
                np.ascontiguousarray(theta, dtype=np.float64),
                self.H_all,
                self.k_all,
                self.starts,
                self.tol,
                self._last,
                self._nb_start,
                self._nb_idx,
            )
        )
        if j >= 0:
            self._last, self._theta_last = j, theta.copy()
        return j

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray | None, int]:
        """(first ``n_out`` entries of z*(θ), region) or (None, -1) outside the stored regions."""
        j = self.locate(theta)
        if j < 0:
            return None, -1
        return self.gains[j] @ theta + self.offsets[j], j

    # ------------------------------------------------------------------ storage
    def save(self, path: Path, key: str, meta: dict) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "key": key,
            "meta": meta,
            "active_sets": [list(a) for a in self.active_sets],
            "counts": self.counts,
        }
        path.write_text(json.dumps(payload))

    @staticmethod
    def load_active_sets(
        path: Path, key: str
    ) -> tuple[list[tuple[int, ...]], list[int], dict] | None:
        if not path.exists():
            return None
        data = json.loads(path.read_text())
        if data.get("key") != key:
            return None
        return [tuple(a) for a in data["active_sets"]], list(data["counts"]), data.get("meta", {})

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
one region, computed exactly.  Online, a compiled point location with a bounded worst case
(:mod:`vehgym.baselines._point_location`: a walk through the region graph from the last
located parameter, then bounded candidate lists, then the most visited regions) finds the
region, then one affine map.  :meth:`ExplicitLaw.solve` answers everywhere: where the point
location finds no region it solves the law's own QP at θ by DAQP hot-started from the active
set of the region the walk reached (:mod:`vehgym.baselines._law_qp`; a few pivots, exact), and
the optimal active set names the stored region θ is in, if any, for the next walk.

The stored artefact is the list of active sets and the region-to-region transitions met in the
training closed loops (small, deterministic to rebuild the regions from), keyed to a hash of
everything the QP depends on.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _point_location as _pl
from ._law_miss import SetTables, miss_finish, miss_prepare
from ._law_qp import HotStartQP
from ._point_location import (
    LAW_ARRAYS,
    b_vector,
    locate_scan,
    locate_step,
    pack_law,
    work_layout,
)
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
    """High-accuracy solution of the QP at θ with DAQP (dual active set, exact to ~1e-12).

    ``primal_tol`` 1e-10 (as LinearMPC's DAQP backend): with DAQP's default 1e-6 a row
    violated by less than that could stay out of the active set, and the answer differed from
    a 1e-12-tolerance solve by up to 9e-7 on the truck's held-out closed loops."""
    import daqp

    f, w = qp.at(theta)
    x, _fval, flag, _info = daqp.solve(
        qp.H,
        f,
        qp.G,
        w,
        np.full(w.size, -1e30),
        np.zeros(w.size, dtype=np.int32),
        primal_tol=1e-10,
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


def _neighbours(active_sets: list[tuple[int, ...]]) -> list[list[int]]:
    """Per region, the regions whose active set differs by exactly one constraint."""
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
    return rows


def _csr(rows: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    start = np.zeros(len(rows) + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(r) for r in rows])
    idx = np.array([j for r in rows for j in r], dtype=np.int64)
    return start, idx


#: The per-region arrays (what the on-disk cache of a law holds), see _point_location: the
#: factored regions (linear algebra), then the region graph and candidate lists (set operations).
REGION_ARRAYS = ("Z", "z0", "act_ptr", "act_idx", "Lam", "lam0", "dsc", "psc", "kept")
GRAPH_ARRAYS = (
    "pnb",
    "dnb",
    "sw_start",
    "sw_idx",
    "sw_add",
    "sw_rem",
    "cand_start",
    "cand_idx",
    "top",
)


class ExplicitLaw:
    """Critical regions of a parametric QP for a list of active sets; evaluates the PWA law.

    The regions are held in factored form (z(θ), λ(θ) affine per region, the shared G, W, w0;
    :mod:`vehgym.baselines._point_location`), in order of how often they were met.
    ``transitions`` ((i, j, count): region of active set j met right after i in a training
    closed loop, indices into ``active_sets``) order each region's candidate list for the
    bounded point location; without them the candidates are the region-graph neighbours.
    ``arrays`` (the :data:`REGION_ARRAYS` of a law built before with the same QP and sets, e.g.
    from a disk cache) skips the linear algebra.
    """

    #: candidate-list length per region, and the length of the most-visited ("top") list
    K_CANDIDATES = 24
    K_TOP = 32

    def __init__(
        self,
        qp: AffineQP,
        active_sets: list[tuple[int, ...]],
        counts: list[int] | None = None,
        n_out: int | None = None,
        tol: float = 1e-8,
        transitions: list[tuple[int, int, int]] | None = None,
        arrays: dict[str, np.ndarray] | None = None,
    ) -> None:
        self.qp = qp
        self.tol = tol
        counts = list(counts) if counts is not None else [1] * len(active_sets)
        n = qp.H.shape[0]
        self.n_out = n if n_out is None else n_out
        order = np.argsort(-np.asarray(counts), kind="stable")
        self.arrays = arrays if arrays is not None else self._regions(active_sets, order)
        kept = self.arrays["kept"]  # indices into active_sets, in stored (count) order
        self.n_degenerate = len(active_sets) - kept.size
        self.active_sets = [tuple(active_sets[i]) for i in kept.tolist()]
        self.counts = [int(counts[i]) for i in kept.tolist()]
        self.index = {a: i for i, a in enumerate(self.active_sets)}
        # W densely on its nonzero columns (b(θ) = W θ + w0 once per call, SIMD)
        W = qp.W
        self._Wcols = np.flatnonzero(np.any(W != 0, axis=0)).astype(np.int64)
        self._Wc = np.ascontiguousarray(W[:, self._Wcols], dtype=np.float64)
        self._w0 = np.ascontiguousarray(qp.w0, dtype=np.float64)
        self._G = np.ascontiguousarray(qp.G, dtype=np.float64)
        # transitions between stored regions (indices in stored order), as saved
        pos = {int(old): new for new, old in enumerate(kept.tolist())}
        self.transitions = [
            (pos[int(i)], pos[int(j)], int(c))
            for i, j, c in transitions or []
            if int(i) in pos and int(j) in pos
        ]
        # drop-one subsets of the stored sets -> the stored sets above them (anchor's extras)
        self._supersets: dict[tuple[int, ...], list[int]] = {}
        for k, act in enumerate(self.active_sets):
            for t in range(len(act)):
                self._supersets.setdefault(act[:t] + act[t + 1 :], []).append(k)
        if not all(k in self.arrays for k in GRAPH_ARRAYS):
            self.arrays = {**self.arrays, **self._graph(kept, self.transitions)}
        # the kernel's law arrays packed into two buffers (one numba argument each, not 21);
        # the stored arrays become views into them (no second copy of the regions)
        named = {**self.arrays, "Wcols": self._Wcols, "Wc": self._Wc, "w0": self._w0, "G": self._G}
        self._lf, self._li, self._lay, views = pack_law(named)
        self.arrays = {k: views.get(k, v) for k, v in self.arrays.items()}
        self._Wc, self._w0, self._G = views["Wc"], views["w0"], views["G"]
        self._law_arrays = tuple(views[k] for k in LAW_ARRAYS)
        self.method = "bounded"
        self.max_walk = 16
        #: region tests after a failed walk (candidate, extra and top lists together); the
        #: default tries every list (at most 4 K_CANDIDATES + K_TOP tests)
        self.max_list_tests = 1 << 30
        dim = qp.F.shape[1]
        self._hot: HotStartQP | None = None
        # the compiled QP-answer glue (_law_miss): the stored sets' hash tables, F and f0
        self._sets = SetTables(self.arrays["act_ptr"], self.arrays["act_idx"], qp.G.shape[0])
        self._F = np.ascontiguousarray(qp.F, dtype=np.float64)
        self._f0 = np.ascontiguousarray(qp.f0, dtype=np.float64)
        self._reset_state()
        if self.n_regions:  # compile (or load the compiled cache) now, not at the first solve
            self.fresh().locate(np.zeros(dim))
            self.fresh().locate_scan(np.zeros(dim))

    @classmethod
    def cached(
        cls,
        name: str,
        law_key: str,
        qp: AffineQP,
        active_sets: list[tuple[int, ...]],
        counts: list[int],
        n_out: int | None = None,
        tol: float = 1e-8,
        transitions: list[tuple[int, int, int]] | None = None,
    ) -> tuple[ExplicitLaw, str]:
        """The law, its regions read from the on-disk cache (:mod:`._law_cache`) when a valid
        entry for exactly this QP, these sets and this code exists, else computed and stored;
        returns (law, "disk" | "built" | "built (not stored)")."""
        from ._law_cache import law_cache_key, load_or_build

        payload = {
            "sets": [list(map(int, a)) for a in active_sets],
            "counts": [int(c) for c in counts],
            "transitions": [list(map(int, t)) for t in transitions or []],
            "tol": tol,
            "k": [cls.K_CANDIDATES, cls.K_TOP],
        }
        built: list[ExplicitLaw] = []

        def build() -> dict[str, np.ndarray]:
            built.append(cls(qp, active_sets, counts, n_out, tol, transitions))
            return built[0].arrays

        def check(arrays: dict[str, np.ndarray]) -> bool:
            return cls._valid_arrays(qp, active_sets, arrays)

        key = law_cache_key(law_key, payload)
        arrays, source = load_or_build(name, key, build, check)
        if built:
            return built[0], source
        return cls(qp, active_sets, counts, n_out, tol, transitions, arrays=arrays), source

    @classmethod
    def _valid_arrays(
        cls, qp: AffineQP, active_sets: list[tuple[int, ...]], a: dict[str, np.ndarray]
    ) -> bool:
        """Shapes and indices consistent with ``qp`` and ``active_sets``, and three regions
        recomputed equal to the stored ones (a stale or damaged cache entry fails)."""
        if not all(k in a for k in REGION_ARRAYS + GRAPH_ARRAYS):
            return False
        n, dim = qp.F.shape
        m = qp.G.shape[0]
        Z, ptr, kept = a["Z"], a["act_ptr"], a["kept"]
        R = Z.shape[0]
        ok = (
            Z.shape == (R, n, dim)
            and a["z0"].shape == (R, n)
            and a["psc"].shape == (R, m)
            and a["pnb"].shape == (R, m)
            and ptr.shape == (R + 1,)
            and kept.shape == (R,)
            and int(ptr[0]) == 0
            and bool(np.all(np.diff(ptr) >= 0))
            and a["act_idx"].size == int(ptr[-1]) == a["Lam"].shape[0] == a["lam0"].size
            and a["dsc"].size == int(ptr[-1]) == a["dnb"].size
            and a["Lam"].shape[1:] == (dim,)
            and bool(np.all((kept >= 0) & (kept < len(active_sets))))
            and np.unique(kept).size == R
        )
        if not ok:
            return False
        for r in range(R):
            if tuple(a["act_idx"][ptr[r] : ptr[r + 1]].tolist()) != tuple(
                active_sets[int(kept[r])]
            ):
                return False
        for arr in ("pnb", "dnb", "sw_idx", "cand_idx", "top"):
            if a[arr].size and (a[arr].min() < -1 or a[arr].max() >= R):
                return False
        probe = cls.__new__(cls)
        probe.qp = qp
        Hinv = np.linalg.inv(qp.H)
        for r in sorted({0, R // 2, R - 1}) if R else []:
            region = probe._region(np.asarray(active_sets[int(kept[r])], dtype=np.int64), Hinv)
            if region is None:
                return False
            sl = slice(int(ptr[r]), int(ptr[r + 1]))
            stored = (Z[r], a["z0"][r], a["Lam"][sl], a["lam0"][sl], a["dsc"][sl], a["psc"][r])
            for x, y in zip(region, stored, strict=True):
                if x.shape != y.shape or not np.allclose(x, y, rtol=1e-9, atol=1e-12):
                    return False
        return True

    def _reset_state(self) -> None:
        """New point-location state (own buffers): no anchor, no counts."""
        n, dim = self.qp.F.shape
        m = self.qp.G.shape[0]
        # the compiled location's state (_point_location.I_*) and work buffers (work_layout)
        self._ist = np.zeros(_pl.I_EXTRA + self.K_CANDIDATES, dtype=np.int64)
        self._ist[[_pl.I_LAST, _pl.I_HINT, _pl.I_REACHED]] = -1
        w = work_layout(dim, m, n)
        self._lw = np.zeros(w["size"].stop)
        self._theta_last = self._lw[w["theta_last"]]
        self._b_last, self._b = self._lw[w["b_last"]], self._lw[w["b"]]
        self._za = self._lw[w["za"]]
        # the compiled miss path's own buffers: f = Fθ + f0, DAQP's working set, a scratch
        self._fq = np.zeros(n)
        self._sense = np.zeros(m, dtype=np.int32)
        self._iw = np.zeros(2 * m + 1, dtype=np.int64)

    # point-location state and counts, read from the compiled state (ist)
    @property
    def _last(self) -> int:
        return int(self._ist[_pl.I_LAST])

    @property
    def _hint(self) -> int:
        return int(self._ist[_pl.I_HINT])

    @property
    def _reached(self) -> int:
        return int(self._ist[_pl.I_REACHED])

    @property
    def walk_misses(self) -> int:
        """Anchored walks that did not end in the region holding θ."""
        return int(self._ist[_pl.I_MISSES])

    @property
    def stage_counts(self) -> list[int]:
        """Answers per stage: walk, candidate list, top list, not found."""
        return self._ist[_pl.I_STAGE : _pl.I_STAGE + 4].tolist()

    @property
    def walk_steps(self) -> list[int]:
        """Facets crossed by every anchored walk (sorted; from a histogram whose last bin,
        ``HIST`` - 1 facets, holds the longer walks: bounded memory)."""
        h = self._ist[_pl.I_HIST : _pl.I_HIST + _pl.HIST]
        return np.repeat(np.arange(h.size), h).tolist()

    def _set_anchor(self, j: int, theta: np.ndarray | None, b: np.ndarray | None) -> None:
        """Anchor the next walk in region j at θ with b(θ) (j < 0 or θ None: no anchor)."""
        ist = self._ist
        ist[_pl.I_LAST] = j
        if j >= 0 and theta is not None and b is not None:
            self._theta_last[:] = theta
            self._b_last[:] = b
            ist[_pl.I_HINT] = j
            ist[_pl.I_NEXTRA] = 0
            ist[_pl.I_ANCHORED] = 1
        else:
            ist[_pl.I_ANCHORED] = 0

    # ------------------------------------------------------------------ construction
    def _regions(self, active_sets: list[tuple[int, ...]], order: np.ndarray) -> dict:
        qp = self.qp
        n, dim = qp.F.shape
        m = qp.G.shape[0]
        Hinv = np.linalg.inv(qp.H)
        Zs, z0s, Lams, lam0s, dscs, pscs, act_ptr, act_idx, kept = (
            [],
            [],
            [],
            [],
            [],
            [],
            [0],
            [],
            [],
        )
        for idx in order.tolist():
            act = np.asarray(active_sets[idx], dtype=np.int64)
            region = self._region(act, Hinv)
            if region is None:
                continue
            Z, z0, Lam, lam0, dsc, psc = region
            Zs.append(Z)
            z0s.append(z0)
            Lams.append(Lam)
            lam0s.append(lam0)
            dscs.append(dsc)
            pscs.append(psc)
            act_idx.append(act)
            act_ptr.append(act_ptr[-1] + act.size)
            kept.append(idx)
        c = np.ascontiguousarray
        return {
            "Z": c(np.array(Zs) if Zs else np.zeros((0, n, dim))),
            "z0": c(np.array(z0s) if z0s else np.zeros((0, n))),
            "act_ptr": np.asarray(act_ptr, dtype=np.int64),
            "act_idx": c(np.concatenate(act_idx) if act_idx else np.zeros(0, np.int64)),
            "Lam": c(np.vstack(Lams) if Lams else np.zeros((0, dim))),
            "lam0": c(np.concatenate(lam0s) if lam0s else np.zeros(0)),
            "dsc": c(np.concatenate(dscs) if dscs else np.zeros(0)),
            "psc": c(np.array(pscs) if pscs else np.zeros((0, m))),
            "kept": np.asarray(kept, dtype=np.int64),
        }

    def _region(self, act: np.ndarray, Hinv: np.ndarray):
        """(Z, z0, Λ, λ0, dual row scales, primal row scales) of the region of ``act``, or None
        (LICQ fails, or a θ-independent row is violated: no full-dimensional region)."""
        qp = self.qp
        m = qp.G.shape[0]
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
        # primal feasibility of the inactive rows, G_i z(θ) - b_i(θ) <= 0, as rows in θ
        Hp = qp.G @ Z - qp.W
        kp = qp.w0 - qp.G @ z0
        inactive = np.ones(m, dtype=bool)
        inactive[act] = False
        # Each row's violation is scaled by its inf-norm in θ (a relative tolerance); rows with
        # no θ-dependence are constant: satisfied ones are skipped (scale 0), a violated one
        # means no region.
        sp = np.abs(Hp).max(axis=1)
        const_p = sp < 1e-14
        if np.any(inactive & const_p & (kp < -1e-9)):
            return None
        psc = np.where(inactive & ~const_p, 1.0 / np.maximum(sp, 1e-12), 0.0)
        sd = np.abs(Lam).max(axis=1) if act.size else np.zeros(0)
        const_d = sd < 1e-14
        if np.any(const_d & (lam0 < -1e-9)):
            return None
        dsc = np.where(~const_d, 1.0 / np.maximum(sd, 1e-12), 0.0)
        return Z, z0, Lam, lam0, dsc, psc

    def _graph(self, kept: np.ndarray, transitions: list[tuple[int, int, int]]) -> dict:
        """Facet neighbours, swap neighbours, candidate and top lists (set operations only)."""
        R, m = self.n_regions, self.qp.G.shape[0]
        ptr = self.arrays["act_ptr"].tolist()
        # across primal facet i of region j: the set with i added; across the dual facet of
        # active c: the set with c dropped.  Both from the drop-one subsets of every set.
        pnb = np.full((R, m), -1, dtype=np.int64)
        dnb = np.full(int(ptr[-1]) if ptr else 0, -1, dtype=np.int64)
        for k, act in enumerate(self.active_sets):
            for t, c in enumerate(act):
                j = self.index.get(act[:t] + act[t + 1 :], -1)
                dnb[ptr[k] + t] = j
                if j >= 0:
                    pnb[j, c] = k
        sw_start, sw_idx, sw_add, sw_rem = _swaps(self.active_sets)
        # candidate lists: the most frequent successors in training closed loops, then the
        # one-constraint neighbours, then the swaps; each at most K_CANDIDATES long
        succ: list[list[tuple[int, int]]] = [[] for _ in range(R)]
        for i, j, cnt in transitions:
            succ[i].append((-cnt, j))
        nbs = _neighbours(self.active_sets)
        rows = []
        for j in range(R):
            seen: dict[int, None] = {}
            for c in [k for _, k in sorted(succ[j])] + nbs[j]:
                seen.setdefault(c, None)
            for c in sw_idx[sw_start[j] : sw_start[j + 1]].tolist():
                seen.setdefault(c, None)
            seen.pop(j, None)
            rows.append(list(seen)[: self.K_CANDIDATES])
        cand_start, cand_idx = _csr(rows)
        return {
            "pnb": pnb,
            "dnb": dnb,
            "sw_start": sw_start,
            "sw_idx": sw_idx,
            "sw_add": sw_add,
            "sw_rem": sw_rem,
            "cand_start": cand_start,
            "cand_idx": cand_idx,
            # the regions are stored most visited first
            "top": np.arange(min(R, self.K_TOP), dtype=np.int64),
        }

    def fresh(self) -> ExplicitLaw:
        """A copy sharing the (read-only) regions with its own point-location state: one per
        controller instance, so a process builds each law's regions once."""
        c = copy.copy(self)
        c._reset_state()
        # its own DAQP workspace (the hot start is per-instance state), set up now: not in a solve
        qp = self.qp
        c._hot = HotStartQP(qp.H, qp.F, qp.f0, qp.G) if self.n_regions else None
        return c

    def anchor(self, theta: np.ndarray, active_set: tuple[int, ...]) -> int:
        """Start the next walk from ``theta`` in the region of ``active_set`` (e.g. the active set
        of an implicit QP solution after a fallback); returns the region or -1 if not stored (the
        next location then starts from the candidate lists of the last region located)."""
        act = tuple(int(c) for c in active_set)
        j = self.index.get(act, -1)
        if j >= 0:
            th = np.array(theta, dtype=np.float64)
            self._set_anchor(j, th, self.qp.W @ th + self.qp.w0)
        else:
            # θ is in no stored region; the next parameters likely re-enter one next to this
            # active set: the stored sets one constraint away become extra candidates
            self._set_anchor(-1, None, None)
            if self.max_list_tests <= 0:
                self._ist[_pl.I_NEXTRA] = 0  # no list tests: the next miss goes to the QP
                return j
            near = [self.index.get(act[:k] + act[k + 1 :], -1) for k in range(len(act))]
            near += self._supersets.get(act, [])
            near = list(dict.fromkeys(c for c in near if c >= 0))[: self.K_CANDIDATES]
            self._ist[_pl.I_EXTRA : _pl.I_EXTRA + len(near)] = near
            self._ist[_pl.I_NEXTRA] = len(near)
        return j

    @property
    def n_regions(self) -> int:
        return len(self.active_sets)

    @property
    def nbytes(self) -> int:
        """Memory of the stored regions and their graph, bytes."""
        return int(sum(x.nbytes for x in self.arrays.values()))

    # ------------------------------------------------------------------ online
    def locate(self, theta: np.ndarray) -> int:
        """Region index (stored order) containing θ, or -1.

        ``method = "bounded"`` (default): the compiled bounded point location
        (:func:`~vehgym.baselines._point_location.locate_bounded`: walk from the last located
        parameter, at most ``max_walk`` facets, then the bounded candidate lists, then the
        ``K_TOP`` most visited regions), at most ``max_walk + 1 + 4 K_CANDIDATES + K_TOP``
        region tests; -1 means θ is in none of them (the caller solves the QP and
        :meth:`anchor` s).  ``method = "scan"``: every region (unbounded; for analysis).
        """
        return self._locate(np.ascontiguousarray(theta, dtype=np.float64))

    def _locate(self, theta: np.ndarray) -> int:
        """:meth:`locate` of a contiguous float64 θ; always leaves b(θ) in ``_b``."""
        if self.n_regions == 0:
            b_vector(theta, self._Wcols, self._Wc, self._w0, self._b)  # solve() reads b(θ)
            return -1
        if self.method == "scan":
            return self.locate_scan(theta)
        # one compiled call: the walk from the anchor, the lists, the state update
        return locate_step(
            theta,
            self._ist,
            self._lw,
            self._lf,
            self._li,
            self._lay,
            self.max_walk,
            self.tol,
            self.max_list_tests,
        )

    def locate_scan(self, theta: np.ndarray) -> int:
        """Exhaustive location (every region, most visited first): unbounded, for analysis.
        Writes b(θ) and z(θ) into the scratch ``_b``, ``_za`` as :meth:`locate` does
        (:meth:`solve` reads them)."""
        a = self.arrays
        return int(
            locate_scan(
                np.ascontiguousarray(theta, dtype=np.float64),
                self.tol,
                self._Wcols,
                self._Wc,
                self._w0,
                self._G,
                a["Z"],
                a["z0"],
                a["act_ptr"],
                a["Lam"],
                a["lam0"],
                a["dsc"],
                a["psc"],
                self._b,
                self._za,
            )
        )

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray | None, int]:
        """(first ``n_out`` entries of z*(θ), region) or (None, -1) outside the stored regions."""
        j = self.locate(theta)
        if j < 0:
            return None, -1
        k = self.n_out
        return self.arrays["Z"][j, :k] @ theta + self.arrays["z0"][j, :k], j

    #: :meth:`solve` answer sources
    LOCATED, QP_IN_REGION, QP_OUTSIDE, QP_FAILED = 0, 1, 2, 3

    def solve(self, theta: np.ndarray) -> tuple[np.ndarray | None, int, int]:
        """The law at θ, exact everywhere: (first ``n_out`` entries of z*(θ), region or -1,
        source).

        Source :attr:`LOCATED`: the bounded point location found stored region j (affine map).
        Otherwise the law's own QP is solved at θ by DAQP (:class:`~._law_qp.HotStartQP`),
        hot-started from the active set of the region the walk reached (else of the last
        located region, else the previous QP's working set): :attr:`QP_IN_REGION` if the
        optimal active set is a stored region's (the region is returned and the next walk
        starts there), :attr:`QP_OUTSIDE` if θ lies in no stored region, :attr:`QP_FAILED`
        (None) if DAQP fails (the caller answers otherwise)."""
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        j = self._locate(theta)
        if j >= 0:
            self._ist[_pl.I_QPLAST] = 0
            # the membership test that found j computed z(θ) = Z_j θ + z0_j into _za
            return self._za[: self.n_out].copy(), j, self.LOCATED
        return self.solve_missed(theta)

    def solve_missed(self, theta: np.ndarray) -> tuple[np.ndarray | None, int, int]:
        """:meth:`solve` after a point location of this contiguous float64 θ found no region
        (it left b(θ) in the work buffer): the law's QP, hot-started (see :meth:`solve`)."""
        k = self.n_out
        if self._hot is None:
            qp = self.qp
            self._hot = HotStartQP(qp.H, qp.F, qp.f0, qp.G)
        warm = None  # the previous QP's working set
        if not self._ist[_pl.I_QPLAST] and self.n_regions:
            # the region the walk reached, else the last located, else the most visited one
            src = self._reached if self._reached >= 0 else max(self._hint, 0)
            ptr = self.arrays["act_ptr"]
            warm = self.arrays["act_idx"][ptr[src] : ptr[src + 1]]
        # b(θ) = Wθ + w0 is in self._b: locate wrote it (and keeps it on a miss)
        b = self._b
        z, lam, flag = self._hot.solve(theta, b, warm)
        if flag <= 0:
            self._ist[_pl.I_QPLAST] = 0
            self._set_anchor(-1, None, None)
            return None, -1, self.QP_FAILED
        self._ist[_pl.I_QPLAST] = 1
        act = tuple(np.flatnonzero(lam).tolist())
        j = self.index.get(act, -1)
        if j < 0:  # weakly active rows (zero multiplier) in a stored set: by the residual, as
            # the build's active_set_of (b is b(θ) already)
            act = tuple(np.flatnonzero(self._G @ z - b >= -1e-7 * (1.0 + np.abs(b))).tolist())
            j = self.index.get(act, -1)
        if j >= 0:
            self._set_anchor(j, theta, b)
        else:
            self.anchor(theta, act)
        return z[:k].copy(), j, self.QP_IN_REGION if j >= 0 else self.QP_OUTSIDE

    def solve_missed_into(
        self, theta: np.ndarray, base: np.ndarray, out: np.ndarray
    ) -> tuple[int, int]:
        """:meth:`solve_missed` with its glue compiled (:mod:`._law_miss`): the same DAQP
        solve, region, anchor and extra candidates; ``out = base + z*(θ)[:len(out)]``
        (``base``: e.g. u_prev, for a law in input increments).  Returns (region or -1,
        source); on :attr:`QP_FAILED` ``out`` is untouched."""
        if self._hot is None:
            qp = self.qp
            self._hot = HotStartQP(qp.H, qp.F, qp.f0, qp.G)
        lf, li, lay, ist = self._lf, self._li, self._lay, self._ist
        warm = miss_prepare(theta, ist, lf, li, lay, self._F, self._f0, self._fq, self._sense)
        # b(θ) = Wθ + w0 is in self._b: locate wrote it (and keeps it on a miss)
        x, lam, flag = self._hot.solve_prepared(
            self._fq, self._b, self._sense if warm >= 0 else None, warm != 0
        )
        if flag <= 0:
            ist[_pl.I_QPLAST] = 0
            self._set_anchor(-1, None, None)
            return -1, self.QP_FAILED
        j = self._miss_finish(
            x, lam, theta, ist, self._lw, self._iw, self.max_list_tests, base, out
        )
        return j, self.QP_IN_REGION if j >= 0 else self.QP_OUTSIDE

    def _miss_finish(
        self,
        x: np.ndarray,
        lam: np.ndarray,
        theta: np.ndarray,
        ist: np.ndarray,
        lw: np.ndarray,
        iw: np.ndarray,
        max_tests: int,
        base: np.ndarray,
        out: np.ndarray,
    ) -> int:
        """The compiled half after DAQP (:func:`._law_miss.miss_finish`) on this law's packed
        arrays and active-set hash tables, with the given state and work buffers."""
        t = self._sets
        return int(
            miss_finish(
                x,
                lam,
                theta,
                ist,
                lw,
                self._lf,
                self._li,
                self._lay,
                t.keys,
                t.hs,
                t.hk,
                t.dh,
                t.dk,
                t.dt,
                iw,
                max_tests,
                self.K_CANDIDATES,
                base,
                out,
            )
        )

    def warm_compiled_miss(self, n_out: int) -> None:
        """Call both compiled halves of :meth:`solve_missed_into` once on copies of this law's
        state and buffers (numba loads its cache at a signature's first call, which would
        otherwise land in the first timed miss); no DAQP solve, nothing of the law changes."""
        ist, lw = self._ist.copy(), self._lw.copy()
        theta = np.zeros(self._F.shape[1])
        miss_prepare(
            theta,
            ist,
            self._lf,
            self._li,
            self._lay,
            self._F,
            self._f0,
            self._fq.copy(),
            self._sense.copy(),
        )
        x, lam = np.zeros(self._F.shape[0]), np.zeros(self._sense.size)
        self._miss_finish(
            x, lam, theta, ist, lw, self._iw.copy(), 0, np.zeros(n_out), np.zeros(n_out)
        )

    # ------------------------------------------------------------------ storage
    def save(self, path: Path, key: str, meta: dict) -> None:
        """Write the active sets (stored order), counts, transitions and ``meta`` as JSON."""
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "key": key,
            "meta": meta,
            "active_sets": [list(a) for a in self.active_sets],
            "counts": self.counts,
        }
        if self.transitions:
            payload["transitions"] = [list(t) for t in self.transitions]
        path.write_text(json.dumps(payload))

    @staticmethod
    def load_active_sets(
        path: Path, key: str, with_transitions: bool = False
    ) -> tuple[list[tuple[int, ...]], list[int], dict] | None:
        """(active sets, counts, meta) of the stored law at ``path`` if its key is ``key``;
        ``with_transitions``: meta["transitions"] holds the stored region transitions."""
        if not path.exists():
            return None
        data = json.loads(path.read_text())
        if data.get("key") != key:
            return None
        meta = dict(data.get("meta", {}))
        if with_transitions:
            meta["transitions"] = [tuple(t) for t in data.get("transitions", [])]
        return [tuple(a) for a in data["active_sets"]], list(data["counts"]), meta

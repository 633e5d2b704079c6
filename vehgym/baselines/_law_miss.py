"""Compiled glue of an explicit law's QP answer (a point-location miss), around DAQP.

Where the bounded point location (:func:`~vehgym.baselines._point_location.locate_step`) finds
no stored region, :meth:`ExplicitLaw.solve_missed
<vehgym.baselines.explicit_mpc.ExplicitLaw.solve_missed>` solves the law's mpQP at θ by DAQP
hot-started from the active set of the region the walk reached, then names the stored region
of the optimal active set (a dict lookup of the set's tuple), anchors the next walk there, or,
outside every stored region, collects the stored sets one constraint away as the next
location's extra candidates.  On the Python path that is ~20 numpy calls and dict lookups
around the solver; in the closed loop, with the code and data cold after the env step, they
cost several times the hot-started solve itself.

Here the same steps are two compiled calls, :func:`miss_prepare` (the linear cost
f = Fθ + f0 and DAQP's initial working set into preallocated buffers) and :func:`miss_finish`
(the active set from the multipliers, its stored region by hash lookup, the residual test for
weakly active rows, the anchor or the extra candidates, the first ``n_out`` entries of z),
with only DAQP's own call in Python.  Active sets are looked up by an order-independent hash
(the XOR of a random 64-bit key per constraint row) in a sorted table, each hit verified
against the stored set element by element, so the answer is the dict lookup's: the fused
``empc`` takes the same decisions as the Python path (tested).
"""

from __future__ import annotations

import numba
import numpy as np

from ._point_location import (
    I_ANCHORED,
    I_EXTRA,
    I_HINT,
    I_LAST,
    I_NEXTRA,
    I_QPLAST,
    I_REACHED,
    _work,
    unpack_law,
)

__all__ = ["SetTables", "miss_prepare", "miss_finish"]


class SetTables:
    """Hash tables of a law's stored active sets (regions in stored order).

    ``hs``/``hk``: the sets' hashes, sorted, and their regions; ``dh``/``dk``/``dt``: the hash
    of every stored set with one element dropped, sorted, its region and the dropped
    position (the regions one constraint *above* an unstored set, ExplicitLaw._supersets).

    Args:
        act_ptr, act_idx: the stored sets in CSR form (ExplicitLaw.arrays).
        m: constraint rows of the law's QP.
        keys: the per-row keys (default: fixed random 64-bit ones; tests pass colliding ones,
            which only cost time: every hit is verified).
    """

    def __init__(
        self, act_ptr: np.ndarray, act_idx: np.ndarray, m: int, keys: np.ndarray | None = None
    ) -> None:
        if keys is None:  # fixed: the tables depend on the sets only
            rng = np.random.default_rng(0x5EED)
            keys = rng.integers(np.iinfo(np.int64).min, np.iinfo(np.int64).max, size=m)
        self.keys = np.asarray(keys, dtype=np.int64)
        ptr = np.asarray(act_ptr, dtype=np.int64)
        idx = np.asarray(act_idx, dtype=np.int64)
        R = ptr.size - 1
        sizes = np.diff(ptr)
        region = np.repeat(np.arange(R, dtype=np.int64), sizes)
        h = np.zeros(R, dtype=np.int64)
        if idx.size:
            np.bitwise_xor.at(h, region, self.keys[idx])
        order = np.argsort(h, kind="stable")
        self.hs, self.hk = h[order], order.astype(np.int64)
        d = h[region] ^ self.keys[idx] if idx.size else np.zeros(0, dtype=np.int64)
        pos = np.arange(idx.size, dtype=np.int64) - ptr[region] if idx.size else d
        o2 = np.argsort(d, kind="stable")
        self.dh, self.dk, self.dt = d[o2], region[o2], pos[o2]


@numba.njit(cache=True)
def _same(ai, start, size, skip, act, na, askip):
    """Stored set ai[start:start+size] without position ``skip`` (-1: none) equals act[:na]
    without position ``askip`` (-1: none), as ordered tuples (the Python path's dict keys)."""
    if size - (skip >= 0) != na - (askip >= 0):
        return False
    i = 0
    k = 0
    while i < size and k < na:
        if i == skip:
            i += 1
            continue
        if k == askip:
            k += 1
            continue
        if ai[start + i] != act[k]:
            return False
        i += 1
        k += 1
    while i < size and i == skip:
        i += 1
    while k < na and k == askip:
        k += 1
    return i == size and k == na


@numba.njit(cache=True)
def _find(h, act, na, askip, hs, hk, ap, ai):
    """Stored region whose set equals act[:na] without position ``askip``, or -1."""
    t = np.searchsorted(hs, h)
    while t < hs.shape[0] and hs[t] == h:
        r = hk[t]
        if _same(ai, ap[r], ap[r + 1] - ap[r], -1, act, na, askip):
            return r
        t += 1
    return -1


@numba.njit(cache=True)
def _push_unique(ext, ne, c):  # pragma: no cover - compiled
    """Append region ``c`` to the first ``ne`` extra candidates ``ext`` unless it is already
    one of them; the new count (the caller checks the capacity)."""
    for q in range(ne):
        if ext[q] == c:
            return ne
    ext[ne] = c
    return ne + 1


@numba.njit(cache=True)
def miss_prepare(theta, ist, lf, li, lay, F, f0, f, sense):  # pragma: no cover - compiled
    """f = Fθ + f0 into ``f``; DAQP's working set into ``sense`` (1: starts active): the set of
    the region the last walk reached, else of the last located region, else of the most
    visited one.  Returns the size of that set, or -1 after a QP answer (then DAQP starts
    from its previous working set and ``sense`` is not used)."""
    n, dim = F.shape
    for a in range(n):
        acc = 0.0
        for c in range(dim):
            acc += F[a, c] * theta[c]
        f[a] = acc + f0[a]  # (F @ θ) + f0, numpy's order
    if ist[I_QPLAST]:
        return -1
    arrs = unpack_law(lf, li, lay)
    ap, ai = arrs[6], arrs[7]
    if ap.shape[0] <= 1:
        return -1
    src = ist[I_REACHED] if ist[I_REACHED] >= 0 else max(ist[I_HINT], 0)
    sense[:] = 0
    for t in range(ap[src], ap[src + 1]):
        sense[ai[t]] = 1
    return ap[src + 1] - ap[src]


@numba.njit(cache=True)
def miss_finish(
    x, lam, theta, ist, lw, lf, li, lay, keys, hs, hk, dh, dk, dt, iw, max_tests, k_cand, base, out
):  # pragma: no cover - compiled
    """After DAQP solved the law's QP at θ (solution ``x``, multipliers ``lam``, success;
    ``iw``: an int64 scratch of at least 2 m + 1 entries, the law instance's own):
    the region of the optimal active set (the rows with a nonzero multiplier; if not stored,
    the rows active by residual, ``G z - b >= -1e-7 (1 + |b|)`` with b = b(θ) from the work
    buffer), then the point-location state as ExplicitLaw.solve_missed leaves it, and
    ``out[q] = base[q] + x[q]`` for q < len(out).  Returns the stored region or -1."""
    arrs = unpack_law(lf, li, lay)
    G, ap, ai = arrs[3], arrs[6], arrs[7]
    m, n = G.shape
    dim = theta.shape[0]
    theta_last, b_last, b, za, zb, probe, bprobe = _work(lw, dim, m, n)
    ist[I_QPLAST] = 1
    act = iw
    na = 0
    h = 0
    for i in range(m):
        if lam[i] != 0.0:
            act[na] = i
            na += 1
            h ^= keys[i]
    j = _find(h, act, na, -1, hs, hk, ap, ai)
    if j < 0:  # weakly active rows (zero multiplier) in a stored set: by the residual
        na = 0
        h = 0
        for i in range(m):
            acc = 0.0
            for a in range(n):
                acc += G[i, a] * x[a]
            if acc - b[i] >= -1e-7 * (1.0 + abs(b[i])):
                act[na] = i
                na += 1
                h ^= keys[i]
        j = _find(h, act, na, -1, hs, hk, ap, ai)
    if j >= 0:  # ExplicitLaw._set_anchor(j, θ, b)
        ist[I_LAST] = j
        theta_last[:] = theta
        b_last[:] = b
        ist[I_HINT] = j
        ist[I_NEXTRA] = 0
        ist[I_ANCHORED] = 1
    else:  # ExplicitLaw.anchor of an unstored set: no anchor, its stored neighbours as extras
        ist[I_LAST] = -1
        ist[I_ANCHORED] = 0
        ne = 0
        if max_tests > 0:
            ext = ist[I_EXTRA : I_EXTRA + k_cand]
            # the stored sets one constraint below (drop position k), in order of k ...
            for k in range(na):
                c = _find(h ^ keys[act[k]], act, na, k, hs, hk, ap, ai)
                if c >= 0 and ne < k_cand:
                    ne = _push_unique(ext, ne, c)
            # ... then those one constraint above, in stored order (collected, sorted, in
            # the tail of the scratch iw: at most m - na of them)
            cnt = 0
            t = np.searchsorted(dh, h)
            start = na
            while t < dh.shape[0] and dh[t] == h:
                r = dk[t]
                if _same(ai, ap[r], ap[r + 1] - ap[r], dt[t], act, na, -1):
                    iw[start + cnt] = r
                    cnt += 1
                t += 1
            if cnt > 1:
                iw[start : start + cnt].sort()
            for q in range(cnt):
                c = iw[start + q]
                if ne >= k_cand:
                    break
                ne = _push_unique(ext, ne, c)
        ist[I_NEXTRA] = ne
    for q in range(out.shape[0]):
        out[q] = base[q] + x[q]
    return j

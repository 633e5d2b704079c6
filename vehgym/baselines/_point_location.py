"""Compiled point location of an explicit (piecewise-affine) MPC law with a bounded worst case.

The critical regions of :class:`~vehgym.baselines.explicit_mpc.ExplicitLaw` are stored in
*factored* form instead of as explicit inequality matrices.  For region j with active set 𝒜:

    z(θ) = Z_j θ + z0_j              (the QP solution, n entries)
    λ(θ) = Λ_j θ + λ0_j              (the active multipliers, |𝒜| entries)
    θ ∈ region j  ⇔  λ(θ) ≥ 0  and  G_i z(θ) ≤ b_i(θ) = W_i θ + w0_i  for i ∉ 𝒜

G, W, w0 are shared by all regions, so a region costs (n + |𝒜|) · dim numbers instead of
(m rows) · dim: for the truck (n = 14, |𝒜| ≈ 8, m = 202, dim = 95) about 9x less memory, and a
membership test is ~5 000 multiply-adds (b(θ) once per call, from a sparse W) instead of ~19 000.
Each row's violation is divided by the inf-norm of that row as a function of θ (``psc``/``dsc``
hold the inverses; 0 marks a row that is constant in θ and satisfied, or an active row), so the
tolerance is relative, as in the explicit form.

:func:`locate_bounded` is the online point location; it tests at most
``max_walk + 1 + max_tests`` regions (``max_tests``: the caller's budget for the lists below,
at most ``4 * K + len(top)``; K: the candidate-list length) and then gives up (the caller solves
the QP, :meth:`ExplicitLaw.solve`, whose optimal active set names the region):

1. **walk**: from the last located parameter θ0 in region j, follow θ(t) = θ0 + t (θ1 − θ0)
   through stored facet neighbours (the parametric active-set path), at most ``max_walk``
   facets; one test when θ1 is still in j (the usual case);
2. **candidate lists**: on a walk miss (a crossing that changes 3+ constraints at once, or
   leaves the stored regions), the bounded per-region candidate lists of the region the walk
   reached, of the anchor and of the last located region: the regions most often met next in
   the training closed loops, then one-constraint and swap neighbours;
   after a QP fallback whose active set is not stored, the stored regions one constraint away
   from that set;
3. **top list**: the most visited regions (an episode's first step: the parameter at rest).

Cost of one region test for the truck law (95 parameters, 202 rows, measured): ~1 µs with the
region's data in cache; b(θ) once per call ~1.7 µs (dense over W's 54 nonzero columns; the
earlier CSR form was a serial chain of dependent adds, 5-10 µs); a walk step ~4 µs.

Every region is exact, so the search order changes only the time, never the answer.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "locate_bounded",
    "locate_scan",
    "locate_step",
    "b_vector",
    "pack_law",
    "unpack_law",
    "work_layout",
    "law_za",
    "LAW_ARRAYS",
]

#: The law's arrays :func:`locate_bounded` takes last, in order (``ExplicitLaw`` passes them as
#: one prebuilt tuple: no per-call lookups)
LAW_ARRAYS = (
    "Wcols",
    "Wc",
    "w0",
    "G",
    "Z",
    "z0",
    "act_ptr",
    "act_idx",
    "Lam",
    "lam0",
    "dsc",
    "psc",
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


#: LLVM fast-math flags of the kernels: reassociation (SIMD sums) and fused multiply-add.  The
#: strict IEEE order made every dot product a serial chain of dependent adds (latency-bound:
#: b(θ) took 5-10 µs, ~6x what the SIMD form takes); reassociation changes sums in the last
#: bits only, far below the membership tolerance (1e-8 relative).  No nnan/ninf: comparisons
#: keep their IEEE meaning.
FASTMATH = {"reassoc", "contract"}


@numba.njit(cache=True, fastmath=FASTMATH)
def b_vector(theta, Wcols, Wc, w0, out):
    """out = W θ + w0 with W stored densely over its nonzero columns ``Wcols`` (``Wc``: W's
    rows on those columns; for the truck 54 of 95 columns: the previews enter only the cost)."""
    nc = Wcols.shape[0]
    t = np.empty(nc)
    for k in range(nc):
        t[k] = theta[Wcols[k]]
    for i in range(w0.shape[0]):
        acc = w0[i]
        for k in range(nc):
            acc += Wc[i, k] * t[k]
        out[i] = acc


@numba.njit(cache=True, fastmath=FASTMATH)
def _z_of(theta, Z, z0, j, out):
    n, dim = Z.shape[1], Z.shape[2]
    for a in range(n):
        acc = z0[j, a]
        for c in range(dim):
            acc += Z[j, a, c] * theta[c]
        out[a] = acc


@numba.njit(cache=True, fastmath=FASTMATH)
def _inside(theta, b, j, G, Z, z0, ap, Lam, lam0, dsc, psc, tol, z):
    """θ (with b = b(θ)) satisfies region j's inequalities to ``tol``; exits at the first
    violated row, dual rows (cheap) first."""
    dim = theta.shape[0]
    for t in range(ap[j], ap[j + 1]):
        s = dsc[t]
        if s == 0.0:
            continue
        acc = lam0[t]
        for c in range(dim):
            acc += Lam[t, c] * theta[c]
        if -acc * s > tol:
            return False
    _z_of(theta, Z, z0, j, z)
    m, n = G.shape
    for i in range(m):
        s = psc[j, i]
        if s == 0.0:
            continue
        acc = -b[i]
        for a in range(n):
            acc += G[i, a] * z[a]
        if acc * s > tol:
            return False
    return True


@numba.njit(cache=True, fastmath=FASTMATH)
def _walk(
    theta0,
    b0,
    theta1,
    b1,
    j,
    max_walk,
    tol,
    G,
    Z,
    z0,
    ap,
    ai,
    Lam,
    lam0,
    dsc,
    psc,
    pnb,
    dnb,
    sw_start,
    sw_idx,
    sw_add,
    sw_rem,
    za,
    zb,
    probe,
    bprobe,
):
    """Follow the segment θ0 → θ1 from region j (which holds θ0); returns (region holding θ1 or
    -1, region reached, facets crossed).  Where the region across a facet is not stored as the
    one-constraint neighbour (a degenerate crossing: constraint c enters while another leaves),
    the stored swap neighbours (c in, one out; or c out, one in) holding the point just past the
    crossing are tried."""
    dim = theta0.shape[0]
    m, n = G.shape
    t_cur = 0.0
    for step in range(max_walk + 1):
        if _inside(theta1, b1, j, G, Z, z0, ap, Lam, lam0, dsc, psc, tol, za):
            return j, j, step
        if step == max_walk:
            return -1, j, step
        # first facet the segment leaves region j by: s(t) = s0 + t (s1 - s0) crosses 0
        _z_of(theta0, Z, z0, j, za)
        _z_of(theta1, Z, z0, j, zb)
        t_min = 2.0
        code = 0  # +(i+1): primal row i (adds constraint i); -(t+1): dual entry t (drops ai[t])
        for i in range(m):
            s = psc[j, i]
            if s == 0.0:
                continue
            s0 = -b0[i]
            s1 = -b1[i]
            for a in range(n):
                s0 += G[i, a] * za[a]
                s1 += G[i, a] * zb[a]
            s0 *= s
            s1 *= s
            if s1 > tol:
                t = -s0 / (s1 - s0) if s1 - s0 > 0.0 else 0.0
                if t < t_cur:
                    t = t_cur
                if t < t_min:
                    t_min = t
                    code = i + 1
        for t_ in range(ap[j], ap[j + 1]):
            s = dsc[t_]
            if s == 0.0:
                continue
            s0 = lam0[t_]
            s1 = lam0[t_]
            for c in range(dim):
                s0 += Lam[t_, c] * theta0[c]
                s1 += Lam[t_, c] * theta1[c]
            s0 *= -s
            s1 *= -s
            if s1 > tol:
                t = -s0 / (s1 - s0) if s1 - s0 > 0.0 else 0.0
                if t < t_cur:
                    t = t_cur
                if t < t_min:
                    t_min = t
                    code = -(t_ + 1)
        if code == 0:  # rounding: θ1 failed the test but crosses no facet; give up
            return -1, j, step
        if code > 0:
            nb = pnb[j, code - 1]
            c = code - 1
        else:
            nb = dnb[-code - 1]
            c = ai[-code - 1]
        if nb < 0:
            tp = min(t_min + 1e-6, 1.0)
            for q in range(dim):
                probe[q] = theta0[q] + tp * (theta1[q] - theta0[q])
            for q in range(m):
                bprobe[q] = b0[q] + tp * (b1[q] - b0[q])
            for t_ in range(sw_start[j], sw_start[j + 1]):
                if (code > 0 and sw_add[t_] == c) or (code < 0 and sw_rem[t_] == c):
                    cand = sw_idx[t_]
                    if _inside(
                        probe, bprobe, cand, G, Z, z0, ap, Lam, lam0, dsc, psc, 1e3 * tol, za
                    ):
                        nb = cand
                        break
            if nb < 0:
                return -1, j, step
        j = nb
        t_cur = t_min
    return -1, j, max_walk


@numba.njit(cache=True, fastmath=FASTMATH)
def locate_bounded(
    theta,
    theta0,
    b0,
    last,
    hint,
    max_walk,
    tol,
    max_tests,
    extra,
    b,
    za,
    zb,
    probe,
    bprobe,
    Wcols,
    Wc,
    w0,
    G,
    Z,
    z0,
    ap,
    ai,
    Lam,
    lam0,
    dsc,
    psc,
    pnb,
    dnb,
    sw_start,
    sw_idx,
    sw_add,
    sw_rem,
    cand_start,
    cand_idx,
    top,
):
    """Bounded point location (module docstring); writes b(θ) into ``b``; the arguments from
    ``Wcols`` on are the law's (read-only) arrays, :data:`LAW_ARRAYS` in order.  ``extra``: more
    candidates tried before the top list (the stored neighbours of an unstored active set the
    caller's QP found last); ``max_tests``: at most this many region tests after the walk
    (candidate, extra and top lists together; 0: the walk only).

    Returns (region or -1, facets crossed, stage, region the walk reached or -1): stage 0 walk,
    1 candidate list, 2 top list, 3 not found; ``last`` (with θ0, b0) anchors the walk,
    ``hint`` (-1: none) is the last region located."""
    b_vector(theta, Wcols, Wc, w0, b)
    reached = -1
    steps = 0
    if last >= 0:
        j, reached, steps = _walk(
            theta0,
            b0,
            theta,
            b,
            last,
            max_walk,
            tol,
            G,
            Z,
            z0,
            ap,
            ai,
            Lam,
            lam0,
            dsc,
            psc,
            pnb,
            dnb,
            sw_start,
            sw_idx,
            sw_add,
            sw_rem,
            za,
            zb,
            probe,
            bprobe,
        )
        if j >= 0:
            return j, steps, 0, reached
    tests = 0
    for k in range(3):
        src = reached if k == 0 else (last if k == 1 else hint)
        if src < 0 or (k == 1 and src == reached) or (k == 2 and (src == reached or src == last)):
            continue
        for t in range(cand_start[src], cand_start[src + 1]):
            if tests >= max_tests:
                return -1, steps, 3, reached
            tests += 1
            c = cand_idx[t]
            if _inside(theta, b, c, G, Z, z0, ap, Lam, lam0, dsc, psc, tol, za):
                return c, steps, 1, reached
    for t in range(extra.shape[0]):
        if tests >= max_tests:
            return -1, steps, 3, reached
        tests += 1
        c = extra[t]
        if _inside(theta, b, c, G, Z, z0, ap, Lam, lam0, dsc, psc, tol, za):
            return c, steps, 1, reached
    for t in range(top.shape[0]):
        if tests >= max_tests:
            return -1, steps, 3, reached
        tests += 1
        c = top[t]
        if _inside(theta, b, c, G, Z, z0, ap, Lam, lam0, dsc, psc, tol, za):
            return c, steps, 2, reached
    return -1, steps, 3, reached


@numba.njit(cache=True, fastmath=FASTMATH)
def locate_scan(theta, tol, Wcols, Wc, w0, G, Z, z0, ap, Lam, lam0, dsc, psc, b, za):
    """Exhaustive point location over every region in stored order (most visited first):
    unbounded, for analysis (coverage checks, partition figures)."""
    b_vector(theta, Wcols, Wc, w0, b)
    for j in range(Z.shape[0]):
        if _inside(theta, b, j, G, Z, z0, ap, Lam, lam0, dsc, psc, tol, za):
            return j
    return -1


# ---------------------------------------------------------------- packed form: one call
# A numba call pays ~0.16 µs per array argument to type-check it (measured: 5.7 µs for 35
# arrays, 0.4 µs for 3); the 21 law arrays are therefore packed into one float and one int
# buffer (:func:`pack_law`) that the kernels slice back into views (no copies).  The law
# arrays of an :class:`~vehgym.baselines.explicit_mpc.ExplicitLaw` *are* views into them.

#: ``LAW_ARRAYS`` entries held in the float buffer (the rest are int64)
_FLOAT = frozenset(("Wc", "w0", "G", "Z", "z0", "Lam", "lam0", "dsc", "psc"))
#: layout row per array: offset, ndim, shape (3 entries, unused ones 1)
_LAY = 5
_ALIGN = 8  # offsets in multiples of 8 entries (64 bytes: a cache line, aligned SIMD loads)

#: The point-location state of one law instance (``ist``, int64), by index: the region the
#: next walk starts from (-1: none), the last located region, the region the last walk
#: reached, 1 if ``theta_last``/``b_last`` hold the anchor, the number of extra candidates,
#: 1 if the last answer was the QP's, walk misses, answers per stage (4), then the histogram
#: of facets crossed per anchored walk (``HIST`` bins, the last one open), then the extra
#: candidates (``EXTRA`` entries).
I_LAST, I_HINT, I_REACHED, I_ANCHORED, I_NEXTRA, I_QPLAST, I_MISSES, I_STAGE = range(8)
I_HIST = I_STAGE + 4
HIST = 64
I_EXTRA = I_HIST + HIST


def pack_law(named: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """(float buffer, int buffer, layout, views): the :data:`LAW_ARRAYS` of ``named`` packed in
    order into two contiguous buffers; ``views`` maps each name to its view into them."""
    lay = np.zeros(len(LAW_ARRAYS) * _LAY, dtype=np.int64)
    sizes = {"f": 0, "i": 0}
    for k, name in enumerate(LAW_ARRAYS):
        a = np.asarray(named[name])
        if a.ndim > 3:
            raise ValueError(f"{name}: at most 3 dimensions, got {a.shape}")
        kind = "f" if name in _FLOAT else "i"
        off = -(-sizes[kind] // _ALIGN) * _ALIGN
        shape = list(a.shape) + [1] * (3 - a.ndim)
        lay[k * _LAY : (k + 1) * _LAY] = [off, a.ndim, *shape]
        sizes[kind] = off + a.size
    lf = np.zeros(max(sizes["f"], 1), dtype=np.float64)
    li = np.zeros(max(sizes["i"], 1), dtype=np.int64)
    views = {}
    for k, name in enumerate(LAW_ARRAYS):
        off, nd, *shape = lay[k * _LAY : (k + 1) * _LAY].tolist()
        buf = lf if name in _FLOAT else li
        v = buf[off : off + int(np.prod(shape))].reshape(shape[:nd])
        v[...] = named[name]
        views[name] = v
    return lf, li, lay, views


@numba.njit(cache=True)
def _v1(buf, lay, k):
    o = lay[k * _LAY]
    return buf[o : o + lay[k * _LAY + 2]]


@numba.njit(cache=True)
def _v2(buf, lay, k):
    o, d0, d1 = lay[k * _LAY], lay[k * _LAY + 2], lay[k * _LAY + 3]
    return buf[o : o + d0 * d1].reshape((d0, d1))


@numba.njit(cache=True)
def _v3(buf, lay, k):
    o, d0, d1, d2 = lay[k * _LAY], lay[k * _LAY + 2], lay[k * _LAY + 3], lay[k * _LAY + 4]
    return buf[o : o + d0 * d1 * d2].reshape((d0, d1, d2))


@numba.njit(cache=True)
def unpack_law(lf, li, lay):
    """The :data:`LAW_ARRAYS` views of packed buffers (:func:`pack_law`), in order."""
    return (
        _v1(li, lay, 0),  # Wcols
        _v2(lf, lay, 1),  # Wc
        _v1(lf, lay, 2),  # w0
        _v2(lf, lay, 3),  # G
        _v3(lf, lay, 4),  # Z
        _v2(lf, lay, 5),  # z0
        _v1(li, lay, 6),  # act_ptr
        _v1(li, lay, 7),  # act_idx
        _v2(lf, lay, 8),  # Lam
        _v1(lf, lay, 9),  # lam0
        _v1(lf, lay, 10),  # dsc
        _v2(lf, lay, 11),  # psc
        _v2(li, lay, 12),  # pnb
        _v1(li, lay, 13),  # dnb
        _v1(li, lay, 14),  # sw_start
        _v1(li, lay, 15),  # sw_idx
        _v1(li, lay, 16),  # sw_add
        _v1(li, lay, 17),  # sw_rem
        _v1(li, lay, 18),  # cand_start
        _v1(li, lay, 19),  # cand_idx
        _v1(li, lay, 20),  # top
    )


def work_layout(dim: int, m: int, n: int) -> dict[str, slice]:
    """Slices of a law instance's float work buffer ``lw``: the anchor θ0 and b(θ0), b(θ),
    two z scratch vectors, the walk's probe point and its b."""
    out, o = {}, 0
    for name, size in (
        ("theta_last", dim),
        ("b_last", m),
        ("b", m),
        ("za", n),
        ("zb", n),
        ("probe", dim),
        ("bprobe", m),
    ):
        out[name] = slice(o, o + size)
        o += -(-size // _ALIGN) * _ALIGN
    out["size"] = slice(0, o)
    return out


def pack_blocks(blocks: list[tuple[str, np.ndarray]]) -> tuple[np.ndarray, dict[str, int]]:
    """(float buffer, offsets): the named arrays of ``blocks`` copied in order into one float64
    buffer, each starting at a multiple of :data:`_ALIGN` entries (an empty block still takes
    one slot), and each name's offset into it -- the layout the fused kernels' index tables
    record."""
    offs, o = {}, 0
    for name, a in blocks:
        offs[name] = o
        o += -(-max(a.size, 1) // _ALIGN) * _ALIGN
    buf = np.zeros(o)
    for name, a in blocks:
        buf[offs[name] : offs[name] + a.size] = a
    return buf, offs


@numba.njit(cache=True)
def _aligned(size):
    """``size`` rounded up to a multiple of :data:`_ALIGN` (as :func:`work_layout` does)."""
    return -(-size // _ALIGN) * _ALIGN


@numba.njit(cache=True)
def _work(lw, dim, m, n):
    """The :func:`work_layout` views of ``lw`` (same order; no allocation)."""
    o1 = _aligned(dim)
    o2 = o1 + _aligned(m)
    o3 = o2 + _aligned(m)
    o4 = o3 + _aligned(n)
    o5 = o4 + _aligned(n)
    o6 = o5 + _aligned(dim)
    return (
        lw[0:dim],
        lw[o1 : o1 + m],
        lw[o2 : o2 + m],
        lw[o3 : o3 + n],
        lw[o4 : o4 + n],
        lw[o5 : o5 + dim],
        lw[o6 : o6 + m],
    )


# layout rows that give a law's sizes: m = len(w0) (constraints), n = Z.shape[1] (inputs)
_K_W0 = LAW_ARRAYS.index("w0")
_K_Z = LAW_ARRAYS.index("Z")


@numba.njit(cache=True)
def law_za(lw, dim, lay):
    """The ``za`` work view of ``lw`` (:func:`work_layout`) for a law packed with layout
    ``lay``: after a hit of :func:`locate_step` it holds z(θ) of the region found."""
    return _work(lw, dim, lay[_K_W0 * _LAY + 2], lay[_K_Z * _LAY + 3])[3]


@numba.njit(cache=True, fastmath=FASTMATH)
def locate_step(theta, ist, lw, lf, li, lay, max_walk, tol, max_tests):
    """One stateful bounded point location: :func:`locate_bounded` from the state in ``ist``
    (indices ``I_*``) and ``lw`` (:func:`work_layout`), then the state updated (anchor on a hit;
    counts).  Returns the region or -1; b(θ) is left in ``lw``'s ``b`` and, on a hit, z(θ) of
    the region in its ``za``."""
    arrs = unpack_law(lf, li, lay)
    dim = theta.shape[0]
    m = arrs[2].shape[0]
    n = arrs[4].shape[1]
    theta_last, b_last, b, za, zb, probe, bprobe = _work(lw, dim, m, n)
    last = ist[I_LAST]
    anchored = last >= 0 and ist[I_ANCHORED] != 0
    extra = ist[I_EXTRA : I_EXTRA + ist[I_NEXTRA]]
    j, steps, stage, reached = locate_bounded(
        theta,
        theta_last if anchored else theta,
        b_last,
        last if anchored else -1,
        ist[I_HINT],
        max_walk,
        tol,
        max_tests,
        extra,
        b,
        za,
        zb,
        probe,
        bprobe,
        *arrs,
    )
    ist[I_STAGE + stage] += 1
    ist[I_REACHED] = reached
    if anchored:
        ist[I_HIST + min(steps, HIST - 1)] += 1
        if stage:
            ist[I_MISSES] += 1
    if j >= 0:
        ist[I_LAST] = j
        ist[I_HINT] = j
        ist[I_NEXTRA] = 0
        ist[I_ANCHORED] = 1
        theta_last[:] = theta
        b_last[:] = b  # b(θ) becomes the next walk's b0
    else:
        ist[I_LAST] = -1
        ist[I_ANCHORED] = 0
    return j

"""Planar road centre-lines parametrised by true arc length: straights, arcs and clothoids.

A :class:`RoadPath` is a chain of segments whose curvature is linear in arc length s
(γ(s) = γ₀ + γ' (s − s₀)): γ' = 0 is an arc (γ₀ = 0 a straight), γ' ≠ 0 a clothoid.  Piecewise
constant curvature (the paper's "severe curvature changes", spec §5) is a chain of arcs.
Heading is closed form, θ(s) = θ₀ + γ₀ σ + γ' σ²/2; positions are integrated numerically
(composite Simpson per segment, ≤ 0.5 m panels) for drawing and for the highway-env adapter.

Units: m, rad, 1/m.  Curvature > 0 turns left (counter-clockwise), heading 0 points along +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ._jit import NO_REFCOUNT

__all__ = ["RoadPath", "mean_curvature_grid", "curvature_at"]


@dataclass(frozen=True)
class RoadPath:
    """Segments ``(length, γ_start, γ_end)`` starting at ``(x0, y0)`` with heading ``theta0``.

    Beyond its end the path continues with its final curvature held (so a vehicle can never run
    off the data); ``length`` is where the designed road ends.
    """

    segments: tuple[tuple[float, float, float], ...]
    x0: float = 0.0
    y0: float = 0.0
    theta0: float = 0.0
    _arrays: tuple[np.ndarray, np.ndarray, np.ndarray] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        if not self.segments:
            raise ValueError("RoadPath needs at least one segment")
        # One array conversion and one compiled pass check and convert every segment (a random
        # road's reset built its ~12 segments value by value in Python: ~16 µs of a ~70 µs
        # reset); anything they do not accept goes through the per-segment checks for their
        # messages.  Same float64 values as float(v) per value, the same running sum (numpy's
        # cumsum is sequential) and quotients, so the same arrays bit for bit.
        try:
            a = np.array(self.segments, dtype=np.float64)
        except (TypeError, ValueError):
            a = None
        ok, tab = (False, None) if a is None or a.ndim != 2 or a.shape[1] != 3 else _tables(a)
        if not ok:
            a = self._checked_segments()
            ok, tab = _tables(a)
        assert a is not None and tab is not None
        self._install(a, tab)

    def _install(self, a: np.ndarray, tab: np.ndarray) -> None:
        """Set the segments from their checked (m, 3) array ``a`` and the kernel arrays from
        ``_tables(a)``'s block ``tab`` (rows: segment starts s (m), curvature at the start
        (1/m), dγ/ds (1/m²); the last entry is a constant-curvature tail from the end to +inf)."""
        object.__setattr__(self, "segments", tuple(map(tuple, a.tolist())))
        object.__setattr__(self, "_arrays", (tab[0], tab[1], tab[2]))

    def _checked_segments(self) -> np.ndarray:
        """The segments as an (m, 3) array, raising on the first invalid one."""
        segs = []
        for seg in self.segments:
            if len(seg) != 3:
                raise ValueError(f"segment must be (length, gamma_start, gamma_end), got {seg!r}")
            L, k0, k1 = (float(v) for v in seg)
            if not all(math.isfinite(v) for v in (L, k0, k1)) or L <= 0:
                raise ValueError(f"segment needs finite values and length > 0, got {seg!r}")
            segs.append((L, k0, k1))
        return np.array(segs, dtype=np.float64)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def piecewise_constant(
        cls, breaks: np.ndarray | list[float], values: np.ndarray | list[float], length: float
    ) -> RoadPath:
        """Arcs: curvature ``values[i]`` on [breaks[i], breaks[i+1]) (breaks[0] = 0), up to ``length``."""
        b = np.asarray(breaks, dtype=float)
        v = np.asarray(values, dtype=float)
        # the increase and length checks and the segment table in one compiled pass (a random
        # road's reset spent ~15 µs here in numpy calls on ~10 values)
        bad = b.shape != v.shape or b.ndim != 1 or b[0] != 0.0
        code, segs = (1, None) if bad else _arc_segments(b, v, float(length))
        if code == 1:
            raise ValueError("breaks must start at 0, increase strictly and match values")
        if code == 2:
            raise ValueError(f"length {length} must exceed the last break {b[-1]}")
        assert segs is not None
        return cls._from_array(segs)

    @classmethod
    def _from_array(cls, a: np.ndarray) -> RoadPath:
        """The path of segments ``a`` ((m, 3) float64, m >= 1) at the default pose: the same
        object as ``cls(tuple(map(tuple, a.tolist())))`` without that constructor's tuple →
        array round trip (``__post_init__`` would convert the tuples back to ``a``, value for
        value): ~5 µs of a random road's ~8 µs path (``piecewise_constant``), per reset."""
        ok, tab = _tables(a)
        if not ok:  # the constructor's per-segment checks raise with their messages
            return cls(tuple(map(tuple, a.tolist())))
        path = object.__new__(cls)
        for name in ("x0", "y0", "theta0"):  # the pose's defaults (class attributes)
            object.__setattr__(path, name, getattr(cls, name))
        path._install(a, tab)
        return path

    @classmethod
    def from_samples(cls, s: np.ndarray, gamma: np.ndarray, **pose: float) -> RoadPath:
        """Clothoid chain through curvature samples ``gamma`` at arc lengths ``s`` (linear in s)."""
        s = np.asarray(s, dtype=float)
        g = np.asarray(gamma, dtype=float)
        if s.ndim != 1 or s.shape != g.shape or s.size < 2 or np.any(np.diff(s) <= 0):
            raise ValueError("s must be increasing with the same length as gamma (>= 2 points)")
        segs = tuple(
            (float(s[i + 1] - s[i]), float(g[i]), float(g[i + 1])) for i in range(s.size - 1)
        )
        return cls(segs, **pose)

    # ------------------------------------------------------------------ queries
    @property
    def length(self) -> float:
        """Designed length of the road, m."""
        return float(self._arrays[0][-1])

    @property
    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(segment starts s, curvature at start, dγ/ds) for :func:`vehgym.models.lateral.step_batch`."""
        return self._arrays

    @property
    def breakpoints(self) -> np.ndarray:
        """Arc lengths where one segment ends and the next begins, m."""
        return self._arrays[0][1:-1].copy()

    def _index(self, s: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self._arrays[0], s, side="right") - 1, 0, None)

    def curvature(self, s: float | np.ndarray) -> np.ndarray:
        """Curvature γ(s), 1/m (vectorized; held at its final value beyond the end)."""
        s = np.asarray(s, dtype=float)
        seg_s, seg_k, seg_dk = self._arrays
        i = self._index(s)
        return seg_k[i] + seg_dk[i] * (s - seg_s[i])

    def mean_curvature(self, s0: float, ds: float, n: int) -> np.ndarray:
        """Mean curvature over the ``n`` intervals [s0 + j ds, s0 + (j+1) ds], 1/m."""
        out = np.empty(int(n))
        mean_curvature_grid(*self._arrays, float(s0), float(ds), int(n), out)
        return out

    def heading(self, s: float | np.ndarray) -> np.ndarray:
        """Tangent heading θ(s), rad (closed form)."""
        s = np.asarray(s, dtype=float)
        seg_s, seg_k, seg_dk = self._arrays
        th_start = self._segment_headings()
        i = self._index(s)
        sig = s - seg_s[i]
        return th_start[i] + seg_k[i] * sig + 0.5 * seg_dk[i] * sig**2

    def _segment_headings(self) -> np.ndarray:
        seg_s, seg_k, seg_dk = self._arrays
        L = np.diff(seg_s)
        dth = seg_k[:-1] * L + 0.5 * seg_dk[:-1] * L**2
        return self.theta0 + np.concatenate([[0.0], np.cumsum(dth)])

    def sample(self, ds: float = 0.5, s_end: float | None = None) -> dict[str, np.ndarray]:
        """Dense samples ``s, x, y, heading, curvature`` from 0 to ``s_end`` (default: length).

        Positions by composite Simpson integration of (cos θ, sin θ) over panels ≤ ``ds``.
        """
        s_end = self.length if s_end is None else float(s_end)
        n = max(2, int(math.ceil(s_end / ds)) + 1)
        s = np.linspace(0.0, s_end, n)
        mid = 0.5 * (s[:-1] + s[1:])
        h = np.diff(s)
        th, thm = self.heading(s), self.heading(mid)
        dx = h / 6.0 * (np.cos(th[:-1]) + 4 * np.cos(thm) + np.cos(th[1:]))
        dy = h / 6.0 * (np.sin(th[:-1]) + 4 * np.sin(thm) + np.sin(th[1:]))
        x = self.x0 + np.concatenate([[0.0], np.cumsum(dx)])
        y = self.y0 + np.concatenate([[0.0], np.cumsum(dy)])
        return {"s": s, "x": x, "y": y, "heading": th, "curvature": self.curvature(s)}

    def pose(
        self, s: float, e_y: float = 0.0, samples: dict[str, np.ndarray] | None = None
    ) -> tuple[float, float, float]:
        """World (x, y, heading) of the point at arc length ``s`` and paper offset ``e_y``.

        ``e_y`` is the path's offset relative to the vehicle (spec §2.1), so the vehicle sits at
        lateral offset n = −e_y (left positive).  ``samples`` (from :meth:`sample`) speeds this up.
        """
        smp = samples if samples is not None else self.sample(s_end=max(s, 1.0) + 1.0)
        x = float(np.interp(s, smp["s"], smp["x"]))
        y = float(np.interp(s, smp["s"], smp["y"]))
        th = float(self.heading(s))
        n = -e_y
        return x - n * math.sin(th), y + n * math.cos(th), th


@numba.njit(cache=True)
def _arc_segments(b, v, length):
    """(0, segments (m, 3)) of arcs with curvature ``v[i]`` on [b[i], b[i+1]) (the last up to
    ``length``), or (1, _) if ``b`` does not increase strictly, (2, _) if ``length`` does not
    exceed ``b[-1]`` (the comparisons of ``np.diff(b) <= 0`` and ``length <= b[-1]``)."""
    m = b.shape[0]
    seg = np.empty((m, 3))
    for i in range(m - 1):
        if b[i + 1] - b[i] <= 0.0:
            return 1, seg
    if length <= b[m - 1]:
        return 2, seg
    for i in range(m):
        end = b[i + 1] if i + 1 < m else length
        seg[i, 0] = end - b[i]
        seg[i, 1] = v[i]
        seg[i, 2] = v[i]
    return 0, seg


@numba.njit(cache=True)
def _tables(a):
    """(all valid, kernel tables (3, m + 1)) of segments ``a`` (m, 3) = (length, γ_start,
    γ_end): every value finite and every length > 0; rows s₀ (0 then the running sum of the
    lengths), γ_start (then γ_end of the last segment), (γ_end − γ_start) / length (then 0)."""
    m = a.shape[0]
    tab = np.empty((3, m + 1))
    s = 0.0
    tab[0, 0] = 0.0
    for i in range(m):
        L, k0, k1 = a[i, 0], a[i, 1], a[i, 2]
        if not (np.isfinite(L) and np.isfinite(k0) and np.isfinite(k1) and L > 0.0):
            return False, tab
        s += L
        tab[0, i + 1] = s
        tab[1, i] = k0
        tab[2, i] = (k1 - k0) / L
    tab[1, m] = a[m - 1, 2]
    tab[2, m] = 0.0
    return True, tab


@numba.njit(cache=True, **NO_REFCOUNT)
def _heading_change(seg_s, seg_k, seg_dk, s):
    """∫₀ˢ γ dσ on the kernel arrays (the tail segment extends to +∞)."""
    th = 0.0
    nseg = seg_s.shape[0]
    for k in range(nseg):
        a = seg_s[k]
        if s <= a:
            break
        b = seg_s[k + 1] if k + 1 < nseg else s
        if b > s:
            b = s
        sig = b - a
        th += seg_k[k] * sig + 0.5 * seg_dk[k] * sig * sig
    return th


@numba.njit(cache=True, **NO_REFCOUNT)
def mean_curvature_grid(seg_s, seg_k, seg_dk, s0, ds, n, out):
    """out[j] = mean curvature over [s0 + j ds, s0 + (j+1) ds], j < n (1/m): Δheading / ds.

    This is the held curvature that makes the linear model's heading-error update exact for the
    path's heading change over each interval (the ZOH disturbance of a preview).

    The grid points increase (ds > 0), so one walk over the segments serves all of them: the
    heading at a point is the running sum of the whole segments before it plus the part of the
    one it lies in, summed in the order :func:`_heading_change` sums, so each value is bitwise
    the same as ``_heading_change`` at that point (one pass instead of n + 1; a profiled hot
    spot of ``LateralTracking-v0``'s observation).  ``ds <= 0`` falls back to the direct sums.
    """
    if not ds > 0.0:
        prev = _heading_change(seg_s, seg_k, seg_dk, s0)
        for j in range(n):
            nxt = _heading_change(seg_s, seg_k, seg_dk, s0 + (j + 1) * ds)
            out[j] = (nxt - prev) / ds
            prev = nxt
        return
    nseg = seg_s.shape[0]
    k = 0
    whole = 0.0  # heading change over the whole segments 0..k-1
    prev = 0.0
    for j in range(n + 1):
        s = s0 + j * ds
        if s <= seg_s[0]:
            th = 0.0
        else:
            while k + 1 < nseg and seg_s[k + 1] < s:
                sig = seg_s[k + 1] - seg_s[k]
                whole += seg_k[k] * sig + 0.5 * seg_dk[k] * sig * sig
                k += 1
            sig = s - seg_s[k]
            th = whole + (seg_k[k] * sig + 0.5 * seg_dk[k] * sig * sig)
        if j > 0:
            out[j - 1] = (th - prev) / ds
        prev = th


@numba.njit(cache=True, **NO_REFCOUNT)
def curvature_at(seg_s, seg_k, seg_dk, s):
    """Point curvature γ(s), 1/m, on the kernel arrays."""
    nseg = seg_s.shape[0]
    k = 0
    while k + 1 < nseg and s >= seg_s[k + 1]:
        k += 1
    return seg_k[k] + seg_dk[k] * (s - seg_s[k])

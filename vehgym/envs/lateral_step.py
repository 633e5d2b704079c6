"""The control step of ``LateralTracking-v0`` as one compiled kernel over sub-envs.

The single env (``LateralTrackingEnv``, one row) and the native vector env
(``lateral_batch``, N rows) both step through :func:`step_rows` and start episodes through
:func:`observe_rows`, so the action clipping, plant integration (``vehgym.models.lateral``
RK4 with breakpoint splitting), observation with its curvature preview, stage cost, reward,
termination (off track, spin), truncation and ``info`` have one definition.  Their meaning
(units, bounds, the reward's terms) is documented in the ``lateral_tracking`` module docstring.

State of N sub-envs (:class:`LateralRows`, sub-env on axis 0): plant state ``X``
[e_y, v_y, e_ψ, ψ̇, δ, s], held input ``U`` (δ̇, rad/s), auxiliary outputs ``AUX``
(``vehgym.models.lateral.AUX_NAMES``), packed true parameters ``P``, the road's kernel arrays
``SEG_S`` / ``SEG_K`` / ``SEG_DK`` (row r uses its first ``SEGN[r]`` entries: each sub-env
has its own road), ``OUTSIDE`` (1 if the road was drawn beyond the guarantee's curvature
bound), step counter ``K``, the scenario's step count ``MAX_STEPS`` (the termination charge
runs to it), the truncation step ``TRUNC_STEPS`` (the scenario's end, or a time limit) and the
clipped-action count ``CLIPPED``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

from ..models import lateral as lm
from ..models._jit import NO_REFCOUNT
from ..models.lateral_params import STATE_NAMES
from ..models.road_path import curvature_at, mean_curvature_grid
from ._batch import non_finite_error, step_buffers

__all__ = ["INFO_KEYS", "LateralRows", "LateralStepConfig", "observe_rows", "step_rows"]

#: Stage weights (spec §3.1), order [e_y, v_y, e_ψ, ψ̇, δ]; R on δ̇.
PAPER_Q = np.array([40.0, 1.0, 1.0, 1.0, 20.0])
PAPER_R = 2.0

#: ``info`` entries, in the order of the kernel's info columns.
INFO_KEYS: tuple[str, ...] = (
    "t",
    "s",
    "gamma",
    *(f"{n}{suffix}" for n in STATE_NAMES[:5] for suffix in ("", "_bound", "_violated")),
    "delta_rate",
    "delta_rate_bound",
    "delta_rate_violated",
    "a_y",
    "a_y_paper",
    "a_y_bound",
    "a_y_violated",
    "constraint_violated",
    "max_constraint_ratio",
    "sat_f",
    "sat_r",
    "alpha_r",
    "stage_cost",
    "off_track",
    "spin",
    "outside_guarantee",
    "action_clipped",
    "action_clipped_total",
    "obs_clipped",
)
N_INFO = len(INFO_KEYS)
_II = {k: i for i, k in enumerate(INFO_KEYS)}
_I_T, _I_S, _I_GAMMA = _II["t"], _II["s"], _II["gamma"]
_I_DR, _I_DR_BOUND, _I_DR_VIOL = (
    _II["delta_rate"],
    _II["delta_rate_bound"],
    _II["delta_rate_violated"],
)
_I_AY, _I_AYP, _I_AYB, _I_AYV = _II["a_y"], _II["a_y_paper"], _II["a_y_bound"], _II["a_y_violated"]
_I_VIOL, _I_RATIO, _I_COST = (
    _II["constraint_violated"],
    _II["max_constraint_ratio"],
    _II["stage_cost"],
)
_I_SATF, _I_SATR, _I_ALPHAR = _II["sat_f"], _II["sat_r"], _II["alpha_r"]
_I_OFF, _I_SPIN = _II["off_track"], _II["spin"]
_I_OUTSIDE, _I_CLIP = _II["outside_guarantee"], _II["action_clipped"]
_I_CLIP_TOTAL, _I_OBSCLIP = _II["action_clipped_total"], _II["obs_clipped"]
_I_X0 = _II["e_y"]
_AUX = {name: i for i, name in enumerate(lm.AUX_NAMES)}
_A_AY, _A_SATF, _A_SATR, _A_ALPHAR = _AUX["a_y"], _AUX["sat_f"], _AUX["sat_r"], _AUX["alpha_r"]
_Q0, _Q1, _Q2, _Q3, _Q4 = (float(q) for q in PAPER_Q)
# indices into LateralStepConfig.scalars
_C_VX, _C_DT, _C_H, _C_DS, _C_TERM_EY, _C_ALPHA_PEAK, _C_AY_MAX = 0, 1, 2, 3, 4, 5, 6
_C_DR_MAX, _C_COST_REF, _C_COST_CAP, _C_VIOL_PEN = 7, 8, 9, 10


@numba.njit(cache=True, **NO_REFCOUNT)
def _observe_kernel(
    x,
    u,
    vx,
    p,
    seg_s,
    seg_k,
    seg_dk,
    ds,
    xmax,
    lo,
    hi,
    term_ey,
    alpha_r_peak,
    ay_max,
    dx,
    aux,
    pv,
    obs,
    ib,
):
    """Plant outputs, preview, clipped observation and the info numbers at state ``x``."""
    gamma = curvature_at(seg_s, seg_k, seg_dk, x[5])
    lm._deriv(x, u, gamma, vx, p, dx, aux)
    mean_curvature_grid(seg_s, seg_k, seg_dk, x[5], ds, pv.shape[0], pv)
    nclip = 0
    for i in range(obs.shape[0]):
        if i < 5:
            v = x[i]
        elif i == 5:
            v = gamma
        else:
            v = pv[i - 6]
        if v < lo[i]:
            obs[i] = lo[i]
            nclip += 1
        elif v > hi[i]:
            obs[i] = hi[i]
            nclip += 1
        else:
            obs[i] = v
    ib[_I_S] = x[5]
    ib[_I_GAMMA] = gamma
    ratio = 0.0
    for i in range(5):
        r = abs(x[i]) / xmax[i]
        if r > ratio:
            ratio = r
        ib[_I_X0 + 3 * i] = x[i]
        ib[_I_X0 + 3 * i + 1] = xmax[i]
        ib[_I_X0 + 3 * i + 2] = 1.0 if r > 1.0 else 0.0
    ib[_I_DR] = u
    ay = aux[_A_AY]
    ib[_I_AY] = ay
    ib[_I_AYP] = vx * x[3]
    ib[_I_AYB] = ay_max
    ib[_I_AYV] = 1.0 if abs(ay) > ay_max else 0.0
    ib[_I_VIOL] = 1.0 if ratio > 1.0 else 0.0
    ib[_I_RATIO] = ratio
    ib[_I_SATF] = aux[_A_SATF]
    ib[_I_SATR] = aux[_A_SATR]
    ib[_I_ALPHAR] = aux[_A_ALPHAR]
    cost = (
        _Q0 * x[0] * x[0]
        + _Q1 * x[1] * x[1]
        + _Q2 * x[2] * x[2]
        + _Q3 * x[3] * x[3]
        + _Q4 * x[4] * x[4]
        + PAPER_R * u * u
    )
    for i in range(6):
        if not math.isfinite(x[i]):
            cost = math.nan
    ib[_I_COST] = cost
    ib[_I_OFF] = 1.0 if abs(x[0]) > term_ey else 0.0
    ib[_I_SPIN] = 1.0 if (abs(aux[_A_ALPHAR]) > alpha_r_peak or abs(x[2]) > 0.5 * math.pi) else 0.0
    ib[_I_OBSCLIP] = nclip


@dataclass(frozen=True)
class LateralStepConfig:
    """What the step needs from the env's configuration (SI units)."""

    v_x: float  # m/s
    dt: float  # s
    h: float  # RK4 sub-step, s
    n_sub: int
    preview_ds: float  # m of arc between preview points (v_x dt preview_stride)
    term_ey: float  # m: |e_y| beyond it is off track
    alpha_r_peak: float  # rad: rear slip angle of the force peak (spin)
    a_y_max: float  # m/s^2
    delta_rate_max: float  # rad/s: the action map
    cost_ref: float  # ℓ that costs 1 per step
    cost_cap: float
    violation_penalty: float
    x_max: np.ndarray  # (5,) half-widths of the state box
    obs_low: np.ndarray  # float32 bounds of the observation space
    obs_high: np.ndarray

    @cached_property
    def scratch(self) -> np.ndarray:
        """The serial step kernel's scratch vector (written before it is read in every row, so
        one per config serves every call; the parallel kernel allocates one per chunk)."""
        return np.empty(scratch_size(lm.N_STATES, len(self.obs_low)))

    @cached_property
    def scalars(self) -> np.ndarray:
        return np.array(
            [
                self.v_x,
                self.dt,
                self.h,
                self.preview_ds,
                self.term_ey,
                self.alpha_r_peak,
                self.a_y_max,
                self.delta_rate_max,
                self.cost_ref,
                self.cost_cap,
                self.violation_penalty,
            ]
        )


@numba.njit(cache=True, **NO_REFCOUNT)
def _start_row(
    i, x0, params, seg_s, seg_k, seg_dk, outside, max_steps, trunc_steps, X, U, P, SEG_S, SEG_K,
    SEG_DK, SEGN, OUTSIDE, K, MAX_STEPS, TRUNC_STEPS, CLIPPED
):  # fmt: skip
    """Row ``i`` of a :class:`LateralRows` table starts an episode (:meth:`LateralRows.start`,
    whose road table is already wide enough): the same values its numpy item writes stored."""
    m = seg_s.shape[0]
    if x0.shape[0] != X.shape[1] or params.shape[0] != P.shape[1] or m > SEG_S.shape[1]:
        raise ValueError("LateralRows.start: state, parameter or road length mismatch")
    if seg_k.shape[0] != m or seg_dk.shape[0] != m:
        raise ValueError("LateralRows.start: road arrays of different lengths")
    for j in range(m):
        SEG_S[i, j] = seg_s[j]
        SEG_K[i, j] = seg_k[j]
        SEG_DK[i, j] = seg_dk[j]
    SEGN[i] = m
    for j in range(X.shape[1]):
        X[i, j] = x0[j]
    U[i] = 0.0
    for j in range(P.shape[1]):
        P[i, j] = params[j]
    OUTSIDE[i] = outside
    K[i] = 0
    MAX_STEPS[i] = max_steps
    TRUNC_STEPS[i] = trunc_steps
    CLIPPED[i] = 0


@dataclass
class LateralRows:
    """Per-sub-env arrays (see the module docstring); road tables grow to the longest road."""

    X: np.ndarray
    U: np.ndarray
    AUX: np.ndarray
    P: np.ndarray
    SEG_S: np.ndarray
    SEG_K: np.ndarray
    SEG_DK: np.ndarray
    SEGN: np.ndarray
    OUTSIDE: np.ndarray
    K: np.ndarray
    MAX_STEPS: np.ndarray
    TRUNC_STEPS: np.ndarray
    CLIPPED: np.ndarray

    @classmethod
    def zeros(cls, n: int, segments: int = 1) -> LateralRows:
        return cls(
            X=np.zeros((n, lm.N_STATES)),
            U=np.zeros(n),
            AUX=np.zeros((n, lm.N_AUX)),
            P=np.zeros((n, lm.N_PARAMS)),
            SEG_S=np.zeros((n, segments)),
            SEG_K=np.zeros((n, segments)),
            SEG_DK=np.zeros((n, segments)),
            SEGN=np.ones(n, dtype=np.int64),
            OUTSIDE=np.zeros(n),
            K=np.zeros(n, dtype=np.int64),
            MAX_STEPS=np.zeros(n, dtype=np.int64),
            TRUNC_STEPS=np.zeros(n, dtype=np.int64),
            CLIPPED=np.zeros(n, dtype=np.int64),
        )

    def start(
        self,
        i: int,
        x0: np.ndarray,
        params: np.ndarray,
        road: tuple[np.ndarray, np.ndarray, np.ndarray],
        outside: bool,
        max_steps: int,
        trunc_steps: int,
    ) -> None:
        """Load a new episode into row ``i``: state ``x0`` (6), packed true ``params``, the
        road's kernel arrays (``RoadPath.kernel_arrays``)."""
        m = len(road[0])
        if m > self.SEG_S.shape[1]:
            pad = ((0, 0), (0, m - self.SEG_S.shape[1]))
            self.SEG_S = np.pad(self.SEG_S, pad)
            self.SEG_K = np.pad(self.SEG_K, pad)
            self.SEG_DK = np.pad(self.SEG_DK, pad)
        # one compiled call writes the row (the ~10 numpy item / slice writes it replaces were
        # ~6 µs of a sub-env reset between steps, ~2 µs in a tight loop)
        _start_row(
            i, x0, params, road[0], road[1], road[2], 1.0 if outside else 0.0, max_steps,
            trunc_steps, self.X, self.U, self.P, self.SEG_S, self.SEG_K, self.SEG_DK, self.SEGN,
            self.OUTSIDE, self.K, self.MAX_STEPS, self.TRUNC_STEPS, self.CLIPPED
        )  # fmt: skip

    def road(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row ``i``'s road kernel arrays (views)."""
        m = int(self.SEGN[i])
        return self.SEG_S[i, :m], self.SEG_K[i, :m], self.SEG_DK[i, :m]

    def copy_row(self, i: int, other: LateralRows, j: int = 0) -> None:
        """Copy row ``j`` of ``other`` into row ``i``."""
        self.start(
            i,
            other.X[j],
            other.P[j],
            other.road(j),
            bool(other.OUTSIDE[j]),
            int(other.MAX_STEPS[j]),
            int(other.TRUNC_STEPS[j]),
        )
        self.U[i] = other.U[j]
        self.AUX[i] = other.AUX[j]
        self.K[i] = other.K[j]
        self.CLIPPED[i] = other.CLIPPED[j]


@numba.njit(cache=True, **NO_REFCOUNT)
def _observe_row(
    r, j, n_clipped, X, U, AUX, P, SEG_S, SEG_K, SEG_DK, SEGN, OUTSIDE, K, CLIPPED, c, xmax, lo,
    hi, dx, pv, OBS, INFO
):  # fmt: skip
    """Observation and info of row ``r`` into ``OBS[j]`` / ``INFO[j]``."""
    m = SEGN[r]
    ib = INFO[j]
    _observe_kernel(
        X[r],
        U[r],
        c[_C_VX],
        P[r],
        SEG_S[r, :m],
        SEG_K[r, :m],
        SEG_DK[r, :m],
        c[_C_DS],
        xmax,
        lo,
        hi,
        c[_C_TERM_EY],
        c[_C_ALPHA_PEAK],
        c[_C_AY_MAX],
        dx,
        AUX[r],
        pv,
        OBS[j],
        ib,
    )
    ib[_I_T] = K[r] * c[_C_DT]
    ib[_I_DR_BOUND] = c[_C_DR_MAX]
    ib[_I_DR_VIOL] = 1.0 if n_clipped > 0 else 0.0
    ib[_I_OUTSIDE] = OUTSIDE[r]
    ib[_I_CLIP] = n_clipped
    ib[_I_CLIP_TOTAL] = CLIPPED[r]


@numba.njit(cache=True, **NO_REFCOUNT)
def scratch_size(n_states, n_obs):
    """Length of :func:`_step_rows`' scratch vector: the derivative, the four RK4 stages, the
    stage state and the saved state (``n_states`` each), the auxiliary outputs and the
    ``n_obs - 6`` preview points (compiled: the parallel kernel sizes its per-chunk scratch
    by this one definition)."""
    return 7 * n_states + lm.N_AUX + n_obs - 6


@numba.njit(cache=True, inline="always")
def _preview_scratch(W, n_states, n_obs):
    """The preview points' part of the scratch vector (its tail, :func:`scratch_size`)."""
    o = 7 * n_states + lm.N_AUX
    return W[o : o + n_obs - 6]


@numba.njit(cache=True, **NO_REFCOUNT)
def _observe_rows(
    rows, X, U, AUX, P, SEG_S, SEG_K, SEG_DK, SEGN, OUTSIDE, K, CLIPPED, c, xmax, lo, hi, OBS,
    INFO, W
):  # fmt: skip
    """Observation and info of rows ``rows`` into ``OBS[j]`` / ``INFO[j]``; ``W`` is
    :func:`_step_rows`' scratch (its derivative and preview parts are used)."""
    nx = X.shape[1]
    dx = W[:nx]
    pv = _preview_scratch(W, nx, OBS.shape[1])
    for j in range(rows.shape[0]):
        _observe_row(
            rows[j], j, 0, X, U, AUX, P, SEG_S, SEG_K, SEG_DK, SEGN, OUTSIDE, K, CLIPPED, c,
            xmax, lo, hi, dx, pv, OBS, INFO
        )  # fmt: skip


@numba.njit(cache=True, **NO_REFCOUNT)
def _step_rows(
    rows, A, X, U, AUX, P, SEG_S, SEG_K, SEG_DK, SEGN, OUTSIDE, K, MAX_STEPS, TRUNC_STEPS,
    CLIPPED, c, n_sub, xmax, lo, hi, OBS, INFO, REW, TERM, TRUNC, W
):  # fmt: skip
    """One control step of rows ``rows`` (state rows) with actions ``A[j]`` into output rows
    ``j``; returns the first ``j`` whose cost became non-finite, else -1.  ``W`` is scratch
    (:func:`scratch_size` float64 entries, contents ignored).

    The per-row body is inline here, not a called per-row function: with ~28 array arguments
    such a call cost the single env ~2-4 % of its step (bench_env_ab.py).  Compiled without
    numba's reference counting (``NO_REFCOUNT``: it allocates nothing, its caller owns every
    array), as are the functions it calls: numba otherwise increfs and decrefs (atomically)
    every array view it makes and every array argument of a callee that loops, and those
    atomics were ~40 % of a row (2.7 -> 1.6 us per row at N = 64, same bits; README)."""
    vx, h, dr_max = c[_C_VX], c[_C_H], c[_C_DR_MAX]
    cost_ref, cost_cap, pen = c[_C_COST_REF], c[_C_COST_CAP], c[_C_VIOL_PEN]
    nx = X.shape[1]
    dx, k1, k2, k3 = W[:nx], W[nx : 2 * nx], W[2 * nx : 3 * nx], W[3 * nx : 4 * nx]
    k4, xt, x0 = W[4 * nx : 5 * nx], W[5 * nx : 6 * nx], W[6 * nx : 7 * nx]
    aux = W[7 * nx : 7 * nx + lm.N_AUX]
    pv = _preview_scratch(W, nx, OBS.shape[1])
    for j in range(rows.shape[0]):
        r = rows[j]
        a0 = A[j, 0]
        n_clipped = 1 if (a0 > 1.0 or a0 < -1.0) else 0
        a0 = 1.0 if a0 > 1.0 else (-1.0 if a0 < -1.0 else a0)
        CLIPPED[r] += n_clipped
        U[r] = a0 * dr_max
        m = SEGN[r]
        lm._step_one_into(
            X[r], U[r], vx, P[r], SEG_S[r, :m], SEG_K[r, :m], SEG_DK[r, :m], h, n_sub, k1, k2, k3,
            k4, xt, x0, aux
        )  # fmt: skip
        K[r] += 1
        _observe_row(
            r, j, n_clipped, X, U, AUX, P, SEG_S, SEG_K, SEG_DK, SEGN, OUTSIDE, K, CLIPPED, c,
            xmax, lo, hi, dx, pv, OBS, INFO
        )  # fmt: skip
        ib = INFO[j]
        if not math.isfinite(ib[_I_COST]):
            return j  # the caller raises, naming the sub-env
        reward = -min(ib[_I_COST] / cost_ref, cost_cap) - pen * ib[_I_VIOL]
        terminated = ib[_I_OFF] != 0.0 or ib[_I_SPIN] != 0.0
        if terminated:
            remaining = max(MAX_STEPS[r] - K[r], 0)
            reward -= (cost_cap + pen) * remaining
        REW[j] = reward
        TERM[j] = terminated
        TRUNC[j] = (not terminated) and K[r] >= TRUNC_STEPS[r]
    return -1


#: Rows from which the vector env steps its sub-envs on all cores (numba ``prange``, threads:
#: ``NUMBA_NUM_THREADS``), as truck_step / wheel_slip_step.  The parallel kernel runs
#: :func:`_step_rows` itself on chunks of rows, so both paths compute each row with the same
#: code and their results are bit-identical (tests/test_parallel_kernels.py).
PARALLEL_MIN_ROWS = 256
#: Rows per chunk of the parallel kernel (a chunk is one serial :func:`_step_rows` call).
PARALLEL_CHUNK = 16


@numba.njit(cache=True, parallel=True)
def _step_rows_parallel(
    rows, A, X, U, AUX, P, SEG_S, SEG_K, SEG_DK, SEGN, OUTSIDE, K, MAX_STEPS, TRUNC_STEPS,
    CLIPPED, c, n_sub, xmax, lo, hi, OBS, INFO, REW, TERM, TRUNC, chunk
):  # fmt: skip
    """:func:`_step_rows` over chunks of ``chunk`` rows in parallel (``prange``; rows are
    independent); returns the first bad output row, else -1."""
    m = rows.shape[0]
    n_chunks = (m + chunk - 1) // chunk
    bad = np.full(n_chunks, -1, dtype=np.int64)
    nw = scratch_size(X.shape[1], OBS.shape[1])  # per chunk (thread)
    for q in numba.prange(n_chunks):
        a, b = q * chunk, min((q + 1) * chunk, m)
        j = _step_rows(
            rows[a:b], A[a:b], X, U, AUX, P, SEG_S, SEG_K, SEG_DK, SEGN, OUTSIDE, K, MAX_STEPS,
            TRUNC_STEPS, CLIPPED, c, n_sub, xmax, lo, hi, OBS[a:b], INFO[a:b], REW[a:b],
            TERM[a:b], TRUNC[a:b], np.empty(nw)
        )  # fmt: skip
        if j >= 0:
            bad[q] = a + j
    for q in range(n_chunks):
        if bad[q] >= 0:
            return bad[q]
    return -1


def observe_rows(
    s: LateralRows, rows: np.ndarray, cfg: LateralStepConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(observations, info columns) of freshly started rows (their AUX computed here)."""
    obs = np.empty((len(rows), len(cfg.obs_low)), dtype=np.float32)
    info = np.empty((len(rows), N_INFO))
    _observe_rows(
        rows, s.X, s.U, s.AUX, s.P, s.SEG_S, s.SEG_K, s.SEG_DK, s.SEGN, s.OUTSIDE, s.K, s.CLIPPED,
        cfg.scalars, cfg.x_max, cfg.obs_low, cfg.obs_high, obs, info, cfg.scratch
    )  # fmt: skip
    return obs, info


def step_rows(
    s: LateralRows,
    actions: np.ndarray,
    rows: np.ndarray,
    cfg: LateralStepConfig,
    env_id: str,
    out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One control step of ``rows`` with finite, unclipped normalized ``actions``
    (len(rows), 1): (observations, info columns, rewards, terminated, truncated).

    ``out``: (info columns, rewards, terminated, truncated) arrays of ``len(rows)`` rows to
    write and return instead of fresh ones (the single env reuses its own: it hands out only
    copies of them); the observations are always a fresh array, as a caller may keep them."""
    obs, info, rew, term, trunc = step_buffers(len(rows), len(cfg.obs_low), N_INFO, out)
    par = len(rows) >= PARALLEL_MIN_ROWS
    bad = (_step_rows_parallel if par else _step_rows)(
        rows,
        np.ascontiguousarray(actions, dtype=np.float64),
        s.X,
        s.U,
        s.AUX,
        s.P,
        s.SEG_S,
        s.SEG_K,
        s.SEG_DK,
        s.SEGN,
        s.OUTSIDE,
        s.K,
        s.MAX_STEPS,
        s.TRUNC_STEPS,
        s.CLIPPED,
        cfg.scalars,
        cfg.n_sub,
        cfg.x_max,
        cfg.obs_low,
        cfg.obs_high,
        obs,
        info,
        rew,
        term,
        trunc,
        PARALLEL_CHUNK if par else cfg.scratch,
    )
    if bad >= 0:
        r = int(rows[bad])
        raise non_finite_error(env_id, r, len(s.K), s.K[r] * cfg.dt, s.X[r])
    return obs, info, rew, term, trunc

"""The control step of ``TruckRollover-v0`` as one compiled kernel over sub-envs.

The single env (``TruckRolloverEnv``, one row) and the native vector env (``truck_batch``, N
rows) both step through :func:`step_rows` and start episodes through :func:`observe_rows`, so
the plant integration, observation, stage cost, reward, termination, truncation and ``info`` have
exactly one definition.  Their meaning (units, bounds, the reward's terms) is documented in the
``truck_rollover`` module docstring; the stage cost is ``truck_cost.stage_cost_kernel``, which
``TruckCostWeights.stage_cost`` also calls.

State of N sub-envs (:class:`TruckRows`, sub-env on axis 0): plant state ``X``, held input ``U``,
auxiliary outputs ``AUX`` (loads, forces, LTR, a_y: ``vehgym.models.truck.AUX_NAMES``), packed
true parameters ``P``, precomputed scenario grids (disturbances ``D``, Y_ref ``YREF``, δ_f
``DF``, one row per control step, padded with the last value), step counter ``K``, the
scenario's step count ``MAX_STEPS`` (the termination charge runs to it), the truncation step
``TRUNC_STEPS`` (the scenario's end, or a time limit), previous normalized action ``PREV``,
side-lift time ``LIFT`` and the clipped-action count ``CLIPPED``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cached_property

import numba
import numpy as np

from ..models import truck as tm
from ..models._jit import NO_REFCOUNT
from ..models.truck_params import N_PARAMS
from ._batch import non_finite_error, step_buffers
from ._validation import check_action
from .truck_cost import stage_cost_kernel

__all__ = ["INFO_KEYS", "TruckRows", "TruckStepConfig", "observe_rows", "step_rows"]

#: ``info`` entries, in the order of the kernel's info columns.
INFO_KEYS: tuple[str, ...] = (
    "t",
    "ltr",
    "ltr_force",
    "lateral_error",
    "y",
    "y_ref",
    "yaw_rate",
    "yaw_rate_limit",
    "a_y",
    "roll_angle",
    "speed",
    "delta_f",
    "delta_r",
    "brake_torque_rl",
    "brake_torque_rr",
    "wheel_lift_fl",
    "wheel_lift_fr",
    "wheel_lift_rl",
    "wheel_lift_rr",
    "side_lifted",
    "lift_time",
    "rollover",
    "road_departure",
    "stalled",
    "action_clipped",
    "action_clipped_total",
    "obs_clipped",
    "stage_cost",
)
N_INFO = len(INFO_KEYS)
N_BASE_OBS = 14  # entries before the previews (truck_rollover._BASE_OBS)

_A = {name: i for i, name in enumerate(tm.AUX_NAMES)}
_LTR_DYN, _LTR_FORCE, _A_Y = _A["ltr_dynamic"], _A["ltr_force"], _A["a_y"]
_P_MU, _P_G, _P_VMIN, _P_RW = tm.P_MU, tm.P_G, tm.P_VMIN, tm.P_RW

#: Shape of the serial step kernel's scratch block (:attr:`TruckStepConfig.scratch`): the
#: integrator's block (rows ``0 .. WS_SHAPE[0] - 1``), then the derivative (row ``WS_SHAPE[0]``,
#: ``N_STATES`` entries) and the six ``extras`` of :func:`_describe` (the next row).
_WS_ROWS = tm.WS_SHAPE[0]
SCRATCH_SHAPE = (_WS_ROWS + 2, tm.WS_SHAPE[1])


@numba.njit(cache=True, inline="always")
def _scratch_parts(W, n_states):
    """(integrator block, derivative, ``extras``) views of a :data:`SCRATCH_SHAPE` block."""
    return W[:_WS_ROWS], W[_WS_ROWS, :n_states], W[_WS_ROWS + 1, :6]


@dataclass(frozen=True)
class TruckStepConfig:
    """What the step needs from the env's configuration (SI units)."""

    dt: float
    h: float  # integrator sub-step, s
    n_sub: int
    delta_r_max: float  # rad
    brake_torque_max: float  # N m
    rollover_lift_time: float  # s
    max_lateral_error: float  # m
    preview_stride: int  # control steps between preview points
    preview_points: int
    obs_low: np.ndarray  # float32 bounds of the observation space
    obs_high: np.ndarray
    nominal: np.ndarray  # [mu, g, v_min] of the nominal parameters (the observed yaw limit)
    weights: np.ndarray  # TruckCostWeights.as_vector() (truck_cost.COST_FIELDS order)
    method: int = 0  # plant integrator, vehgym.models.truck.INTEGRATORS code (0: RK4)

    @cached_property
    def scratch(self) -> np.ndarray:
        """The serial step kernel's scratch block (:data:`SCRATCH_SHAPE`; every entry is
        written before it is read in each row, so one per config serves every call; the
        parallel kernel allocates one per chunk)."""
        return np.empty(SCRATCH_SHAPE)

    @cached_property
    def scalars(self) -> np.ndarray:
        return np.array(
            [
                self.dt,
                self.h,
                self.delta_r_max,
                self.brake_torque_max,
                self.rollover_lift_time,
                self.max_lateral_error,
            ]
        )


@dataclass
class TruckRows:
    """Per-sub-env arrays (see the module docstring); grids grow to the longest episode."""

    X: np.ndarray
    U: np.ndarray
    AUX: np.ndarray
    P: np.ndarray
    D: np.ndarray
    YREF: np.ndarray
    DF: np.ndarray
    K: np.ndarray
    MAX_STEPS: np.ndarray
    TRUNC_STEPS: np.ndarray
    PREV: np.ndarray
    LIFT: np.ndarray
    CLIPPED: np.ndarray

    @classmethod
    def zeros(cls, n: int, grid_length: int = 1) -> TruckRows:
        return cls(
            X=np.zeros((n, tm.N_STATES)),
            U=np.zeros((n, 3)),
            AUX=np.zeros((n, tm.N_AUX)),
            P=np.zeros((n, N_PARAMS)),
            D=np.zeros((n, grid_length, 4)),
            YREF=np.zeros((n, grid_length)),
            DF=np.zeros((n, grid_length)),
            K=np.zeros(n, dtype=np.int64),
            MAX_STEPS=np.zeros(n, dtype=np.int64),
            TRUNC_STEPS=np.zeros(n, dtype=np.int64),
            PREV=np.zeros((n, 3)),
            LIFT=np.zeros(n),
            CLIPPED=np.zeros(n, dtype=np.int64),
        )

    def start(
        self,
        i: int,
        x0: np.ndarray,
        params: np.ndarray,
        d_grid: np.ndarray,
        yref_grid: np.ndarray,
        df_grid: np.ndarray,
        max_steps: int,
        trunc_steps: int,
    ) -> None:
        """Load a new episode into row ``i`` (grids padded with their last value)."""
        m = len(yref_grid)
        if m > self.YREF.shape[1]:
            pad = m - self.YREF.shape[1]
            self.D = np.pad(self.D, ((0, 0), (0, pad), (0, 0)), mode="edge")
            self.YREF = np.pad(self.YREF, ((0, 0), (0, pad)), mode="edge")
            self.DF = np.pad(self.DF, ((0, 0), (0, pad)), mode="edge")
        self.D[i, :m], self.D[i, m:] = d_grid, d_grid[-1]
        self.YREF[i, :m], self.YREF[i, m:] = yref_grid, yref_grid[-1]
        self.DF[i, :m], self.DF[i, m:] = df_grid, df_grid[-1]
        self.X[i] = x0
        self.U[i] = 0.0
        self.P[i] = params
        self.K[i] = 0
        self.MAX_STEPS[i] = max_steps
        self.TRUNC_STEPS[i] = trunc_steps
        self.PREV[i] = 0.0
        self.LIFT[i] = 0.0
        self.CLIPPED[i] = 0

    def copy_row(self, i: int, other: TruckRows, j: int = 0) -> None:
        """Copy row ``j`` of ``other`` into row ``i`` (grids padded as in :meth:`start`)."""
        self.start(
            i,
            other.X[j],
            other.P[j],
            other.D[j],
            other.YREF[j],
            other.DF[j],
            int(other.MAX_STEPS[j]),
            int(other.TRUNC_STEPS[j]),
        )
        for f in fields(self):
            if f.name not in ("D", "YREF", "DF"):
                getattr(self, f.name)[i] = getattr(other, f.name)[j]


@numba.njit(cache=True, inline="always")
def _put(OBS, j, q, value, low, high):
    """``OBS[j, q]`` = float32 ``value`` clipped to the space; returns 1 if it was clipped."""
    v = np.float32(value)
    c = min(max(v, low[q]), high[q])
    OBS[j, q] = c
    return 1 if c != v else 0


@numba.njit(cache=True, **NO_REFCOUNT)
def _observe(r, j, X, AUX, YREF, DF, K, PREV, nominal, stride, points, low, high, OBS):
    """Observation of row ``r`` into ``OBS[j]``; returns the number of clipped entries."""
    k = K[r]
    vx = X[r, 0]
    y = X[r, 3]
    n = _put(OBS, j, 0, vx, low, high)
    n += _put(OBS, j, 1, X[r, 1], low, high)
    n += _put(OBS, j, 2, X[r, 5], low, high)
    n += _put(OBS, j, 3, (X[r, 4] + np.pi) % (2 * np.pi) - np.pi, low, high)
    n += _put(OBS, j, 4, X[r, 6], low, high)
    n += _put(OBS, j, 5, X[r, 7], low, high)
    n += _put(OBS, j, 6, AUX[r, _A_Y], low, high)
    n += _put(OBS, j, 7, AUX[r, _LTR_DYN], low, high)
    n += _put(OBS, j, 8, y - YREF[r, k], low, high)
    n += _put(OBS, j, 9, DF[r, k], low, high)
    n += _put(OBS, j, 10, nominal[0] * nominal[1] / max(abs(vx), nominal[2]), low, high)
    n += _put(OBS, j, 11, PREV[r, 0], low, high)
    n += _put(OBS, j, 12, PREV[r, 1], low, high)
    n += _put(OBS, j, 13, PREV[r, 2], low, high)
    for p in range(points):
        kp = k + stride * (p + 1)
        n += _put(OBS, j, N_BASE_OBS + p, YREF[r, kp] - y, low, high)
        n += _put(OBS, j, N_BASE_OBS + points + p, DF[r, kp], low, high)
    return n


@numba.njit(cache=True, **NO_REFCOUNT)
def _describe(r, j, X, U, AUX, P, YREF, DF, K, LIFT, CLIPPED, dt, extras, INFO):
    """info row of sub-env ``r`` into ``INFO[j]``; ``extras`` = (cost, rollover, departure,
    stalled, action_clipped, obs_clipped)."""
    k = K[r]
    vx = X[r, 0]
    INFO[j, 0] = k * dt
    INFO[j, 1] = AUX[r, _LTR_DYN]
    INFO[j, 2] = AUX[r, _LTR_FORCE]
    INFO[j, 3] = X[r, 3] - YREF[r, k]
    INFO[j, 4] = X[r, 3]
    INFO[j, 5] = YREF[r, k]
    INFO[j, 6] = X[r, 5]
    INFO[j, 7] = P[r, _P_MU] * P[r, _P_G] / max(abs(vx), P[r, _P_VMIN])
    INFO[j, 8] = AUX[r, _A_Y]
    INFO[j, 9] = X[r, 6]
    INFO[j, 10] = vx
    INFO[j, 11] = DF[r, k]
    INFO[j, 12] = U[r, 0]
    INFO[j, 13] = U[r, 1]
    INFO[j, 14] = U[r, 2]
    for w in range(4):
        INFO[j, 15 + w] = 1.0 if AUX[r, w] <= 0.0 else 0.0
    side = (AUX[r, 0] <= 0.0 and AUX[r, 2] <= 0.0) or (AUX[r, 1] <= 0.0 and AUX[r, 3] <= 0.0)
    INFO[j, 19] = 1.0 if side else 0.0
    INFO[j, 20] = LIFT[r]
    INFO[j, 21] = extras[1]
    INFO[j, 22] = extras[2]
    INFO[j, 23] = extras[3]
    INFO[j, 24] = extras[4]
    INFO[j, 25] = CLIPPED[r]
    INFO[j, 26] = extras[5]
    INFO[j, 27] = extras[0]


@numba.njit(cache=True)
def _observe_rows(
    rows,
    X,
    U,
    AUX,
    P,
    D,
    YREF,
    DF,
    K,
    PREV,
    LIFT,
    CLIPPED,
    c,
    nominal,
    stride,
    points,
    low,
    high,
    OBS,
    INFO,
):
    dx = np.empty(X.shape[1])
    extras = np.zeros(6)
    for j in range(rows.shape[0]):
        r = rows[j]
        tm._deriv(X[r], U[r], D[r, K[r]], P[r], dx, AUX[r])
        extras[5] = _observe(
            r, j, X, AUX, YREF, DF, K, PREV, nominal, stride, points, low, high, OBS
        )
        _describe(r, j, X, U, AUX, P, YREF, DF, K, LIFT, CLIPPED, c[0], extras, INFO)


@numba.njit(cache=True, **NO_REFCOUNT)
def _step_row(
    j,
    r,
    A,
    X,
    U,
    AUX,
    P,
    D,
    YREF,
    DF,
    K,
    MAX_STEPS,
    TRUNC_STEPS,
    PREV,
    LIFT,
    CLIPPED,
    c,
    n_sub,
    method,
    w,
    nominal,
    stride,
    points,
    low,
    high,
    OBS,
    INFO,
    REW,
    TERM,
    TRUNC,
    dx,
    extras,
    ws,
):
    """One control step of row ``r`` with action ``A[j]`` into output row ``j``; returns True
    if the plant state became non-finite.  ``dx``, ``extras``, ``ws``: scratch (12,), (6,) and
    the integrator's block (``truck.WS_SHAPE``)."""
    dt, h, dr_max, tb_max, lift_limit, max_lat = c[0], c[1], c[2], c[3], c[4], c[5]
    a0 = min(max(A[j, 0], -1.0), 1.0)
    a1 = min(max(A[j, 1], -1.0), 1.0)
    a2 = min(max(A[j, 2], -1.0), 1.0)
    n_clipped = int(a0 != A[j, 0]) + int(a1 != A[j, 1]) + int(a2 != A[j, 2])
    b1 = max(a1, 0.0)
    b2 = max(a2, 0.0)
    u0, u1, u2 = a0 * dr_max, b1 * tb_max, b2 * tb_max
    du0, du1, du2 = u0 - U[r, 0], u1 - U[r, 1], u2 - U[r, 2]
    U[r, 0], U[r, 1], U[r, 2] = u0, u1, u2
    CLIPPED[r] += n_clipped
    tm._integrate_ws(X[r], U[r], D[r, K[r]], P[r], h, n_sub, method, ws)
    K[r] += 1
    k = K[r]
    PREV[r, 0], PREV[r, 1], PREV[r, 2] = a0, b1, b2
    for q in range(X.shape[1]):
        if not np.isfinite(X[r, q]):
            return True  # the caller raises, naming the sub-env
    tm._deriv(X[r], U[r], D[r, k], P[r], dx, AUX[r])
    extras[5] = _observe(r, j, X, AUX, YREF, DF, K, PREV, nominal, stride, points, low, high, OBS)
    ltr = AUX[r, _LTR_DYN]
    lat_err = X[r, 3] - YREF[r, k]
    r_w = P[r, _P_RW]
    cost = stage_cost_kernel(w, lat_err, ltr, du0, du1 / r_w, du2 / r_w, u1 / r_w, u2 / r_w)
    side = (AUX[r, 0] <= 0 and AUX[r, 2] <= 0) or (AUX[r, 1] <= 0 and AUX[r, 3] <= 0)
    LIFT[r] = LIFT[r] + dt if side else 0.0
    reward = -min(cost / w[7], w[8]) - w[9] * (1.0 if side else 0.0)
    rollover = side and LIFT[r] >= lift_limit - 1e-9
    departure = abs(lat_err) > max_lat
    stalled = X[r, 0] < 2.0
    terminated = rollover or departure or stalled
    if terminated:
        reward -= (w[8] + w[9]) * max(MAX_STEPS[r] - k, 0)  # TruckCostWeights.max_step_penalty
    REW[j] = reward
    TERM[j] = terminated
    TRUNC[j] = (not terminated) and k >= TRUNC_STEPS[r]
    extras[0] = cost
    extras[1] = 1.0 if rollover else 0.0
    extras[2] = 1.0 if departure else 0.0
    extras[3] = 1.0 if stalled else 0.0
    extras[4] = n_clipped
    _describe(r, j, X, U, AUX, P, YREF, DF, K, LIFT, CLIPPED, dt, extras, INFO)
    return False


#: Rows from which the vector env steps its sub-envs on all cores (numba ``prange``, threads:
#: ``NUMBA_NUM_THREADS``).  Both paths run :func:`_step_row` per row, so their results are
#: bit-identical (tests/test_parallel_kernels.py).  Measured under heavy load on the 2-core
#: development machine, the threads made N = 64 3x slower (they wait for each other) and
#: N = 1024 1.2x faster: hence the high threshold; NUMBA_NUM_THREADS=1 turns them off.
PARALLEL_MIN_ROWS = 256
#: Rows per chunk of the parallel kernel (one scratch block per chunk).
PARALLEL_CHUNK = 16


@numba.njit(cache=True, **NO_REFCOUNT)
def _first_bad_action(A):
    """Index of the first row of ``A`` with a NaN/inf entry, or -1."""
    for j in range(A.shape[0]):
        for q in range(A.shape[1]):
            if not np.isfinite(A[j, q]):
                return j
    return -1


@numba.njit(cache=True, **NO_REFCOUNT)
def _step_rows(
    rows,
    A,
    X,
    U,
    AUX,
    P,
    D,
    YREF,
    DF,
    K,
    MAX_STEPS,
    TRUNC_STEPS,
    PREV,
    LIFT,
    CLIPPED,
    c,
    n_sub,
    method,
    w,
    nominal,
    stride,
    points,
    low,
    high,
    OBS,
    INFO,
    REW,
    TERM,
    TRUNC,
    W,
):
    """One control step of rows ``rows`` with actions ``A[j]`` into output rows ``j``; returns
    the first ``j`` whose plant state became non-finite, ``-2 - j`` for a non-finite action
    ``A[j]`` (no row stepped), else -1.  ``W``: scratch (:data:`SCRATCH_SHAPE`, contents
    ignored).

    Compiled without numba's reference counting (``_nrt=False``: it allocates nothing, its
    caller owns every array), as is everything it calls (the row step, observation, info,
    cost, integrators and right-hand side): numba otherwise increfs and decrefs, atomically,
    every array view a function makes and every array argument of a callee that loops (7
    arrays per right-hand side, ~24 right-hand sides per row), and those atomics were ~40 % of
    a row (perf, issue 11 follow-up); same arithmetic, same bits."""
    # NaN/inf actions are refused before any row moves (the caller raises, naming the entries).
    bad_a = _first_bad_action(A)
    if bad_a >= 0:
        return -2 - bad_a
    ws, dx, extras = _scratch_parts(W, X.shape[1])
    for j in range(rows.shape[0]):
        if _step_row(
            j,
            rows[j],
            A,
            X,
            U,
            AUX,
            P,
            D,
            YREF,
            DF,
            K,
            MAX_STEPS,
            TRUNC_STEPS,
            PREV,
            LIFT,
            CLIPPED,
            c,
            n_sub,
            method,
            w,
            nominal,
            stride,
            points,
            low,
            high,
            OBS,
            INFO,
            REW,
            TERM,
            TRUNC,
            dx,
            extras,
            ws,
        ):
            return j  # the caller raises, naming the sub-env
    return -1


@numba.njit(cache=True, parallel=True)
def _step_rows_parallel(
    rows,
    A,
    X,
    U,
    AUX,
    P,
    D,
    YREF,
    DF,
    K,
    MAX_STEPS,
    TRUNC_STEPS,
    PREV,
    LIFT,
    CLIPPED,
    c,
    n_sub,
    method,
    w,
    nominal,
    stride,
    points,
    low,
    high,
    OBS,
    INFO,
    REW,
    TERM,
    TRUNC,
    chunk,
):
    """:func:`_step_rows` over the rows in parallel (``prange`` over chunks of ``chunk`` rows,
    one scratch block each; rows are independent).  Every row is stepped; the first bad one is
    reported."""
    bad_a = _first_bad_action(A)
    if bad_a >= 0:
        return -2 - bad_a
    m = rows.shape[0]
    bad = np.zeros(m, dtype=np.bool_)
    n_chunks = (m + chunk - 1) // chunk
    for q in numba.prange(n_chunks):
        ws, dx, extras = _scratch_parts(np.empty(SCRATCH_SHAPE), X.shape[1])
        for j in range(q * chunk, min((q + 1) * chunk, m)):
            bad[j] = _step_row(
                j,
                rows[j],
                A,
                X,
                U,
                AUX,
                P,
                D,
                YREF,
                DF,
                K,
                MAX_STEPS,
                TRUNC_STEPS,
                PREV,
                LIFT,
                CLIPPED,
                c,
                n_sub,
                method,
                w,
                nominal,
                stride,
                points,
                low,
                high,
                OBS,
                INFO,
                REW,
                TERM,
                TRUNC,
                dx,
                extras,
                ws,
            )
    for j in range(m):
        if bad[j]:
            return j
    return -1


def observe_rows(
    s: TruckRows, rows: np.ndarray, cfg: TruckStepConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(observations, info columns) of freshly started rows (their AUX computed here)."""
    obs, info, _, _, _ = step_buffers(len(rows), len(cfg.obs_low), N_INFO)
    _observe_rows(
        rows,
        s.X,
        s.U,
        s.AUX,
        s.P,
        s.D,
        s.YREF,
        s.DF,
        s.K,
        s.PREV,
        s.LIFT,
        s.CLIPPED,
        cfg.scalars,
        cfg.nominal,
        cfg.preview_stride,
        cfg.preview_points,
        cfg.obs_low,
        cfg.obs_high,
        obs,
        info,
    )
    return obs, info


def step_rows(
    s: TruckRows,
    actions: np.ndarray,
    rows: np.ndarray,
    cfg: TruckStepConfig,
    env_id: str,
    out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One control step of ``rows`` with normalized ``actions`` (len(rows), 3): (observations,
    info columns, rewards, terminated, truncated).  A NaN/inf action raises ``ValueError``
    before any row is stepped; out-of-range entries are clipped and counted.

    ``out``: (info columns, rewards, terminated, truncated) arrays of ``len(rows)`` rows to
    write and return instead of fresh ones (the single env reuses its own: it hands out only
    copies of them); the observations are always a fresh array, as a caller may keep them."""
    obs, info, rew, term, trunc = step_buffers(len(rows), len(cfg.obs_low), N_INFO, out)
    kernel = _step_rows_parallel if len(rows) >= PARALLEL_MIN_ROWS else _step_rows
    bad = kernel(
        rows,
        np.ascontiguousarray(actions, dtype=np.float64),
        s.X,
        s.U,
        s.AUX,
        s.P,
        s.D,
        s.YREF,
        s.DF,
        s.K,
        s.MAX_STEPS,
        s.TRUNC_STEPS,
        s.PREV,
        s.LIFT,
        s.CLIPPED,
        cfg.scalars,
        cfg.n_sub,
        cfg.method,
        cfg.weights,
        cfg.nominal,
        cfg.preview_stride,
        cfg.preview_points,
        cfg.obs_low,
        cfg.obs_high,
        obs,
        info,
        rew,
        term,
        trunc,
        PARALLEL_CHUNK if kernel is _step_rows_parallel else cfg.scratch,
    )
    if bad >= 0:
        r = int(rows[bad])
        raise non_finite_error(env_id, r, len(s.K), s.K[r] * cfg.dt, s.X[r])
    if bad <= -2:  # a non-finite action (no row was stepped): check_action's message
        check_action(env_id, actions[-2 - bad], (3,))
    return obs, info, rew, term, trunc

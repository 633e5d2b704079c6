"""The control step of ``WheelSlip-v0`` as one compiled kernel over sub-envs.

The single env (``WheelSlipEnv``, one row) and the native vector env (``wheel_slip_batch``, N
rows) both step through :func:`step_rows` and start episodes through :func:`observe_rows`, so
the road lookup, the driver's cap on the brake command, the plant integration
(``vehgym.models.wheel_slip`` kernels), observation, stage cost, termination (stopped),
truncation (the scenario's end or a time limit) and ``info`` have one definition; their meaning
is documented in the ``wheel_slip`` module docstring.

State of N sub-envs (:class:`WheelSlipRows`, sub-env on axis 0): plant state ``X`` (quarter car
[u, ω, T_b, s], half car [u, ω_f, ω_r, T_bf, T_br, s]), packed kernel parameters per road
segment under the wheel(s) ``PT`` (segment of the front wheel, segment of the rear wheel),
segment switch distances ``SW`` (padded with +inf), driver demand per control step ``DRV``
(padded with its last value), target slip ``TGT``, peak friction per segment ``MU_PEAK``, ideal
and locked-wheel distances, step counter ``K``, truncation step ``TRUNC_STEPS``, previous
normalized action ``PREV``, applied command ``CMD``, true and observed deceleration ``ACC`` /
``ACC_OBS``, lock time ``LOCK``, clipped-action count ``CLIPPED``, current segment ``SEG``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..models import wheel_slip_etd as wse
from ._batch import non_finite_error, step_buffers

__all__ = [
    "INFO_KEYS",
    "TERMINAL_KEYS",
    "WheelSlipRows",
    "WheelSlipStepConfig",
    "info_keys",
    "observe_rows",
    "step_rows",
]

#: ``info`` entries of every step and reset, in the kernel's column order.
INFO_KEYS: tuple[str, ...] = (
    "t",
    "speed",
    "wheel_speed",
    "wheel_speed_linear",
    "slip",
    "target_slip",
    "slip_ref",
    "slip_error",
    "wheel_locked",
    "lock_time",
    "brake_torque",
    "brake_torque_cmd",
    "driver_torque",
    "distance",
    "accel",
    "mu_peak",
    "surface_index",
    "ideal_distance",
    "locked_distance",
    "stage_cost",
    "action_clipped",
    "action_clipped_total",
    "obs_clipped",
)
#: Half car: per-wheel entries, for each suffix (front, rear) in this order.
WHEEL_KEYS: tuple[str, ...] = (
    "wheel_speed",
    "slip",
    "slip_error",
    "brake_torque",
    "brake_torque_cmd",
)
#: Entries reported only at the step where the vehicle stops (``terminated``).
TERMINAL_KEYS: tuple[str, ...] = ("stopping_distance", "stopping_time", "distance_ratio")
_N_BASE = len(INFO_KEYS)


def info_keys(suffixes: tuple[str, ...]) -> tuple[str, ...]:
    """All info columns for wheels ``suffixes`` (``("",)`` quarter car, front/rear half car)."""
    per_wheel = tuple(k + sfx for sfx in suffixes for k in WHEEL_KEYS) if len(suffixes) > 1 else ()
    return INFO_KEYS + per_wheel + TERMINAL_KEYS


@dataclass(frozen=True)
class WheelSlipStepConfig:
    """What the step needs from the env's configuration (SI units)."""

    n_wheels: int
    dt: float
    n_sub: int
    method: int  # plant integrator, vehgym.models.wheel_slip_etd.INTEGRATORS code (0: RK4)
    u_stop: float  # m/s: below it the vehicle has stopped (terminated)
    slip_weight: float
    slip_scale: float
    distance_weight: float  # 1/m
    torque_max: float  # N m
    R_e: float  # m
    u_guard: float  # m/s, slip denominator floor
    lock_slip: float  # slip at/above which a wheel counts as locked
    wheel_offsets: np.ndarray  # m, road position of each wheel relative to the CG
    obs_low: np.ndarray
    obs_high: np.ndarray

    @property
    def scalars(self) -> np.ndarray:
        return np.array(
            [
                self.dt,
                self.u_stop,
                self.slip_weight,
                self.slip_scale,
                self.distance_weight,
                self.torque_max,
                self.R_e,
                self.u_guard,
                self.lock_slip,
            ]
        )


@dataclass
class WheelSlipRows:
    """Per-sub-env arrays (see the module docstring)."""

    X: np.ndarray
    PT: np.ndarray
    SW: np.ndarray
    DRV: np.ndarray
    TGT: np.ndarray
    MU_PEAK: np.ndarray
    IDEAL: np.ndarray
    LOCKED: np.ndarray
    K: np.ndarray
    TRUNC_STEPS: np.ndarray
    PREV: np.ndarray
    CMD: np.ndarray
    ACC: np.ndarray
    ACC_OBS: np.ndarray
    LOCK: np.ndarray
    CLIPPED: np.ndarray
    SEG: np.ndarray

    @classmethod
    def zeros(cls, n: int, n_wheels: int, n_packed: int) -> WheelSlipRows:
        nx = 4 if n_wheels == 1 else 6
        return cls(
            X=np.zeros((n, nx)),
            PT=np.zeros((n, 1, 1, n_packed)),
            SW=np.full((n, 1), np.inf),
            DRV=np.zeros((n, 1)),
            TGT=np.zeros(n),
            MU_PEAK=np.zeros((n, 1)),
            IDEAL=np.zeros(n),
            LOCKED=np.zeros(n),
            K=np.zeros(n, dtype=np.int64),
            TRUNC_STEPS=np.zeros(n, dtype=np.int64),
            PREV=np.zeros((n, n_wheels)),
            CMD=np.zeros((n, n_wheels)),
            ACC=np.zeros(n),
            ACC_OBS=np.zeros(n),
            LOCK=np.zeros(n),
            CLIPPED=np.zeros(n, dtype=np.int64),
            SEG=np.zeros(n, dtype=np.int64),
        )

    def _fit(self, segments: int, steps: int) -> None:
        """Grow the per-segment tables to ``segments`` and the demand grid to ``steps``."""
        n, s_old, s2_old, n_packed = self.PT.shape
        if segments > s_old:
            s2 = segments if self.PREV.shape[1] == 2 else 1  # rear-wheel segment: half car only
            pt = np.zeros((n, segments, s2, n_packed))
            pt[:, :s_old, :s2_old] = self.PT
            self.PT = pt
            mu = np.zeros((n, segments))
            mu[:, :s_old] = self.MU_PEAK
            self.MU_PEAK = mu
            sw = np.full((n, segments - 1), np.inf)
            sw[:, : self.SW.shape[1]] = self.SW
            self.SW = sw
        if steps > self.DRV.shape[1]:
            self.DRV = np.pad(self.DRV, ((0, 0), (0, steps - self.DRV.shape[1])), mode="edge")

    def start(
        self,
        i: int,
        x0: np.ndarray,
        packed: np.ndarray,
        switches: tuple[float, ...],
        mu_peaks: list[float],
        drv_grid: np.ndarray,
        target_slip: float,
        ideal: float,
        locked: float,
        trunc_steps: int,
    ) -> None:
        """Load a new episode into row ``i``; ``packed`` is (segments, segments or 1, n_packed)."""
        self._fit(packed.shape[0], len(drv_grid))
        s = packed.shape[0]
        self.PT[i] = 0.0
        self.PT[i, :s, : packed.shape[1]] = packed
        self.SW[i] = np.inf
        self.SW[i, : len(switches)] = switches
        self.MU_PEAK[i] = 0.0
        self.MU_PEAK[i, :s] = mu_peaks
        self.DRV[i, : len(drv_grid)], self.DRV[i, len(drv_grid) :] = drv_grid, drv_grid[-1]
        self.X[i] = x0
        self.TGT[i] = target_slip
        self.IDEAL[i], self.LOCKED[i] = ideal, locked
        self.K[i] = 0
        self.TRUNC_STEPS[i] = trunc_steps
        self.PREV[i] = -1.0
        self.CMD[i] = 0.0
        self.ACC[i] = self.ACC_OBS[i] = 0.0
        self.LOCK[i] = 0.0
        self.CLIPPED[i] = 0
        self.SEG[i] = 0

    def copy_row(self, i: int, other: WheelSlipRows, j: int = 0) -> None:
        """Copy row ``j`` of ``other`` (the same model) into row ``i``."""
        self._fit(other.PT.shape[1], other.DRV.shape[1])
        s, m = other.PT.shape[1], other.DRV.shape[1]
        self.PT[i] = 0.0
        self.PT[i, :s, : other.PT.shape[2]] = other.PT[j]
        self.MU_PEAK[i] = 0.0
        self.MU_PEAK[i, :s] = other.MU_PEAK[j]
        self.SW[i] = np.inf
        self.SW[i, : other.SW.shape[1]] = other.SW[j]
        self.DRV[i, :m], self.DRV[i, m:] = other.DRV[j], other.DRV[j, -1]
        for name in (
            "X",
            "TGT",
            "IDEAL",
            "LOCKED",
            "K",
            "TRUNC_STEPS",
            "PREV",
            "CMD",
            "ACC",
            "ACC_OBS",
            "LOCK",
            "CLIPPED",
            "SEG",
        ):
            getattr(self, name)[i] = getattr(other, name)[j]


@numba.njit(cache=True)
def _segment(sw, s):
    """Index of the road segment at distance ``s`` (switches ``sw`` ascending, +inf padded)."""
    n = 0
    for q in range(sw.shape[0]):
        if sw[q] <= s:
            n += 1
    return n


@numba.njit(cache=True)
def _slips(x, nw, R_e, ug, lam):
    u = x[0]
    den = u if u > ug else ug
    for q in range(nw):
        lam[q] = (u - R_e * x[1 + q]) / den


@numba.njit(cache=True)
def _observe(r, j, X, TGT, DRV, K, PREV, ACC_OBS, nw, c, lam, low, high, OBS):
    Tm = c[5]
    x = X[r]
    raw = np.empty(OBS.shape[1])
    raw[0] = x[0]
    for q in range(nw):
        raw[1 + q] = x[1 + q]
        raw[1 + nw + q] = lam[q]
        raw[1 + 2 * nw + q] = x[1 + nw + q] / Tm
        raw[1 + 3 * nw + q] = PREV[r, q]
    raw[1 + 4 * nw] = TGT[r]
    raw[2 + 4 * nw] = DRV[r, K[r]] / Tm
    raw[3 + 4 * nw] = ACC_OBS[r]
    n_clipped = 0
    for q in range(OBS.shape[1]):
        v = np.float32(raw[q])
        cl = min(max(v, low[q]), high[q])
        if cl != v:
            n_clipped += 1
        OBS[j, q] = cl
    return n_clipped


@numba.njit(cache=True)
def _describe(
    r,
    j,
    X,
    TGT,
    DRV,
    MU_PEAK,
    IDEAL,
    LOCKED,
    K,
    CMD,
    ACC,
    LOCK,
    CLIPPED,
    SEG,
    nw,
    c,
    lam,
    cost,
    n_clipped,
    obs_clipped,
    INFO,
):
    dt, R_e, lock_slip = c[0], c[6], c[8]
    x = X[r]
    tgt = TGT[r]
    worst = lam[0]
    err = lam[0] - tgt
    for q in range(1, nw):
        worst = max(worst, lam[q])
        if abs(lam[q] - tgt) > abs(err):
            err = lam[q] - tgt
    T_sum = 0.0
    C_sum = 0.0
    for q in range(nw):
        T_sum += x[1 + nw + q]
        C_sum += CMD[r, q]
    INFO[j, 0] = K[r] * dt
    INFO[j, 1] = x[0]
    INFO[j, 2] = x[1]
    INFO[j, 3] = x[1] * R_e
    INFO[j, 4] = worst
    INFO[j, 5] = tgt
    INFO[j, 6] = tgt
    INFO[j, 7] = err
    INFO[j, 8] = 1.0 if worst >= lock_slip else 0.0
    INFO[j, 9] = LOCK[r]
    INFO[j, 10] = T_sum
    INFO[j, 11] = C_sum
    INFO[j, 12] = DRV[r, K[r]]
    INFO[j, 13] = x[x.shape[0] - 1]
    INFO[j, 14] = ACC[r]
    INFO[j, 15] = MU_PEAK[r, SEG[r]]
    INFO[j, 16] = SEG[r]
    INFO[j, 17] = IDEAL[r]
    INFO[j, 18] = LOCKED[r]
    INFO[j, 19] = cost
    INFO[j, 20] = n_clipped
    INFO[j, 21] = CLIPPED[r]
    INFO[j, 22] = obs_clipped
    col = _N_BASE
    if nw == 2:
        for q in range(2):
            INFO[j, col] = x[1 + q]
            INFO[j, col + 1] = lam[q]
            INFO[j, col + 2] = lam[q] - tgt
            INFO[j, col + 3] = x[3 + q]
            INFO[j, col + 4] = CMD[r, q]
            col += 5
    for q in range(3):
        INFO[j, col + q] = np.nan  # TERMINAL_KEYS, set by the step that stops


@numba.njit(cache=True)
def _observe_rows(
    rows,
    X,
    TGT,
    DRV,
    MU_PEAK,
    IDEAL,
    LOCKED,
    K,
    PREV,
    CMD,
    ACC,
    ACC_OBS,
    LOCK,
    CLIPPED,
    SEG,
    nw,
    c,
    low,
    high,
    OBS,
    INFO,
):
    lam = np.empty(nw)
    for j in range(rows.shape[0]):
        r = rows[j]
        _slips(X[r], nw, c[6], c[7], lam)
        oc = _observe(r, j, X, TGT, DRV, K, PREV, ACC_OBS, nw, c, lam, low, high, OBS)
        _describe(
            r,
            j,
            X,
            TGT,
            DRV,
            MU_PEAK,
            IDEAL,
            LOCKED,
            K,
            CMD,
            ACC,
            LOCK,
            CLIPPED,
            SEG,
            nw,
            c,
            lam,
            0.0,
            0,
            oc,
            INFO,
        )


@numba.njit(cache=True)
def _step_row(
    j,
    r,
    A,
    noise,
    X,
    PT,
    SW,
    TGT,
    DRV,
    MU_PEAK,
    IDEAL,
    LOCKED,
    K,
    TRUNC_STEPS,
    PREV,
    CMD,
    ACC,
    ACC_OBS,
    LOCK,
    CLIPPED,
    SEG,
    nw,
    n_sub,
    method,
    offsets,
    c,
    low,
    high,
    OBS,
    INFO,
    REW,
    TERM,
    TRUNC,
    lam,
    x_new,
):
    """One control step of row ``r`` with action ``A[j]`` into output row ``j``; returns True
    if the plant state became non-finite.  ``lam``, ``x_new``: scratch (n_wheels,), (n_x,)."""
    dt, u_stop, w_slip, scale, w_dist, Tm, lock_slip = c[0], c[1], c[2], c[3], c[4], c[5], c[8]
    nx = X.shape[1]
    half = Tm * 0.5
    n_clipped = 0
    x_old = X[r].copy()
    s_old = x_old[nx - 1]
    i_f = _segment(SW[r], s_old + offsets[0])
    i_r = _segment(SW[r], s_old + offsets[1]) if nw == 2 else 0
    p = PT[r, i_f, i_r]
    demand = DRV[r, K[r]]
    for q in range(nw):
        a = min(max(A[j, q], -1.0), 1.0)
        if a != A[j, q]:
            n_clipped += 1
        PREV[r, q] = a
        CMD[r, q] = min((a + 1.0) * half, demand)
    CLIPPED[r] += n_clipped
    if nw == 1:
        wse.qc_advance(x_old, CMD[r, 0], dt, n_sub, p, x_new, method)
    else:
        wse.hc_advance(x_old, CMD[r, 0], CMD[r, 1], dt, n_sub, p, x_new, method)
    for q in range(nx):
        if not np.isfinite(x_new[q]):
            return True  # the caller raises, naming the sub-env
    X[r] = x_new
    K[r] += 1
    k = K[r]
    ACC[r] = (x_new[0] - x_old[0]) / dt
    ACC_OBS[r] = ACC[r] + noise[j] if noise.shape[0] > 0 else ACC[r]
    s_now = x_new[nx - 1]
    while SEG[r] < SW.shape[1] and s_now >= SW[r, SEG[r]]:
        SEG[r] += 1
    _slips(x_new, nw, c[6], c[7], lam)
    worst = lam[0]
    for q in range(1, nw):
        worst = max(worst, lam[q])
    if worst >= lock_slip:
        LOCK[r] += dt
    e2 = 0.0
    for q in range(nw):
        e2 += ((lam[q] - TGT[r]) / scale) ** 2
    e2 /= nw
    ds = s_now - s_old
    cost = w_slip * e2 + w_dist * ds
    terminated = x_new[0] < u_stop
    REW[j] = -cost
    TERM[j] = terminated
    TRUNC[j] = (not terminated) and k >= TRUNC_STEPS[r]
    oc = _observe(r, j, X, TGT, DRV, K, PREV, ACC_OBS, nw, c, lam, low, high, OBS)
    _describe(
        r,
        j,
        X,
        TGT,
        DRV,
        MU_PEAK,
        IDEAL,
        LOCKED,
        K,
        CMD,
        ACC,
        LOCK,
        CLIPPED,
        SEG,
        nw,
        c,
        lam,
        cost,
        n_clipped,
        oc,
        INFO,
    )
    if terminated:  # where the speed crossed u_stop within the period
        du = x_old[0] - x_new[0]
        frac = (x_old[0] - u_stop) / du if du > 0 else 1.0
        frac = min(max(frac, 0.0), 1.0)
        dist = s_old + frac * ds
        col = INFO.shape[1] - 3
        INFO[j, col] = dist
        INFO[j, col + 1] = (k - 1 + frac) * dt
        INFO[j, col + 2] = dist / IDEAL[r]
    return False


#: Rows from which the vector env steps its sub-envs on all cores (numba ``prange``, threads:
#: ``NUMBA_NUM_THREADS``).  Both paths run :func:`_step_row` per row, so their results are
#: bit-identical (tests/test_parallel_kernels.py).  Measured under heavy load on the 2-core
#: development machine, the threads made N = 64 3x slower (they wait for each other) and
#: N = 1024 1.2x faster: hence the high threshold; NUMBA_NUM_THREADS=1 turns them off.
PARALLEL_MIN_ROWS = 256


@numba.njit(cache=True)
def _step_rows(
    rows,
    A,
    noise,
    X,
    PT,
    SW,
    TGT,
    DRV,
    MU_PEAK,
    IDEAL,
    LOCKED,
    K,
    TRUNC_STEPS,
    PREV,
    CMD,
    ACC,
    ACC_OBS,
    LOCK,
    CLIPPED,
    SEG,
    nw,
    n_sub,
    method,
    offsets,
    c,
    low,
    high,
    OBS,
    INFO,
    REW,
    TERM,
    TRUNC,
):
    lam = np.empty(nw)
    x_new = np.empty(X.shape[1])
    for j in range(rows.shape[0]):
        if _step_row(
            j,
            rows[j],
            A,
            noise,
            X,
            PT,
            SW,
            TGT,
            DRV,
            MU_PEAK,
            IDEAL,
            LOCKED,
            K,
            TRUNC_STEPS,
            PREV,
            CMD,
            ACC,
            ACC_OBS,
            LOCK,
            CLIPPED,
            SEG,
            nw,
            n_sub,
            method,
            offsets,
            c,
            low,
            high,
            OBS,
            INFO,
            REW,
            TERM,
            TRUNC,
            lam,
            x_new,
        ):
            return j  # the caller raises, naming the sub-env
    return -1


@numba.njit(cache=True, parallel=True)
def _step_rows_parallel(
    rows,
    A,
    noise,
    X,
    PT,
    SW,
    TGT,
    DRV,
    MU_PEAK,
    IDEAL,
    LOCKED,
    K,
    TRUNC_STEPS,
    PREV,
    CMD,
    ACC,
    ACC_OBS,
    LOCK,
    CLIPPED,
    SEG,
    nw,
    n_sub,
    method,
    offsets,
    c,
    low,
    high,
    OBS,
    INFO,
    REW,
    TERM,
    TRUNC,
):
    """:func:`_step_rows` over the rows in parallel (``prange``; rows are independent)."""
    m = rows.shape[0]
    bad = np.zeros(m, dtype=np.bool_)
    for j in numba.prange(m):
        lam = np.empty(nw)
        x_new = np.empty(X.shape[1])
        bad[j] = _step_row(
            j,
            rows[j],
            A,
            noise,
            X,
            PT,
            SW,
            TGT,
            DRV,
            MU_PEAK,
            IDEAL,
            LOCKED,
            K,
            TRUNC_STEPS,
            PREV,
            CMD,
            ACC,
            ACC_OBS,
            LOCK,
            CLIPPED,
            SEG,
            nw,
            n_sub,
            method,
            offsets,
            c,
            low,
            high,
            OBS,
            INFO,
            REW,
            TERM,
            TRUNC,
            lam,
            x_new,
        )
    for j in range(m):
        if bad[j]:
            return j
    return -1


def observe_rows(
    s: WheelSlipRows, rows: np.ndarray, cfg: WheelSlipStepConfig, n_info: int
) -> tuple[np.ndarray, np.ndarray]:
    """(observations, info columns) of freshly started rows."""
    obs, info, _, _, _ = step_buffers(len(rows), len(cfg.obs_low), n_info)
    _observe_rows(
        rows,
        s.X,
        s.TGT,
        s.DRV,
        s.MU_PEAK,
        s.IDEAL,
        s.LOCKED,
        s.K,
        s.PREV,
        s.CMD,
        s.ACC,
        s.ACC_OBS,
        s.LOCK,
        s.CLIPPED,
        s.SEG,
        cfg.n_wheels,
        cfg.scalars,
        cfg.obs_low,
        cfg.obs_high,
        obs,
        info,
    )
    return obs, info


def step_rows(
    s: WheelSlipRows,
    actions: np.ndarray,
    rows: np.ndarray,
    cfg: WheelSlipStepConfig,
    n_info: int,
    env_id: str,
    accel_noise: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One control step of ``rows`` with finite normalized ``actions`` (len(rows), n_wheels) and
    the observed-deceleration noise draw of each row (m/s², None: no noise): (observations, info
    columns, rewards, terminated, truncated)."""
    obs, info, rew, term, trunc = step_buffers(len(rows), len(cfg.obs_low), n_info)
    noise = np.zeros(0) if accel_noise is None else np.asarray(accel_noise, dtype=np.float64)
    kernel = _step_rows_parallel if len(rows) >= PARALLEL_MIN_ROWS else _step_rows
    bad = kernel(
        rows,
        np.ascontiguousarray(actions, dtype=np.float64),
        noise,
        s.X,
        s.PT,
        s.SW,
        s.TGT,
        s.DRV,
        s.MU_PEAK,
        s.IDEAL,
        s.LOCKED,
        s.K,
        s.TRUNC_STEPS,
        s.PREV,
        s.CMD,
        s.ACC,
        s.ACC_OBS,
        s.LOCK,
        s.CLIPPED,
        s.SEG,
        cfg.n_wheels,
        cfg.n_sub,
        cfg.method,
        cfg.wheel_offsets,
        cfg.scalars,
        cfg.obs_low,
        cfg.obs_high,
        obs,
        info,
        rew,
        term,
        trunc,
    )
    if bad >= 0:
        r = int(rows[bad])
        raise non_finite_error(env_id, r, len(s.K), s.K[r] * cfg.dt)
    return obs, info, rew, term, trunc

"""The control step of ``Platoon-v0`` as one compiled kernel over sub-envs.

The single env (``PlatoonEnv``, one row) and the native vector env (``platoon_batch``, N
rows) both step through :func:`step_rows` and start episodes through :func:`observe_rows`, so
the action map (``_platoon_kernel.pre_step``), the plant integration of every vehicle
(``vehgym.models.platoon`` RK4), the prescribed leader, the observation, stage cost, safety
checks and per-vehicle info (``_platoon_kernel.post_step``), the reward, termination
(collision, road departure), truncation and the remaining ``info`` entries have one
definition.  Their meaning is documented in the ``platoon`` module docstring.

A row is one whole platoon of ``n_vehicles`` vehicles.  State of N sub-envs
(:class:`PlatoonRows`, sub-env on axis 0): vehicle states ``X`` (N, n_vehicles, 7), applied
inputs ``U`` (N, n_vehicles, 2), auxiliary outputs ``AUX``, accelerations ``ACC``, packed true
parameters ``P`` (τ and μ come from each sub-env's scenario), the leader's x / v / a on the
control grid ``LX`` / ``LV`` / ``LA`` (padded with the last value), the scenario's numbers
``SC`` (columns ``SC_*``), step counter ``K``, the scenario's step count ``MAX_STEPS``, the
truncation step ``TRUNC_STEPS``, the previous commands ``UCMD_PREV`` / ``DPREV`` (observed),
the powertrain state and steer before the step ``AP_OLD`` / ``D_OLD`` (jerk and steer rate),
the running minimum gap ``MIN_GAP`` and the clipped-action count ``CLIPPED``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

from ..models import platoon as pm
from ..models._jit import NO_REFCOUNT
from ..models.platoon_params import N_PARAMS
from ._batch import non_finite_error, step_buffers
from ._platoon_kernel import AGG_NAMES, N_AGG, post_step, post_step_scratch, pre_step

__all__ = [
    "EXTRA_KEYS",
    "PlatoonRows",
    "PlatoonStepConfig",
    "info_keys",
    "observe_rows",
    "step_rows",
]

#: info entries after ``t`` and :func:`post_step`'s entries, in the kernel's column order.
EXTRA_KEYS: tuple[str, ...] = (
    "min_gap_episode",
    "accel_window_min",
    "accel_window_max",
    "stage_cost",
    "effort",
    "action_clipped",
    "action_clipped_total",
    "obs_clipped",
)
_N_EXTRA = len(EXTRA_KEYS)
_N_AGG = N_AGG
# columns of PlatoonRows.SC (the scenario's numbers, per sub-env)
SC_TARGET_Y, SC_CENTRE, SC_LENGTH, SC_WIDTH, SC_GAP0, SC_H, SC_ROAD_HALF = 0, 1, 2, 3, 4, 5, 6
SC_AWIN_LO, SC_AWIN_HI, SC_TAU, SC_STANDSTILL, SC_DURATION = 7, 8, 9, 10, 11
N_SC = 12


def info_keys(n_vehicles: int) -> tuple[str, ...]:
    """Every info entry of an ``n_vehicles`` platoon, in the kernel's column order."""
    keys: list[str] = ["t"]
    for k in range(1, n_vehicles):
        keys += [f"spacing_error_{k}", f"gap_{k}", f"spacing_{k}"]
    for i in range(n_vehicles):
        keys += [
            f"speed_{i}",
            f"accel_{i}",
            f"u_{i}",
            f"delta_{i}",
            f"lateral_error_{i}",
            f"yaw_rate_{i}",
            f"yaw_rate_limit_{i}",
        ]
    return (*keys, *AGG_NAMES, *EXTRA_KEYS)


@dataclass(frozen=True)
class PlatoonStepConfig:
    """What the step needs from the env's configuration (SI units); the same for every sub-env
    of a vector env (its kwargs fix N, the scenario kind and so the spaces)."""

    dt: float  # control period, s
    h: float  # RK4 sub-step, s
    n_sub: int
    prescribed: bool  # vehicle 0 is the prescribed leader (string kind)
    steer: bool  # the action has a steer entry per vehicle (formation kind)
    ctrl: np.ndarray  # (nc,) intp: controlled vehicle indices
    u_min: float  # m/s^2, the action map
    u_max: float
    delta_max: float  # rad
    weights: np.ndarray  # (8,) q_gap q_speed q_lat q_heading r_u r_jerk r_steer_rate cost_cap
    collision_penalty: float
    obs_low: np.ndarray  # float32 bounds of the observation space
    obs_high: np.ndarray
    n_info: int
    n_vehicles: int

    @cached_property
    def scratch(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The serial step kernel's scratch (float64 vector of :func:`scratch_size`, int64
        vector, (8, 2) corners): every entry is written before it is read in each row, so one
        set per config serves every call; the parallel kernel allocates one set per chunk."""
        nf, ni = scratch_size(self.n_vehicles, len(self.ctrl), self.n_act)
        return np.empty(nf), np.empty(ni, dtype=np.int64), np.empty((8, 2))

    @property
    def n_act(self) -> int:
        """Action entries per platoon (acceleration, and steer with ``steer``, per controlled
        vehicle)."""
        return len(self.ctrl) * (2 if self.steer else 1)

    @cached_property
    def scalars(self) -> np.ndarray:
        return np.array(
            [
                self.dt,
                self.h,
                self.u_min,
                self.u_max,
                self.delta_max,
                self.collision_penalty,
            ]
        )


@dataclass
class PlatoonRows:
    """Per-sub-env arrays (see the module docstring); leader grids grow to the longest episode."""

    X: np.ndarray
    U: np.ndarray
    AUX: np.ndarray
    ACC: np.ndarray
    P: np.ndarray
    LX: np.ndarray
    LV: np.ndarray
    LA: np.ndarray
    SC: np.ndarray
    K: np.ndarray
    MAX_STEPS: np.ndarray
    TRUNC_STEPS: np.ndarray
    UCMD_PREV: np.ndarray
    DPREV: np.ndarray
    AP_OLD: np.ndarray
    D_OLD: np.ndarray
    MIN_GAP: np.ndarray
    CLIPPED: np.ndarray

    @classmethod
    def zeros(cls, n: int, n_vehicles: int, grid_length: int = 1) -> PlatoonRows:
        nv = n_vehicles
        return cls(
            X=np.zeros((n, nv, pm.N_STATES)),
            U=np.zeros((n, nv, pm.N_INPUTS)),
            AUX=np.zeros((n, nv, pm.N_AUX)),
            ACC=np.zeros((n, nv)),
            P=np.zeros((n, N_PARAMS)),
            LX=np.zeros((n, grid_length)),
            LV=np.zeros((n, grid_length)),
            LA=np.zeros((n, grid_length)),
            SC=np.zeros((n, N_SC)),
            K=np.zeros(n, dtype=np.int64),
            MAX_STEPS=np.zeros(n, dtype=np.int64),
            TRUNC_STEPS=np.zeros(n, dtype=np.int64),
            UCMD_PREV=np.zeros((n, nv)),
            DPREV=np.zeros((n, nv)),
            AP_OLD=np.zeros((n, nv)),
            D_OLD=np.zeros((n, nv)),
            MIN_GAP=np.full(n, np.inf),
            CLIPPED=np.zeros(n, dtype=np.int64),
        )

    @property
    def n_vehicles(self) -> int:
        return int(self.X.shape[1])

    def start(
        self,
        i: int,
        x0: np.ndarray,
        u0: np.ndarray,
        params: np.ndarray,
        leader: tuple[np.ndarray, np.ndarray, np.ndarray],
        sc: np.ndarray,
        max_steps: int,
        trunc_steps: int,
    ) -> None:
        """Load a new episode into row ``i``: vehicle states ``x0`` (n_vehicles, 7), inputs
        ``u0``, packed true ``params``, the leader's x, v, a on the control grid, the scenario's
        numbers ``sc`` (``SC_*`` columns)."""
        m = len(leader[0])
        if m > self.LX.shape[1]:
            pad = ((0, 0), (0, m - self.LX.shape[1]))
            self.LX = np.pad(self.LX, pad, mode="edge")
            self.LV = np.pad(self.LV, pad, mode="edge")
            self.LA = np.pad(self.LA, pad, mode="edge")
        for grid, sig in zip((self.LX, self.LV, self.LA), leader, strict=True):
            grid[i, :m], grid[i, m:] = sig, sig[-1]
        self.X[i] = x0
        self.U[i] = u0
        self.P[i] = params
        self.SC[i] = sc
        self.K[i] = 0
        self.MAX_STEPS[i] = max_steps
        self.TRUNC_STEPS[i] = trunc_steps
        self.UCMD_PREV[i] = 0.0
        self.DPREV[i] = 0.0
        self.AP_OLD[i] = x0[:, 6]
        self.D_OLD[i] = 0.0
        self.MIN_GAP[i] = np.inf
        self.CLIPPED[i] = 0

    def copy_row(self, i: int, other: PlatoonRows, j: int = 0) -> None:
        """Copy row ``j`` of ``other`` (a table of the same platoon size) into row ``i``."""
        if other.n_vehicles != self.n_vehicles:
            raise ValueError(
                f"Platoon-v0: a sub-env's platoon has {other.n_vehicles} vehicles, the batch "
                f"{self.n_vehicles}: every sub-env of a vector env needs the same n_vehicles"
            )
        self.start(  # the grids are padded with their last value: copying all of them is exact
            i,
            other.X[j],
            other.U[j],
            other.P[j],
            (other.LX[j], other.LV[j], other.LA[j]),
            other.SC[j],
            int(other.MAX_STEPS[j]),
            int(other.TRUNC_STEPS[j]),
        )
        for name in ("AUX", "ACC", "K", "UCMD_PREV", "DPREV", "AP_OLD", "D_OLD", "MIN_GAP"):
            getattr(self, name)[i] = getattr(other, name)[j]
        self.CLIPPED[i] = other.CLIPPED[j]


_W_RK4 = 7  # offset of the RK4 scratch in the float64 scratch (scratch_size)
_W_POST = _W_RK4 + pm.RK4_SCRATCH  # offset of post_step's part


@numba.njit(cache=True, **NO_REFCOUNT)
def scratch_size(n_vehicles, n_ctrl, n_act):
    """Lengths of the step kernel's float64 and int64 scratch vectors.  The float64 one, in
    order: the leader's x / v / a (3), the observation globals (4), the RK4 scratch
    (``pm.RK4_SCRATCH``), :func:`post_step`'s (``post_step_scratch``), the squared commands
    (``n_ctrl``), the clipped action (``n_act``); the int64 one is :func:`post_step`'s.
    Compiled, so the kernels check and lay out the scratch by this one definition."""
    nf, ni = post_step_scratch(n_vehicles)
    return _W_POST + nf + n_ctrl + n_act, ni


@numba.njit(cache=True, **NO_REFCOUNT)
def _pairwise_sum(a, lo, n):
    """numpy's pairwise summation of a[lo:lo+n] (``np.add.reduce`` on a contiguous float64
    array), reproduced operation for operation so the effort entry is bitwise numpy's.

    Only numpy's two leaf cases (n < 8, n <= 128): a platoon has at most 32 vehicles.  Not
    recursive on purpose: numba's on-disk cache of a recursive function crashes when loaded.
    """
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < n - (n % 8):
            r0 += a[lo + i]
            r1 += a[lo + i + 1]
            r2 += a[lo + i + 2]
            r3 += a[lo + i + 3]
            r4 += a[lo + i + 4]
            r5 += a[lo + i + 5]
            r6 += a[lo + i + 6]
            r7 += a[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    raise ValueError("_pairwise_sum: more than 128 terms (numpy would split them)")


@numba.njit(cache=True, **NO_REFCOUNT)
def _observe_row(
    r, j, dt_ctrl, dt, n_clipped, X, U, AUX, ACC, P, LX, LV, LA, SC, K, UCMD_PREV, DPREV,
    AP_OLD, D_OLD, MIN_GAP, CLIPPED, prescribed, ctrl, w, lo, hi, W, WI, CC, OBS, INFO
):  # fmt: skip
    """Observation and info of row ``r`` after its state update into ``OBS[j]`` / ``INFO[j]``
    (``dt`` = 0 at a reset: no jerk or steer rate yet); returns (cost, collision, departure).
    ``W`` / ``WI`` / ``CC``: the step kernel's scratch (:func:`scratch_size`, the layout
    there; contents ignored)."""
    nc = ctrl.shape[0]
    n_wp = post_step_scratch(X.shape[1])[0]
    lead, glob = W[:3], W[3:7]
    wp = W[_W_POST : _W_POST + n_wp]
    sq = W[_W_POST + n_wp : _W_POST + n_wp + nc]
    k = K[r]
    sc = SC[r]
    lead[0], lead[1], lead[2] = LX[r, k], LV[r, k], LA[r, k]
    t = k * dt_ctrl
    glob[0] = sc[SC_TAU]
    glob[1] = sc[SC_H]
    glob[2] = sc[SC_STANDSTILL]
    frac = t / sc[SC_DURATION]
    glob[3] = 1.0 if 1.0 < frac else frac  # Python's min(frac, 1.0)
    ib = INFO[j]
    n_post = ib.shape[0] - 1 - _N_EXTRA
    cost, collision, departure, n_obs_clip = post_step(
        X[r],
        U[r],
        P[r : r + 1],
        ACC[r],
        AUX[r],
        wp,
        WI,
        CC,
        prescribed,
        LA[r, k],
        lead,
        sc[SC_TARGET_Y],
        sc[SC_CENTRE],
        sc[SC_LENGTH],
        sc[SC_WIDTH],
        sc[SC_GAP0],
        sc[SC_H],
        sc[SC_ROAD_HALF],
        ctrl,
        UCMD_PREV[r],
        DPREV[r],
        AP_OLD[r],
        D_OLD[r],
        dt,
        w,
        glob,
        lo,
        hi,
        sc[SC_AWIN_LO : SC_AWIN_HI + 1],
        OBS[j],
        ib[1 : 1 + n_post],
    )
    ib[0] = t
    min_gap = ib[1 + n_post - _N_AGG]  # AGG_NAMES[0]
    MIN_GAP[r] = min_gap if min_gap < MIN_GAP[r] else MIN_GAP[r]  # Python's min(running, now)
    e = 1 + n_post
    ib[e] = MIN_GAP[r]
    ib[e + 1] = sc[SC_AWIN_LO]
    ib[e + 2] = sc[SC_AWIN_HI]
    ib[e + 3] = cost
    nc = ctrl.shape[0]
    for c in range(nc):
        uc = U[r, ctrl[c], 0]
        sq[c] = uc * uc
    ib[e + 4] = math.sqrt(_pairwise_sum(sq, 0, nc) / nc)  # RMS command: np.sqrt(np.mean(u²))
    ib[e + 5] = n_clipped
    ib[e + 6] = CLIPPED[r]
    ib[e + 7] = n_obs_clip
    return cost, collision, departure


@numba.njit(cache=True, **NO_REFCOUNT)
def _check_scratch(X, ctrl, n_act, W, WI, CC):
    """Refuse scratch shorter than :func:`scratch_size` says (the kernels index it unchecked)."""
    nf, ni = scratch_size(X.shape[1], ctrl.shape[0], n_act)
    if W.shape[0] < nf or WI.shape[0] < ni or CC.shape[0] < 8 or X.shape[2] != pm.N_STATES:
        raise ValueError("Platoon-v0 step kernel: scratch too short for the platoon")


@numba.njit(cache=True, **NO_REFCOUNT)
def _observe_rows(
    rows, dt_ctrl, X, U, AUX, ACC, P, LX, LV, LA, SC, K, UCMD_PREV, DPREV, AP_OLD, D_OLD,
    MIN_GAP, CLIPPED, prescribed, ctrl, w, lo, hi, OBS, INFO, W, WI, CC
):  # fmt: skip
    """Observation and info of freshly started rows ``rows`` into ``OBS[j]`` / ``INFO[j]``;
    ``W`` / ``WI`` / ``CC``: :func:`_step_rows`' scratch (contents ignored)."""
    _check_scratch(X, ctrl, 0, W, WI, CC)
    for j in range(rows.shape[0]):
        _observe_row(
            rows[j], j, dt_ctrl, 0.0, 0, X, U, AUX, ACC, P, LX, LV, LA, SC, K, UCMD_PREV, DPREV,
            AP_OLD, D_OLD, MIN_GAP, CLIPPED, prescribed, ctrl, w, lo, hi, W, WI, CC, OBS, INFO
        )  # fmt: skip


@numba.njit(cache=True, **NO_REFCOUNT)
def _step_rows(
    rows, A, X, U, AUX, ACC, P, LX, LV, LA, SC, K, MAX_STEPS, TRUNC_STEPS, UCMD_PREV, DPREV,
    AP_OLD, D_OLD, MIN_GAP, CLIPPED, c, n_sub, prescribed, steer, ctrl, w, lo, hi, OBS, INFO,
    REW, TERM, TRUNC, W, WI, CC
):  # fmt: skip
    """One control step of rows ``rows`` (state rows) with actions ``A[j]`` into output rows
    ``j``; returns the first ``j`` whose state became non-finite, else -1.  ``W`` / ``WI`` /
    ``CC`` are scratch (:func:`scratch_size` float64 and int64 entries, (8, 2) corners;
    contents ignored).

    The per-row body is inline here, not a called per-row function: with ~40 array arguments
    such a call cost the single env ~6 % of its step (bench_env_ab.py).  Compiled without
    numba's reference counting (``_nrt=False``: it allocates nothing, its caller owns every
    array), as are the functions it calls: numba otherwise increfs and decrefs (atomically)
    every array view it makes (``X[r]``, ``X[i]`` per vehicle, ...) and every array argument
    of a callee that loops, and those atomics were ~2/3 of the kernel's compiled time (perf,
    issue 11 follow-up; same bits)."""
    dt, h, umin, umax, dmax, pen = c[0], c[1], c[2], c[3], c[4], c[5]
    cap = w[7]
    nv = X.shape[1]
    n_act = A.shape[1]
    _check_scratch(X, ctrl, n_act, W, WI, CC)
    rk = W[_W_RK4 : _W_RK4 + pm.RK4_SCRATCH]
    o = _W_POST + post_step_scratch(nv)[0] + ctrl.shape[0]  # after post_step's part and sq
    a = W[o : o + n_act]
    for j in range(rows.shape[0]):
        r = rows[j]
        n_clipped = 0
        for q in range(n_act):
            v = min(max(A[j, q], -1.0), 1.0)
            if v != A[j, q]:
                n_clipped += 1
            a[q] = v
        CLIPPED[r] += n_clipped
        pre_step(a, U[r], X[r], ctrl, steer, umin, umax, dmax, AP_OLD[r], D_OLD[r])
        # a prescribed leader is not integrated: its whole state is overwritten just below
        pm._rk4_rows_into(X[r], U[r], P[r : r + 1], h, n_sub, 1 if prescribed else 0, rk)
        K[r] += 1
        k = K[r]
        sc = SC[r]
        if prescribed:  # the leader follows the scenario's profile exactly
            X[r, 0, 0] = LX[r, k]
            X[r, 0, 1] = sc[SC_TARGET_Y]
            X[r, 0, 2] = 0.0
            X[r, 0, 3] = LV[r, k]
            X[r, 0, 4] = 0.0
            X[r, 0, 5] = 0.0
            X[r, 0, 6] = LA[r, k]
            U[r, 0, 0] = LA[r, k]
            U[r, 0, 1] = 0.0
        for i in range(nv):
            for q in range(X.shape[2]):
                if not np.isfinite(X[r, i, q]):
                    return j  # the caller raises, naming the sub-env
        for i in range(nv):
            UCMD_PREV[r, i] = U[r, i, 0]
            DPREV[r, i] = U[r, i, 1]
        cost, collision, departure = _observe_row(
            r, j, dt, dt, n_clipped, X, U, AUX, ACC, P, LX, LV, LA, SC, K, UCMD_PREV, DPREV,
            AP_OLD, D_OLD, MIN_GAP, CLIPPED, prescribed, ctrl, w, lo, hi, W, WI, CC, OBS, INFO
        )  # fmt: skip
        reward = -dt * cost
        terminated = collision or departure
        if terminated:
            remaining = max(MAX_STEPS[r] - k, 0)
            reward -= pen + cap * dt * remaining
        REW[j] = reward
        TERM[j] = terminated
        TRUNC[j] = (not terminated) and k >= TRUNC_STEPS[r]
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
    rows, A, X, U, AUX, ACC, P, LX, LV, LA, SC, K, MAX_STEPS, TRUNC_STEPS, UCMD_PREV, DPREV,
    AP_OLD, D_OLD, MIN_GAP, CLIPPED, c, n_sub, prescribed, steer, ctrl, w, lo, hi, OBS, INFO,
    REW, TERM, TRUNC, chunk, nf, ni
):  # fmt: skip
    """:func:`_step_rows` over chunks of ``chunk`` rows in parallel (``prange``; rows are
    independent), each chunk (thread) with its own scratch (``nf`` / ``ni`` entries,
    :func:`scratch_size`); returns the first bad output row, else -1."""
    m = rows.shape[0]
    n_chunks = (m + chunk - 1) // chunk
    bad = np.full(n_chunks, -1, dtype=np.int64)
    for q in numba.prange(n_chunks):
        a, b = q * chunk, min((q + 1) * chunk, m)
        j = _step_rows(
            rows[a:b], A[a:b], X, U, AUX, ACC, P, LX, LV, LA, SC, K, MAX_STEPS, TRUNC_STEPS,
            UCMD_PREV, DPREV, AP_OLD, D_OLD, MIN_GAP, CLIPPED, c, n_sub, prescribed, steer,
            ctrl, w, lo, hi, OBS[a:b], INFO[a:b], REW[a:b], TERM[a:b], TRUNC[a:b], np.empty(nf),
            np.empty(ni, dtype=np.int64), np.empty((8, 2))
        )  # fmt: skip
        if j >= 0:
            bad[q] = a + j
    for q in range(n_chunks):
        if bad[q] >= 0:
            return bad[q]
    return -1


def observe_rows(
    s: PlatoonRows, rows: np.ndarray, cfg: PlatoonStepConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(observations, info columns) of freshly started rows."""
    obs, info, _, _, _ = step_buffers(len(rows), len(cfg.obs_low), cfg.n_info)
    _observe_rows(
        rows, cfg.dt, s.X, s.U, s.AUX, s.ACC, s.P, s.LX, s.LV, s.LA, s.SC, s.K, s.UCMD_PREV,
        s.DPREV, s.AP_OLD, s.D_OLD, s.MIN_GAP, s.CLIPPED, cfg.prescribed, cfg.ctrl, cfg.weights,
        cfg.obs_low, cfg.obs_high, obs, info, *cfg.scratch
    )  # fmt: skip
    return obs, info


def step_rows(
    s: PlatoonRows,
    actions: np.ndarray,
    rows: np.ndarray,
    cfg: PlatoonStepConfig,
    env_id: str,
    out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One control step of ``rows`` with finite, unclipped normalized ``actions``
    (len(rows), n_act): (observations, info columns, rewards, terminated, truncated).

    ``out``: (info columns, rewards, terminated, truncated) arrays of ``len(rows)`` rows to
    write and return instead of fresh ones (the single env reuses its own: it hands out only
    copies of them); the observations are always a fresh array, as a caller may keep them."""
    obs, info, rew, term, trunc = step_buffers(len(rows), len(cfg.obs_low), cfg.n_info, out)
    par = len(rows) >= PARALLEL_MIN_ROWS
    w = cfg.scratch  # the parallel kernel allocates a set of these lengths per chunk
    tail = (PARALLEL_CHUNK, len(w[0]), len(w[1])) if par else w
    bad = (_step_rows_parallel if par else _step_rows)(
        rows, np.ascontiguousarray(actions, dtype=np.float64), s.X, s.U, s.AUX, s.ACC, s.P,
        s.LX, s.LV, s.LA, s.SC, s.K, s.MAX_STEPS, s.TRUNC_STEPS, s.UCMD_PREV, s.DPREV,
        s.AP_OLD, s.D_OLD, s.MIN_GAP, s.CLIPPED, cfg.scalars, cfg.n_sub, cfg.prescribed,
        cfg.steer, cfg.ctrl, cfg.weights, cfg.obs_low, cfg.obs_high, obs, info, rew, term,
        trunc, *tail
    )  # fmt: skip
    if bad >= 0:
        r = int(rows[bad])
        raise non_finite_error(env_id, r, len(s.K), s.K[r] * cfg.dt)
    return obs, info, rew, term, trunc

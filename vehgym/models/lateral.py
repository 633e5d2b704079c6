"""Nonlinear single-track car in path coordinates at constant speed (``LateralTracking-v0`` plant).

State ``x`` (6), names in :data:`STATE_NAMES`; the first five are the paper's states in the
paper's order and signs (spec §2.1, §2.3), so the linearization at straight running *is*
model (4) (tests/test_lateral_plant.py)::

    0 e_y       path offset relative to the vehicle, m (= −n, n: CoG offset left of the path)
    1 v_y       lateral velocity, body frame (y to the left), m/s
    2 e_psi     heading error ψ_des − ψ, rad (= −θ, θ: vehicle heading relative to the tangent)
    3 yaw_rate  ψ̇, rad/s
    4 delta     front road-wheel angle, rad (integrator of the input)
    5 s         arc length of the CoG's projection on the path, m

Input ``u`` (1): steering rate δ̇ (rad/s).  Disturbance: road curvature γ (1/m) at ``s``; the
stepping functions read it from the path's piecewise-linear-in-s curvature arrays (arcs,
clothoids, straights), :func:`f` takes it as ``d = [γ]``.

Equations (issue 9 "Plant"; spec §2.1–§2.2 generalised):

* Kinematics, exact curvilinear (not the small-angle (1c)–(1d)), written in n = −e_y, θ = −e_ψ::

      ṡ = (v_x cos θ − v_y sin θ) / (1 − γ n),  ṅ = v_x sin θ + v_y cos θ,  θ̇ = ψ̇ − γ ṡ

  whose linearization at n = θ = 0 gives the paper's ė_y = −v_y + v_x e_ψ, ė_ψ = v_x γ − ψ̇.
* Body dynamics at constant v_x (Eqs. (1a)–(1b) without the factor 2, spec READ FIRST #2)::

      m (v̇_y + v_x ψ̇) = F_yf cos δ + F_yr,     I_z ψ̈ = l_f F_yf cos δ − l_r F_yr

  The front force's longitudinal component −F_yf sin δ is taken by the speed controller that
  holds v_x (the paper's constant-speed assumption, spec §1).
* Tires: axle Magic Formula F_y = −μ F_z sin(C atan(B α − E(B α − atan B α))) with B C μ F_z =
  C_f (C_r) at the static axle load, so the initial slope is exactly the paper's linear tire (2);
  slip angles exact, α_f = atan((v_y + l_f ψ̇)/v_x) − δ, α_r = atan((v_y − l_r ψ̇)/v_x) (Eq. (3)
  is their small-angle form).  The force is capped at μ F_z (friction-limited); no load transfer
  (a single-track model has none laterally; longitudinal transfer is zero at constant v_x).

Integration: classical RK4 in a compiled (numba) kernel with ``max_substep`` (default 5 ms)
sub-steps, the input and the path held; a sub-step that would cross a curvature breakpoint is
split at the predicted crossing time, so each RK4 piece sees a smooth right-hand side (a
curvature step mid-step would otherwise cost one order of accuracy).
``tests/test_lateral_plant.py`` proves the choice against ``solve_ivp(Radau, rtol=1e-9)`` with
events at the breakpoints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ._jit import NO_REFCOUNT
from .jacobian import central_jacobians
from .lateral_params import PACKED_ORDER, LateralParams

__all__ = [
    "STATE_NAMES",
    "AUX_NAMES",
    "N_STATES",
    "deriv_batch",
    "step_batch",
    "LateralModel",
]

STATE_NAMES = ("e_y", "v_y", "e_psi", "yaw_rate", "delta", "s")
AUX_NAMES = (
    "alpha_f",  # front slip angle, rad
    "alpha_r",  # rear slip angle, rad
    "F_yf",  # front axle lateral force (wheel frame), N
    "F_yr",  # rear axle lateral force, N
    "a_y",  # lateral acceleration v̇_y + v_x ψ̇, m/s^2 (spec A9: the exact form)
    "s_dot",  # progress speed along the path, m/s
    "sat_f",  # |F_yf| / (μ F_zf): front friction utilisation
    "sat_r",  # |F_yr| / (μ F_zr)
    "yaw_acc",  # ψ̈, rad/s^2
)
N_STATES = len(STATE_NAMES)
N_AUX = len(AUX_NAMES)

_I = {name: i for i, name in enumerate(PACKED_ORDER)}
P_M, P_IZ, P_LF, P_LR = _I["m"], _I["I_z"], _I["l_f"], _I["l_r"]
P_MU, P_C, P_E, P_BF, P_BR = _I["mu"], _I["C_tire"], _I["E_tire"], _I["B_f"], _I["B_r"]
P_FZF, P_FZR = _I["Fz_f"], _I["Fz_r"]
N_PARAMS = len(PACKED_ORDER)


@numba.njit(cache=True, inline="always")
def _mf(alpha: float, B: float, C: float, E: float, D: float) -> float:
    """Lateral axle force for slip angle ``alpha`` (N, opposite to the slip: F = −MF(α)).

    At E = 0 (the default tire) the inner atan drops out: ``ba − 0·(ba − atan ba)`` is ``ba``
    exactly for every finite ``ba``, so skipping it changes no bit and saves 2 of the 11 libm
    calls of an RHS evaluation."""
    ba = B * alpha
    if E == 0.0:
        return -D * math.sin(C * math.atan(ba))
    return -D * math.sin(C * math.atan(ba - E * (ba - math.atan(ba))))


@numba.njit(cache=True, **NO_REFCOUNT)
def _deriv(x, u, gamma, vx, p, dx, aux):
    """ẋ for one car at curvature ``gamma`` (1/m), speed ``vx`` (m/s); fills dx (6) and aux."""
    n = -x[0]
    vy = x[1]
    th = -x[2]
    r = x[3]
    delta = x[4]
    m, iz, lf, lr = p[P_M], p[P_IZ], p[P_LF], p[P_LR]
    mu, C, E = p[P_MU], p[P_C], p[P_E]
    alpha_f = math.atan((vy + lf * r) / vx) - delta
    alpha_r = math.atan((vy - lr * r) / vx)
    dfz = mu * p[P_FZF]
    drz = mu * p[P_FZR]
    fyf = _mf(alpha_f, p[P_BF], C, E, dfz)
    fyr = _mf(alpha_r, p[P_BR], C, E, drz)
    cd = math.cos(delta)
    fyf_b = fyf * cd
    a_y = (fyf_b + fyr) / m
    vy_dot = a_y - vx * r
    r_dot = (lf * fyf_b - lr * fyr) / iz
    ct, st = math.cos(th), math.sin(th)
    # 1 − γ n = 0 at the curvature centre, where the projection on the path is undefined; the
    # env terminates long before (|e_y| ≤ a few × 0.2 m against 1/γ ≥ 100 m), the guard only keeps
    # the kernel finite for arbitrary inputs.
    den = 1.0 - gamma * n
    if den < 1e-3:
        den = 1e-3
    s_dot = (vx * ct - vy * st) / den
    n_dot = vx * st + vy * ct
    th_dot = r - gamma * s_dot
    dx[0] = -n_dot
    dx[1] = vy_dot
    dx[2] = -th_dot
    dx[3] = r_dot
    dx[4] = u
    dx[5] = s_dot
    aux[0] = alpha_f
    aux[1] = alpha_r
    aux[2] = fyf
    aux[3] = fyr
    aux[4] = a_y
    aux[5] = s_dot
    aux[6] = abs(fyf) / dfz
    aux[7] = abs(fyr) / drz
    aux[8] = r_dot


@numba.njit(cache=True, inline="always")
def _kappa(s, k, seg_s, seg_k, seg_dk):
    """Curvature of path segment ``k`` (locked) at arc length ``s``."""
    return seg_k[k] + seg_dk[k] * (s - seg_s[k])


@numba.njit(cache=True, **NO_REFCOUNT)
def _locate(s, seg_s):
    """Index of the segment containing ``s`` (clamped to the first/last segment)."""
    nseg = seg_s.shape[0]
    k = 0
    while k + 1 < nseg and s >= seg_s[k + 1]:
        k += 1
    return k


@numba.njit(cache=True, **NO_REFCOUNT)
def _rk4_piece(x, u, vx, p, h, k, seg_s, seg_k, seg_dk, k1, k2, k3, k4, xt, aux):
    """One RK4 step of ``h`` s with the curvature locked to segment ``k``."""
    nx = N_STATES  # a compile-time trip count: LLVM unrolls the stage loops (~8 % of a step)
    _deriv(x, u, _kappa(x[5], k, seg_s, seg_k, seg_dk), vx, p, k1, aux)
    for j in range(nx):
        xt[j] = x[j] + 0.5 * h * k1[j]
    _deriv(xt, u, _kappa(xt[5], k, seg_s, seg_k, seg_dk), vx, p, k2, aux)
    for j in range(nx):
        xt[j] = x[j] + 0.5 * h * k2[j]
    _deriv(xt, u, _kappa(xt[5], k, seg_s, seg_k, seg_dk), vx, p, k3, aux)
    for j in range(nx):
        xt[j] = x[j] + h * k3[j]
    _deriv(xt, u, _kappa(xt[5], k, seg_s, seg_k, seg_dk), vx, p, k4, aux)
    for j in range(nx):
        x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@numba.njit(cache=True)
def _step_one(x, u, vx, p, seg_s, seg_k, seg_dk, h, n):
    """Advance one state by ``n`` sub-steps of ``h`` s, splitting at curvature breakpoints."""
    nx = x.shape[0]
    _step_one_into(
        x, u, vx, p, seg_s, seg_k, seg_dk, h, n, np.empty(nx), np.empty(nx), np.empty(nx),
        np.empty(nx), np.empty(nx), np.empty(nx), np.empty(N_AUX)
    )  # fmt: skip


@numba.njit(cache=True, **NO_REFCOUNT)
def _step_one_into(x, u, vx, p, seg_s, seg_k, seg_dk, h, n, k1, k2, k3, k4, xt, x0, aux):
    """:func:`_step_one` with caller-owned scratch ``k1``..``k4``, ``xt``, ``x0`` (len(x)) and
    ``aux`` (N_AUX), so that a kernel over many rows allocates them once.

    Compiled without numba's reference counting (``NO_REFCOUNT``; it allocates nothing, and
    every array it gets lives in its caller): each array argument of a compiled function that
    loops is otherwise an atomic incref / decref pair per call; with those of its callees and of
    the observation they were ~40 % of a LateralTracking-v0 kernel row (perf, README).  The
    arithmetic is unchanged, so are its bits."""
    nx = x.shape[0]
    nseg = seg_s.shape[0]
    k = _locate(x[5], seg_s)
    for _ in range(n):
        remaining = h
        for _piece in range(64):  # at most 64 breakpoints inside one sub-step
            if remaining <= 0.0:
                break
            tau = remaining
            nxt = False
            # Cheap bound first (|ṡ| < 2 v_x on any admissible state): most sub-steps are far
            # from a breakpoint and skip the extra derivative evaluation.
            if k + 1 < nseg and seg_s[k + 1] - x[5] < 2.0 * vx * remaining:
                _deriv(x, u, _kappa(x[5], k, seg_s, seg_k, seg_dk), vx, p, k1, aux)
                sd = k1[5]
                if sd > 0.0:
                    t_cross = (seg_s[k + 1] - x[5]) / sd
                    if t_cross < remaining:
                        tau = t_cross if t_cross > 0.0 else 0.0
                        nxt = True
            if nxt and tau > 0.0:
                # The crossing time from ṡ at the start is off by O(s̈ τ²); one Newton correction
                # on s(τ) = s_break (re-stepping from the saved state) removes it, otherwise the
                # curvature jump acts for the wrong time and e_ψ carries a ~1e-9 rad error.
                for j in range(nx):
                    x0[j] = x[j]
                _rk4_piece(x, u, vx, p, tau, k, seg_s, seg_k, seg_dk, k1, k2, k3, k4, xt, aux)
                _deriv(x, u, _kappa(x[5], k, seg_s, seg_k, seg_dk), vx, p, k1, aux)
                if k1[5] > 0.0:
                    tau2 = tau - (x[5] - seg_s[k + 1]) / k1[5]
                    if 0.0 < tau2 <= remaining:
                        for j in range(nx):
                            x[j] = x0[j]
                        tau = tau2
                        _rk4_piece(
                            x, u, vx, p, tau, k, seg_s, seg_k, seg_dk, k1, k2, k3, k4, xt, aux
                        )
            elif tau > 0.0:
                _rk4_piece(x, u, vx, p, tau, k, seg_s, seg_k, seg_dk, k1, k2, k3, k4, xt, aux)
            remaining -= tau
            if nxt:
                k += 1


@numba.njit(cache=True)
def _step_batch(X, U, VX, P, seg_s, seg_k, seg_dk, h, n):
    for i in range(X.shape[0]):
        _step_one(
            X[i],
            U[i, 0],
            VX[i if VX.shape[0] > 1 else 0],
            P[i if P.shape[0] > 1 else 0],
            seg_s,
            seg_k,
            seg_dk,
            h,
            n,
        )


@numba.njit(cache=True)
def _deriv_batch(X, U, G, VX, P, DX, AUX):
    for i in range(X.shape[0]):
        _deriv(
            X[i],
            U[i, 0],
            G[i, 0],
            VX[i if VX.shape[0] > 1 else 0],
            P[i if P.shape[0] > 1 else 0],
            DX[i],
            AUX[i],
        )


def _as_batch(a: np.ndarray | float, width: int, name: str) -> np.ndarray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim == 1:
        arr = arr[None, :] if width > 1 or arr.size == 1 else arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name} must have shape (n, {width}) or ({width},), got {arr.shape}")
    return arr


def _params_batch(p: np.ndarray | LateralParams) -> np.ndarray:
    if isinstance(p, LateralParams):
        return p.to_array()[None, :]
    return _as_batch(p, N_PARAMS, "params")


def _speed_batch(vx: float | np.ndarray) -> np.ndarray:
    v = np.ascontiguousarray(np.atleast_1d(np.asarray(vx, dtype=np.float64)))
    if v.ndim != 1 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"v_x must be positive finite speed(s) in m/s, got {vx!r}")
    return v


def deriv_batch(X, U, G, v_x, P) -> tuple[np.ndarray, np.ndarray]:
    """ẋ and auxiliary outputs for a batch: X (n,6), U (n,1), curvature G (n,1), v_x, P."""
    X = _as_batch(X, N_STATES, "x")
    U = _as_batch(U, 1, "u")
    G = _as_batch(G, 1, "gamma")
    DX = np.empty_like(X)
    AUX = np.empty((X.shape[0], N_AUX))
    _deriv_batch(X, U, G, _speed_batch(v_x), _params_batch(P), DX, AUX)
    return DX, AUX


def step_batch(
    X,
    U,
    v_x,
    P,
    path_arrays: tuple[np.ndarray, np.ndarray, np.ndarray],
    dt: float,
    max_substep: float = 5e-3,
) -> np.ndarray:
    """Integrate a batch over ``dt`` s on the path ``(seg_s, seg_k, seg_dk)`` with u held.

    ``seg_s`` are segment start arc lengths (m, increasing, the last segment extends to +∞),
    ``seg_k`` the curvature at each start (1/m), ``seg_dk`` its rate dγ/ds (1/m²).  Returns the
    new states; ``X`` is not modified.
    """
    X = _as_batch(X, N_STATES, "x").copy()
    n = max(1, int(math.ceil(dt / max_substep - 1e-9)))
    seg_s, seg_k, seg_dk = path_arrays
    _step_batch(
        X,
        _as_batch(U, 1, "u"),
        _speed_batch(v_x),
        _params_batch(P),
        seg_s,
        seg_k,
        seg_dk,
        dt / n,
        n,
    )
    return X


@dataclass
class LateralModel:
    """The env's model object (DESIGN: named states, nominal and true parameters, f, linearize).

    ``nominal`` is what controllers may read; ``true`` is what the plant integrates.  ``v_x`` is
    the constant speed (m/s).
    """

    v_x: float
    nominal: LateralParams = field(default_factory=LateralParams)
    true: LateralParams | None = None
    max_substep: float = 5e-3

    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = ("delta_rate",)
    disturbance_names: tuple[str, ...] = ("gamma",)

    def __post_init__(self) -> None:
        if self.true is None:
            self.true = self.nominal
        if not 0 < self.max_substep <= 0.05:
            raise ValueError(f"max_substep must be in (0, 0.05] s, got {self.max_substep}")
        self._vx = _speed_batch(self.v_x)
        self._p_true = self.true.to_array()[None, :]

    def set_true(self, params: LateralParams) -> None:
        """Replace the plant's true parameters (e.g. per-episode randomization)."""
        self.true = params
        self._p_true = params.to_array()[None, :]

    def f(self, x, u, d, p: LateralParams | None = None) -> np.ndarray:
        """Continuous dynamics ẋ at curvature ``d = [γ]``; parameters ``p`` (default: true)."""
        P = self._p_true if p is None else p.to_array()[None, :]
        dx, _ = deriv_batch(x, u, d, self._vx, P)
        return dx.reshape(np.shape(x))

    def step(self, x, u, path_arrays, dt: float) -> np.ndarray:
        """One zero-order-hold interval of the true plant on ``path_arrays``."""
        return step_batch(x, u, self._vx, self._p_true, path_arrays, dt, self.max_substep).reshape(
            np.shape(x)
        )

    def aux(self, x, u, gamma: float) -> dict[str, float]:
        """Named auxiliary outputs of the true plant at one state."""
        a = deriv_batch(x, u, gamma, self._vx, self._p_true)[1][0]
        return dict(zip(AUX_NAMES, a.tolist(), strict=True))

    def linearize(self, x, u, d, p: LateralParams | None = None, eps: float = 1e-6):
        """Central-difference Jacobians (A, B, E) of f at (x, u, d) with parameters ``p``
        (default: nominal, since controllers linearize)."""
        P = (self.nominal if p is None else p).to_array()[None, :]
        vx = self._vx
        return central_jacobians(
            lambda xx, uu, dd: deriv_batch(xx, uu, dd, vx, P)[0][0], x, u, d, eps
        )

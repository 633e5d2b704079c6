"""N-vehicle platoon plant: planar single-track bodies with saturating tires behind a lagged
powertrain (specs/platoon-formation.md §2.2–2.4, specs/platoon-string.md §2.3.1), compiled with
numba, vehicles batched on axis 0.

State ``x`` (7) per vehicle, index names in :data:`STATE_NAMES`::

    0 X         inertial position along the road, m
    1 Y         inertial lateral position, m (ISO: Y to the left, formation spec §8.15)
    2 psi       heading, rad (counter-clockwise positive)
    3 v_x       body longitudinal velocity, m/s (>= 0: the vehicles do not reverse)
    4 v_y       body lateral velocity, m/s
    5 yaw_rate  γ, rad/s
    6 a_p       powertrain acceleration state (the textbook's a0), m/s^2

Input ``u`` (2) per vehicle: commanded acceleration u (m/s², clipped to [u_min, u_max], the
actuator limits) and front steer δ (rad, clipped to ±delta_max).

Equations (one vehicle; parameters :class:`~vehgym.models.platoon_params.PlatoonVehicleParams`):

* **Powertrain** (textbook Example 19.2, the Fig. 19.8b chain): ȧ_p = clip((u − a_p)/τ,
  ±JLim).  The low-level controller turns a_p into a traction/brake force command
  F_X,cmd = M a_p + c F_R(v_x) with c = ``drag_compensation``: c = 1 is the textbook's feedback
  linearisation (the resistance is cancelled, so the commanded acceleration reaches v_x through
  the pure lag), c = 0 is a raw powertrain.
* **Resistance** F_R = M g k_r + ½ k_d S_d ρ v_x² for v_x > 0 (formation spec §2.2; 0 at rest).
* **Loads**: quasi-static longitudinal transfer F_zf = M (g l_r − a_p h_g)/L,
  F_zr = M (g l_f + a_p h_g)/L (a_p as the acceleration, which avoids an algebraic loop).
* **Longitudinal tire forces**: F_X,cmd split between the axles in proportion to their loads
  (an ideal 4WD/brake balance), each clipped to ±μ F_z (friction).
* **Lateral tire forces** per axle, slip angles with the **rear-tire sign fix** (formation spec
  §2.3, §8.2): α_f = δ − atan((v_y + l_f γ)/v_x), α_r = atan((l_r γ − v_y)/v_x); Dugoff's
  saturating form at zero slip ratio (spec §2.4) with the friction left by the longitudinal
  force: t = 2C tan α, F_max = sqrt((μF_z)² − F_x²), λ = F_max/(2|t|),
  F_y = t·λ(2 − λ) if λ < 1 else t.  Small slip: F_y = 2C α (the MPC's linear tires, Eq. 14).
* **Body** (formation Eq. 13 for a single track, front forces rotated by δ):
  v̇_x = γ v_y + (F_xf cos δ − F_yf sin δ + F_xr − F_R)/M,
  v̇_y = −γ v_x + (F_xf sin δ + F_yf cos δ + F_yr)/M,
  γ̇ = (l_f (F_xf sin δ + F_yf cos δ) − l_r F_yr)/I_z,
  Ẋ = v_x cos ψ − v_y sin ψ, Ẏ = v_x sin ψ + v_y cos ψ, ψ̇ = γ (spec §2.4 global pose).
* **Standstill**: v̇_x is held at 0 while v_x <= 0 and the forces push backwards, and v_x is
  clamped at 0 after every sub-step (the vehicles brake to a stop, they never reverse).

**Reduction to the textbook's linear model** (string spec §2.3.1): on a straight run
(ψ = v_y = γ = δ = 0) the lateral forces vanish, and with ``drag_compensation = 1`` and no axle
at its friction limit the equations reduce exactly to ȧ = (u − a)/τ, v̇ = a, ẋ = v — the
model under which Table 19.2's gains and the string-stability results hold.
``tests/test_platoon_model.py`` proves it against the closed-form linear solution.

Integration: fixed-step classical RK4 in one compiled kernel over all vehicles, sub-steps of at
most ``max_substep`` (10 ms default; the fastest mode is the lateral one near standstill,
≈ 2(C_f + C_r)/(M v_min) ≈ 140 1/s, so h λ ≈ 1.4, inside RK4's stability region of 2.78;
the 10 ms run stays within 5e-7 of Radau on a lane change with braking).  ``tests/test_platoon_model.py``
proves the choice against ``scipy.integrate.solve_ivp(method="Radau", rtol=1e-9)``.

Collisions: footprints are oriented rectangles (``length`` × ``width`` centred on the CoG,
heading ψ); :func:`footprint_overlaps` tests every pair with the separating-axis theorem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ._jit import NO_REFCOUNT
from .jacobian import central_jacobians
from .platoon_params import PACKED_ORDER, PlatoonVehicleParams

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "AUX_NAMES",
    "N_STATES",
    "N_INPUTS",
    "N_AUX",
    "deriv_batch",
    "rk4_batch",
    "footprint_overlaps",
    "footprint_corners",
    "initial_state",
    "PlatoonModel",
]

STATE_NAMES = ("X", "Y", "psi", "v_x", "v_y", "yaw_rate", "a_p")
INPUT_NAMES = ("u_accel", "delta")
AUX_NAMES = (
    "F_xf",  # front axle longitudinal tire force, N (tire frame)
    "F_xr",
    "F_yf",  # front axle lateral tire force, N (tire frame)
    "F_yr",
    "alpha_f",  # slip angles, rad
    "alpha_r",
    "F_zf",  # axle normal loads, N
    "F_zr",
    "F_R",  # resistance, N
    "a_x",  # v̇_x, m/s^2 (what an accelerometer on the longitudinal axis reads, minus γ v_y)
    "a_y",  # v̇_y + v_x γ, m/s^2
    "jerk",  # ȧ_p, m/s^3
)
N_STATES = len(STATE_NAMES)
N_INPUTS = len(INPUT_NAMES)
N_AUX = len(AUX_NAMES)

_I = {name: i for i, name in enumerate(PACKED_ORDER)}
P_M, P_IZ, P_LF, P_LR, P_HG = _I["M"], _I["I_z"], _I["l_f"], _I["l_r"], _I["h_g"]
P_CF, P_CR, P_MU = _I["C_f"], _I["C_r"], _I["mu"]
P_KR, P_KD, P_SD, P_RHO, P_G = _I["k_r"], _I["k_d"], _I["S_d"], _I["rho"], _I["g"]
P_TAU, P_UMIN, P_UMAX, P_JMAX = _I["tau"], _I["u_min"], _I["u_max"], _I["jerk_max"]
P_COMP, P_DMAX, P_VMIN = _I["drag_compensation"], _I["delta_max"], _I["v_min"]


@numba.njit(cache=True)
def _dugoff_lateral(c_axle, alpha, f_max):
    """Saturating lateral axle force, N: Dugoff at zero slip ratio with friction budget f_max."""
    t = c_axle * math.tan(alpha)
    at = abs(t)
    if at < 1e-12:
        return t
    lam = f_max / (2.0 * at)
    if lam < 1.0:
        return t * lam * (2.0 - lam)
    return t


@numba.njit(cache=True, inline="always")
def _steer(u, p):
    """(δ, cos δ, sin δ) of the held input: the road-wheel angle clipped to ±δ_max."""
    dmax = p[P_DMAX]
    delta = min(max(u[1], -dmax), dmax)
    return delta, math.cos(delta), math.sin(delta)


@numba.njit(cache=True, **NO_REFCOUNT)
def _deriv(x, u, p, dx, aux):
    """ẋ = f(x, u; p) for one vehicle; fills ``dx`` (7) and ``aux`` (N_AUX)."""
    delta, cd, sd = _steer(u, p)
    _deriv_steer(x, u, p, dx, aux, delta, cd, sd)


@numba.njit(cache=True, inline="always")
def _deriv_steer(x, u, p, dx, aux, delta, cd, sd):
    """:func:`_deriv` with the steer's (δ, cos δ, sin δ) from :func:`_steer`: the input is held
    over a control step, so the integrator computes them once per vehicle and step instead of
    once per RK4 stage (the same values, bit for bit)."""
    psi, vx, vy, r, ap = x[2], x[3], x[4], x[5], x[6]
    M, Iz, lf, lr, hg = p[P_M], p[P_IZ], p[P_LF], p[P_LR], p[P_HG]
    mu, g = p[P_MU], p[P_G]
    L = lf + lr
    ucmd = min(max(u[0], p[P_UMIN]), p[P_UMAX])

    jerk = (ucmd - ap) / p[P_TAU]
    jm = p[P_JMAX]
    jerk = min(max(jerk, -jm), jm)

    FR = M * g * p[P_KR] + 0.5 * p[P_KD] * p[P_SD] * p[P_RHO] * vx * vx if vx > 0.0 else 0.0
    fx_cmd = M * ap + p[P_COMP] * FR
    fzf = M * (g * lr - ap * hg) / L
    fzr = M * (g * lf + ap * hg) / L
    fzf = fzf if fzf > 0.0 else 0.0
    fzr = fzr if fzr > 0.0 else 0.0
    fz = fzf + fzr
    fxf = fx_cmd * fzf / fz if fz > 0.0 else 0.0
    fxr = fx_cmd * fzr / fz if fz > 0.0 else 0.0
    lim_f, lim_r = mu * fzf, mu * fzr
    fxf = min(max(fxf, -lim_f), lim_f)
    fxr = min(max(fxr, -lim_r), lim_r)

    vxg = vx if vx > p[P_VMIN] else p[P_VMIN]
    alpha_f = delta - math.atan((vy + lf * r) / vxg)
    alpha_r = math.atan((lr * r - vy) / vxg)  # rear-tire sign fix (formation spec §2.3)
    fmax_f = math.sqrt(max(lim_f * lim_f - fxf * fxf, 0.0))
    fmax_r = math.sqrt(max(lim_r * lim_r - fxr * fxr, 0.0))
    fyf = _dugoff_lateral(2.0 * p[P_CF], alpha_f, fmax_f)
    fyr = _dugoff_lateral(2.0 * p[P_CR], alpha_r, fmax_r)

    fbx_f = fxf * cd - fyf * sd
    fby_f = fxf * sd + fyf * cd
    vx_dot = r * vy + (fbx_f + fxr - FR) / M
    if vx <= 0.0 and vx_dot < 0.0:
        vx_dot = 0.0  # at rest: brakes hold, the vehicle does not reverse
    vy_dot = -r * vx + (fby_f + fyr) / M
    r_dot = (lf * fby_f - lr * fyr) / Iz

    cps, sps = math.cos(psi), math.sin(psi)
    dx[0] = vx * cps - vy * sps
    dx[1] = vx * sps + vy * cps
    dx[2] = r
    dx[3] = vx_dot
    dx[4] = vy_dot
    dx[5] = r_dot
    dx[6] = jerk

    aux[0] = fxf
    aux[1] = fxr
    aux[2] = fyf
    aux[3] = fyr
    aux[4] = alpha_f
    aux[5] = alpha_r
    aux[6] = fzf
    aux[7] = fzr
    aux[8] = FR
    aux[9] = vx_dot
    aux[10] = vy_dot + vx * r
    aux[11] = jerk


@numba.njit(cache=True)
def _rk4_batch(X, U, P, h, n):
    """Advance every vehicle (rows of X) by ``n`` RK4 steps of ``h`` s, inputs held (ZOH)."""
    _rk4_rows(X, U, P, h, n, 0)


#: Length of :func:`_rk4_rows_into`'s scratch vector: four RK4 stages, the stage state (N_STATES
#: each) and the auxiliary outputs.
RK4_SCRATCH = 5 * N_STATES + N_AUX


@numba.njit(cache=True)
def _rk4_rows(X, U, P, h, n, first):
    """:func:`_rk4_batch` of the vehicles ``first``, ``first + 1``, ... (the vehicles are
    independent here; the env skips a prescribed leader, whose state it overwrites)."""
    _rk4_rows_into(X, U, P, h, n, first, np.empty(RK4_SCRATCH))


@numba.njit(cache=True, **NO_REFCOUNT)
def _rk4_rows_into(X, U, P, h, n, first, W):
    """:func:`_rk4_rows` with caller-owned scratch ``W`` (:data:`RK4_SCRATCH` float64 entries,
    contents ignored: each is written before it is read), so that a kernel over many rows
    allocates nothing per row.

    Compiled without numba's reference counting (``_nrt=False``: it allocates nothing, its
    caller owns every array): the vehicle views ``X[i]``, ``U[i]``, ``P[i]`` are otherwise an
    atomic incref / decref each per vehicle, which with the step kernel's other views were
    ~2/3 of its compiled time (perf, Platoon-v0 at N = 64).  The arithmetic is unchanged."""
    nx = N_STATES  # a compile-time trip count (X has N_STATES columns): LLVM unrolls the loops
    k1, k2, k3 = W[:nx], W[nx : 2 * nx], W[2 * nx : 3 * nx]
    k4, xt, aux = W[3 * nx : 4 * nx], W[4 * nx : 5 * nx], W[5 * nx : 5 * nx + N_AUX]
    multi = P.shape[0] > 1
    for i in range(first, X.shape[0]):
        x = X[i]
        p = P[i] if multi else P[0]
        u = U[i]
        delta, cd, sd = _steer(u, p)
        for _ in range(n):
            _deriv_steer(x, u, p, k1, aux, delta, cd, sd)
            for j in range(nx):
                xt[j] = x[j] + 0.5 * h * k1[j]
            _deriv_steer(xt, u, p, k2, aux, delta, cd, sd)
            for j in range(nx):
                xt[j] = x[j] + 0.5 * h * k2[j]
            _deriv_steer(xt, u, p, k3, aux, delta, cd, sd)
            for j in range(nx):
                xt[j] = x[j] + h * k3[j]
            _deriv_steer(xt, u, p, k4, aux, delta, cd, sd)
            for j in range(nx):
                x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            if x[3] < 0.0:
                x[3] = 0.0


@numba.njit(cache=True)
def _deriv_batch(X, U, P, DX, AUX):
    multi = P.shape[0] > 1
    for i in range(X.shape[0]):
        _deriv(X[i], U[i], P[i] if multi else P[0], DX[i], AUX[i])


@numba.njit(cache=True, **NO_REFCOUNT)
def _corners(x, y, psi, half_l, half_w, out):
    c, s = math.cos(psi), math.sin(psi)
    k = 0
    for sl in (1.0, -1.0):
        for sw in (1.0, -1.0):
            lx, ly = sl * half_l, (sw if sl > 0 else -sw) * half_w
            out[k, 0] = x + c * lx - s * ly
            out[k, 1] = y + s * lx + c * ly
            k += 1


@numba.njit(cache=True, **NO_REFCOUNT)
def _separated(ca, cb, psi):
    """True if the projections of corner sets ca, cb onto the axes of heading psi are disjoint."""
    for axis in range(2):
        ax = math.cos(psi) if axis == 0 else -math.sin(psi)
        ay = math.sin(psi) if axis == 0 else math.cos(psi)
        amin, amax, bmin, bmax = 1e300, -1e300, 1e300, -1e300
        for k in range(4):
            pa = ca[k, 0] * ax + ca[k, 1] * ay
            pb = cb[k, 0] * ax + cb[k, 1] * ay
            amin, amax = min(amin, pa), max(amax, pa)
            bmin, bmax = min(bmin, pb), max(bmax, pb)
        if amax < bmin or bmax < amin:
            return True
    return False


@numba.njit(cache=True)
def _overlaps(X, lengths, widths, flags):
    """Per-vehicle collision flags (any pair of overlapping footprints); returns #pairs."""
    n = X.shape[0]
    ca = np.empty((4, 2))
    cb = np.empty((4, 2))
    pairs = 0
    for i in range(n):
        flags[i] = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            dxc = X[i, 0] - X[j, 0]
            dyc = X[i, 1] - X[j, 1]
            reach = 0.5 * (math.hypot(lengths[i], widths[i]) + math.hypot(lengths[j], widths[j]))
            if dxc * dxc + dyc * dyc > reach * reach:
                continue  # bounding circles apart
            _corners(X[i, 0], X[i, 1], X[i, 2], 0.5 * lengths[i], 0.5 * widths[i], ca)
            _corners(X[j, 0], X[j, 1], X[j, 2], 0.5 * lengths[j], 0.5 * widths[j], cb)
            if _separated(ca, cb, X[i, 2]) or _separated(ca, cb, X[j, 2]):
                continue
            flags[i] = 1.0
            flags[j] = 1.0
            pairs += 1
    return pairs


# --------------------------------------------------------------------------- python wrappers
def _as_batch(a, width: int, name: str) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (n, {width}) or ({width},), got {a.shape}")
    return a


def _params_batch(p) -> np.ndarray:
    if isinstance(p, PlatoonVehicleParams):
        p = p.to_array()
    elif isinstance(p, (list, tuple)) and p and isinstance(p[0], PlatoonVehicleParams):
        p = np.stack([q.to_array() for q in p])
    return _as_batch(p, len(PACKED_ORDER), "params")


def deriv_batch(X, U, P) -> tuple[np.ndarray, np.ndarray]:
    """ẋ (n, 7) and auxiliary outputs (n, N_AUX) for X (n, 7), U (n, 2), P (n or 1, N_PARAMS)."""
    X = _as_batch(X, N_STATES, "x")
    U = _as_batch(U, N_INPUTS, "u")
    P = _params_batch(P)
    DX = np.empty_like(X)
    AUX = np.empty((X.shape[0], N_AUX))
    _deriv_batch(X, U, P, DX, AUX)
    return DX, AUX


def rk4_batch(X, U, P, dt: float, max_substep: float = 1e-2) -> np.ndarray:
    """Integrate every vehicle over ``dt`` s with inputs held; returns new states (X unchanged)."""
    X = _as_batch(X, N_STATES, "x").copy()
    n = max(1, int(math.ceil(dt / max_substep - 1e-9)))
    _rk4_batch(X, _as_batch(U, N_INPUTS, "u"), _params_batch(P), dt / n, n)
    return X


def footprint_overlaps(X, length, width) -> tuple[np.ndarray, int]:
    """(per-vehicle collision flags as 0./1., number of overlapping pairs) for states X (n, ≥3).

    ``length``/``width`` are scalars or per-vehicle arrays, m.  Exact for oriented rectangles
    (separating-axis theorem); touching edges do not count.
    """
    X = np.ascontiguousarray(X, dtype=np.float64)
    n = X.shape[0]
    lengths = np.broadcast_to(np.asarray(length, float), (n,)).copy()
    widths = np.broadcast_to(np.asarray(width, float), (n,)).copy()
    flags = np.zeros(n)
    pairs = _overlaps(X, lengths, widths, flags)
    return flags, int(pairs)


def footprint_corners(x: float, y: float, psi: float, length: float, width: float) -> np.ndarray:
    """The 4 corners (front-left, front-right, rear-right, rear-left) of a footprint, (4, 2) m."""
    out = np.empty((4, 2))
    _corners(float(x), float(y), float(psi), 0.5 * length, 0.5 * width, out)
    return out


def initial_state(X: float, Y: float, v_x: float, psi: float = 0.0, a: float = 0.0) -> np.ndarray:
    """Straight running: position (X, Y), heading ψ, speed v_x, powertrain state a (steady)."""
    x = np.zeros(N_STATES)
    x[0], x[1], x[2], x[3], x[6] = X, Y, psi, v_x, a
    return x


@dataclass
class PlatoonModel:
    """The env's model object (DESIGN: named states/inputs, nominal and true parameters).

    ``nominal`` is what controllers may read; ``true`` is what the plant integrates (one
    parameter set shared by every vehicle: the platoon is homogeneous, as both sources).
    """

    nominal: PlatoonVehicleParams = field(default_factory=PlatoonVehicleParams)
    true: PlatoonVehicleParams | None = None
    max_substep: float = 1e-2

    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES

    def __post_init__(self) -> None:
        if self.true is None:
            self.true = self.nominal
        if not 0 < self.max_substep <= 0.01:
            raise ValueError(f"max_substep must be in (0, 0.01] s, got {self.max_substep}")
        self._p_true = self.true.to_array()[None, :]

    def set_true(self, params: PlatoonVehicleParams) -> None:
        """Replace the plant's true parameters (e.g. the road μ of a random scenario)."""
        self.true = params
        self._p_true = params.to_array()[None, :]

    def f(self, x, u, p: PlatoonVehicleParams | None = None) -> np.ndarray:
        """Continuous dynamics ẋ (same shape as x), parameters ``p`` (default: true)."""
        P = self._p_true if p is None else _params_batch(p)
        dx, _ = deriv_batch(x, u, P)
        return dx.reshape(np.shape(x))

    def step(self, x, u, dt: float) -> np.ndarray:
        """One zero-order-hold interval of the true plant (any number of vehicles)."""
        return rk4_batch(x, u, self._p_true, dt, self.max_substep).reshape(np.shape(x))

    def aux(self, x, u) -> dict[str, float]:
        """Named auxiliary outputs of the true plant for one vehicle."""
        a = deriv_batch(x, u, self._p_true)[1][0]
        return dict(zip(AUX_NAMES, a.tolist(), strict=True))

    def linearize(self, x, u, p: PlatoonVehicleParams | None = None, eps: float = 1e-6):
        """Central-difference Jacobians (A, B) of one vehicle's f at (x, u), parameters ``p``
        (default: nominal, since controllers linearize)."""
        P = _params_batch(self.nominal if p is None else p)
        A, B, _ = central_jacobians(
            lambda xx, uu, dd: deriv_batch(xx, uu, P)[0][0], x, u, np.zeros(0), eps
        )
        return A, B

"""Nonlinear yaw-roll double-track truck model (specs/truck-rollover.md §2), compiled with numba.

State ``x`` (12), index names in :data:`STATE_NAMES`::

    0 v_x   longitudinal velocity, body frame, m/s
    1 v_y   lateral velocity, body frame (y to the left), m/s
    2 X     inertial position, m
    3 Y     inertial lateral position, m
    4 psi   yaw angle, rad
    5 r     yaw rate psi_dot, rad/s
    6 phi   sprung-mass roll angle, rad (> 0: body rolls toward -y, i.e. in a left turn)
    7 p     roll rate phi_dot, rad/s
    8-11    wheel spin speeds omega_fl, omega_fr, omega_rl, omega_rr, rad/s

Input ``u`` (3): rear steer δ_r (rad), rear-left and rear-right brake torque T_b (N m, >= 0).
Disturbance ``d`` (4): front steer δ_f (rad), wind side force F_w (N), wind yaw moment M_w
(N m), driver speed set-point v_set (m/s; the driver holds speed, spec §6; <= 0 disables).

Equations (spec §2.2, mass-matrix form, with the §8 fixes):

* rows 2–4 (v̇_y, ψ̈, φ̈) form a symmetric 3×3 system for the consistent roll sign s = −1 (A1);
  row 1 then gives v̇_x.  Unequal unsprung masses enter through their first moment
  m_uf l_f − m_ur l_r in place of m_u (l_f − l_r) (spec §5.3, A21).
* Tire forces per wheel from the Magic Formula with friction-ellipse combination (§2.5, A8);
  one slip angle per axle (Eq. 10); slip ratio per wheel from Eqs. 11–12 in the unified form
  (r_w ω − v_x) / max(v_x, r_w ω) with the vehicle v_x (A22), denominators floored at v_min.
  Forces are not projected through the steer angles (faithful to Eqs. 1–3, A19).
* Normal loads: static axle split plus lateral transfer F_zR − F_zL = LTR·m g split in
  proportion to static load and clipped at 0 (§2.5 fallback), so both wheels of a side lift at
  |LTR| = 1.  The LTR driving the loads is Eq. 14 with its lateral-force term
  h_u m_u (a_y − h φ̈) written as h_u (m_u/m)(ΣF_y + F_w) (exact for the linear model, §3.2);
  since ΣF_y depends on the loads, the algebraic load–force loop is closed by one fixed-point
  pass (ΣF_y at the static load split, exact for E = 0 until a wheel lifts or brakes, then the
  full Eq. 14).
* Wheel spin Eq. 5: J_w ω̇ = −r_w F_x − T_b tanh(ω/ε) − b_w ω + T_drive.  The tanh makes the
  Coulomb brake well posed at lock-up; T_drive is the driver's speed-holding torque on the rear
  wheels (spec §6/§9.1; the paper assumes constant speed).
* Inertial kinematics Ẋ = v_x cos ψ − v_y sin ψ, Ẏ = v_x sin ψ + v_y cos ψ: the exact form of
  which the paper's Eqs. 6–7 are the small-β version (spec §2.3).

Integration (:data:`INTEGRATORS`, compiled kernels): the wheel-spin modes have time constants
near 0.5–1.3 ms (|λ| up to ~2300 1/s on a heavily loaded wheel; the body's Jacobian stays below
~10 1/s), and the Jacobian's stiff part is exactly its wheel diagonal ∂ω̇_i/∂ω_i, which
:func:`_deriv_core` returns analytically.

* ``"etdrk4"`` (the env's default): Krogstad's exponential Runge–Kutta method ETDRK4-B with
  that diagonal as the linear part (:func:`_etd4_step`; the body rows reduce to classical RK4),
  4 ms base sub-step, shortened (down to 0.25 ms) where a wheel's Jacobian changes across a sub-step
  by more than ``ETD_TAU / h`` (a brake step, lock-up, release from lock: the one thing the
  frozen linear part gets wrong).  Measured against Radau (``benchmarks/
  bench_truck_integrators.py``, 2026-12-15): max state error relative to each state's range
  9.0e-6 paper case, 3.0e-8 benign, 4.8e-5 benign with switching brakes, 3.7e-4 worst of 20
  random-action episodes; ~6 sub-steps (~24 RHS evaluations) per 20 ms step.  Tried and
  dropped (same benchmark): Cox–Matthews ETDRK4 (error 1e-4 on the paper case at 2 ms), the
  Hochbruck–Ostermann 5-stage scheme (no better than Krogstad here), fixed 2 ms Krogstad (8e-4,
  40 evaluations), fixed 4 ms (1.1e-2: a wheel spinning back up after a lock-release stiffens
  within the step), a geometric mesh graded at each step's start (1.5e-3).
* ``"rk4"``: classical RK4 at 1 ms sub-steps (80 RHS evaluations per 20 ms step; RK4 is
  unstable on the wheel modes above ~1 ms): 2.3e-7 on the paper case, 6.1e-4 worst random
  episode.

``tests/test_truck_integration.py`` proves both against
``scipy.integrate.solve_ivp(method="Radau", rtol=1e-9)``.  The RHS evaluates one lateral Magic
Formula per axle (B is load-independent, spec §2.5) and skips the brake tanh on unbraked wheels:
bit-identical to the per-wheel form, half the transcendental calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from ._jit import NO_REFCOUNT
from .jacobian import central_jacobians
from .truck_params import PACKED_ORDER, TruckParams

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "DISTURBANCE_NAMES",
    "AUX_NAMES",
    "N_STATES",
    "deriv_batch",
    "rk4_batch",
    "integrate_batch",
    "INTEGRATORS",
    "aux_batch",
    "wind_force_moment",
    "initial_state",
    "TruckModel",
]

STATE_NAMES = (
    "v_x",
    "v_y",
    "X",
    "Y",
    "psi",
    "yaw_rate",
    "phi",
    "roll_rate",
    "omega_fl",
    "omega_fr",
    "omega_rl",
    "omega_rr",
)
INPUT_NAMES = ("delta_r", "T_b_rl", "T_b_rr")
DISTURBANCE_NAMES = ("delta_f", "F_w", "M_w", "v_set")
AUX_NAMES = (
    "Fz_fl",
    "Fz_fr",
    "Fz_rl",
    "Fz_rr",
    "Fx_fl",
    "Fx_fr",
    "Fx_rl",
    "Fx_rr",
    "Fy_fl",
    "Fy_fr",
    "Fy_rl",
    "Fy_rr",
    "kappa_fl",
    "kappa_fr",
    "kappa_rl",
    "kappa_rr",
    "alpha_f",
    "alpha_r",
    "ltr_load",  # unclipped load-transfer LTR driving the loads (|.| >= 1: a side lifted)
    "ltr_force",  # Eq. 13 force ratio from the clipped loads, in [-1, 1]
    "ltr_dynamic",  # Eq. 14 with the actual accelerations
    "a_y",  # lateral acceleration v̇_y + v_x r, m/s^2
    "roll_acc",  # φ̈, rad/s^2
    "yaw_acc",  # ψ̈, rad/s^2
)
N_STATES = len(STATE_NAMES)
N_AUX = len(AUX_NAMES)

# Packed parameter indices (compile-time constants for numba).
_I = {name: i for i, name in enumerate(PACKED_ORDER)}
P_M, P_MS, P_H, P_HU = _I["m"], _I["m_s"], _I["h"], _I["h_u"]
P_IXX, P_IXZ, P_IZZ = _I["I_xx"], _I["I_xz"], _I["I_zz"]
P_LF, P_LR, P_TW = _I["l_f"], _I["l_r"], _I["t_w"]
P_K, P_B = _I["k_phi"], _I["b_phi"]
P_CY, P_EY, P_CX, P_EX = _I["C_y"], _I["E_y"], _I["C_x"], _I["E_x"]
P_MU, P_RW, P_JW, P_BW, P_EPS = _I["mu"], _I["r_w"], _I["J_w"], _I["b_w"], _I["brake_omega_eps"]
P_KV, P_G, P_S, P_LTRMS, P_VMIN = (
    _I["speed_hold_gain"],
    _I["g"],
    _I["roll_sign"],
    _I["ltr_mass_sprung"],
    _I["v_min"],
)
P_BYF, P_BYR, P_BX = _I["B_yf"], _I["B_yr"], _I["B_x"]
P_FZ0F, P_FZ0R, P_MU1, P_MUT = _I["Fz0_f"], _I["Fz0_r"], _I["mu1"], _I["m_u_total"]


@numba.njit(cache=True, inline="always")
def _mf_shape(x, B, C, E):
    """sin(C atan(B x − E (B x − atan(B x)))): the Magic Formula without its peak D (spec §2.5).

    Same arithmetic as :func:`vehgym.models.tires.magic_formula` (bit for bit), with the inner
    atan skipped when E = 0 (the default tire), where it drops out."""
    bx = B * x
    if E == 0.0:
        return math.sin(C * math.atan(bx))
    return math.sin(C * math.atan(bx - E * (bx - math.atan(bx))))


@numba.njit(cache=True, inline="always")
def _mf_shape_and_slope(x, B, C, E):
    """(:func:`_mf_shape`, its derivative in x): the wheel-spin Jacobian of the exponential
    integrator."""
    bx = B * x
    if E == 0.0:
        t = C * math.atan(bx)
        return math.sin(t), math.cos(t) * C * B / (1.0 + bx * bx)
    arg = bx - E * (bx - math.atan(bx))
    darg = B * (1.0 - E + E / (1.0 + bx * bx))
    t = C * math.atan(arg)
    return math.sin(t), math.cos(t) * C * darg / (1.0 + arg * arg)


@numba.njit(cache=True, inline="always")
def _tire_set(p, ltr, sy_f, sy_r, aux, jac, want_jac):
    """Loads for a given LTR and the four tire forces, written into aux (Fz, Fx, Fy slots);
    the slip ratios are read from aux[12:16] and the longitudinal Magic-Formula shape of each
    wheel (:func:`_mf_shape` of its slip ratio, load-independent) from aux[16:20], which
    :func:`_deriv_core` fills once per evaluation (scratch until its last lines).  ``sy_f``,
    ``sy_r``: lateral Magic-Formula shape per axle (B is load-independent, so both wheels of an
    axle share it and the lateral force is D times it, spec §2.5).  Friction ellipse as
    :func:`vehgym.models.tires.combined_forces` (A8), bit for bit.

    With ``want_jac``, ``jac[i]`` gets ∂F_x,i/∂κ_i at these loads: on entry it holds the shape's
    slope in κ (from :func:`_mf_shape_and_slope`), the ellipse's factor is applied here with
    the same r² the force used (no second Magic Formula per wheel)."""
    mu = p[P_MU]
    for i in range(4):
        fz0 = p[P_FZ0F] if i < 2 else p[P_FZ0R]
        side = -1.0 if i % 2 == 0 else 1.0  # left wheels unload when LTR > 0
        fz = fz0 * (1.0 + side * ltr)
        fz = fz if fz > 0.0 else 0.0
        fx = 0.0
        fy = 0.0
        dfx = 0.0
        if fz > 0.0:
            D = mu * fz
            fx = D * aux[16 + i]
            fy = D * (sy_f if i < 2 else sy_r)
            rr2 = (fx / D) ** 2 + (fy / D) ** 2
            rr = math.sqrt(rr2)
            if want_jac:
                dfx = D * jac[i]
                if rr2 > 1.0:  # on the friction ellipse: F_x = F_x0 / r
                    dfx *= (fy / D) ** 2 / (rr2 * rr)
            if rr > 1.0:
                fx = fx / rr
                fy = fy / rr
        aux[i] = fz
        aux[4 + i] = fx
        aux[8 + i] = fy
        if want_jac:
            jac[i] = dfx


@numba.njit(cache=True, **NO_REFCOUNT)
def _deriv(x, u, d, p, dx, aux):
    """Right-hand side ẋ = f(x, u, d; p) for one truck; fills ``dx`` (12) and ``aux`` (N_AUX)."""
    _deriv_core(x, u, d, p, dx, aux, dx, False)


@numba.njit(cache=True, **NO_REFCOUNT)
def _deriv_core(x, u, d, p, dx, aux, jac, want_jac):
    """:func:`_deriv`; with ``want_jac`` also ``jac[i]`` = ∂ω̇_i/∂ω_i (1/s) of the four wheels,
    the stiff diagonal the exponential integrator takes as its linear part (it only steers
    the integrator's stability and stiff accuracy: the scheme is 4th order for any choice).

    Written for speed, every value bit for bit as the plain per-wheel form: each wheel's
    longitudinal Magic Formula is evaluated once (its shape depends on the slip ratio only),
    shared by both passes of the load-force loop and by the Jacobian; no array slices or
    non-inlined calls (a numba call passes each array as 7 words).  Compiled without numba's
    reference counting (``_jit.NO_REFCOUNT``; it allocates nothing), as are the integrators'
    ``*_ws`` kernels: their callers own every array."""
    vx, vy, psi, r, phi, pr = x[0], x[1], x[4], x[5], x[6], x[7]
    m, ms, h, hu = p[P_M], p[P_MS], p[P_H], p[P_HU]
    lf, lr, tw = p[P_LF], p[P_LR], p[P_TW]
    k, b, g, rw = p[P_K], p[P_B], p[P_G], p[P_RW]
    vmin = p[P_VMIN]
    delta_r = u[0]
    delta_f, Fw, Mw, vset = d[0], d[1], d[2], d[3]

    vxg = vx if vx > vmin else vmin
    alpha_f = delta_f - math.atan((vy + lf * r) / vxg)  # Eq. 10
    alpha_r = delta_r - math.atan((vy - lr * r) / vxg)
    bx, cx, ex = p[P_BX], p[P_CX], p[P_EX]
    for i in range(4):
        vw = rw * x[8 + i]
        den = max(abs(vx), abs(vw), vmin)
        kap = (vw - vx) / den  # Eqs. 11-12, unified
        aux[12 + i] = kap
        if want_jac:
            aux[16 + i], jac[i] = _mf_shape_and_slope(kap, bx, cx, ex)
        else:
            aux[16 + i] = _mf_shape(kap, bx, cx, ex)
    sy_f = _mf_shape(alpha_f, p[P_BYF], p[P_CY], p[P_EY])
    sy_r = _mf_shape(alpha_r, p[P_BYR], p[P_CY], p[P_EY])
    mass_ltr = ms if p[P_LTRMS] > 0.5 else p[P_MUT]  # spec §8 A4
    mgt = m * g * tw
    ltr_susp = 2.0 * (b * pr + k * phi) / mgt
    # First pass of the load-force loop: with D = mu F_z and a load-independent B, an axle's
    # pure-slip lateral force does not depend on how its load is split, so the axle sums at the
    # static loads are exact until a wheel lifts or braking engages the friction ellipse.
    if p[P_EY] == 0.0:
        mu = p[P_MU]
        sfy1 = 2.0 * mu * (p[P_FZ0F] * sy_f + p[P_FZ0R] * sy_r)
    else:  # a curved tire (E != 0): evaluate the forces at the suspension-only load split
        _tire_set(p, ltr_susp, sy_f, sy_r, aux, jac, False)
        sfy1 = aux[8] + aux[9] + aux[10] + aux[11]
    ltr_load = ltr_susp + 2.0 * hu * (mass_ltr / m) * (sfy1 + Fw) / mgt
    _tire_set(p, ltr_load, sy_f, sy_r, aux, jac, want_jac)
    fz0_, fz1_, fz2_, fz3_ = aux[0], aux[1], aux[2], aux[3]
    fx0_, fx1_, fx2_, fx3_ = aux[4], aux[5], aux[6], aux[7]
    fy0_, fy1_, fy2_, fy3_ = aux[8], aux[9], aux[10], aux[11]

    sfx = fx0_ + fx1_ + fx2_ + fx3_
    sfy = fy0_ + fy1_ + fy2_ + fy3_
    m_tire = 0.5 * tw * (-fx0_ + fx1_ - fx2_ + fx3_) + lf * (fy0_ + fy1_) - lr * (fy2_ + fy3_)
    m1u = p[P_MU1]
    s = p[P_S]
    msh = ms * h

    # Rows 2-4 of the mass-matrix form (spec §2.2), unknowns (v̇_y, ψ̈, φ̈).
    a11, a12, a13 = m, m1u, -msh
    a21, a22, a23 = m1u, p[P_IZZ], -p[P_IXZ]
    a31, a32, a33 = s * msh, -p[P_IXZ], p[P_IXX] + msh * h
    b1 = sfy - m * vx * r - msh * phi * r * r - msh * phi * pr * pr + Fw
    b2 = m_tire - m1u * vx * r + Mw
    b3 = msh * g * phi - k * phi - b * pr - s * msh * vx * r
    det = (
        a11 * (a22 * a33 - a23 * a32)
        - a12 * (a21 * a33 - a23 * a31)
        + a13 * (a21 * a32 - a22 * a31)
    )
    vy_dot = (
        b1 * (a22 * a33 - a23 * a32) - a12 * (b2 * a33 - a23 * b3) + a13 * (b2 * a32 - a22 * b3)
    ) / det
    r_dot = (
        a11 * (b2 * a33 - a23 * b3) - b1 * (a21 * a33 - a23 * a31) + a13 * (a21 * b3 - b2 * a31)
    ) / det
    p_dot = (
        a11 * (a22 * b3 - b2 * a32) - a12 * (a21 * b3 - b2 * a31) + b1 * (a21 * a32 - a22 * a31)
    ) / det
    # Row 1.
    vx_dot = (sfx + m * vy * r - 2.0 * msh * pr * r + m1u * r * r - msh * phi * r_dot) / m

    cps, sps = math.cos(psi), math.sin(psi)
    dx[0] = vx_dot
    dx[1] = vy_dot
    dx[2] = vx * cps - vy * sps
    dx[3] = vx * sps + vy * cps
    dx[4] = r
    dx[5] = r_dot
    dx[6] = pr
    dx[7] = p_dot

    f_drive = m * p[P_KV] * (vset - vx) if vset > 0.0 else 0.0
    t_drive_rear = 0.5 * rw * f_drive if f_drive > 0.0 else 0.0
    eps = p[P_EPS]
    jw, bw = p[P_JW], p[P_BW]
    for i in range(4):
        w = x[8 + i]
        tb = u[1] if i == 2 else (u[2] if i == 3 else 0.0)
        td = t_drive_rear if i >= 2 else 0.0
        th = math.tanh(w / eps) if tb != 0.0 else 0.0  # the front wheels have no brake
        dx[8 + i] = (-rw * aux[4 + i] - tb * th - bw * w + td) / jw
        if want_jac:
            dfx = jac[i]  # ∂F_x/∂κ from _tire_set (0 on a lifted wheel)
            if aux[i] > 0.0:
                vw = rw * w
                avw = abs(vw)
                if avw > abs(vx) and avw > vmin:  # kappa = (vw - vx) / |vw|
                    dk = rw * vx / (vw * avw)
                else:
                    dk = rw / max(abs(vx), vmin)
                dfx *= dk
            jac[i] = (-rw * dfx - tb * (1.0 - th * th) / eps - bw) / jw

    a_y = vy_dot + vx * r
    aux[16] = alpha_f
    aux[17] = alpha_r
    aux[18] = ltr_load
    fzl = fz0_ + fz2_
    fzr = fz1_ + fz3_
    aux[19] = (fzr - fzl) / (fzr + fzl) if fzr + fzl > 0.0 else 0.0
    aux[20] = 2.0 * (b * pr + k * phi + hu * mass_ltr * (a_y - h * p_dot)) / mgt
    aux[21] = a_y
    aux[22] = p_dot
    aux[23] = r_dot


#: Rows x columns of the integrators' scratch block (:func:`_integrate_ws`): 7 state vectors,
#: the auxiliary outputs, the wheel vectors and the 4 x 7 φ-function table.
WS_SHAPE = (13, max(N_STATES, N_AUX, 20))


@numba.njit(cache=True)
def _rk4_inplace(x, u, d, p, h, n):
    """Advance one truck state ``x`` by ``n`` classical RK4 steps of ``h`` seconds (inputs held)."""
    _rk4_ws(x, u, d, p, h, n, np.empty(WS_SHAPE))


@numba.njit(cache=True, **NO_REFCOUNT)
def _rk4_ws(x, u, d, p, h, n, ws):
    """:func:`_rk4_inplace` with the scratch block ``ws`` (:data:`WS_SHAPE`) from the caller."""
    nx = x.shape[0]
    k1, k2, k3, k4, xt, aux = ws[0, :nx], ws[1, :nx], ws[2, :nx], ws[3, :nx], ws[4, :nx], ws[7]
    for _ in range(n):
        _deriv_core(x, u, d, p, k1, aux, k1, False)
        for j in range(nx):
            xt[j] = x[j] + 0.5 * h * k1[j]
        _deriv_core(xt, u, d, p, k2, aux, k2, False)
        for j in range(nx):
            xt[j] = x[j] + 0.5 * h * k2[j]
        _deriv_core(xt, u, d, p, k3, aux, k3, False)
        for j in range(nx):
            xt[j] = x[j] + h * k3[j]
        _deriv_core(xt, u, d, p, k4, aux, k4, False)
        for j in range(nx):
            x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@numba.njit(cache=True, inline="always")
def _phi123(z):
    """e^z and φ_1, φ_2, φ_3 (φ_k(z) = Σ_j z^j / (j + k)!) of a scalar z, without cancellation."""
    ez = math.exp(z)
    if abs(z) < 0.25:  # Taylor: the truncation error is below 1e-16 relative
        p1 = 0.0
        p2 = 0.0
        p3 = 0.0
        zj = 1.0
        f1, f2, f3 = 1.0, 0.5, 1.0 / 6.0
        for j in range(11):
            p1 += zj * f1
            p2 += zj * f2
            p3 += zj * f3
            zj *= z
            f1 /= j + 2
            f2 /= j + 3
            f3 /= j + 4
        return ez, p1, p2, p3
    p1 = (ez - 1.0) / z
    p2 = (p1 - 1.0) / z
    p3 = (p2 - 0.5) / z
    return ez, p1, p2, p3


@numba.njit(cache=True, **NO_REFCOUNT)
def _etd4_step(x, u, d, p, h, f0, lam, f1, f2, f3, xt, aux, c, w2, w3, w4):
    """One step of ``h`` s of Krogstad's exponential Runge–Kutta method ETDRK4-B, in place.

    ẋ = L x + N(x) with L = diag(0 (body), λ_i (wheels)), λ_i = ∂ω̇_i/∂ω_i at the step's start
    (``lam``, with ``f0`` = f(x) from :func:`_deriv_core`) and N = f − L x.  The wheel rows take
    the exponential stages (φ-functions of hλ, exact for the linear part, so the 1–2 ms wheel
    modes set no stability limit); the body rows have L = 0, where the method is classical
    RK4.  Classical order 4 for any L; Krogstad's coefficients keep stiff order 3 (Hochbruck &
    Ostermann, Acta Numerica 19, 2010, §2.3), which the quasi-static wheel needs.  ``f1``..``w4``
    are scratch arrays.
    """
    for i in range(4):
        z = lam[i] * h
        e1, p1, p2, p3 = _phi123(z)
        e2, q1, q2, _q3 = _phi123(0.5 * z)
        c[i, 0], c[i, 1], c[i, 2], c[i, 3], c[i, 4] = e1, e2, p1, p2, p3
        c[i, 5], c[i, 6] = q1, q2
    # stage 2 (c = 1/2)
    for j in range(8):
        xt[j] = x[j] + 0.5 * h * f0[j]
    for i in range(4):
        j = 8 + i
        n0 = f0[j] - lam[i] * x[j]
        w2[i] = c[i, 1] * x[j] + 0.5 * h * c[i, 5] * n0
        xt[j] = w2[i]
    _deriv_core(xt, u, d, p, f1, aux, f1, False)
    # stage 3 (c = 1/2)
    for j in range(8):
        xt[j] = x[j] + 0.5 * h * f1[j]
    for i in range(4):
        j = 8 + i
        n0 = f0[j] - lam[i] * x[j]
        n1 = f1[j] - lam[i] * w2[i]
        w3[i] = c[i, 1] * x[j] + h * ((0.5 * c[i, 5] - c[i, 6]) * n0 + c[i, 6] * n1)
        xt[j] = w3[i]
    _deriv_core(xt, u, d, p, f2, aux, f2, False)
    # stage 4 (c = 1)
    for j in range(8):
        xt[j] = x[j] + h * f2[j]
    for i in range(4):
        j = 8 + i
        n0 = f0[j] - lam[i] * x[j]
        n2 = f2[j] - lam[i] * w3[i]
        w4[i] = c[i, 0] * x[j] + h * ((c[i, 2] - 2.0 * c[i, 3]) * n0 + 2.0 * c[i, 3] * n2)
        xt[j] = w4[i]
    _deriv_core(xt, u, d, p, f3, aux, f3, False)
    for j in range(8):
        x[j] += h / 6.0 * (f0[j] + 2.0 * f1[j] + 2.0 * f2[j] + f3[j])
    for i in range(4):
        j = 8 + i
        n0 = f0[j] - lam[i] * x[j]
        n1 = f1[j] - lam[i] * w2[i]
        n2 = f2[j] - lam[i] * w3[i]
        n3 = f3[j] - lam[i] * w4[i]
        p1, p2, p3 = c[i, 2], c[i, 3], c[i, 4]
        x[j] = c[i, 0] * x[j] + h * (
            (p1 - 3.0 * p2 + 4.0 * p3) * n0
            + (2.0 * p2 - 4.0 * p3) * (n1 + n2)
            + (4.0 * p3 - p2) * n3
        )


#: Step control of "etdrk4": a sub-step is redone shorter when a wheel's Jacobian
#: λ_i = ∂ω̇_i/∂ω_i changes across it by more than ETD_TAU / h (the exponential stages are exact
#: for a frozen linear part, so its change within the step is what the method gets wrong:
#: a wheel locking or spinning back up after a brake release), down to ETD_H_MIN seconds.
#: Tuned on the accuracy cases of tests/test_truck_integration.py (benchmarks/
#: bench_truck_integrators.py): τ = 0.15 keeps 2.5x margin on the 1e-3 bound.
ETD_TAU = 0.15
ETD_H_MIN = 2.5e-4


@numba.njit(cache=True)
def _etd4_inplace(x, u, d, p, h, n):
    """Advance ``x`` over ``n * h`` seconds (inputs held) by ETDRK4-B (:func:`_etd4_step`)
    sub-steps of at most ``h``, shortened where the wheel Jacobian moves (:data:`ETD_TAU`).

    The step control is a pure function of the state and inputs, so a batch row and a single
    env with the same state take the same sub-steps.  The derivative at an accepted sub-step's
    end (needed for the check) is the next sub-step's first stage: 4 evaluations per sub-step.
    """
    _etd4_ws(x, u, d, p, h, n, np.empty(WS_SHAPE))


@numba.njit(cache=True, **NO_REFCOUNT)
def _etd4_ws(x, u, d, p, h, n, ws):
    """:func:`_etd4_inplace` with the scratch block ``ws`` (:data:`WS_SHAPE`) from the caller
    (the step kernels pass one per batch: no allocation per row)."""
    nx = x.shape[0]
    f0, fe, f1, f2, f3 = ws[0, :nx], ws[1, :nx], ws[2, :nx], ws[3, :nx], ws[4, :nx]
    xt, xs, aux = ws[5, :nx], ws[6, :nx], ws[7]
    lam, lam_e, w2, w3, w4 = ws[8, 0:4], ws[8, 4:8], ws[8, 8:12], ws[8, 12:16], ws[8, 16:20]
    c = ws[9:13, 0:7]
    T = n * h
    _deriv_core(x, u, d, p, f0, aux, lam, True)
    t = 0.0
    hk = h
    while t < T * (1.0 - 1e-12):
        hk = min(hk, T - t)
        for j in range(nx):
            xs[j] = x[j]
        _etd4_step(x, u, d, p, hk, f0, lam, f1, f2, f3, xt, aux, c, w2, w3, w4)
        _deriv_core(x, u, d, p, fe, aux, lam_e, True)
        moved = 0.0
        for i in range(4):
            moved = max(moved, abs(lam_e[i] - lam[i]) * hk)
        # The change grows about as h^2 (λ drifts at a rate, over h, times h): the next try
        # or step is scaled by sqrt(ETD_TAU / moved) with a 0.9 safety factor, within [0.2, 2].
        if moved > ETD_TAU and hk > ETD_H_MIN * (1.0 + 1e-9):
            for j in range(nx):
                x[j] = xs[j]
            hk = max(hk * max(0.2, 0.9 * math.sqrt(ETD_TAU / moved)), ETD_H_MIN)
            continue
        t += hk
        for j in range(nx):
            f0[j] = fe[j]
        for i in range(4):
            lam[i] = lam_e[i]
        hk = min(h, hk * min(2.0, 0.9 * math.sqrt(ETD_TAU / max(moved, 1e-12))))


#: Integrators of the truck plant: name -> (kernel code, default and largest sub-step in s).
#: "rk4" is classical RK4 (the reference; unstable above ~1 ms on the wheel modes);
#: "etdrk4" the exponential ETDRK4-B with Jacobian-change step control (:func:`_etd4_inplace`),
#: proved against Radau at a 4 ms base sub-step (tests/test_truck_integration.py).
INTEGRATORS: dict[str, tuple[int, float, float]] = {
    "rk4": (0, 1e-3, 1e-3),
    "etdrk4": (1, 4e-3, 4e-3),
}


@numba.njit(cache=True)
def _integrate(x, u, d, p, h, n, method):
    """``n`` sub-steps of ``h`` s with the integrator ``method`` (INTEGRATORS code)."""
    _integrate_ws(x, u, d, p, h, n, method, np.empty(WS_SHAPE))


@numba.njit(cache=True, **NO_REFCOUNT)
def _integrate_ws(x, u, d, p, h, n, method, ws):
    """:func:`_integrate` with the scratch block ``ws`` (:data:`WS_SHAPE`) from the caller."""
    if method == 1:
        _etd4_ws(x, u, d, p, h, n, ws)
    else:
        _rk4_ws(x, u, d, p, h, n, ws)


@numba.njit(cache=True)
def _rk4_batch(X, U, D, P, h, n):
    for i in range(X.shape[0]):
        _rk4_inplace(X[i], U[i], D[i], P[i if P.shape[0] > 1 else 0], h, n)


@numba.njit(cache=True)
def _integrate_batch(X, U, D, P, h, n, method):
    for i in range(X.shape[0]):
        _integrate(X[i], U[i], D[i], P[i if P.shape[0] > 1 else 0], h, n, method)


@numba.njit(cache=True)
def _deriv_batch(X, U, D, P, DX, AUX):
    for i in range(X.shape[0]):
        _deriv(X[i], U[i], D[i], P[i if P.shape[0] > 1 else 0], DX[i], AUX[i])


def _as_batch(a: np.ndarray, width: int, name: str) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (n, {width}) or ({width},), got {a.shape}")
    return a


def _params_batch(p: np.ndarray | TruckParams) -> np.ndarray:
    if isinstance(p, TruckParams):
        p = p.to_array()
    return _as_batch(p, len(PACKED_ORDER), "params")


def deriv_batch(X, U, D, P) -> tuple[np.ndarray, np.ndarray]:
    """ẋ and auxiliary outputs for a batch: X (n,12), U (n,3), D (n,4), P (n or 1, N_PARAMS)."""
    X = _as_batch(X, N_STATES, "x")
    U = _as_batch(U, 3, "u")
    D = _as_batch(D, 4, "d")
    P = _params_batch(P)
    DX = np.empty_like(X)
    AUX = np.empty((X.shape[0], N_AUX))
    _deriv_batch(X, U, D, P, DX, AUX)
    return DX, AUX


def aux_batch(X, U, D, P) -> np.ndarray:
    """Auxiliary outputs (loads, forces, slips, LTRs, accelerations; :data:`AUX_NAMES`)."""
    return deriv_batch(X, U, D, P)[1]


def rk4_batch(X, U, D, P, dt: float, max_substep: float = 1e-3) -> np.ndarray:
    """Integrate a batch over ``dt`` seconds with inputs held (ZOH); returns the new states.

    Uses ceil(dt / max_substep) equal RK4 sub-steps.  ``X`` is not modified.
    """
    X = _as_batch(X, N_STATES, "x").copy()
    n = max(1, int(math.ceil(dt / max_substep - 1e-9)))
    _rk4_batch(X, _as_batch(U, 3, "u"), _as_batch(D, 4, "d"), _params_batch(P), dt / n, n)
    return X


def integrate_batch(
    X, U, D, P, dt: float, integrator: str = "etdrk4", max_substep: float | None = None
) -> np.ndarray:
    """Integrate a batch over ``dt`` seconds with inputs held (ZOH) by ``integrator`` (a key of
    :data:`INTEGRATORS`) in ceil(dt / max_substep) equal sub-steps (default: the integrator's
    proved sub-step); returns the new states, ``X`` is not modified."""
    code, default, _largest = INTEGRATORS[integrator]
    h_max = default if max_substep is None else max_substep
    X = _as_batch(X, N_STATES, "x").copy()
    n = max(1, int(math.ceil(dt / h_max - 1e-9)))
    _integrate_batch(
        X, _as_batch(U, 3, "u"), _as_batch(D, 4, "d"), _params_batch(P), dt / n, n, code
    )
    return X


def wind_force_moment(v_wind: float | np.ndarray, params: TruckParams) -> tuple[Any, Any]:
    """Side-wind force (N) and yaw moment (N m) for wind speed ``v_wind`` (m/s), toward +y.

    F_w = ½ ρ C_y A v_w |v_w|, M_w = F_w e_w (spec §2.6 fallback; lateral and yaw only, §1).
    """
    Fw = 0.5 * params.rho_air * params.C_side * params.A_side * v_wind * np.abs(v_wind)
    return Fw, Fw * params.e_w


def initial_state(v_x: float, params: TruckParams) -> np.ndarray:
    """Straight running at ``v_x`` m/s, free-rolling wheels ω = v_x / r_w (spec §6)."""
    x = np.zeros(N_STATES)
    x[0] = v_x
    x[8:12] = v_x / params.r_w
    return x


@dataclass
class TruckModel:
    """The env's model object (DESIGN: named states/inputs, nominal and true parameters).

    ``nominal`` is what controllers may read; ``true`` is what the plant integrates.
    """

    nominal: TruckParams = field(default_factory=TruckParams)
    true: TruckParams | None = None
    max_substep: float = 1e-3
    integrator: str = "rk4"

    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    disturbance_names: tuple[str, ...] = DISTURBANCE_NAMES

    def __post_init__(self) -> None:
        if self.true is None:
            self.true = self.nominal
        if self.integrator not in INTEGRATORS:
            raise ValueError(
                f"integrator must be one of {sorted(INTEGRATORS)}, got {self.integrator!r}"
            )
        if not 0 < self.max_substep <= 0.01:
            raise ValueError(f"max_substep must be in (0, 0.01] s, got {self.max_substep}")
        self._p_true = self.true.to_array()[None, :]

    def set_true(self, params: TruckParams) -> None:
        """Replace the plant's true parameters (e.g. per-episode randomization)."""
        self.true = params
        self._p_true = params.to_array()[None, :]

    def f(self, x, u, d, p: TruckParams | None = None) -> np.ndarray:
        """Continuous dynamics ẋ (same shape as x), parameters ``p`` (default: true)."""
        P = self._p_true if p is None else p
        dx, _ = deriv_batch(x, u, d, P)
        return dx.reshape(np.shape(x))

    def step(self, x, u, d, dt: float) -> np.ndarray:
        """One zero-order-hold interval of the true plant."""
        X = integrate_batch(x, u, d, self._p_true, dt, self.integrator, self.max_substep)
        return X.reshape(np.shape(x))

    def aux(self, x, u, d) -> dict[str, float]:
        """Named auxiliary outputs of the true plant at one state."""
        a = aux_batch(x, u, d, self._p_true)[0]
        return dict(zip(AUX_NAMES, a.tolist(), strict=True))

    def linearize(self, x, u, d, p: TruckParams | None = None, eps: float = 1e-6):
        """Central-difference Jacobians (A, B, B_d) of f at (x, u, d) with parameters ``p``
        (default: nominal, since controllers linearize)."""
        P = (self.nominal if p is None else p).to_array()[None, :]
        return central_jacobians(lambda xx, uu, dd: deriv_batch(xx, uu, dd, P)[0][0], x, u, d, eps)

"""Exponential integrator ``"etdrk4"`` for the wheel-slip plants (quarter car and half car).

Why: the slip dynamics have a pole near ``-(F_z/u) mu'(lambda) ((1-lambda)/m_c + R_e^2/I_w)``
(spec §2.4), up to ~1.9e3 1/s at the slip guard, so classical RK4 needs 20 sub-steps of 0.5 ms
per 10 ms control period (``vehgym.models.wheel_slip`` module docstring).  The stiffness lives
in one direction per wheel, and it is exactly known:

Structure of the Jacobian
=========================

The right-hand side depends on the wheel speeds and the vehicle speed only through the slips
``lambda_i = (u - R_e omega_i) / max(u, u_guard)`` (the brake torque is a known function of
time, the closed-form actuator).  With ``y = (u, omega_1[, omega_2])`` the Jacobian is therefore

    J = sum_i a_i b_i^T,    a_i = df/dlambda_i,    b_i = grad lambda_i,

rank 1 for the quarter car, rank 2 for the half car.  A wheel held by its brake (the friction
element of ``wheel_slip``: omega <= 0 and road torque below the brake torque) has a zero row.

Method
======

Krogstad's exponential Runge-Kutta method ETDRK4-B (the one ``vehgym.models.truck`` uses;
Hochbruck & Ostermann, Acta Numerica 19, 2010, §2.3) on ``y' = L y + N(t, y)`` with the linear
part ``L = sum_i a_i b_i^T`` taken at each sub-step's start and ``N = f - L y``.  Its matrix
functions are cheap because ``L`` is low rank: when ``b_i . a_j = 0`` for ``i != j``,

    phi_k(h L) v = v / k! + h sum_i phi_{k+1}(h sigma_i) (b_i . v) a_i,    sigma_i = b_i . a_i

(from ``L^m = sum_i sigma_i^(m-1) a_i b_i^T`` and ``phi_k(z) = 1/k! + z phi_{k+1}(z)``), so each
sub-step needs four scalar phi-function sets, no matrix exponential.  ``sigma_i`` is wheel
``i``'s slip pole.  For the quarter car ``L`` is the exact Jacobian.  For the half car the two
wheels' terms are made orthogonal (``b_r . a_f = 0``, ``b_f . a_r = 0``) by changing each
term's entry in the other wheel's row; what is changed is the cross-wheel coupling through the
shared speed and the load transfer, ~110/u 1/s (against ~2000/u 1/s on the diagonal), which
``N`` then carries explicitly.  The scheme is 4th order for any ``L``; ``L`` only decides that
the slip poles set no stability limit (they are integrated exactly in their linear part).
The distance ``s`` and the speed rows outside the stiff directions reduce to classical RK4.

Written in ``f``-form (``w2 = y + (h/2) phi_1(hL/2) f_0``, ...), so a zero ``L`` is exactly
RK4 and no ``e^{hL} y`` cancellation occurs.

Step control: the frozen linear part is what the method gets wrong when a slip pole moves
within a sub-step (a torque step, a wheel locking or spinning back up).  A sub-step is redone
shorter when a pole changes across it by more than ``ETD_TAU / h`` (the truck's rule), down to
``ETD_H_MIN``; the next sub-step grows back by at most 2x up to the base step ``dt /
n_substeps``.  The control is a pure function of the state and inputs, so a vector-env row and
a single env with the same state take the same sub-steps.  The clamps ``omega >= 0`` and
``u >= 0`` are applied after every accepted sub-step as in the RK4 kernels.

Accuracy and cost are measured against Radau (rtol 1e-9) in tests/test_wheel_slip_etd.py and
``benchmarks/bench_wheel_slip_model.py``.  Units: SI (m, s, N, N m, rad/s).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .wheel_slip import (
    HC_A,
    HC_B,
    HC_C1F,
    HC_C1R,
    HC_C2F,
    HC_C2R,
    HC_C3F,
    HC_C3R,
    HC_G,
    HC_H,
    HC_IWF,
    HC_IWR,
    HC_M,
    HC_RATE,
    HC_RE,
    HC_TAU,
    HC_TMAX,
    HC_UG,
    QC_C1,
    QC_C2,
    QC_C3,
    QC_G,
    QC_IW,
    QC_M_C,
    QC_RATE,
    QC_RE,
    QC_TAU,
    QC_TMAX,
    QC_UG,
    _act_nb,
    _hc_step_into,
    _qc_step_into,
)

__all__ = [
    "ETD_H_MIN",
    "ETD_TAU",
    "INTEGRATORS",
    "default_substeps",
    "hc_advance",
    "hc_rollout",
    "integrator_code",
    "qc_advance",
    "qc_rollout",
]

#: Step control of "etdrk4" (see the module docstring): largest accepted change of a slip pole
#: across a sub-step, times the sub-step (dimensionless), and the shortest sub-step, s.
#: Tuned on the Radau cases of tests/test_wheel_slip_etd.py (benchmarks/bench_wheel_slip_model.py).
ETD_TAU = 0.15
ETD_H_MIN = 1.25e-4
#: Default base sub-step of "etdrk4", s (1 ms gave 4.7e-4 on the ideal-actuator bang-bang case
#: against 8e-5 at 5 ms, too close to the 1e-3 bound; see benchmarks/bench_wheel_slip_model.py).
ETD_H_BASE = 5e-3

#: Integrators of the wheel-slip plants: name -> (kernel code, default n_substeps per 10 ms).
#: "rk4": classical RK4 at 0.5 ms (the reference, bit-for-bit the earlier kernels);
#: "etdrk4": this module, base sub-step 5 ms, shortened by the step control.
INTEGRATORS: dict[str, tuple[int, int]] = {"rk4": (0, 20), "etdrk4": (1, 2)}


def default_substeps(name: str, dt: float) -> int:
    """Default ``n_substeps`` of integrator ``name`` for control period ``dt`` (s): RK4 20 (as
    before the exponential integrator), "etdrk4" a 5 ms base sub-step (2 at 10 ms)."""
    if name == "rk4":
        return INTEGRATORS["rk4"][1]
    return max(1, math.ceil(dt / ETD_H_BASE - 1e-9))


def integrator_code(name: str) -> int:
    """Kernel code of integrator ``name`` (a key of :data:`INTEGRATORS`)."""
    if name not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {name!r}")
    return INTEGRATORS[name][0]


@numba.njit(cache=True, inline="always")
def _phi234(z):
    """phi_2, phi_3, phi_4 of a scalar z (phi_k(z) = sum_j z^j / (j + k)!), no cancellation."""
    if abs(z) < 0.25:  # Taylor: the truncation error is below 1e-16 relative
        p2 = 0.0
        p3 = 0.0
        p4 = 0.0
        zj = 1.0
        f2, f3, f4 = 0.5, 1.0 / 6.0, 1.0 / 24.0
        for j in range(11):
            p2 += zj * f2
            p3 += zj * f3
            p4 += zj * f4
            zj *= z
            f2 /= j + 3
            f3 /= j + 4
            f4 /= j + 5
        return p2, p3, p4
    p1 = math.expm1(z) / z
    p2 = (p1 - 1.0) / z
    p3 = (p2 - 0.5) / z
    p4 = (p3 - 1.0 / 6.0) / z
    return p2, p3, p4


@numba.njit(cache=True, inline="always")
def _mu_dmu(lam, c1, c2, c3):
    """Plant friction (as ``wheel_slip._mu_nb``, same expression) and its slope d mu/d lambda."""
    a = abs(lam)
    if a > 1.0:
        e = math.expm1(-c2)
        m = -c1 * e - c3
        return (m if lam >= 0.0 else -m), 0.0
    e = math.expm1(-c2 * a)
    m = -c1 * e - c3 * a
    return (m if lam >= 0.0 else -m), c1 * c2 * (e + 1.0) - c3


@numba.njit(cache=True, inline="always")
def _qc_f(u, w, T, m_c, F_z, R_e, I_w, ug, c1, c2, c3):
    """Quarter car: (du/dt, domega/dt, a_u, a_omega, b_u, b_omega, held) at (u, omega) and brake
    torque T: the right-hand side (as ``wheel_slip._qc_rhs``), the Jacobian's factors
    a = df/dlambda, b = grad lambda (module docstring) and whether the brake holds the wheel."""
    den = u if u > ug else ug
    lam = (u - R_e * w) / den
    mu, dmu = _mu_dmu(lam, c1, c2, c3)
    F_x = -mu * F_z
    d = -R_e * F_x - T
    held = w <= 0.0 and d < 0.0  # the brake holds the wheel (wheel_slip._wheel_nb)
    k = F_z * dmu  # -dF_x/dlambda
    b_u = (1.0 - lam) / u if u > ug else 1.0 / ug
    if held:
        return F_x / m_c, 0.0, -k / m_c, 0.0, b_u, -R_e / den, held
    return F_x / m_c, d / I_w, -k / m_c, R_e * k / I_w, b_u, -R_e / den, held


@numba.njit(cache=True)
def _qc_etd_period(state, cmd, dt, n_sub, p, out):
    """One quarter-car control period by ETDRK4-B with step control (module docstring);
    ``state`` / ``out``: [u, omega, T_b, s], ``cmd``: commanded torque (N m, clipped here)."""
    m_c, R_e, I_w, ug = p[QC_M_C], p[QC_RE], p[QC_IW], p[QC_UG]
    F_z = m_c * p[QC_G]
    tau, R, Tmax = p[QC_TAU], p[QC_RATE], p[QC_TMAX]
    c1, c2, c3 = p[QC_C1], p[QC_C2], p[QC_C3]
    c = min(max(cmd, 0.0), Tmax)
    u, w, T0, s = state[0], state[1], state[2], state[3]
    # the torque at t = 0+ (the ideal actuator jumps to the command)
    f_u, f_w, a_u, a_w, b_u, b_w, held = _qc_f(
        u, w, _act_nb(T0, c, tau, R, 0.0), m_c, F_z, R_e, I_w, ug, c1, c2, c3
    )
    h_base = dt / n_sub
    t = 0.0
    h = h_base
    while t < dt * (1.0 - 1e-12):
        h = min(h, dt - t)
        sig = a_u * b_u + a_w * b_w
        p2, p3, p4 = _phi234(h * sig)
        q2, q3, _q4 = _phi234(0.5 * h * sig)
        Tm = _act_nb(T0, c, tau, R, t + 0.5 * h)
        Te = _act_nb(T0, c, tau, R, t + h)
        bf0 = b_u * f_u + b_w * f_w
        # stage 2: y2 = y + (h/2) phi_1(hL/2) f0
        k = 0.25 * h * h * q2 * bf0
        u2 = u + 0.5 * h * f_u + k * a_u
        w2 = w + 0.5 * h * f_w + k * a_w
        g_u, g_w, _a, _b, _c, _d, h2 = _qc_f(u2, w2, Tm, m_c, F_z, R_e, I_w, ug, c1, c2, c3)
        bd = b_u * (u2 - u) + b_w * (w2 - w)
        d1u = g_u - f_u - a_u * bd
        d1w = g_w - f_w - a_w * bd
        # stage 3: y3 = y2 + h phi_2(hL/2) D1
        k = 0.5 * h * h * q3 * (b_u * d1u + b_w * d1w)
        u3 = u2 + 0.5 * h * d1u + k * a_u
        w3 = w2 + 0.5 * h * d1w + k * a_w
        g_u, g_w, _a, _b, _c, _d, h3 = _qc_f(u3, w3, Tm, m_c, F_z, R_e, I_w, ug, c1, c2, c3)
        bd = b_u * (u3 - u) + b_w * (w3 - w)
        d2u = g_u - f_u - a_u * bd
        d2w = g_w - f_w - a_w * bd
        # stage 4: y4 = y + h phi_1(hL) f0 + 2 h phi_2(hL) D2
        k = h * h * (p2 * bf0 + 2.0 * p3 * (b_u * d2u + b_w * d2w))
        u4 = u + h * (f_u + d2u) + k * a_u
        w4 = w + h * (f_w + d2w) + k * a_w
        g_u, g_w, _a, _b, _c, _d, h4 = _qc_f(u4, w4, Te, m_c, F_z, R_e, I_w, ug, c1, c2, c3)
        bd = b_u * (u4 - u) + b_w * (w4 - w)
        d3u = g_u - f_u - a_u * bd
        d3w = g_w - f_w - a_w * bd
        # y+ = y + h phi_1 f0 + h phi_2 E + 4 h phi_3 F, E = 2 (D1 + D2) - D3, F = D3 - D1 - D2
        eu, ew = 2.0 * (d1u + d2u) - d3u, 2.0 * (d1w + d2w) - d3w
        fu, fw = d3u - d1u - d2u, d3w - d1w - d2w
        k = h * h * (p2 * bf0 + p3 * (b_u * eu + b_w * ew) + 4.0 * p4 * (b_u * fu + b_w * fw))
        un = u + h * (f_u + 0.5 * eu + (2.0 / 3.0) * fu) + k * a_u
        wn = w + h * (f_w + 0.5 * ew + (2.0 / 3.0) * fw) + k * a_w
        changed = h2 != held or h3 != held or h4 != held
        if wn < 0.0:  # the brake can stop the wheel, not reverse it
            wn = 0.0
        if un < 0.0:  # the tyre force vanishes at u = 0 (slip guard); never reverse
            un = 0.0
        e_u, e_w, ea_u, ea_w, eb_u, eb_w, held_e = _qc_f(
            un, wn, Te, m_c, F_z, R_e, I_w, ug, c1, c2, c3
        )
        moved = abs(ea_u * eb_u + ea_w * eb_w - sig) * h
        # The pole's change grows about as h^2 (a drift rate over h, times h): the next try or
        # sub-step is scaled by sqrt(ETD_TAU / moved) with a 0.9 safety factor, within [0.2, 2].
        if h > ETD_H_MIN * (1.0 + 1e-9) and (moved > ETD_TAU or changed or held_e != held):
            if moved > ETD_TAU:
                h = max(h * max(0.2, 0.9 * math.sqrt(ETD_TAU / moved)), ETD_H_MIN)
            else:  # a wheel locks (or is released) within the sub-step: find it to ETD_H_MIN
                h = max(0.25 * h, ETD_H_MIN)
            continue
        t += h
        s += h / 6.0 * (u + 2.0 * u2 + 2.0 * u3 + u4)
        u, w = un, wn
        f_u, f_w, a_u, a_w, b_u, b_w, held = e_u, e_w, ea_u, ea_w, eb_u, eb_w, held_e
        h = min(h_base, h * min(2.0, 0.9 * math.sqrt(ETD_TAU / max(moved, 1e-12))))
    out[0] = u
    out[1] = w
    out[2] = _act_nb(T0, c, tau, R, dt)
    out[3] = s


@numba.njit(cache=True, inline="always")
def _hc_f(u, wf, wr, Tf, Tr, m, a, b, hcg, g, R_e, I_f, I_r, ug, c1f, c2f, c3f, c1r, c2r, c3r):
    """Half car: the right-hand side (du/dt, domega_f/dt, domega_r/dt, as
    ``wheel_slip._hc_rhs``), the decoupled low-rank factors a_f (3), a_r (3), b_f = (b_fu, b_ff,
    0), b_r = (b_ru, 0, b_rr) (module docstring) and the bit mask of held wheels."""
    l = a + b  # noqa: E741 - the thesis's symbol
    den = u if u > ug else ug
    lf = (u - R_e * wf) / den
    lr = (u - R_e * wr) / den
    muf, dmf = _mu_dmu(lf, c1f, c2f, c3f)
    mur, dmr = _mu_dmu(lr, c1r, c2r, c3r)
    num = muf * b + mur * a
    D = l - hcg * (muf - mur)
    a_x = -g * num / D
    kz = m * hcg / (2.0 * l)
    F_zf = m * g * b / (2.0 * l) - kz * a_x
    F_zr = m * g * a / (2.0 * l) + kz * a_x
    df = R_e * muf * F_zf - Tf
    dr = R_e * mur * F_zr - Tr
    st_f = wf <= 0.0 and df < 0.0
    st_r = wr <= 0.0 and dr < 0.0
    held = (1 if st_f else 0) + (2 if st_r else 0)
    fwf = 0.0 if st_f else df / I_f
    fwr = 0.0 if st_r else dr / I_r
    # d a_x / d mu_f, d a_x / d mu_r of the closed-form load transfer
    ax_f = -g * (b * D + hcg * num) / (D * D)
    ax_r = -g * (a * D - hcg * num) / (D * D)
    b_fu = (1.0 - lf) / u if u > ug else 1.0 / ug
    b_ru = (1.0 - lr) / u if u > ug else 1.0 / ug
    b_w = -R_e / den  # b_ff = b_rr
    # a_f = dmu_f df/dmu_f, a_r = dmu_r df/dmu_r.  A held wheel's row is zero and its own term
    # has no stiff direction left (dropped), so the cross entries (front term in the rear row,
    # rear term in the front row) are zero unless both wheels turn; then they are set so that
    # b_r . a_f = b_f . a_r = 0 (module docstring).
    afu = aff = afr = aru = arf = arr = 0.0
    if not st_f:
        afu = dmf * ax_f
        aff = dmf * R_e * (F_zf - muf * kz * ax_f) / I_f
    if not st_r:
        aru = dmr * ax_r
        arr = dmr * R_e * (F_zr + mur * kz * ax_r) / I_r
    if not (st_f or st_r):
        afr = -b_ru * afu / b_w
        arf = -b_fu * aru / b_w
    return (a_x, fwf, fwr, afu, aff, afr, aru, arf, arr, b_fu, b_ru, b_w, held)


@numba.njit(cache=True)
def _hc_etd_period(state, cf, cr, dt, n_sub, p, out):
    """One half-car control period by ETDRK4-B (as :func:`_qc_etd_period`); ``state`` /
    ``out``: [u, omega_f, omega_r, T_bf, T_br, s]."""
    m, a, b, hcg, g = p[HC_M], p[HC_A], p[HC_B], p[HC_H], p[HC_G]
    R_e, I_f, I_r, ug = p[HC_RE], p[HC_IWF], p[HC_IWR], p[HC_UG]
    tau, R, Tmax = p[HC_TAU], p[HC_RATE], p[HC_TMAX]
    c1f, c2f, c3f = p[HC_C1F], p[HC_C2F], p[HC_C3F]
    c1r, c2r, c3r = p[HC_C1R], p[HC_C2R], p[HC_C3R]
    cf = min(max(cf, 0.0), Tmax)
    cr = min(max(cr, 0.0), Tmax)
    u, wf, wr, Tf0, Tr0, s = state[0], state[1], state[2], state[3], state[4], state[5]
    # (f_u, f_f, f_r, afu, aff, afr, aru, arf, arr, b_fu, b_ru, b_w, held)
    J = _hc_f(
        u, wf, wr, _act_nb(Tf0, cf, tau, R, 0.0), _act_nb(Tr0, cr, tau, R, 0.0),
        m, a, b, hcg, g, R_e, I_f, I_r, ug, c1f, c2f, c3f, c1r, c2r, c3r,
    )  # fmt: skip
    h_base = dt / n_sub
    t = 0.0
    h = h_base
    while t < dt * (1.0 - 1e-12):
        h = min(h, dt - t)
        f_u, f_f, f_r, afu, aff, afr, aru, arf, arr, b_fu, b_ru, b_w, held = J
        sf = afu * b_fu + aff * b_w  # the wheels' slip poles (b_r . a_f = b_f . a_r = 0)
        sr = aru * b_ru + arr * b_w
        pf2, pf3, pf4 = _phi234(h * sf)
        qf2, qf3, _qf4 = _phi234(0.5 * h * sf)
        pr2, pr3, pr4 = _phi234(h * sr)
        qr2, qr3, _qr4 = _phi234(0.5 * h * sr)
        Tfm = _act_nb(Tf0, cf, tau, R, t + 0.5 * h)
        Trm = _act_nb(Tr0, cr, tau, R, t + 0.5 * h)
        Tfe = _act_nb(Tf0, cf, tau, R, t + h)
        Tre = _act_nb(Tr0, cr, tau, R, t + h)
        bf0 = b_fu * f_u + b_w * f_f
        br0 = b_ru * f_u + b_w * f_r
        # stage 2
        kf = 0.25 * h * h * qf2 * bf0
        kr = 0.25 * h * h * qr2 * br0
        u2 = u + 0.5 * h * f_u + kf * afu + kr * aru
        f2 = wf + 0.5 * h * f_f + kf * aff + kr * arf
        r2 = wr + 0.5 * h * f_r + kf * afr + kr * arr
        G = _hc_f(
            u2, f2, r2, Tfm, Trm,
            m, a, b, hcg, g, R_e, I_f, I_r, ug, c1f, c2f, c3f, c1r, c2r, c3r,
        )  # fmt: skip
        changed = G[12] != held
        bdf = b_fu * (u2 - u) + b_w * (f2 - wf)
        bdr = b_ru * (u2 - u) + b_w * (r2 - wr)
        d1u = G[0] - f_u - afu * bdf - aru * bdr
        d1f = G[1] - f_f - aff * bdf - arf * bdr
        d1r = G[2] - f_r - afr * bdf - arr * bdr
        # stage 3
        kf = 0.5 * h * h * qf3 * (b_fu * d1u + b_w * d1f)
        kr = 0.5 * h * h * qr3 * (b_ru * d1u + b_w * d1r)
        u3 = u2 + 0.5 * h * d1u + kf * afu + kr * aru
        f3 = f2 + 0.5 * h * d1f + kf * aff + kr * arf
        r3 = r2 + 0.5 * h * d1r + kf * afr + kr * arr
        G = _hc_f(
            u3, f3, r3, Tfm, Trm,
            m, a, b, hcg, g, R_e, I_f, I_r, ug, c1f, c2f, c3f, c1r, c2r, c3r,
        )  # fmt: skip
        changed = changed or G[12] != held
        bdf = b_fu * (u3 - u) + b_w * (f3 - wf)
        bdr = b_ru * (u3 - u) + b_w * (r3 - wr)
        d2u = G[0] - f_u - afu * bdf - aru * bdr
        d2f = G[1] - f_f - aff * bdf - arf * bdr
        d2r = G[2] - f_r - afr * bdf - arr * bdr
        # stage 4
        kf = h * h * (pf2 * bf0 + 2.0 * pf3 * (b_fu * d2u + b_w * d2f))
        kr = h * h * (pr2 * br0 + 2.0 * pr3 * (b_ru * d2u + b_w * d2r))
        u4 = u + h * (f_u + d2u) + kf * afu + kr * aru
        f4 = wf + h * (f_f + d2f) + kf * aff + kr * arf
        r4 = wr + h * (f_r + d2r) + kf * afr + kr * arr
        G = _hc_f(
            u4, f4, r4, Tfe, Tre,
            m, a, b, hcg, g, R_e, I_f, I_r, ug, c1f, c2f, c3f, c1r, c2r, c3r,
        )  # fmt: skip
        changed = changed or G[12] != held
        bdf = b_fu * (u4 - u) + b_w * (f4 - wf)
        bdr = b_ru * (u4 - u) + b_w * (r4 - wr)
        d3u = G[0] - f_u - afu * bdf - aru * bdr
        d3f = G[1] - f_f - aff * bdf - arf * bdr
        d3r = G[2] - f_r - afr * bdf - arr * bdr
        # new state
        eu, ef, er = 2.0 * (d1u + d2u) - d3u, 2.0 * (d1f + d2f) - d3f, 2.0 * (d1r + d2r) - d3r
        fu, ff, fr = d3u - d1u - d2u, d3f - d1f - d2f, d3r - d1r - d2r
        kf = h * h * (pf2 * bf0 + pf3 * (b_fu * eu + b_w * ef) + 4.0 * pf4 * (b_fu * fu + b_w * ff))
        kr = h * h * (pr2 * br0 + pr3 * (b_ru * eu + b_w * er) + 4.0 * pr4 * (b_ru * fu + b_w * fr))
        un = u + h * (f_u + 0.5 * eu + (2.0 / 3.0) * fu) + kf * afu + kr * aru
        wfn = wf + h * (f_f + 0.5 * ef + (2.0 / 3.0) * ff) + kf * aff + kr * arf
        wrn = wr + h * (f_r + 0.5 * er + (2.0 / 3.0) * fr) + kf * afr + kr * arr
        if wfn < 0.0:
            wfn = 0.0
        if wrn < 0.0:
            wrn = 0.0
        if un < 0.0:
            un = 0.0
        Je = _hc_f(
            un, wfn, wrn, Tfe, Tre,
            m, a, b, hcg, g, R_e, I_f, I_r, ug, c1f, c2f, c3f, c1r, c2r, c3r,
        )  # fmt: skip
        sfe = Je[3] * Je[9] + Je[4] * Je[11]
        sre = Je[6] * Je[10] + Je[8] * Je[11]
        moved = max(abs(sfe - sf), abs(sre - sr)) * h
        if h > ETD_H_MIN * (1.0 + 1e-9) and (moved > ETD_TAU or changed or Je[12] != held):
            if moved > ETD_TAU:
                h = max(h * max(0.2, 0.9 * math.sqrt(ETD_TAU / moved)), ETD_H_MIN)
            else:  # a wheel locks (or is released) within the sub-step: find it to ETD_H_MIN
                h = max(0.25 * h, ETD_H_MIN)
            continue
        t += h
        s += h / 6.0 * (u + 2.0 * u2 + 2.0 * u3 + u4)
        u, wf, wr = un, wfn, wrn
        J = Je
        h = min(h_base, h * min(2.0, 0.9 * math.sqrt(ETD_TAU / max(moved, 1e-12))))
    out[0] = u
    out[1] = wf
    out[2] = wr
    out[3] = _act_nb(Tf0, cf, tau, R, dt)
    out[4] = _act_nb(Tr0, cr, tau, R, dt)
    out[5] = s


@numba.njit(cache=True)
def qc_advance(state, cmd, dt, n_sub, p, out, method):
    """One quarter-car control period into ``out`` with integrator ``method`` (0 RK4 with
    ``n_sub`` sub-steps, bit-for-bit ``wheel_slip._qc_step_into``; 1 ETDRK4-B, base sub-step
    ``dt / n_sub``)."""
    if method == 1:
        _qc_etd_period(state, cmd, dt, n_sub, p, out)
    else:
        _qc_step_into(state, cmd, dt, n_sub, p, out)


@numba.njit(cache=True)
def hc_advance(state, cf, cr, dt, n_sub, p, out, method):
    """One half-car control period (as :func:`qc_advance`; commands front ``cf``, rear ``cr``)."""
    if method == 1:
        _hc_etd_period(state, cf, cr, dt, n_sub, p, out)
    else:
        _hc_step_into(state, cf, cr, dt, n_sub, p, out)


@numba.njit(cache=True)
def qc_rollout(x0, cmds, dt, n_sub, p, method):
    """Open-loop quarter-car rollout: ``cmds`` (K,) held per period; states (K+1, 4)."""
    K = cmds.shape[0]
    traj = np.empty((K + 1, 4))
    traj[0, :] = x0
    for k in range(K):
        qc_advance(traj[k], cmds[k], dt, n_sub, p, traj[k + 1], method)
    return traj


@numba.njit(cache=True)
def hc_rollout(x0, cmds, dt, n_sub, p, method):
    """Open-loop half-car rollout: ``cmds`` (K, 2); states (K+1, 6)."""
    K = cmds.shape[0]
    traj = np.empty((K + 1, 6))
    traj[0, :] = x0
    for k in range(K):
        hc_advance(traj[k], cmds[k, 0], cmds[k, 1], dt, n_sub, p, traj[k + 1], method)
    return traj

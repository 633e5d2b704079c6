"""Linear 3-DoF lateral–yaw–roll truck model for MPC design (specs/truck-rollover.md §3.1–§3.2).

State x = [v_y, Y, ψ̇, ψ, φ̇, φ] (m/s, m, rad/s, rad, rad/s, rad), input u = [δ_r, ρ_rl, ρ_rr]
(rad, N, N; ρ = rear brake force, yaw moment (t_w/2)(ρ_rl − ρ_rr), spec §4.1 A10), measured
disturbance δ_f (rad), outputs y = [Y, LTR].  Constant v_x, linear tires (axle stiffnesses
C_f, C_r), I_xz neglected, with the sign fixes A2 (+C_r δ_r in Eq. 17), A3, A5 (J_eq = I_xx +
m h²), A12 (Ẏ = v_y + v_x ψ) and A13 (state-only LTR row by default).

The model is built from its mass-matrix form

    m v̇_y − m_r h φ̈ = ΣF_y − m v_x ψ̇
    I_zz ψ̈          = l_f F_yf − l_r F_yr + (t_w/2)(ρ_rl − ρ_rr)
    (I_xx + m_r h²) φ̈ − m_r h v̇_y = (m_r g h − k_φ) φ − b_φ φ̇ + m_r h v_x ψ̇

with ``m_r`` the mass that rolls.  ``roll_mass="total"`` (m_r = m) reproduces the paper's printed
Eqs. 17–19 exactly (spec §5.3: "the linear model uses m in place of m_s"); the default
``"sprung"`` (m_r = m_s) is the linearization of the nonlinear plant of :mod:`vehgym.models.truck`,
whose steady roll it matches (the paper's lumping overstates roll by ~14 % on the placeholder
vehicle).  Deviation documented in the README.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .truck_params import TruckParams

__all__ = ["LinearTruckModel", "linear_truck_model", "load_inputs", "LIN_STATE_NAMES"]

LIN_STATE_NAMES = ("v_y", "Y", "yaw_rate", "psi", "roll_rate", "phi")


@dataclass(frozen=True)
class LinearTruckModel:
    """Continuous-time ẋ = A x + B u + B_d δ_f, y = C x + D u + D_d δ_f (SI units)."""

    A: np.ndarray
    B: np.ndarray
    B_d: np.ndarray
    C: np.ndarray
    D: np.ndarray
    D_d: np.ndarray
    v_x: float

    def steady_state(self, delta_f: float, u: np.ndarray | None = None) -> np.ndarray:
        """Steady (v_y, ψ̇, φ̇, φ) for constant inputs; Y and ψ are integrators (returned as 0)."""
        u = np.zeros(self.B.shape[1]) if u is None else np.asarray(u, float)
        idx = [0, 2, 4, 5]  # rows/cols without the Y and ψ integrators
        Ar = self.A[np.ix_(idx, idx)]
        rhs = -(self.B[idx] @ u + self.B_d[idx, 0] * delta_f)
        xs = np.zeros(6)
        xs[idx] = np.linalg.solve(Ar, rhs)
        return xs


def linear_truck_model(
    p: TruckParams, v_x: float, roll_mass: str = "sprung", ltr_feedthrough: bool = False
) -> LinearTruckModel:
    """Build the §3.2 model at speed ``v_x`` (m/s) for parameters ``p`` (controllers: nominal)."""
    if v_x <= 0:
        raise ValueError(f"v_x must be > 0, got {v_x}")
    if roll_mass not in ("sprung", "total"):
        raise ValueError(f"roll_mass must be 'sprung' or 'total', got {roll_mass!r}")
    m, h, g = p.m, p.h, p.g
    mr = p.m_s if roll_mass == "sprung" else p.m
    Cf, Cr, lf, lr = p.C_f, p.C_r, p.l_f, p.l_r
    k, b = p.k_phi, p.b_phi
    # ΣF_y and the yaw moment of the linear tires as rows over (v_y, ψ̇) and inputs (δ_r, δ_f).
    fy_x = np.array([-(Cf + Cr) / v_x, (Cr * lr - Cf * lf) / v_x])  # per (v_y, ψ̇)
    mz_x = np.array([(Cr * lr - Cf * lf) / v_x, -(Cf * lf**2 + Cr * lr**2) / v_x])
    # Mass matrix over (v̇_y, ψ̈, φ̈) and right-hand side over x = [v_y, Y, ψ̇, ψ, φ̇, φ].
    M = np.array([[m, 0.0, -mr * h], [0.0, p.I_zz, 0.0], [-mr * h, 0.0, p.I_xx + mr * h * h]])
    K = np.zeros((3, 6))
    K[0, 0], K[0, 2] = fy_x[0], fy_x[1] - m * v_x
    K[1, 0], K[1, 2] = mz_x
    K[2, 2], K[2, 4], K[2, 5] = mr * h * v_x, -b, mr * g * h - k
    Bu = np.zeros((3, 3))
    Bu[0, 0] = Cr  # δ_r (fix A2: same sign as δ_f)
    Bu[1, 0] = -Cr * lr
    Bu[1, 1], Bu[1, 2] = p.t_w / 2, -p.t_w / 2  # ρ_rl, ρ_rr (A10)
    Bdd = np.array([[Cf], [Cf * lf], [0.0]])
    Minv = np.linalg.inv(M)
    acc_x, acc_u, acc_d = Minv @ K, Minv @ Bu, Minv @ Bdd
    A = np.zeros((6, 6))
    B = np.zeros((6, 3))
    Bd = np.zeros((6, 1))
    for row, acc in ((0, 0), (2, 1), (4, 2)):
        A[row] = acc_x[acc]
        B[row] = acc_u[acc]
        Bd[row] = acc_d[acc]
    A[1, 0], A[1, 3] = 1.0, v_x  # Ẏ = v_y + v_x ψ (A12)
    A[3, 2] = 1.0
    A[5, 4] = 1.0
    # LTR (Eq. 14 with m(a_y − h φ̈) = ΣF_y, spec §3.2): state part; feedthrough optional (A13).
    mass_ltr = p.m_s if p.ltr_mass_sprung else p.m_u
    c = 2.0 / (m * g * p.t_w)
    w = p.h_u * mass_ltr / m
    C = np.zeros((2, 6))
    C[0, 1] = 1.0
    C[1, 0], C[1, 2], C[1, 4], C[1, 5] = c * w * fy_x[0], c * w * fy_x[1], c * b, c * k
    D = np.zeros((2, 3))
    Dd = np.zeros((2, 1))
    if ltr_feedthrough:
        D[1, 0] = c * w * Cr
        Dd[1, 0] = c * w * Cf
    return LinearTruckModel(A, B, Bd, C, D, Dd, float(v_x))


def load_inputs(p: TruckParams, roll_mass: str = "sprung") -> np.ndarray:
    """(6, 3) continuous input columns of an external lateral force F_y (N, at the CG), yaw
    moment M_z (N m) and roll moment M_x (N m) on the state [v_y, Y, ψ̇, ψ, φ̇, φ].

    They enter the right-hand sides of the lateral, yaw and roll rows of the mass-matrix form
    above, as the side wind does in the plant (spec §2.2 Eqs. 2–3: F_w, M_w); independent of v_x.
    """
    if roll_mass not in ("sprung", "total"):
        raise ValueError(f"roll_mass must be 'sprung' or 'total', got {roll_mass!r}")
    mr = p.m_s if roll_mass == "sprung" else p.m
    h = p.h
    M = np.array([[p.m, 0.0, -mr * h], [0.0, p.I_zz, 0.0], [-mr * h, 0.0, p.I_xx + mr * h * h]])
    acc = np.linalg.inv(M)  # columns: unit F_y, M_z, M_x
    B = np.zeros((6, 3))
    B[[0, 2, 4]] = acc
    return B

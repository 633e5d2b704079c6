"""The paper's linear lateral model (4) and its exact zero-order-hold discretisation (10).

State order ``x = [e_y, v_y, e_ψ, ψ̇, δ]`` (m, m/s, rad, rad/s, rad): the order of the printed
Q, K, P and of constraint list (25), **not** the order the paper's text declares (spec READ
FIRST #1, §7 A2).  Input ``u = δ̇`` (rad/s), disturbance ``w = γ`` (road curvature, 1/m).

Continuous model (spec §2.3, Eqs. (1)–(4), without the printed factor 2 — READ FIRST #2, A3)::

    ė_y = −v_y + v_x e_ψ                                              (1d)
    m v̇_y = −m v_x ψ̇ + F_yf + F_yr                                   (1a)
    ė_ψ = v_x γ − ψ̇                                                   (1c), (1e)
    J_z ψ̈ = l_f F_yf − l_r F_yr                                       (1b)
    δ̇ = u                                                              (augmented integrator)

with the linear tires F_yf = C_f (δ − (v_y + l_f ψ̇)/v_x), F_yr = −C_r (v_y − l_r ψ̇)/v_x
(Eqs. (2)–(3)).  Signs: e_ψ = ψ_des − ψ and e_y is the path's offset relative to the vehicle
(spec §2.1 [INFER]); these are the signs that reproduce the printed K and P.

Discretisation: exact ZOH of the augmented [A | B E] (the curvature is held over a sample too,
spec §2.4 [INFER]), via the matrix exponential.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .lateral_params import STATE_NAMES, LateralParams

__all__ = [
    "LateralLinearModel",
    "DiscreteLateralModel",
    "lateral_linear_model",
    "continuous_matrices",
    "zoh",
    "STATE_NAMES",
]


def continuous_matrices(p: LateralParams, v_x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (5×5), B (5×1), E (5×1)) of model (4) at speed ``v_x`` (m/s), spec §2.3 / §10."""
    if not (np.isfinite(v_x) and v_x > 0):
        raise ValueError(f"v_x must be a positive finite speed in m/s, got {v_x!r}")
    m, Jz, lf, lr, Cf, Cr = p.m, p.I_z, p.l_f, p.l_r, p.C_f, p.C_r
    A = np.zeros((5, 5))
    A[0, 1] = -1.0  # ė_y = −v_y + v_x e_ψ (1d)
    A[0, 2] = v_x
    A[1, 1] = -(Cf + Cr) / (m * v_x)
    A[1, 3] = -v_x - (Cf * lf - Cr * lr) / (m * v_x)
    A[1, 4] = Cf / m
    A[2, 3] = -1.0  # ė_ψ = v_x γ − ψ̇ (1c)
    A[3, 1] = -(Cf * lf - Cr * lr) / (Jz * v_x)
    A[3, 3] = -(Cf * lf**2 + Cr * lr**2) / (Jz * v_x)
    A[3, 4] = Cf * lf / Jz
    B = np.zeros((5, 1))
    B[4, 0] = 1.0  # δ̇ = u
    E = np.zeros((5, 1))
    E[2, 0] = v_x  # ψ̇_des = v_x γ (1e)
    return A, B, E


def zoh(
    A: np.ndarray, B: np.ndarray, E: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact zero-order-hold (A_d, B_d, E_d) of ẋ = A x + B u + E w over ``dt`` seconds."""
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite time in s, got {dt!r}")
    n, nu, nw = A.shape[0], B.shape[1], E.shape[1]
    M = np.zeros((n + nu + nw, n + nu + nw))
    M[:n, :n] = A
    M[:n, n : n + nu] = B
    M[:n, n + nu :] = E
    Phi = expm(M * dt)
    return Phi[:n, :n], Phi[:n, n : n + nu], Phi[:n, n + nu :]


@dataclass(frozen=True)
class DiscreteLateralModel:
    """x⁺ = A_d x + B_d u + E_d w at sample time ``dt`` (s), speed ``v_x`` (m/s), Eq. (10)."""

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    dt: float
    v_x: float

    def step(self, x: np.ndarray, u: float | np.ndarray, w: float | np.ndarray) -> np.ndarray:
        """One step; ``x`` may be batched on axis 0 (shape (..., 5)), ``u``, ``w`` broadcast."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)[..., None]
        w = np.asarray(w, dtype=float)[..., None]
        return x @ self.A.T + u * self.B[:, 0] + w * self.E[:, 0]


@dataclass(frozen=True)
class LateralLinearModel:
    """Continuous ẋ = A x + B u + E w of model (4) at speed ``v_x`` (m/s)."""

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    v_x: float
    state_names: tuple[str, ...] = STATE_NAMES

    def discretize(self, dt: float) -> DiscreteLateralModel:
        """Exact ZOH discretisation at sample time ``dt`` (s), spec §2.4."""
        Ad, Bd, Ed = zoh(self.A, self.B, self.E, dt)
        return DiscreteLateralModel(Ad, Bd, Ed, float(dt), self.v_x)

    def steady_state(self, gamma: float) -> np.ndarray:
        """Steady cornering state on constant curvature ``gamma`` (1/m) with e_y = 0, u = 0.

        Solves A x + E γ = 0 for (v_y, e_ψ, ψ̇, δ) with ψ̇ = v_x γ (spec §2.5 [INFER]); e_y is free
        (an integrator) and set to 0.
        """
        A = self.A
        # Unknowns z = [v_y, e_ψ, ψ̇, δ]; equations: rows e_y, v_y, e_ψ, ψ̇ of A x + E γ = 0.
        M = A[:4, 1:]
        rhs = -self.E[:4, 0] * gamma
        z = np.linalg.solve(M, rhs)
        return np.concatenate([[0.0], z])


def lateral_linear_model(p: LateralParams, v_x: float) -> LateralLinearModel:
    """Model (4) for parameters ``p`` (controllers pass the nominal ones) at speed ``v_x`` (m/s)."""
    A, B, E = continuous_matrices(p, v_x)
    return LateralLinearModel(A, B, E, float(v_x))

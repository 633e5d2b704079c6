"""LQ design of ``LateralTracking-v0`` (spec §3.1, §3.3, §10) and the paper's clipped-LQR baseline.

``lqr_design`` reproduces the paper's terminal cost P (DARE (21)) and gain K (u = K x, closed
loop A_d + B_d K) from model (4), ZOH at T_s, and the weights Q = diag(40, 1, 1, 1, 20), R = 2
in the state order [e_y, v_y, e_ψ, ψ̇, δ] (spec READ FIRST #1).  Nothing is pasted: at 75 km/h
and 25 ms the result equals the printed K = [3.6538, −0.5135, 27.9792, −1.5585, −14.6065] to
4 decimals (tests/test_lateral_linear.py); at other speeds the same code gives that speed's K, P.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import solve_discrete_are

from ..models.lateral_linear import DiscreteLateralModel, lateral_linear_model
from ..models.lateral_params import LateralParams
from .base import Controller

__all__ = ["PAPER_Q", "PAPER_R", "lqr_design", "paper_lqr", "ClippedLQR"]

#: Stage weights of Problem 1, spec §3.1 / §10, order [e_y, v_y, e_ψ, ψ̇, δ].
PAPER_Q = np.diag([40.0, 1.0, 1.0, 1.0, 20.0])
PAPER_R = np.array([[2.0]])


def lqr_design(
    model: DiscreteLateralModel, Q: np.ndarray = PAPER_Q, R: np.ndarray = PAPER_R
) -> tuple[np.ndarray, np.ndarray]:
    """(K (1×5), P (5×5)): DARE solution P (Eq. (21)) and K = −(R + BᵀPB)⁻¹BᵀPA (u = K x)."""
    A, B = model.A, model.B
    P = solve_discrete_are(A, B, Q, R)
    K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return K, P


def paper_lqr(
    params: LateralParams | None = None, v_x: float = 75.0 / 3.6, dt: float = 0.025
) -> tuple[np.ndarray, np.ndarray, DiscreteLateralModel]:
    """(K, P, discrete model) at speed ``v_x`` (m/s) and sample time ``dt`` (s) with the paper's Q, R."""
    model = lateral_linear_model(params or LateralParams(), v_x).discretize(dt)
    K, P = lqr_design(model)
    return K, P, model


class ClippedLQR(Controller):
    """The paper's baseline (spec §3.3): u = K x with the LQ gain of the nominal model at the
    env's speed and sample time, clipped to |δ̇| ≤ δ̇_max.  No curvature feedforward (the paper's
    LQR has none: a constant γ leaves the steady offset e_y = 29.31 γ, spec §2.5)."""

    name = "lqr-clipped"
    env_ids = ("LateralTracking-v0",)

    def reset(self, env: Any) -> None:
        super().reset(env)
        u = self.env
        self.K, self.P, self.model = paper_lqr(u.model.nominal, u.v_x, u.dt)
        self._k = self.K[0].copy()
        self._scale = 1.0 / u.delta_rate_max

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = float(self._k @ obs[:5]) * self._scale
        return np.array([min(max(a, -1.0), 1.0)], dtype=np.float32)

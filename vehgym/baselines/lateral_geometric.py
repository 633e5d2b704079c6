"""A Stanley-type geometric path tracker for ``LateralTracking-v0`` (the practitioner's first try).

Not in the paper (spec §3.3: no PID, pure-pursuit or Stanley baselines appear); the classical
reference of issue 9.  Hoffmann, Tomlin, Montemerlo, Thrun, "Autonomous Automobile Trajectory
Tracking for Off-Road Driving" (ACC 2007), in the paper's signs (e_y: path offset relative to the
vehicle, e_ψ = ψ_des − ψ, both > 0 ask for a left steer)::

    e_front = e_y + l_f sin e_ψ                        (offset of the front axle from the path)
    δ_ref   = δ_ff(γ_ahead) + e_ψ + atan(k e_front / (v_x + v_soft)) + k_yaw (v_x γ − ψ̇)
    δ̇       = clip((δ_ref − δ) / τ, ±δ̇_max)

with the kinematic feedforward δ_ff = (L + K_us v_x²) γ (L wheelbase, K_us the nominal
understeer gradient) on the curvature previewed ``lookahead`` s ahead, which compensates for the
slow steering-rate limit.  Because the actuator is a rate, the steering-angle reference is
tracked by a first-order loop of time constant τ.  Gains were picked on the paper scenario by a
coarse grid (k ∈ {0.5, 1, 2, 4}, lookahead ∈ {0, 0.3, 0.6} s, τ ∈ {0.05, 0.1, 0.2} s,
k_yaw ∈ {0, 0.1} s): the chosen set keeps every §2.6 bound there (peak |x_i| / bound_i = 0.64)
with RMS e_y = 0.04 m.  The law knows nothing about the constraints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import Controller

__all__ = ["StanleyGains", "StanleyController"]


@dataclass(frozen=True)
class StanleyGains:
    k: float = 2.0  # 1/s, cross-track gain (atan(k e / v))
    v_soft: float = 1.0  # m/s, softening speed
    k_yaw: float = 0.1  # s, yaw-rate damping gain on (v_x γ − ψ̇)
    tau: float = 0.1  # s, time constant of the steering-angle loop
    lookahead: float = 0.3  # s, preview time of the feedforward curvature


class StanleyController(Controller):
    """Stanley cross-track + heading law with curvature feedforward, rate-limited steering."""

    name = "stanley"
    env_ids = ("LateralTracking-v0",)

    def __init__(self, gains: StanleyGains | None = None) -> None:
        super().__init__()
        self.gains = gains or StanleyGains()

    def reset(self, env: Any) -> None:
        super().reset(env)
        u = self.env
        p = u.model.nominal
        self._lf = p.l_f
        self._vx = u.v_x
        self._L_eff = p.wheelbase + p.understeer_gradient() * u.v_x**2
        self._dr = u.delta_rate_max
        idx = u.obs_index
        self._i_gamma = idx["gamma"]
        self._i_prev0 = idx["gamma_preview_1"]
        n_prev = u.preview_points
        j = int(round(self.gains.lookahead / (u.dt * u.preview_stride)))
        self._j_ff = min(max(j, 0), n_prev - 1)

    def act(self, obs: np.ndarray) -> np.ndarray:
        g = self.gains
        e_y, _, e_psi, r, delta = obs[:5]
        gamma = obs[self._i_gamma]
        gamma_ff = obs[self._i_prev0 + self._j_ff]
        e_front = e_y + self._lf * math.sin(e_psi)
        delta_ref = (
            self._L_eff * gamma_ff
            + e_psi
            + math.atan(g.k * e_front / (self._vx + g.v_soft))
            + g.k_yaw * (self._vx * gamma - r)
        )
        rate = (delta_ref - delta) / g.tau
        a = rate / self._dr
        return np.array([min(max(a, -1.0), 1.0)], dtype=np.float32)

"""A cascaded feedback baseline for TruckRollover-v0 (no model, no optimization).

Rear steer, from the observation only:

1. course reference χ_d = −k_e (Y − Y_ref) − k_v v_e, clipped to ±χ_max, with the course
   χ = ψ + atan(v_y / v_x) (the direction of travel; the crab heading ψ ≈ −β is free, spec §9);
2. yaw-rate reference r_d = k_χ (χ_d − χ), clipped to ±ρ μ g / v_x (paper Eq. 8) and shrunk as
   |LTR| approaches the band, so the lane change slows down instead of lifting wheels;
3. δ_r = δ_f + k_r (ψ̇ − r_d): steering the rear with the front cancels the driver's steer step
   in steady state (the crab of spec §9), and a positive δ_r yaws the truck to the right
   (yaw row of spec §3.2: −C_r l_r δ_r), so the feedback sign is +.

Rear differential braking (spec §4.1, Eqs. 28–29): only above the yaw-stability bound, brake the
rear wheel on the side that opposes the yaw rate (ψ̇ > 0: right rear), proportionally to the
excess.  Gains were tuned on the paper scenario (see ``benchmarks/sweep_truck_feedback.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import Controller

__all__ = ["TruckFeedbackController", "TruckFeedbackGains"]


@dataclass(frozen=True)
class TruckFeedbackGains:
    k_e: float = 0.05  # rad/m, course per lateral error
    k_ve: float = 0.0  # rad/(m/s), course per lateral velocity error (unused by default)
    chi_max: float = 0.25  # rad, largest course angle asked for
    k_chi: float = 1.5  # 1/s, yaw rate per course error
    yaw_fraction: float = 0.8  # of mu g / v_x
    ltr_soft: float = 0.5  # |LTR| where the yaw-rate reference starts shrinking
    ltr_hard: float = 0.85  # |LTR| where it reaches zero
    k_r: float = 1.0  # s, rear steer per yaw-rate error
    k_brake: float = 4.0  # normalized brake per rad/s of yaw rate above the bound


class TruckFeedbackController(Controller):
    """Cascaded course / yaw-rate / rear-steer feedback with yaw-gated differential braking."""

    name = "feedback"
    env_ids = ("TruckRollover-v0",)

    def __init__(self, gains: TruckFeedbackGains | None = None) -> None:
        super().__init__()
        self.gains = gains or TruckFeedbackGains()

    def reset(self, env) -> None:
        super().reset(env)
        self._i = env.unwrapped.obs_index
        self._dr_max = env.unwrapped.delta_r_max
        self._mu_g = env.unwrapped.model.nominal.mu * env.unwrapped.model.nominal.g

    def act(self, obs: np.ndarray) -> np.ndarray:
        g, i = self.gains, self._i
        vx = max(float(obs[i["v_x"]]), 1.0)
        r = float(obs[i["yaw_rate"]])
        chi = float(obs[i["psi"]]) + math.atan(float(obs[i["v_y"]]) / vx)
        e = float(obs[i["lateral_error"]])
        ltr = abs(float(obs[i["ltr"]]))
        chi_d = float(np.clip(-g.k_e * e, -g.chi_max, g.chi_max))
        r_lim = g.yaw_fraction * self._mu_g / vx
        shrink = float(np.clip((g.ltr_hard - ltr) / (g.ltr_hard - g.ltr_soft), 0.0, 1.0))
        r_d = float(np.clip(g.k_chi * (chi_d - chi), -r_lim, r_lim)) * shrink
        delta_r = float(obs[i["delta_f"]]) + g.k_r * (r - r_d)
        excess = abs(r) - self._mu_g / vx
        brake = float(np.clip(g.k_brake * excess, 0.0, 1.0)) if excess > 0 else 0.0
        a = np.zeros(3, dtype=np.float32)
        a[0] = np.clip(delta_r / self._dr_max, -1.0, 1.0)
        if brake > 0:
            a[2 if r > 0 else 1] = brake
        a[1:] = np.where(a[1:] > 0, a[1:], -1.0)  # release: any non-positive value is "no brake"
        return a

"""The shared stage cost of ``TruckRollover-v0`` (reward = minus this, scaled; the MPC minimizes it).

Spec §3.4 (Eq. 23): ‖y − r‖²_{S_q} + ‖Δu‖²_{S_r} with y = [Y, LTR], r = [Y_ref, 0]; the weights of
Table 2 are lost (§8 A7), so the defaults are the spec's [GUESS] S_q = diag(1, 10) on (Y in m,
LTR) and S_r = diag(0.1, 1e-8, 1e-8) on (Δδ_r in rad per step, Δρ in N per step, ρ = T_b / r_w,
§4.1 A10).  The soft LTR band (the MPC's soft output constraint) adds
``band_weight * max(0, |LTR| − ltr_band)²``, and braking itself costs ``u_rho * ρ²`` per side:
the plant's driver holds speed, so without this term a policy can brake continuously to slow
the truck below the driver's set speed (the first PPO agent did, at ~16 kN m); the MPC's input
weight R_u on ρ is the same term (``TruckMPCDesign.r_rho`` = 1e-2 per kN² = 1e-8 per N²).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numba
import numpy as np

from ..models._jit import NO_REFCOUNT

__all__ = ["COST_FIELDS", "TruckCostWeights", "stage_cost_kernel"]

#: Order of the cost weights in the kernel's weight vector (TruckCostWeights field names).
COST_FIELDS = (
    "q_y",
    "q_ltr",
    "r_delta_r",
    "r_rho",
    "u_rho",
    "ltr_band",
    "band_weight",
    "cost_scale",
    "cost_cap",
    "lift_penalty",
)


@numba.njit(cache=True, **NO_REFCOUNT)
def stage_cost_kernel(w, lateral_error, ltr, d_delta_r, d_rho_rl, d_rho_rr, rho_rl, rho_rr):
    """Unscaled stage cost ℓ with the weights ``w`` in :data:`COST_FIELDS` order (compiled, so
    the env's step kernel and :meth:`TruckCostWeights.stage_cost` share one definition)."""
    over = abs(ltr) - w[5]
    c = (
        w[0] * lateral_error**2
        + w[1] * ltr**2
        + w[2] * d_delta_r**2
        + w[3] * (d_rho_rl**2 + d_rho_rr**2)
        + w[4] * (rho_rl**2 + rho_rr**2)
    )
    if over > 0:
        c += w[6] * over * over
    return c


@dataclass(frozen=True)
class TruckCostWeights:
    """Stage-cost weights and reward scaling of TruckRollover-v0 (physical units)."""

    q_y: float = 1.0  # 1/m^2, lateral position error (S_q[0])
    q_ltr: float = 10.0  # LTR^2 (S_q[1])
    r_delta_r: float = 0.1  # 1/rad^2, rear-steer move per step (S_r[0])
    r_rho: float = 1e-8  # 1/N^2, rear brake-force move per step, each side (S_r[1:])
    u_rho: float = 1e-8  # 1/N^2, rear brake force itself, each side (the MPC's R_u on ρ)
    ltr_band: float = 0.8  # |LTR| above which the soft-constraint penalty starts (spec §3.5)
    band_weight: float = 1000.0
    cost_scale: float = 100.0  # reward = -cost / cost_scale: a 10 m error costs -1 per step
    cost_cap: float = 5.0  # per-step scaled cost cap (and per remaining step at termination)
    lift_penalty: float = 1.0  # extra per-step penalty while a side's wheels are lifted

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(
                    f"TruckCostWeights.{f.name} must be a finite number >= 0, got {v!r}"
                )
        if self.cost_scale <= 0 or self.cost_cap <= 0:
            raise ValueError("cost_scale and cost_cap must be > 0")
        if not 0 < self.ltr_band <= 1:
            raise ValueError(f"ltr_band must be in (0, 1], got {self.ltr_band}")

    def stage_cost(
        self,
        lateral_error: float,
        ltr: float,
        d_delta_r: float,
        d_rho_rl: float,
        d_rho_rr: float,
        rho_rl: float = 0.0,
        rho_rr: float = 0.0,
    ) -> float:
        """Unscaled stage cost ℓ (dimensionless): tracking + LTR + input moves + braking + LTR band.

        Brake forces ρ and their moves in N (ρ = T_b / r_w), steer moves in rad per step.
        """
        return float(
            stage_cost_kernel(
                self.as_vector(), lateral_error, ltr, d_delta_r, d_rho_rl, d_rho_rr, rho_rl, rho_rr
            )
        )

    def as_vector(self) -> np.ndarray:
        """The weights in :data:`COST_FIELDS` order (for the compiled kernels)."""
        return np.array([float(getattr(self, f)) for f in COST_FIELDS])

    @property
    def max_step_penalty(self) -> float:
        """The most a single step can cost (capped cost plus lift penalty), per step."""
        return self.cost_cap + self.lift_penalty

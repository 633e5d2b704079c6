"""Tracking-level MPC of the formation paper (spec §4.5, Eqs. 31–34), one per vehicle.

specs/platoon-formation.md §2.2–2.3 and §4.5.  Each vehicle tracks the planner's references
y* = [v_x*, γ*] (Fig. 3 signal III) with a linear time-varying MPC obtained by successive
linearisation of a 3-DOF single-track model with linear tires (Eqs. 13–17), horizons
H_p = 4, H_c = 2, on :class:`vehgym.baselines.linear_mpc.LinearMPC` (DAQP).

Design model (continuous; the only parameters it reads are the env's *nominal* ones)::

    x = [v_x, v_y, γ, a, δ_prev]          u = [a_cmd, δ]
    α_f = δ − (v_y + l_f γ)/v_x,  α_r = (l_r γ − v_y)/v_x      (Eq. 14, rear sign fixed, §8.2)
    F_yf = 2 C_f α_f,  F_yr = 2 C_r α_r                         (per-tire C, two tires per axle)
    v̇_x = γ v_y + a − F_yf sin δ / M − F_R / M
    v̇_y = −γ v_x + (F_yf cos δ + F_yr)/M
    γ̇   = (l_f F_yf cos δ − l_r F_yr)/I_z
    ȧ   = (a_cmd − a)/τ                                          (powertrain lag)
    F_R = M g k_r + ½ k_d S_d ρ v_x²                              (rolling + drag, §2.2)

Deviation from the paper's input vector (documented): Platoon-v0 is a single-track plant whose
formation action per vehicle is [commanded acceleration, steering angle] (its model has no four
wheel forces), so the MPC's inputs are u = [a_cmd, δ] instead of [F_x1..F_x4, δ]; the
differential-force yaw moment (l_t/2)(F_xr − F_xl) of Eq. (13) does not exist in this plant.
The powertrain lag of the plant is modelled (state a) so the MPC sees the delay it must beat.

Linearisation (spec §2.3, §8 item 3): Jacobians of the corrected right-hand side by central
differences (:func:`vehgym.models.jacobian.central_jacobians`, never the printed a_i/b_i), at
(ς̄_k = ς(k), ū_k = u(k−1)); A_k = I + T J_x, B_k = T J_u, e_k = f̄(ς̄_k, ū_k) − A_k ς̄_k −
B_k ū_k (Eq. 17), frozen over the horizon.

Outputs: y = [v_x, γ, α_f, α_r].  v_x and γ are tracked (Eq. 31–32, weight P2); α_f, α_r carry
the ±5° slip constraints of (33) as soft bounds (LinearMPC's exact-penalty slack).  The slip
angles depend on δ, and LinearMPC's outputs have no input feed-through, so the state carries
δ_prev (δ_prev[k+1] = δ[k]) and y[k+1]'s slip angles use the steering applied over [k, k+1]:
the bound holds at the end of every sample.  1/v_x in α is frozen at the linearisation speed.

Increments (spec §8 item 14): the cumulative form u[k+i] = u[k+i−1] + Δu[k+i] (LinearMPC's
Δu formulation), held after H_c (Eq. 33); u(k) = u(k−1) + Δu*_k (Eq. 34).

Reference over the horizon: the planner's N_t = 4 roll-out (spec §4.5 "Reference over the
horizon", second option), so H_p = N_t.

Weights and bounds ([GUESS], spec §4.5): P2 = diag(1/(1 m/s)², 1/(0.05 rad/s)²),
Q2 = diag(1/(Δa_ref)², 1/(0.01 rad)²) with Δa_ref = 4 × 500 N / M (the spec's per-wheel force
increment in acceleration units); |Δa| ≤ 4 × 500 N / M per step, |Δδ| ≤ 0.01 rad per step,
|δ| ≤ 0.35 rad; |a_cmd| within the env's documented actuator limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..models.jacobian import central_jacobians
from .linear_mpc import LinearModel, LinearMPC, MPCConfig

__all__ = ["FormationVehicle", "FormationMPCDesign", "design_rhs", "TrackingMPC"]

NX = 5  # [v_x, v_y, γ, a, δ_prev]
NU = 2  # [a_cmd, δ]


@dataclass(frozen=True)
class FormationVehicle:
    """Nominal vehicle parameters the design model reads (Table 1, spec §5.1; SI units)."""

    M: float = 1723.0  # kg
    I_z: float = 4175.0  # kg m²
    l_f: float = 1.4  # m
    l_r: float = 1.6  # m
    C_f: float = 52700.0  # N/rad per tire
    C_r: float = 66900.0  # N/rad per tire
    k_r: float = 0.1  # rolling-resistance coefficient (as printed, spec §8 item 10)
    k_d: float = 0.018  # drag coefficient (as printed)
    S_d: float = 1.8  # m²
    rho: float = 1.206  # kg/m³
    g: float = 9.8  # m/s²
    tau: float = 0.1  # powertrain lag, s (the env's τ)
    resistance: bool = True  # F_R acts on the vehicle (False: the plant compensates it)

    def resistance_accel(self, vx: float) -> float:
        """F_R / M = g k_r + ½ k_d S_d ρ v_x² / M, m/s² (0 when ``resistance`` is False)."""
        if not self.resistance:
            return 0.0
        return self.g * self.k_r + 0.5 * self.k_d * self.S_d * self.rho * vx * vx / self.M


def design_rhs(x: np.ndarray, u: np.ndarray, p: FormationVehicle) -> np.ndarray:
    """ẋ of the design model (module docstring) at x = [v_x, v_y, γ, a, δ_prev], u = [a_cmd, δ]."""
    vx, vy, r, a = x[0], x[1], x[2], x[3]
    a_cmd, delta = u[0], u[1]
    vxs = max(vx, 1.0)
    alpha_f = delta - (vy + p.l_f * r) / vxs
    alpha_r = (p.l_r * r - vy) / vxs
    fyf = 2.0 * p.C_f * alpha_f
    fyr = 2.0 * p.C_r * alpha_r
    return np.array(
        [
            r * vy + a - fyf * math.sin(delta) / p.M - p.resistance_accel(vx),
            -r * vx + (fyf * math.cos(delta) + fyr) / p.M,
            (p.l_f * fyf * math.cos(delta) - p.l_r * fyr) / p.I_z,
            (a_cmd - a) / p.tau,
            0.0,  # δ_prev is a discrete delay, set in the discretisation below
        ]
    )


@dataclass(frozen=True)
class FormationMPCDesign:
    """Tracking-MPC parameters (spec §4.5, §5.2; [GUESS] where the paper gives none)."""

    T: float = 0.05  # s [paper §5.2]
    Hp: int = 4  # [paper]
    Hc: int = 2  # [paper]
    w_vx: float = 100.0  # 1/(m/s)² [GUESS; spec §4.5 suggests 1: measured too slow, see doc]
    w_yaw: float = 10.0 / 0.05**2  # 1/(rad/s)² [GUESS, spec §4.5 ratio scaled]
    da_step: float = 4 * 500.0 / 1723.0  # m/s² per sample: 4 wheels × 500 N / M [GUESS]
    ddelta_step: float = 0.01  # rad per sample [GUESS spec §4.5]
    delta_max: float = 0.35  # rad [GUESS spec §4.5]
    alpha_max: float = math.radians(5.0)  # slip-angle bound [paper §5.2]
    a_min: float = -6.0  # m/s², overridden by the env's actuator limits
    a_max: float = 3.0  # m/s², overridden by the env's actuator limits
    backend: str = "daqp"


class TrackingMPC:
    """LTV tracking MPC for one vehicle (rebuilt around the current state every step)."""

    def __init__(self, vehicle: FormationVehicle, design: FormationMPCDesign | None = None):
        self.vehicle = vehicle
        self.design = design or FormationMPCDesign()
        d = self.design
        am = d.alpha_max
        self._cfg = MPCConfig(
            Hp=d.Hp,
            Hc=d.Hc,
            Q=[d.w_vx, d.w_yaw, 0.0, 0.0],
            R_du=[1.0 / d.da_step**2, 1.0 / d.ddelta_step**2],
            u_min=[d.a_min, -d.delta_max],
            u_max=[d.a_max, d.delta_max],
            du_min=[-d.da_step, -d.ddelta_step],
            du_max=[d.da_step, d.ddelta_step],
            y_min=[-np.inf, -np.inf, -am, -am],
            y_max=[np.inf, np.inf, am, am],
            # exact penalty: 1 rad of slip over the bound costs like 1e3 rad/s of yaw error
            slack_l1=1e4,
            slack_l2=1e4,
            backend=d.backend,  # type: ignore[arg-type]
        )
        self.n_fallback = 0
        self.n_solves = 0
        self.last_slack = np.zeros(2)

    def linearize(self, x: np.ndarray, u_prev: np.ndarray) -> LinearModel:
        """Discrete LTV model (Eq. 17) at (x, u_prev): A = I + T J_x, B = T J_u, offset e."""
        T, p = self.design.T, self.vehicle
        Jx, Ju, _ = central_jacobians(
            lambda xx, uu, _d: design_rhs(xx, uu, p), x, u_prev, np.zeros(0)
        )
        A = np.eye(NX) + T * Jx
        B = T * Ju
        # δ_prev[k+1] = δ[k] (discrete delay state; its Euler row above is zero)
        A[4, :] = 0.0
        B[4, :] = [0.0, 1.0]
        f_next = x + T * design_rhs(x, u_prev, p)
        f_next[4] = u_prev[1]
        e = f_next - A @ x - B @ u_prev
        vx = max(float(x[0]), 1.0)
        C = np.array(
            [
                [1.0, 0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0, 0.0],
                [0.0, -1.0 / vx, -p.l_f / vx, 0.0, 1.0],  # α_f with δ over the last sample
                [0.0, -1.0 / vx, p.l_r / vx, 0.0, 0.0],  # α_r
            ]
        )
        return LinearModel(A=A, B=B, C=C, e=e)

    def step(
        self,
        x: np.ndarray,
        u_prev: np.ndarray,
        v_ref: np.ndarray,
        yaw_ref: np.ndarray,
        a_bounds: tuple[float, float] | None = None,
    ) -> np.ndarray:
        """u(k) = [a_cmd, δ] from the state x (NX,), u(k−1) and references (H_p,) each.

        ``a_bounds`` overrides (a_min, a_max) for this step (the env's actuator limits).
        """
        x = np.asarray(x, dtype=float).copy()
        x[4] = u_prev[1]
        model = self.linearize(x, np.asarray(u_prev, dtype=float))
        cfg = self._cfg
        mpc = LinearMPC(model, cfg)
        d = self.design
        R = np.zeros((d.Hp, 4))
        R[:, 0] = v_ref[: d.Hp]
        R[:, 1] = yaw_ref[: d.Hp]
        ub = None
        if a_bounds is not None:
            ub = (
                np.array([a_bounds[0], -d.delta_max]),
                np.array([a_bounds[1], d.delta_max]),
            )
        sol = mpc.solve(x, u_prev, R, u_bounds=ub)
        self.n_solves += 1
        self.n_fallback += int(sol.used_fallback)
        self.last_slack = np.asarray(sol.slack, dtype=float)
        return np.asarray(sol.u0, dtype=float)

"""Implicit MPC for TruckRollover-v0: active rear steering (``ars-mpc``) and ARS + rear
differential braking (``mpc``), specs/truck-rollover.md §3–§4.

Prediction model: the linear 3-DoF lateral–yaw–roll model of spec §3.1 (with fixes A2, A3, A5,
A12, A13; :func:`vehgym.models.truck_linear.linear_truck_model`) at the scenario speed, built
from the env's **nominal** parameters, discretized by zero-order hold at ``Ts``.  Outputs
[Y, LTR, ψ̇]: Y tracks the previewed Y_ref, LTR tracks 0 under a soft band (spec §3.5), ψ̇ has
zero weight and a soft bound at ``yaw_fraction`` · μg/v_x (paper Eq. 8; spec §9.1: without it
the previewing MPC overshoots the yaw limit).  The measured disturbance δ_f is previewed from
the env's scenario object; the wind is unmeasured (spec A9).  Rear-steer bounds: ±δ_r,max
intersected with the tire-saturation bound of Eq. 25 with the sign fix A3, recomputed every step.

Table 2 of the paper is lost (A7); the defaults below were chosen with
``benchmarks/sweep_truck_mpc.py`` (closed loop on the paper scenario and randomized scenarios).

DBC (spec §4.1, Eqs. 28–29): the MPC's rear brake forces ρ_rl, ρ_rr give the yaw moment
M_z = (t_w/2)(ρ_rl − ρ_rr); it is applied only when |ψ̇| exceeds ``brake_gate`` · μg/v_x, on the
single rear wheel whose braking opposes the yaw rate, as T_b = 2|M_z| r_w / t_w.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from ..models.truck_linear import linear_truck_model
from .base import Controller
from .linear_mpc import LinearModel, LinearMPC, MPCConfig, discretize

__all__ = ["TruckMPCDesign", "TruckMPC", "make_ars_mpc", "make_mpc"]


@dataclass(frozen=True)
class TruckMPCDesign:
    """Design parameters (sample time s, horizons in samples, weights on SI outputs)."""

    Ts: float = 0.04  # an integer multiple of the env's dt; the MPC acts every Ts
    Hp: int = 38  # 1.52 s: under ~1 s the non-minimum-phase Y response fails (§9.1)
    Hc: int = 4
    q_y: float = 1.0  # 1/m^2
    q_ltr: float = 10.0
    r_d_delta: float = 0.1  # 1/rad^2 per sample (spec §3.4 guess)
    r_d_rho: float = 1e-2  # 1/kN^2 per sample (spec's 1e-8 per N^2)
    r_rho: float = 1e-2  # 1/kN^2: braking slows the truck, which the model ignores
    delta_r_max_deg: float = 15.0
    delta_r_rate_deg: float = 30.0  # deg/s
    rho_max_kN: float = 40.0  # T_b,max / r_w
    rho_rate_kN: float = 200.0  # kN/s
    ltr_band: float = 0.8
    yaw_fraction: float = 1.0
    brake_gate: float = 0.8
    slack_l1: float = 1e4
    slack_l2: float = 1e2
    backend: Literal["osqp", "daqp"] = "daqp"
    braking: bool = True
    v_design: float | None = None  # model speed, m/s; None: the scenario's speed at each reset
    preview: bool = True  # False: Y_ref and δ_f held at their current values (MATLAB's
    # explicit-MPC convention; what the explicit law is built on)


class TruckMPC(Controller):
    """Implicit linear MPC with preview; ``design.braking`` selects ARS + DBC or ARS only."""

    env_ids = ("TruckRollover-v0",)
    needs_reset_env = True  # the prediction model is built at the scenario's speed

    def __init__(self, design: TruckMPCDesign | None = None, name: str = "mpc") -> None:
        super().__init__()
        self.design = design or TruckMPCDesign()
        self.name = name
        self.mpc: LinearMPC | None = None
        self._key: tuple[Any, ...] | None = None

    # ------------------------------------------------------------------ set-up
    def _build(self, env) -> None:
        d = self.design
        p = env.model.nominal
        v = d.v_design or env.scenario.v0
        lin = linear_truck_model(p, v)
        nu = 3 if d.braking else 1
        B = lin.B[:, :nu].copy()
        if d.braking:
            B[:, 1:] *= 1e3  # inputs in kN for conditioning
        C = np.vstack([lin.C, np.eye(6)[2]])  # [Y, LTR, yaw rate]
        Ad, Bd, Bdd = discretize(lin.A, B, lin.B_d, d.Ts, method="zoh")
        model = LinearModel(A=Ad, B=Bd, C=C, Bd=Bdd)
        r_lim = d.yaw_fraction * p.mu * p.g / v
        dr_max = math.radians(d.delta_r_max_deg)
        ddr = math.radians(d.delta_r_rate_deg) * d.Ts
        if d.braking:
            u_min, u_max = [-dr_max, 0.0, 0.0], [dr_max, d.rho_max_kN, d.rho_max_kN]
            du = [ddr, d.rho_rate_kN * d.Ts, d.rho_rate_kN * d.Ts]
            R_du, R_u = [d.r_d_delta, d.r_d_rho, d.r_d_rho], [0.0, d.r_rho, d.r_rho]
        else:
            u_min, u_max, du, R_du, R_u = [-dr_max], [dr_max], [ddr], [d.r_d_delta], None
        cfg = MPCConfig(
            Hp=d.Hp,
            Hc=d.Hc,
            Q=[d.q_y, d.q_ltr, 0.0],
            R_du=R_du,
            R_u=R_u,
            u_min=u_min,
            u_max=u_max,
            du_min=[-x for x in du],
            du_max=du,
            y_min=[-np.inf, -d.ltr_band, -r_lim],
            y_max=[np.inf, d.ltr_band, r_lim],
            slack_l1=d.slack_l1,
            slack_l2=d.slack_l2,
            backend=d.backend,
        )
        self.mpc = LinearMPC(model, cfg)
        self._alpha_max = p.alpha_r_peak
        self._p = p
        self._nu = nu

    def reset(self, env) -> None:
        super().reset(env)
        u = self.env
        if u.scenario is None:  # bound before the env's first reset: build at the next reset
            return
        key = (id(u.model.nominal), self.design.v_design or u.scenario.v0, u.dt)
        if self.mpc is None or key != self._key:
            self._build(u)
            self._key = key
        else:
            self.mpc.reset_stats()
        self._u_prev = np.zeros(self._nu)
        self._i = u.obs_index
        every = self.design.Ts / u.dt
        if abs(every - round(every)) > 1e-9 or round(every) < 1:
            raise ValueError(
                f"MPC sample time Ts = {self.design.Ts} s must be a multiple of the env dt = {u.dt} s"
            )
        # Holding each move for exactly Ts keeps the rate bounds (per sample) physical.
        self._every = int(round(every))
        self._step = 0
        self._held = np.zeros(3, dtype=np.float32)

    # ------------------------------------------------------------------ control law
    def state_from_obs(self, obs: np.ndarray) -> np.ndarray:
        """MPC state [v_y, Y, ψ̇, ψ, φ̇, φ] from the observation (Y = error + Y_ref(t))."""
        i, env = self._i, self.env
        Y = float(obs[i["lateral_error"]]) + float(env.scenario.y_ref(env.time))
        return np.array(
            [
                obs[i["v_y"]],
                Y,
                obs[i["yaw_rate"]],
                obs[i["psi"]],
                obs[i["roll_rate"]],
                obs[i["phi"]],
            ],
            float,
        )

    def act(self, obs: np.ndarray) -> np.ndarray:
        k = self._step
        self._step += 1
        if k % self._every:
            return self._held
        self._held = self._solve(obs)
        return self._held

    def qp_arguments(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """The MPC's parameters at this step: state, previous input, previews and input bounds.

        The rear-steer bounds are ±δ_r,max intersected with Eq. 25 (fix A3); the per-solve
        override replaces the configured bounds, so the brake-force bounds are passed too.
        """
        d, env, i = self.design, self.env, self._i
        x = self.state_from_obs(obs)
        if d.preview:
            t_r = env.time + d.Ts * np.arange(1, d.Hp + 1)
            t_d = env.time + d.Ts * np.arange(d.Hp)
        else:
            t_r = t_d = np.full(d.Hp, env.time)
        vx = max(float(obs[i["v_x"]]), 1.0)
        beta_r = (x[0] - self._p.l_r * x[2]) / vx
        dr_max = math.radians(d.delta_r_max_deg)
        lo = max(-dr_max, -self._alpha_max + beta_r)
        hi = min(dr_max, self._alpha_max + beta_r)
        lo, hi = min(lo, hi), max(lo, hi)
        u_min = np.array([lo, 0.0, 0.0][: self._nu])
        u_max = np.array([hi, d.rho_max_kN, d.rho_max_kN][: self._nu])
        return {
            "x": x,
            "u_prev": self._u_prev.copy(),
            "y_ref": env.scenario.y_ref(t_r),
            "delta_f": env.scenario.delta_f(t_d),
            "u_min": u_min,
            "u_max": u_max,
        }

    def solve_qp(self, args: dict[str, np.ndarray]) -> np.ndarray:
        """Implicit MPC: first move u0 of the QP for ``args`` (solver status in ``last_solution``)."""
        Hp = self.design.Hp
        r = np.column_stack([args["y_ref"], np.zeros(Hp), np.zeros(Hp)])
        assert self.mpc is not None, "reset(env) builds the MPC"
        sol = self.mpc.solve(
            args["x"],
            args["u_prev"],
            r,
            args["delta_f"][:, None],
            u_bounds=(args["u_min"], args["u_max"]),
        )
        self.last_solution = sol
        return np.asarray(sol.u0, float)

    def to_action(self, u: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """Normalized env action from the MPC input u = [δ_r, ρ_rl, ρ_rr] (rad, kN)."""
        self._u_prev = np.asarray(u, float).copy()
        a = np.zeros(3, dtype=np.float32)
        a[0] = np.clip(u[0] / self.env.delta_r_max, -1.0, 1.0)
        if self._nu == 3:
            vx = max(float(obs[self._i["v_x"]]), 1.0)
            a[1:] = self.brake_command(np.asarray(u[1:]) * 1e3, float(obs[self._i["yaw_rate"]]), vx)
        return a

    def _solve(self, obs: np.ndarray) -> np.ndarray:
        return self.to_action(self.solve_qp(self.qp_arguments(obs)), obs)

    def brake_command(self, rho: np.ndarray, yaw_rate: float, vx: float) -> np.ndarray:
        """Eqs. 28–29: one-side rear braking from the MPC's forces, gated by yaw rate."""
        p, env = self._p, self.env
        out = np.zeros(2, dtype=np.float32)
        if abs(yaw_rate) < self.design.brake_gate * p.mu * p.g / vx or env.brake_torque_max <= 0:
            return out
        Mz = 0.5 * p.t_w * (rho[0] - rho[1])
        T = 2.0 * abs(Mz) * p.r_w / p.t_w
        if yaw_rate > 0 and Mz < 0:  # brake right rear to yaw right
            out[1] = T / env.brake_torque_max
        elif yaw_rate < 0 and Mz > 0:  # brake left rear to yaw left
            out[0] = T / env.brake_torque_max
        return np.clip(out, 0.0, 1.0)

    def stats(self) -> dict[str, float]:
        s = super().stats()
        if self.mpc is not None:
            for k, v in self.mpc.stats().items():
                if isinstance(v, (int, float)):
                    s[f"qp_{k}"] = float(v)
        return s


def make_ars_mpc() -> TruckMPC:
    return TruckMPC(replace(TruckMPCDesign(), braking=False), name="ars-mpc")


def make_mpc() -> TruckMPC:
    return TruckMPC(TruckMPCDesign(), name="mpc")

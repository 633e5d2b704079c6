"""Tracking-level MPC of the formation paper (spec §4.5, Eqs. 31–34), one per vehicle.

specs/platoon-formation.md §2.2–2.3 and §4.5.  Each vehicle tracks the planner's references
y* = [v_x*, γ*] (Fig. 3 signal III) with a linear time-varying MPC obtained by successive
linearisation (Eqs. 15–17), horizons H_p = 4, H_c = 2, on
:class:`vehgym.baselines.linear_mpc.LinearMPC` (DAQP).

Design model: the Platoon-v0 plant (:class:`vehgym.models.platoon.PlatoonModel`, the planar
single-track body of Eq. 13 with the rear-tire sign fix, behind the lagged powertrain) with its
**nominal** parameters only.  Its Jacobians come from
:meth:`~vehgym.models.platoon.PlatoonModel.linearize` (central differences of the corrected
right-hand side, spec §2.3 / §8 items 2–3: never the printed a_i, b_i).  The MPC state is

    x = [v_x, v_y, γ, a_p, δ_prev]          u = [u_accel, δ]

(the pose X, Y, ψ does not enter these dynamics).  At small slip the plant's Dugoff tires are
the linear tires of Eq. 14 (F_y = 2Cα per axle), so the linearisation equals the paper's
linear-tire model there; away from it the MPC sees the local tangent (the paper's MPC keeps
linear tires throughout, a model mismatch that the nonlinear plant keeps here too).

Deviation from the paper's input vector (documented): Platoon-v0's formation action per vehicle
is [commanded acceleration, steering angle] (its single-track model has no four wheel forces),
so u = [u_accel, δ] instead of [F_x1..F_x4, δ]; the differential-force yaw moment
(l_t/2)(F_xr − F_xl) of Eq. (13) does not exist in this plant.  The powertrain lag is part of
the model (state a_p), so the MPC sees the delay it must overcome.

Discretisation (spec §2.3, §8 item 3): A_k = I + T J_x, B_k = T J_u at (ς̄_k = ς(k),
ū_k = u(k−1)), offset e_k = f̄(ς̄_k, ū_k) − A_k ς̄_k − B_k ū_k (Eq. 17), frozen over the
horizon.

Outputs: y = [v_x, γ, α_f, α_r].  v_x and γ are tracked (Eqs. 31–32, weight P2); α_f, α_r carry
the ±5° slip constraints of (33) as soft bounds (LinearMPC's exact-penalty slack).  The slip
angles depend on δ and LinearMPC's outputs have no input feed-through, so the state carries
δ_prev (δ_prev[k+1] = δ[k]) and y[k+1]'s slip angles use the steering applied over [k, k+1]:
the bound holds at the end of every sample.  1/v_x in α is frozen at the linearisation speed.

Increments (spec §8 item 14): the cumulative form u[k+i] = u[k+i−1] + Δu[k+i] (LinearMPC's
Δu formulation), held after H_c (Eq. 33); u(k) = u(k−1) + Δu*_k (Eq. 34).

Reference over the horizon: the planner's N_t = 4 roll-out (spec §4.5 "Reference over the
horizon", second option), so H_p = N_t.

Weights and bounds ([GUESS], spec §4.5): Q2 = diag(1/(Δa_ref)², 1/(0.01 rad)²) with
Δa_ref = 4 × 500 N / M (the spec's per-wheel force increment in acceleration units) and
|Δu_accel| ≤ Δa_ref, |Δδ| ≤ 0.01 rad per step; |δ| ≤ δ_max and u_accel within the plant's
nominal actuator limits.  P2 = diag(100/(1 m/s)², 10/(0.05 rad/s)²): the spec's normalisation
P2 = diag(1/(1 m/s)², 1/(0.05 rad/s)²) with the same Q2 made the speed loop so slow (with a
0.2 s horizon and the powertrain lag, a 1 m/s step took > 1 s and overshot by 0.7 m/s, measured
with tests/test_formation_mpc.py's closed loop) that the flocking string oscillated; ×100 on the
speed weight tracks a 1 m/s step in ≈ 0.6 s, the rate bound's limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..models.platoon import PlatoonModel, deriv_batch
from .linear_mpc import LinearModel, LinearMPC, MPCConfig

__all__ = ["FormationMPCDesign", "TrackingMPC", "mpc_state"]

NX = 5  # [v_x, v_y, γ, a, δ_prev]
NU = 2  # [a_cmd, δ]


@dataclass(frozen=True)
class FormationMPCDesign:
    """Tracking-MPC parameters (spec §4.5, §5.2; [GUESS] where the paper gives none)."""

    T: float = 0.05  # s [paper §5.2]
    Hp: int = 4  # [paper]
    Hc: int = 2  # [paper]
    w_vx: float = 100.0  # 1/(m/s)² [GUESS; spec §4.5 suggests 1: too slow, module doc]
    w_yaw: float = 10.0 / 0.05**2  # 1/(rad/s)² [GUESS, spec §4.5 ratio scaled]
    da_step: float = 4 * 500.0 / 1723.0  # m/s² per sample: 4 wheels × 500 N / M [GUESS]
    ddelta_step: float = 0.01  # rad per sample [GUESS spec §4.5]
    delta_max: float = 0.35  # rad [GUESS spec §4.5]
    alpha_max: float = math.radians(5.0)  # slip-angle bound [paper §5.2]
    rebuild_tol: float = 0.01  # rebuild the condensed QP when the Jacobians move > 1 %
    backend: str = "daqp"


def mpc_state(plant_state: np.ndarray, delta_prev: float) -> np.ndarray:
    """MPC state [v_x, v_y, γ, a_p, δ_prev] from a plant state (X, Y, ψ, v_x, v_y, γ, a_p)."""
    x = np.asarray(plant_state, dtype=float)
    return np.array([x[3], x[4], x[5], x[6], float(delta_prev)])


class TrackingMPC:
    """LTV tracking MPC for one vehicle (re-linearised around the current state every step).

    Args:
        model: the env's plant model; only ``model.nominal`` is read (DESIGN "Controllers").
        design: :class:`FormationMPCDesign`.
    """

    def __init__(self, model: PlatoonModel, design: FormationMPCDesign | None = None):
        self.model = model
        self.design = design or FormationMPCDesign()
        d = self.design
        p = model.nominal
        self._p_nom = p.to_array()[None, :]
        self.da_step = 4 * 500.0 / p.M  # spec §4.5: 500 N per wheel and step
        am = d.alpha_max
        self._cfg = MPCConfig(
            Hp=d.Hp,
            Hc=d.Hc,
            Q=[d.w_vx, d.w_yaw, 0.0, 0.0],
            R_du=[1.0 / self.da_step**2, 1.0 / d.ddelta_step**2],
            u_min=[p.u_min, -min(d.delta_max, p.delta_max)],
            u_max=[p.u_max, min(d.delta_max, p.delta_max)],
            du_min=[-self.da_step, -d.ddelta_step],
            du_max=[self.da_step, d.ddelta_step],
            y_min=[-np.inf, -np.inf, -am, -am],
            y_max=[np.inf, np.inf, am, am],
            slack_l1=1e4,
            slack_l2=1e4,
            backend=d.backend,  # type: ignore[arg-type]
            # 5x5 matrices: BLAS never threads them, and entering the limit costs ~30 us a solve
            limit_blas_threads=False,
        )
        self.n_fallback = 0
        self.n_solves = 0
        self.n_builds = 0
        self.last_slack = np.zeros(2)
        self._mpc: LinearMPC | None = None
        self._AB: tuple[np.ndarray, np.ndarray, float] | None = None

    def jacobians(self, x: np.ndarray, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Discrete (A, B) (Eq. 17) at (x, u_prev): A = I + T J_x, B = T J_u (nominal model).

        J_x, J_u are central differences of the plant's right-hand side with the step rule of
        :func:`vehgym.models.jacobian.central_jacobians` (eps·max(1, |v|)), evaluated in one
        batched call of the compiled kernel (12 perturbed rows) instead of 12 Python calls;
        ``tests/test_formation_mpc.py`` checks it equals ``PlatoonModel.linearize``.
        """
        T, eps = self.design.T, 1e-6
        z0 = np.concatenate([x[:4], u_prev])  # [v_x, v_y, γ, a_p, u_accel, δ]
        h = eps * np.maximum(1.0, np.abs(z0))
        Z = np.repeat(z0[None, :], 12, axis=0)
        Z[np.arange(6), np.arange(6)] += h
        Z[6 + np.arange(6), np.arange(6)] -= h
        X = np.zeros((12, 7))
        X[:, 3:7] = Z[:, :4]
        dX, _ = deriv_batch(X, Z[:, 4:6], self._p_nom)
        J = (dX[:6, 3:7] - dX[6:, 3:7]).T / (2.0 * h)  # (4, 6): d[v̇_x, v̇_y, γ̇, ȧ_p]/dz
        A = np.zeros((5, 5))
        B = np.zeros((5, 2))
        A[:4, :4] = np.eye(4) + T * J[:, :4]
        B[:4, :] = T * J[:, 4:]
        B[4, 1] = 1.0  # δ_prev[k+1] = δ[k]
        return A, B

    def offset(self, x: np.ndarray, u_prev: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """e_k = f̄(x̄_k, ū_k) − A x̄_k − B ū_k (Eq. 17), f̄ the Euler step of the nominal model."""
        full = np.zeros((1, 7))
        full[0, 3:7] = x[:4]
        f = deriv_batch(full, np.asarray(u_prev, dtype=float)[None, :], self._p_nom)[0][0]
        f_next = np.empty(5)
        f_next[:4] = x[:4] + self.design.T * f[3:7]
        f_next[4] = u_prev[1]
        return f_next - A @ x - B @ u_prev

    def output_matrix(self, vx: float) -> np.ndarray:
        """C of y = [v_x, γ, α_f, α_r] with 1/v_x frozen at ``vx``."""
        p = self.model.nominal
        v = max(float(vx), p.v_min)
        return np.array(
            [
                [1.0, 0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0, 0.0],
                [0.0, -1.0 / v, -p.l_f / v, 0.0, 1.0],  # α_f with δ over the last sample
                [0.0, -1.0 / v, p.l_r / v, 0.0, 0.0],  # α_r (rear sign fixed, spec §8.2)
            ]
        )

    def step(
        self, x: np.ndarray, u_prev: np.ndarray, v_ref: np.ndarray, yaw_ref: np.ndarray
    ) -> np.ndarray:
        """u(k) = [u_accel, δ] from the MPC state x (5,), u(k−1) (2,) and references (≥ H_p,).

        ``x[4]`` (δ_prev) is overwritten with ``u_prev[1]``.  The Jacobians are recomputed every
        step; the condensed QP is rebuilt only when they moved by more than
        ``design.rebuild_tol`` (max-abs, relative to the last build) — the affine term e_k is
        exact every step (it enters as a disturbance), so the prediction passes through the
        true Euler step f̄(ς̄_k, ū_k) and only its tangent is approximated within the tolerance.
        """
        x = np.asarray(x, dtype=float).copy()
        u_prev = np.asarray(u_prev, dtype=float)
        x[4] = u_prev[1]
        A, B = self.jacobians(x, u_prev)
        if self._mpc is None or self._needs_rebuild(A, B, float(x[0])):
            self._AB = (A, B, float(x[0]))
            model = LinearModel(
                A=A, B=B, C=self.output_matrix(x[0]), Bd=np.eye(5), Dd=np.zeros((4, 5))
            )
            self._mpc = LinearMPC(model, self._cfg)
            self.n_builds += 1
        assert self._AB is not None
        A0, B0, _ = self._AB
        e = self.offset(x, u_prev, A0, B0)
        d = self.design
        R = np.zeros((d.Hp, 4))
        R[:, 0] = v_ref[: d.Hp]
        R[:, 1] = yaw_ref[: d.Hp]
        sol = self._mpc.solve(x, u_prev, R, d_preview=np.tile(e, (d.Hp, 1)))
        self.n_solves += 1
        self.n_fallback += int(sol.used_fallback)
        self.last_slack = np.asarray(sol.slack, dtype=float)
        return np.asarray(sol.u0, dtype=float)

    def _needs_rebuild(self, A: np.ndarray, B: np.ndarray, vx: float) -> bool:
        assert self._AB is not None
        A0, B0, vx0 = self._AB
        tol = self.design.rebuild_tol
        dA = np.abs(A - A0).max() / max(np.abs(A0 - np.eye(5)).max(), 1e-12)
        dB = np.abs(B - B0).max() / max(np.abs(B0).max(), 1e-12)
        return bool(dA > tol or dB > tol or abs(vx - vx0) > tol * max(vx0, 1.0))

    def reset(self) -> None:
        """Forget the cached QP (new episode)."""
        self._mpc = None
        self._AB = None

"""MPC of ``LateralTracking-v0``: Problem 1 with terminal cost P and robust invariant terminal set.

Problem 1 (spec §3.1, Eqs. (12), (20)–(22)) on :class:`~vehgym.baselines.linear_mpc.LinearMPC`
(DAQP)::

    min  sum_{k=1}^{N-1} x_k' Q x_k + x_N' P x_N + sum_{k=0}^{N-1} R u_k^2
    s.t. x_{k+1} = A_d x_k + B_d u_k + E_d γ_k            (γ_k: the curvature preview)
         C x_k ∈ Y_k  (k = 1..N),  |u_k| <= ū_k  (k = 0..N-1)
         F (x_N − x̄ γ_N) <= g                             (terminal set O, deviation coords)

with x = [e_y, v_y, e_ψ, ψ̇, δ], u = δ̇ (rad/s), Q = diag(40, 1, 1, 1, 20), R = 2, P the DARE
solution, outputs C x = [x; α_f; α_r].  The sets Y_k, ū_k and O come from
:mod:`vehgym.baselines.lateral_guarantee` (read its docstring for the curvature-bound reading,
the residual disturbance and the tube):

* ``mpc`` (default, ``tube=True``): X_adm = X ∩ {|α_f|, |α_r| <= 0.02} tightened by the
  mismatch tube R_k, terminal set robust to curvature changes and the mismatch: the guarantee
  on the nonlinear plant.
* ``mpc-nominal`` (``tube=False``): the paper's design with the residual terminal set: recursive
  feasibility and constraint satisfaction on the linear model (10) only.

Constraints are imposed on x_1..x_N (the measured x_0 is given; spec §3.1 [GUESS]).  They are
LinearMPC's soft rows with an exact l1 penalty (``slack_l1``): whenever the hard problem is
feasible the solution equals the hard optimum (tests compare against a hard QP), and the
reported slacks (``last_solution.slack``, ``terminal_slack``) certify it (> 0: the hard problem
was infeasible, e.g. outside the guarantee's assumptions).  The input is held at ``u_prev``
only through LinearMPC's move variables (R_du = 0: no penalty on moves, exactly Problem 1).

The environment's action is ``a = δ̇ / delta_rate_max`` (clipped to [−1, 1]).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import numpy as np

from ..models.lateral_params import LateralConstraints, LateralParams
from .base import Controller
from .lateral_guarantee import GuaranteeDesign, LateralSets, get_sets
from .linear_mpc import LinearModel, LinearMPC, MPCConfig, MPCSolution

logger = logging.getLogger(__name__)

__all__ = ["LateralMPCCore", "LateralMPC", "make_mpc", "make_mpc_nominal", "STATE_KEYS"]

#: Observation names of the five model states, in the model's order.
STATE_KEYS = ("e_y", "v_y", "e_psi", "yaw_rate", "delta")


class LateralMPCCore:
    """The guaranteed MPC apart from any env: ``solve(x, gamma_preview, u_prev) -> u``.

    Args:
        sets: the design (:func:`~vehgym.baselines.lateral_guarantee.get_sets`).
        slack_l1, slack_l2: exact-penalty weights of the soft rows (per unit of output).
        backend: LinearMPC backend ("daqp" default).
    """

    def __init__(
        self,
        sets: LateralSets,
        slack_l1: float = 1e5,
        slack_l2: float = 1e2,
        backend: str = "daqp",
    ) -> None:
        if sets.empty:
            raise ValueError(
                "the robust terminal set is empty for this design (curvature bound, rate or "
                "mismatch too large); see vehgym.baselines.lateral_guarantee"
            )
        self.sets = sets
        N = sets.design.N
        self.N = N
        ny = sets.C_out.shape[0]
        model = LinearModel(A=sets.A, B=sets.B, C=sets.C_out, Bd=sets.E)
        Qy = np.zeros((ny, ny))
        Qy[:5, :5] = np.diag(sets.design.Q_diag)
        QT = np.zeros((ny, ny))
        QT[:5, :5] = sets.P
        big = np.where(np.isfinite(sets.y_max), sets.y_max, np.inf)
        cfg = MPCConfig(
            Hp=N,
            Hc=N,
            Q=Qy,
            Q_terminal=QT,
            R_du=[0.0],
            R_u=[sets.design.R],
            u_min=[-sets.u_max],
            u_max=[sets.u_max],
            y_min=-big,
            y_max=big,
            terminal_F=sets.terminal.A,
            terminal_g=sets.terminal.b,
            slack_l1=slack_l1,
            slack_l2=slack_l2,
            backend=backend,  # type: ignore[arg-type]
        )
        self.mpc = LinearMPC(model, cfg)
        fin = np.isfinite(sets.y_max)
        ylo = np.where(fin, -sets.stage_y_max, -np.inf)
        yhi = np.where(fin, sets.stage_y_max, np.inf)
        su = sets.stage_u_max[:, None]
        # fixed per-step (tube) bounds: validated once, not on every solve
        self.mpc.set_default_bounds(u_bounds=(-su, su), y_bounds=(ylo, yhi))
        self._r = np.zeros((N, ny))
        self.last_solution: MPCSolution | None = None

    def qp_arguments(
        self, x: np.ndarray, gamma_preview: np.ndarray, u_prev: float
    ) -> dict[str, np.ndarray]:
        """Parameters of the QP at this step (for the explicit MPC): x, u_prev, γ_0..γ_N."""
        g = np.asarray(gamma_preview, float).reshape(-1)
        if g.size != self.N + 1:
            raise ValueError(f"gamma_preview must have N+1 = {self.N + 1} values, got {g.size}")
        return {"x": np.asarray(x, float).reshape(5), "u_prev": np.array([u_prev]), "gamma": g}

    def solve_args(self, args: dict[str, np.ndarray]) -> float:
        g = args["gamma"]
        sol = self.mpc.solve(
            args["x"],
            args["u_prev"],
            self._r,
            g[:, None],
            terminal_center=self.sets.xbar * g[-1],
        )
        self.last_solution = sol
        return float(sol.u0[0])

    def solve(self, x: np.ndarray, gamma_preview: np.ndarray, u_prev: float = 0.0) -> float:
        """First move δ̇ (rad/s) of Problem 1 at state x with curvature preview γ_0..γ_N (1/m)."""
        return self.solve_args(self.qp_arguments(x, gamma_preview, u_prev))

    def condensed_qp(self, args: dict[str, np.ndarray]):
        g = args["gamma"]
        return self.mpc.condensed_qp(
            args["x"],
            args["u_prev"],
            self._r,
            g[:, None],
            terminal_center=self.sets.xbar * g[-1],
        )

    def feasible(self, tol: float = 1e-7) -> bool:
        """Whether the last solve met every hard constraint (zero slacks, no fallback)."""
        s = self.last_solution
        return bool(
            s is not None
            and not s.used_fallback
            and float(np.max(s.slack, initial=0.0)) <= tol
            and s.terminal_slack <= tol
        )


class LateralMPC(Controller):
    """``mpc`` / ``mpc-nominal`` for LateralTracking-v0 (see the module docstring).

    Binds to the env's nominal parameters, constraints, speed and sample time at ``reset``
    (sets recomputed, or loaded from the cache, when any of them changes).
    """

    env_ids = ("LateralTracking-v0",)

    def __init__(self, design: GuaranteeDesign | None = None, name: str = "mpc") -> None:
        super().__init__()
        self.design = design or GuaranteeDesign()
        self.name = name
        self.core: LateralMPCCore | None = None
        self._key: Any = None
        self.n_infeasible = 0
        self.n_solves = 0

    def reset(self, env) -> None:
        super().reset(env)
        u = env.unwrapped
        p: LateralParams = u.model.nominal
        c: LateralConstraints = u.constraints
        key = (p, c, float(u.v_x), float(u.dt), self.design)
        if self.core is None or key != self._key:
            sets = get_sets(p, c, float(u.v_x), float(u.dt), self.design)
            if sets.empty and self.design.tube:
                # e.g. 25 m/s with |γ| <= 0.0025: the mismatch tube leaves no terminal set; keep
                # the linear-model guarantee and say so (stats()["guarantee_tube"] = 0).
                logger.warning(
                    "LateralMPC: tube terminal set empty at v_x = %.3g m/s (gamma_max %.3g); "
                    "falling back to the linear-model design (no guarantee on the plant)",
                    u.v_x,
                    c.gamma_max,
                )
                sets = get_sets(
                    p, c, float(u.v_x), float(u.dt), dataclasses.replace(self.design, tube=False)
                )
            if sets.empty:
                raise ValueError(
                    f"LateralMPC: no robust terminal set at v_x = {u.v_x:.4g} m/s with "
                    f"gamma_max = {c.gamma_max:.4g} 1/m and curvature rate "
                    f"{self.design.curvature_rate_max:.3g} 1/m^2 (the steady cornering state or "
                    "its transients do not fit the §2.6 bounds); lower the env's "
                    "bounds={'gamma_max': ...} or the speed"
                )
            self.core = LateralMPCCore(sets)
            self._key = key
        else:
            self.core.mpc.reset_stats()
        self.core.mpc.reset()
        self._idx = self._obs_index(u)
        self._u_prev = 0.0
        self._rate_max = float(u.delta_rate_max)
        self.n_infeasible = 0
        self.n_solves = 0

    @staticmethod
    def _obs_index(u) -> list[int]:
        from ..envs.lateral_tracking import OBS_INDEX

        return [OBS_INDEX[k] for k in STATE_KEYS]

    def state_from_obs(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, float)[self._idx]

    def qp_arguments(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        assert self.core is not None
        env = self.env
        return self.core.qp_arguments(
            self.state_from_obs(obs), env.preview(self.core.N + 1), self._u_prev
        )

    def solve_qp(self, args: dict[str, np.ndarray]) -> float:
        assert self.core is not None
        u = self.core.solve_args(args)
        self.n_solves += 1
        self.n_infeasible += int(not self.core.feasible())
        return u

    def act(self, obs: np.ndarray) -> np.ndarray:
        u = self.solve_qp(self.qp_arguments(obs))
        self._u_prev = u
        return np.array([np.clip(u / self._rate_max, -1.0, 1.0)], dtype=np.float32)

    def stats(self) -> dict[str, float]:
        s = super().stats()
        if self.core is not None:
            for k, v in self.core.mpc.stats().items():
                if isinstance(v, (int, float)):
                    s[f"qp_{k}"] = float(v)
        s["infeasible_steps"] = float(self.n_infeasible)
        if self.core is not None:
            s["guarantee_tube"] = float(self.core.sets.design.tube)
        return s


def make_mpc() -> LateralMPC:
    return LateralMPC(GuaranteeDesign(), name="mpc")


def make_mpc_nominal() -> LateralMPC:
    return LateralMPC(dataclasses.replace(GuaranteeDesign(), tube=False), name="mpc-nominal")

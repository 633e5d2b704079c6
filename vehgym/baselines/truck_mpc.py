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

Offset-free by default (issue 12; MATLAB's MPC toolbox adds a disturbance model and a Kalman
estimator by default, spec §7): a steady-state Kalman filter (:class:`TruckEstimatorDesign`,
:mod:`vehgym.control.estimators`) estimates the state and four integrating disturbances from the
observation, the MPC starts from x̂ and predicts with ŵ held, and tracks the LTR row's steady-state
target; a reference governor (``y_ref_speed``) keeps the lane change robust to parameter mismatch.
``PAPER_DESIGN`` (``mpc-paper``) is the printed design: the measured state, the wind unmodelled.

Table 2 of the paper is lost (A7); the defaults below were chosen with
``benchmarks/sweep_truck_mpc.py`` (closed loop on the paper scenario and randomized scenarios).

DBC (spec §4.1, Eqs. 28–29): the MPC's rear brake forces ρ_rl, ρ_rr give the yaw moment
M_z = (t_w/2)(ρ_rl − ρ_rr); it is applied only when |ψ̇| exceeds ``brake_gate`` · μg/v_x, on the
single rear wheel whose braking opposes the yaw rate, as T_b = 2|M_z| r_w / t_w.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from ..control.estimators import SteadyStateKalman
from ..models.truck_linear import linear_truck_model, load_inputs
from . import _truck_empc_kernel as _fused
from .base import Controller
from .linear_mpc import (
    BIG_BOUND,
    LinearModel,
    LinearMPC,
    MPCConfig,
    MPCSolution,
    _DAQPBackend,
    _QPResult,
    discretize,
)

logger = logging.getLogger(__name__)

__all__ = [
    "TruckEstimatorDesign",
    "TruckMPCDesign",
    "TruckMPC",
    "make_ars_mpc",
    "make_mpc",
    "make_mpc_paper",
    "W_NAMES",
    "PAPER_DESIGN",
]

#: The integrating disturbances of the offset-free design, in the MPC's units.
W_NAMES = ("force_kN", "yaw_moment_kNm", "roll_moment_kNm", "drift_m_s")


@dataclass(frozen=True)
class TruckEstimatorDesign:
    """Steady-state Kalman filter of the offset-free truck MPC (standard deviations per sample).

    Disturbance model (integrating, held over the MPC horizon), w = [F_y (kN), M_z (kN m),
    M_x (kN m), Ẏ drift (m/s)]:

    * **F_y and M_z are input disturbances on the lateral and yaw rows**: the side wind enters the
      plant exactly there (spec §1, §2.2 Eqs. 2–3, §2.6: lateral force F_w and yaw moment M_w),
      so an input disturbance on those channels is the physical model of the unmeasured gust and
      also takes up the steady force/moment errors of wrong cornering stiffnesses or masses;
    * **M_x on the roll row** takes up steady roll errors (m_s h, k_φ mismatch under the env's
      ``param_randomization``) that F_y and M_z cannot;
    * **the Ẏ drift on the Y row** takes up the kinematic error of the linear row Ẏ = v_y + v_x ψ
      (A12) at the 10° crab (v_x(ψ − tan ψ) ≈ 0.03 m/s) and a speed different from the design
      speed (braking, other scenarios).

    With these four the stationary points of the plant (ψ̇ = φ̇ = 0, every measured state
    constant) are consistent with the augmented model for some constant w (its four columns span
    the four dynamic rows v̇_y, Ẏ, ψ̈, φ̈), so the estimate has no bias there and the MPC, which
    predicts with ŵ held, has no steady offset (``vehgym.control.estimators``).  Output
    disturbances on Y alone (MATLAB's default for a measured output) would also remove the Y
    offset, but would not tell the MPC how the wind moves yaw and roll during the transient.

    ``sigma_y`` is the measurement noise the filter assumes, per state [v_y, Y, ψ̇, ψ, φ̇, φ]: the
    env's documented ``sensor_noise=1`` level (:data:`vehgym.envs.truck_rollover.SENSOR_NOISE_STD`).
    """

    sigma_x: tuple[float, ...] = (0.02, 1e-3, 5e-3, 1e-4, 5e-3, 1e-4)
    sigma_w: tuple[float, ...] = (0.3, 0.3, 0.3, 0.02, 0.01)
    sigma_y: tuple[float, ...] = (0.05, 0.02, 0.005, 0.005, 0.005, 0.005, 0.01)
    # Alternative to the LTR target: an output disturbance on LTR estimated from the measured
    # LTR (MATLAB's default for a measured output); same offset (0.002 m on the paper case),
    # one more explicit-law parameter, no robustness gain measured.
    ltr_disturbance: bool = False
    ltr_target: bool = True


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
    # LTR row of the prediction model: "state" = the state part of Eq. 14 (A13, spec §3.2);
    # "roll" = only its roll part 2(b_φ φ̇ + k_φ φ)/(m g t_w), without the unsprung term
    # h_u m_u ΣF_y whose state-only form reads −0.12 at the 10° crab where the plant's LTR is 0.
    ltr_row: Literal["state", "roll"] = "state"
    # Reference governor: the previewed Y_ref is approached from the current Y at most at this
    # lateral speed (m/s); None: the raw step (spec A15).  With the raw 3-10 m step previewed
    # 1.5 s ahead the MPC pre-turns hard, and under parameter mismatch (true h up, k_φ down,
    # μ < nominal) the true LTR ran 30 % above the model's and rolled the truck over on 6 of
    # 60 seeds; 3 m/s (the feedback's course limit χ_max v_x ≈ 0.25 · 15) removed every failure
    # (README "Off the paper case"); 4 m/s still failed 3 of those 6.
    y_ref_speed: float | None = 3.0
    # Offset-free design (state and disturbance estimate, the MPC toolbox default, spec §7);
    # None: the measured state and no disturbance model (the paper's printed design, A9).
    estimator: TruckEstimatorDesign | None = TruckEstimatorDesign()


#: The design as the paper prints it (spec §3–§4 with the Table 2 guesses of the sweep): the
#: measured state, the wind unmodelled (A9), tuned on the nominal plant.  ``mpc-paper``.
PAPER_DESIGN = TruckMPCDesign(estimator=None, y_ref_speed=None)


# Designs built in this process, keyed by (design, nominal parameters, speed): the model, the
# MPC configuration and the Kalman gain (a DARE) are computed once; instances get their own
# filter state and their own condensed QP solver.
_BUILD_CACHE: dict[tuple[Any, ...], tuple] = {}
_MPC_PROTOTYPES: dict[int, tuple[tuple, LinearMPC]] = {}  # id(spec) -> (spec kept alive, MPC)


class TruckMPC(Controller):
    """Implicit linear MPC with preview; ``design.braking`` selects ARS + DBC or ARS only."""

    env_ids = ("TruckRollover-v0",)
    needs_reset_env = True  # the prediction model is built at the scenario's speed
    lazy_qp = False  # True: condense the QP only when a solve needs it (the explicit MPC)
    #: The implicit MPC's sample in two compiled calls around DAQP
    #: (:func:`~vehgym.baselines._truck_empc_kernel.truck_mpc_vectors`: Kalman update, θ, the
    #: condensed QP's f, l, u on preallocated buffers; DAQP's persistent hot-started model;
    #: :func:`~vehgym.baselines._truck_empc_kernel.truck_mpc_finish`: plan, bound check,
    #: brake gating, action).  False: the Python path (TruckMPC.estimate → qp_arguments →
    #: LinearMPC.solve → to_action; the same closed loop to rounding, tested).  Only for the
    #: DAQP backend and this class's own methods (a subclass that overrides one of
    #: :data:`_FUSED_METHODS`, or an instance that overrides ``solve_qp``, runs the Python path).
    FUSED = True
    _FUSED_METHODS = (
        "_solve",
        "solve_qp",
        "qp_arguments",
        "estimate",
        "to_action",
        "references",
        "d_preview",
        "state_from_obs",
        "brake_command",
    )

    def __init__(self, design: TruckMPCDesign | None = None, name: str = "mpc") -> None:
        super().__init__()
        self.design = design or TruckMPCDesign()
        self.name = name
        self._mpc: LinearMPC | None = None
        self._mpc_spec: tuple[LinearModel, MPCConfig] | None = None
        self.kf: SteadyStateKalman | None = None
        self._key: tuple[Any, ...] | None = None
        self._fz: _fused.FusedBuffers | None = None
        self._qb: _fused.QPBuffers | None = None
        self._last_sol: MPCSolution | None = None
        self._fast_last: tuple | None = None  # the last fused solve, for last_solution

    @property
    def last_solution(self) -> MPCSolution | None:
        """The last implicit solve's :class:`MPCSolution` (on the fused path built on first
        access from that solve's buffers: predicted outputs, slack, cost)."""
        if self._fast_last is not None:
            self._last_sol = self._fused_solution(*self._fast_last)
            self._fast_last = None
        return self._last_sol

    @last_solution.setter
    def last_solution(self, value: MPCSolution | None) -> None:
        self._last_sol, self._fast_last = value, None

    @property
    def mpc(self) -> LinearMPC | None:
        """The implicit MPC, condensed on first use (an explicit MPC needs it only to fall back)."""
        if self._mpc is None and self._mpc_spec is not None:
            spec = self._mpc_spec
            if id(spec) not in _MPC_PROTOTYPES:  # condense once per design in a process
                _MPC_PROTOTYPES[id(spec)] = (spec, LinearMPC(*spec))
            self._mpc = _MPC_PROTOTYPES[id(spec)][1].fresh_copy()
        return self._mpc

    @mpc.setter
    def mpc(self, value: LinearMPC | None) -> None:
        self._mpc = value

    # ------------------------------------------------------------------ set-up
    def _build(self, env) -> None:
        d = self.design
        p = env.model.nominal
        v = d.v_design or env.scenario.v0
        key = (d, p, float(v))
        if key not in _BUILD_CACHE:
            model, cfg, kf, ltr, nu = self._design_model(d, p, v)
            _BUILD_CACHE[key] = (model, cfg, kf, ltr, nu, (model, cfg))
        _model, _cfg, kf, self._ltr_target, nu, self._mpc_spec = _BUILD_CACHE[key]
        self._mpc = None
        self.kf = copy.copy(kf) if kf is not None else None  # own estimate, shared gain
        self._alpha_max = p.alpha_r_peak
        self._p = p
        self._nu = nu

    @staticmethod
    def _design_model(d: TruckMPCDesign, p: Any, v: float) -> tuple:
        """(prediction model, MPC config, Kalman filter, LTR target gain, nu) of a design."""
        lin = linear_truck_model(p, v)
        nu = 3 if d.braking else 1
        B = lin.B[:, :nu].copy()
        if d.braking:
            B[:, 1:] *= 1e3  # inputs in kN for conditioning
        C = np.vstack([lin.C, np.eye(6)[2]])  # [Y, LTR, yaw rate]
        if d.ltr_row == "roll":
            C[1, [0, 2]] = 0.0
        Bdist = lin.B_d
        if d.estimator is not None:
            nw = 5 if d.estimator.ltr_disturbance else 4
            Bw = np.zeros((6, nw))
            Bw[:, :3] = load_inputs(p) * 1e3  # kN, kN m
            Bw[1, 3] = 1.0  # Ẏ drift, m/s
            Bdist = np.hstack([lin.B_d, Bw])
        Ad, Bd, Bdd = discretize(lin.A, B, Bdist, d.Ts, method="zoh")
        assert Bdd is not None
        Dd = np.zeros((3, Bdd.shape[1]))
        if d.estimator is not None and d.estimator.ltr_disturbance:
            Dd[1, 5] = 1.0  # output disturbance on LTR
        model = LinearModel(A=Ad, B=Bd, C=C, Bd=Bdd, Dd=Dd)
        kf = None
        ltr_target = np.zeros(0)
        if d.estimator is not None:
            e = d.estimator
            ltr_target = (
                _ltr_target_gain(lin.A, B[:, 0], Bdist, C[1])
                if e.ltr_target
                else np.zeros(Bdist.shape[1])
            )
            nw = Bdd.shape[1] - 1
            Cy = np.vstack([np.eye(6), lin.C[1:2]]) if e.ltr_disturbance else np.eye(6)
            kf = SteadyStateKalman(
                Ad,
                Bd,
                Cy,
                Bw=Bdd[:, 1:],
                Cw=np.vstack([np.zeros((6, nw)), Dd[1:2, 1:]]) if e.ltr_disturbance else None,
                Bm=Bdd[:, :1],
                Q_x=np.square(e.sigma_x),
                Q_w=np.square(e.sigma_w[:nw]),
                R=np.square(e.sigma_y[: Cy.shape[0]]),
            )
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
        return model, cfg, kf, ltr_target, nu

    def reset(self, env) -> None:
        super().reset(env)
        u = self.env
        if u.scenario is None:  # bound before the env's first reset: build at the next reset
            return
        key = (id(u.model.nominal), self.design.v_design or u.scenario.v0, u.dt)
        if self._mpc_spec is None or key != self._key:
            self._build(u)
            self._key = key
        elif self._mpc is not None:
            self._mpc.reset_stats()
        if not self.lazy_qp:
            assert self.mpc is not None  # condense now, not inside the first solve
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
        self._x_est: np.ndarray | None = None
        self._w_est = np.zeros(self.kf.nw if self.kf is not None else 0)
        self._kf_started = False
        self._qb = None
        self.last_solution = None
        if not self.lazy_qp:
            self._fz = None
            if self._fusable():
                self._fz = self._fused_buffers()
                self._qb = _fused.QPBuffers(self)
                if not _fused_warmed:
                    _warm_fused(self._fz, self._qb)

    def _fusable(self) -> bool:
        """The fused sample applies: DAQP, no overridden method, a scenario to tabulate."""
        if not self.FUSED or self.env.scenario is None or "solve_qp" in self.__dict__:
            return False
        if any(getattr(type(self), k) is not getattr(TruckMPC, k) for k in self._FUSED_METHODS):
            return False
        return self.mpc is not None and isinstance(self.mpc._backend, _DAQPBackend)

    def _fused_buffers(self) -> _fused.FusedBuffers:
        """The episode's fused-kernel buffers; the controller's state attributes become views
        of them (u_prev, ŵ, the filter state)."""
        u = self.env
        steps = int(round(u.scenario.duration / u.dt))
        fz = _fused.FusedBuffers(self, steps // self._every + 2)
        self._u_prev, self._w_est = fz.u_prev, fz.w
        if self.kf is not None:
            self.kf._z = fz.z
        return fz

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

    def estimate(self, obs: np.ndarray) -> None:
        """One estimator step at a sample: time update with the input applied over the last
        sample (what the env actually applied: gated brakes, clipped steer), then the measurement
        update with this observation.  No-op without an estimator."""
        if self.kf is None:
            return
        x = self.state_from_obs(obs)
        y = np.append(x, float(obs[self._i["ltr"]])) if self.kf.ny == 7 else x
        if self._kf_started:
            self.kf.predict(self._u_applied, self._df_applied)
        else:
            self.kf.reset(x0=x)
            self._kf_started = True
        self._x_est, self._w_est = self.kf.update(y)

    def _record_applied(self, a: np.ndarray) -> None:
        env, p = self.env, self._p
        u = np.zeros(self._nu)
        u[0] = float(a[0]) * env.delta_r_max
        if self._nu == 3:
            u[1:] = np.maximum(np.asarray(a[1:], float), 0.0) * env.brake_torque_max / p.r_w / 1e3
        self._u_applied = u
        self._df_applied = np.array([float(env.scenario.delta_f(env.time))])

    def qp_arguments(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """The MPC's parameters at this step: state, previous input, previews and input bounds.

        The rear-steer bounds are ±δ_r,max intersected with Eq. 25 (fix A3); the per-solve
        override replaces the configured bounds, so the brake-force bounds are passed too.
        """
        d, env, i = self.design, self.env, self._i
        x = (
            self._x_est
            if self.kf is not None and self._x_est is not None
            else self.state_from_obs(obs)
        )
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
        y_ref = env.scenario.y_ref(t_r)
        if d.y_ref_speed is not None:
            reach = d.y_ref_speed * d.Ts * np.arange(1, d.Hp + 1)
            y_ref = x[1] + np.clip(y_ref - x[1], -reach, reach)
        out = {
            "x": x,
            "u_prev": self._u_prev.copy(),
            "y_ref": y_ref,
            "delta_f": env.scenario.delta_f(t_d),
            "u_min": u_min,
            "u_max": u_max,
        }
        if self.kf is not None:
            out["w"] = self._w_est.copy()
        return out

    def solve_qp(self, args: dict[str, np.ndarray]) -> np.ndarray:
        """Implicit MPC: first move u0 of the QP for ``args`` (solver status in ``last_solution``)."""
        assert self.mpc is not None, "reset(env) builds the MPC"
        sol = self.mpc.solve(
            args["x"],
            args["u_prev"],
            self.references(args),
            self.d_preview(args),
            u_bounds=(args["u_min"], args["u_max"]),
        )
        self.last_solution = sol
        return np.asarray(sol.u0, float)

    def references(self, args: dict[str, np.ndarray]) -> np.ndarray:
        """(Hp, 3) references of [Y, LTR, ψ̇]: the previewed Y_ref, LTR target, 0 (zero weight).

        Without an estimator the LTR reference is 0 (spec A17).  With it, the LTR reference is the
        *steady-state target* of the model's LTR row (offset-free MPC with a target calculation,
        Muske & Rawlings 1993): the state-only LTR row (A13) reads −0.12 at the paper's 10° crab
        where the plant's LTR is 0 (it drops the δ_f, δ_r feedthrough, spec §3.2), and tracking 0
        against it traded 0.15 m of steady Y offset for a fictitious LTR.  The target is the row's
        value at the model steady state (ψ̇ = φ̇ = 0, Ẏ = 0, no braking) for the previewed δ_f and
        the held ŵ: affine in both, so the explicit law keeps its affine parameter.
        """
        y_ref = np.asarray(args["y_ref"], float)
        ltr = np.zeros_like(y_ref)
        if "w" in args:
            df = np.asarray(args["delta_f"], float)
            df_next = np.append(df[1:], df[-1])  # r[k] is y[k+1]: the δ_f one sample later
            ltr = self._ltr_target[0] * df_next + float(self._ltr_target[1:] @ args["w"])
        return np.column_stack([y_ref, ltr, np.zeros_like(y_ref)])

    def d_preview(self, args: dict[str, np.ndarray]) -> np.ndarray:
        """(Hp, nd) disturbance preview: δ_f, and the estimate ŵ held over the horizon."""
        df = np.asarray(args["delta_f"], float)[:, None]
        if "w" not in args:
            return df
        return np.hstack([df, np.tile(np.asarray(args["w"], float), (df.shape[0], 1))])

    def to_action(self, u: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """Normalized env action from the MPC input u = [δ_r, ρ_rl, ρ_rr] (rad, kN)."""
        self._u_prev = np.asarray(u, float).copy()
        a = np.zeros(3, dtype=np.float32)
        a[0] = np.clip(u[0] / self.env.delta_r_max, -1.0, 1.0)
        if self._nu == 3:
            vx = max(float(obs[self._i["v_x"]]), 1.0)
            a[1:] = self.brake_command(np.asarray(u[1:]) * 1e3, float(obs[self._i["yaw_rate"]]), vx)
        self._record_applied(a)
        return a

    def _solve(self, obs: np.ndarray) -> np.ndarray:
        if self._qb is not None:
            return self._solve_fused(obs, self._qb)
        self.estimate(obs)
        return self.to_action(self.solve_qp(self.qp_arguments(obs)), obs)

    def _solve_fused(self, obs: np.ndarray, qb: _fused.QPBuffers) -> np.ndarray:
        """One sample on the fused path (:attr:`FUSED`): LinearMPC.solve's steps, counters and
        fallback (the plan shifted, then held) with the vector work compiled."""
        fz, mpc = self._fz, self._mpc
        assert fz is not None and mpc is not None
        k = self.env._k
        s = k // self._every
        tab = fz.tab
        if k % self._every or s >= tab.shape[0]:  # off the sample grid
            tab, s = fz.table_at(np.array([k])), 0
        t0 = time.perf_counter()
        if not _fused.truck_mpc_vectors(obs, s, tab, fz.fb, fz.ci, qb.qf, qb.qi):
            raise ValueError(f"{self.name}: the MPC parameters (state estimate) contain NaN or inf")
        if self.kf is not None and self._x_est is None:
            self._x_est = fz.x
        try:
            res = mpc._backend.solve(qb.f, qb.l, qb.u, None)
        except Exception as exc:  # as LinearMPC.solve: the loop must not die on a solver bug
            logger.debug("QP backend raised %r", exc)
            res = _QPResult(x=None, status="solver_error", ok=False, iterations=0, time_s=math.nan)
        if res.ok and (res.x is None or res.x.shape != (mpc._n,) or not np.isfinite(res.x).all()):
            res.ok, res.status = False, "nan_solution"
        U: np.ndarray = qb.plan
        if res.ok:
            assert res.x is not None
            mpc._z_prev = res.x
            if not _fused.truck_mpc_finish(res.x, obs, s, tab, fz.fb, fz.ci, fz.act, qb.qf, qb.qi):
                # a solver-tolerance overshoot of a hard bound: LinearMPC's projection
                up, ulo, uhi = self._fused_bounds()
                U, _ = mpc._project_plan(qb.plan.copy(), up, ulo, uhi)
                self._fused_action(U[0], obs, s, tab)
            mpc._plan, mpc._plan_age = U, 0
        else:
            up, ulo, uhi = self._fused_bounds()
            U = mpc._fallback_plan(up, ulo, uhi)
            mpc._z_prev = None
            mpc._backend.reset()
            if not mpc._warned:
                logging.getLogger("vehgym.baselines.linear_mpc").warning(
                    "LinearMPC: QP %s, using fallback plan (logged once)", res.status
                )
                mpc._warned = True
            self._fused_action(U[0], obs, s, tab)
        dt = time.perf_counter() - t0
        mpc._n_solves += 1
        mpc._n_fallback += int(not res.ok)
        mpc._times.append(dt)
        mpc._status[res.status] += 1
        mpc._iter_max = max(mpc._iter_max, res.iterations)
        self._fast_last = (res, U, dt)
        return fz.act.copy()

    def _fused_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u_prev, u_min, u_max) of the current sample from the fused θ, in LinearMPC's
        per-step (Hc, nu) form, clipped to ±BIG_BOUND (LinearMPC._input_bounds)."""
        assert self._fz is not None and self._mpc is not None
        th, nu, Hp, Hc = self._fz.theta, self._nu, self.design.Hp, self._mpc._Hc
        o = 6 + nu + 2 * Hp
        lo = np.clip(np.broadcast_to(th[o : o + nu], (Hc, nu)), -BIG_BOUND, BIG_BOUND)
        hi = np.clip(np.broadcast_to(th[o + nu : o + 2 * nu], (Hc, nu)), -BIG_BOUND, BIG_BOUND)
        return th[6 : 6 + nu].copy(), lo, hi

    def _fused_action(self, u0: np.ndarray, obs: np.ndarray, s: int, tab: np.ndarray) -> None:
        assert self._fz is not None
        fz = self._fz
        u = np.ascontiguousarray(u0, dtype=np.float64)
        _fused.truck_empc_finish(u, obs, s, tab, fz.fb, fz.ci, fz.act)

    def _fused_solution(self, res: _QPResult, U: np.ndarray, dt: float) -> MPCSolution:
        """MPCSolution of a fused solve (what LinearMPC.solve returns), from its buffers."""
        assert self._qb is not None and self._mpc is not None
        qb, mpc = self._qb, self._mpc
        assert self._fz is not None
        up = self._fz.theta[6 : 6 + self._nu].copy()
        U = np.array(U, dtype=float)
        dU = np.diff(U, axis=0, prepend=up[None, :])
        Yvec = qb.yfree + mpc._Su @ dU.ravel()
        slack = mpc._slack_of(Yvec, mpc._ylo_default, mpc._yhi_default)
        E = qb.e
        c0 = float(E @ (mpc._Qbar @ E))
        if mpc._Ku is not None and mpc._Rubar is not None:
            w = np.tile(up, mpc._Hp) - np.tile(mpc._u_ref_default, mpc._Hp)
            c0 += float(w @ (mpc._Rubar @ w))
        return MPCSolution(
            u0=U[0].copy(),
            U=U,
            Y_pred=Yvec.reshape(mpc._Hp, mpc._ny),
            slack=slack,
            status=res.status,
            solve_time_s=dt,
            qp_time_s=res.time_s,
            iterations=res.iterations,
            used_fallback=not res.ok,
            cost=mpc._cost(dU.ravel(), slack, qb.f, c0),
        )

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
        if self._mpc is not None:
            for k, v in self._mpc.stats().items():
                if isinstance(v, (int, float)):
                    s[f"qp_{k}"] = float(v)
        return s


_fused_warmed: list[bool] = []


def _warm_fused(fz: _fused.FusedBuffers, qb: _fused.QPBuffers) -> None:
    """Run the fused kernels once on copies (numba loads its cache at a signature's first call,
    ~20 ms that would otherwise land in the first timed solve)."""
    obs = np.zeros(fz.ci.max() + 1)
    obs[fz.ci[_fused.C_IVX]] = 10.0
    fb, act, tab, qf = fz.fb.copy(), fz.act.copy(), fz.tab.copy(), qb.qf.copy()
    _fused.truck_mpc_vectors(obs, 0, tab, fb, fz.ci, qf, qb.qi)
    _fused.truck_mpc_finish(np.zeros(qb.f.size), obs, 0, tab, fb, fz.ci, act, qf, qb.qi)
    _fused.truck_empc_finish(np.zeros(fz.u_prev.size), obs, 0, tab, fb, fz.ci, act)
    _fused_warmed.append(True)


def _ltr_target_gain(A: np.ndarray, b_dr: np.ndarray, Bdist: np.ndarray, c_ltr: np.ndarray):
    """Gain g with LTR_row(x_ss) = g · [δ_f, w]: the continuous model's steady state with
    ψ̇ = φ̇ = 0 and Ẏ = 0, solved for (v_y, ψ, φ, δ_r) from the rows v̇_y, Ẏ, ψ̈, φ̈ = 0."""
    rows, cols = [0, 1, 2, 4], [0, 3, 5]
    M = np.column_stack([A[np.ix_(rows, cols)], b_dr[rows]])
    z = np.linalg.solve(M, -Bdist[rows])  # (4, 1 + nw): per unit δ_f and w
    return c_ltr[cols] @ z[:3]


def make_ars_mpc() -> TruckMPC:
    return TruckMPC(replace(TruckMPCDesign(), braking=False), name="ars-mpc")


def make_mpc() -> TruckMPC:
    return TruckMPC(TruckMPCDesign(), name="mpc")


def make_mpc_paper() -> TruckMPC:
    """``mpc`` without the estimator: the measured state and the wind unmodelled (spec A9)."""
    return TruckMPC(PAPER_DESIGN, name="mpc-paper")

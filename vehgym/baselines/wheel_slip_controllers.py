"""Reference controllers for ``WheelSlip-v0`` (specs/wheel-slip.md §3).

Every controller reads only the observation (speed u, wheel speed, slip λ, applied torque,
previous command, slip target λ_d, driver demand T_bD, measured acceleration) and the env's
*nominal* model (``env.unwrapped.model.nominal``: corner mass m_c, F_z = m_c g, R_e, I_w;
``model.nominal_surface``: the road it may assume).  None reads the true road.

Half car (``model="half-car"``): every law runs per wheel, decentralised (spec §5 [GUESS]: "each
wheel gets its own controller, with its own F_z and u = vehicle u").  The wheel loads are the
nominal quasi-static ones of spec Eq. (2.2.9) at the measured acceleration, and the single-corner
"corner mass" of each wheel is m_c,i = F_z,i / g (so that μ F_z,i / m_c,i = μ g, the vehicle
deceleration when both wheels use the same friction).

Common logic (spec §3.1, Eq. 3.2.5, faithful-intent reading of spec §7 item 9): the applied
command is ``T_b = clip(min(T_bD, T_bC), 0, T_max)``, the slip controller only ever *reduces*
the driver's demand; below the env's ``u_stop`` the episode has ended.

| name | law | model knowledge |
|---|---|---|
| ``open-loop`` | T_b = T_bD (no slip control, spec §5 S1: the wheel locks) | none |
| ``exact-cancellation`` | feedback linearisation, Eq. (3.2.2): T_bC = (I_w u/R_e)[(1/u) k(λ) F_z μ_n(λ) + K_P e], e = λ_d − λ, k(λ) = (1 − λ)/m_c + R_e²/I_w | nominal vehicle and nominal surface μ_n |
| ``adaptive`` | certainty equivalence, Eqs. (3.3.1), (3.3.5): θ = μ F_z unknown, θ̂' = γ e k(λ)/u, with projection onto [0, 1.5 F_z] | nominal vehicle only |
| ``onoff-abs`` | rule-based increase / hold / release modulator on slip thresholds, low-speed cut-off | none |
| ``pid`` | PI on slip error with the gain scheduled by speed (the torque-to-slip gain is R_e/(I_w u)), integrator in torque units with anti-windup | nominal vehicle (R_e, I_w) for the schedule |
| ``mpc`` | linear slip MPC (:mod:`vehgym.baselines.linear_mpc`) on [λ, T_b] with the actuator's rate limit as a move bound, re-linearised every step, friction from the measured acceleration, offset-free disturbance estimate | nominal vehicle and actuator |

Gains are [GUESS] values (the thesis gives none, spec §4.3): K_P = 50 1/s (spec §8.1),
γ = 5e7 (spec §8.1), θ̂(0) = 0.5 F_z (spec §8.1: "deliberately wrong initial estimate"); the
PI, on/off and MPC settings were tuned on the emergency stop (benchmarks/wheel_slip_stopping_table.py).

Actuator: the laws of spec §3 assume an instantaneous torque (spec §2.8).  The env's default
actuator lags by 20 ms and is rate limited, so every controller except ``open-loop`` inverts
the *nominal* lag over one period (``compensate_actuator``, see :class:`_SlipController`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..models import burckhardt as bk
from .base import Controller

__all__ = [
    "OpenLoopBraking",
    "ExactCancellationController",
    "AdaptiveSlipController",
    "OnOffABS",
    "SlipPIDController",
    "SlipMPCController",
    "register",
]

ENV_ID = "WheelSlip-v0"


class _SlipController(Controller):
    """Shared plumbing: observation indices, nominal parameters, driver cap, torque → action.

    Per-wheel quantities are numpy arrays of length ``n_wheels`` (1: quarter car, 2: half car).

    ``compensate_actuator``: invert the nominal actuator's first-order lag over one period, so
    the applied torque reaches the desired one at the end of the period when the rate limit
    allows: ``c = T_b + (T_des − T_b) / (1 − exp(−dt/τ))`` (identity for an ideal actuator).
    The laws of spec §3 assume an instantaneous torque (spec §2.8); without this the 20 ms lag
    makes them overshoot on low-friction roads.
    """

    compensate_actuator = True
    env_ids = (ENV_ID,)

    def reset(self, env) -> None:
        super().reset(env)
        e = self.env
        i = e.obs_index
        sfx = getattr(e, "wheel_suffixes", ("",))
        self._nw = len(sfx)
        self._i = i
        self._i_slip = [i["slip" + s] for s in sfx]
        self._i_T = [i["brake_torque" + s] for s in sfx]
        self._i_prev = [i["prev_torque_cmd" + s] for s in sfx]
        self._i_u, self._i_acc = i["speed"], i["accel"]
        self._i_tgt, self._i_drv = i["target_slip"], i["driver_torque"]
        p = e.model.nominal
        self._g = float(p.g)
        self._R_e = float(p.R_e)
        if self._nw == 1:
            self._I_w = np.array([p.I_w])
            self._F_z0 = np.array([p.F_z])
            self._m_c0 = np.array([p.m_c])
        else:
            self._I_w = np.array([p.I_wf, p.I_wr])
            self._F_z0 = np.array(p.static_loads)
            self._m_c0 = self._F_z0 / self._g
            self._hc = (p.m, p.h, p.l)
        self._F_z, self._m_c = self._F_z0.copy(), self._m_c0.copy()
        self._Tmax = float(e.torque_max)
        self._dt = float(e.dt)
        self._u_stop = float(e.u_stop)
        self._surf = e.model.nominal_surface
        act = p.actuator
        self._lag_gain = 1.0 / (1.0 - math.exp(-self._dt / act.tau)) if act.tau > 0 else 1.0

    def _read(self, obs):
        """(u, λ (n_w,), λ_d, T_bD, T_b (n_w,)) from the observation; updates the wheel loads."""
        obs = np.asarray(obs, dtype=float)
        u = max(float(obs[self._i_u]), 0.5)
        lam = obs[self._i_slip]
        T_b = obs[self._i_T] * self._Tmax
        if self._nw == 2:  # quasi-static load transfer at the measured acceleration (Eq. 2.2.9)
            m, h, l = self._hc
            dF = m * h * float(obs[self._i_acc]) / (2.0 * l)
            self._F_z = np.maximum(self._F_z0 + np.array([-dF, dF]), 1.0)
            self._m_c = self._F_z / self._g
        return u, lam, self._slip_target(obs), float(obs[self._i_drv]) * self._Tmax, T_b

    def _slip_target(self, obs):
        """Slip set-point λ_d: the scenario's, from the observation (a float).

        Surface-adaptive subclasses (:mod:`vehgym.baselines.wheel_slip_abs`) override this with
        their per-wheel estimated-peak target (an array of length ``n_wheels``)."""
        return float(obs[self._i_tgt])

    def _k(self, lam):
        return (1.0 - lam) / self._m_c + self._R_e**2 / self._I_w

    def _action(self, torque, T_d: float, T_b=None) -> np.ndarray:
        T = np.clip(np.minimum(torque, T_d), 0.0, self._Tmax)
        if self.compensate_actuator and T_b is not None and self._lag_gain != 1.0:
            T = np.clip(T_b + (T - T_b) * self._lag_gain, 0.0, self._Tmax)
        return (2.0 * np.broadcast_to(T, (self._nw,)) / self._Tmax - 1.0).astype(np.float32)


class OpenLoopBraking(_SlipController):
    """No slip control: the driver's demand goes straight to the brake (spec §5 S1)."""

    name = "open-loop"

    def act(self, obs):
        return self._action(self._Tmax, self._read(obs)[3])


@dataclass(frozen=True)
class CancellationGains:
    K_P: float = 50.0  # 1/s, spec §8.1 [GUESS]


class ExactCancellationController(_SlipController):
    """Known-parameter feedback linearisation, Eq. (3.2.2), with the nominal surface."""

    name = "exact-cancellation"

    def __init__(self, gains: CancellationGains | None = None) -> None:
        super().__init__()
        self.gains = gains or CancellationGains()

    def _mu_model(self, lam):
        """Friction the law cancels: the nominal surface's μ_n(λ) (overridden by the ABS
        variant with the estimated curve)."""
        return bk.mu_signed(lam, self._surf)

    def act(self, obs):
        u, lam, lam_d, T_d, T_b = self._read(obs)
        e = lam_d - lam
        mu_n = self._mu_model(lam)
        T_c = (self._I_w * u / self._R_e) * (
            self._k(lam) * self._F_z * mu_n / u + self.gains.K_P * e
        )
        return self._action(T_c, T_d, T_b)


@dataclass(frozen=True)
class AdaptiveGains:
    K_P: float = 50.0  # 1/s, spec §8.1 [GUESS]
    gamma: float = 5e7  # spec §8.1 [GUESS]
    theta0_frac: float = 0.5  # θ̂(0) / F_z, spec §8.1 [GUESS]
    theta_max_frac: float = 1.5  # projection bound θ̂ <= 1.5 F_z (above every Table 2.1 μ_max)
    gain_cap: float = (
        0.3  # largest per-step adaptation loop gain (dt k/u)^2 γ (discretization guard)
    )


class AdaptiveSlipController(_SlipController):
    """Certainty-equivalence adaptive slip control, Eqs. (3.3.1) and (3.3.5), θ = μ F_z unknown.

    The update is integrated with forward Euler at the control period and projected onto
    [0, θ_max] (standard parameter projection; it keeps the Lyapunov argument of Eq. 3.3.6).
    Near standstill γ is capped (``gain_cap``) because the continuous-time law, sampled every
    10 ms, has a per-step loop gain growing like 1/u² (deviation from the thesis, which
    integrates in continuous time).
    """

    name = "adaptive"

    def __init__(self, gains: AdaptiveGains | None = None) -> None:
        super().__init__()
        self.gains = gains or AdaptiveGains()

    def reset(self, env) -> None:
        super().reset(env)
        self.theta_hat = self.gains.theta0_frac * self._F_z0.copy()

    def act(self, obs):
        g = self.gains
        u, lam, lam_d, T_d, T_b = self._read(obs)
        e = lam_d - lam
        k = self._k(lam)
        T_c = (self._I_w * u / self._R_e) * (g.K_P * e + k * self.theta_hat / u)
        # Discrete-time cap: one adaptation step moves the slip by about (dt k / u)^2 γ e, so the
        # continuous law's effective gain grows like 1/u^2 and a 10 ms update goes unstable near
        # u_stop (seen on snow).  Cap it so that this per-step loop gain stays <= gain_cap.
        gamma = np.minimum(g.gamma, g.gain_cap * (u / (self._dt * k)) ** 2)
        self.theta_hat = np.clip(
            self.theta_hat + self._dt * gamma * e * k / u, 0.0, g.theta_max_frac * self._F_z0
        )
        return self._action(T_c, T_d, T_b)


@dataclass(frozen=True)
class OnOffGains:
    band_low: float = 0.02  # increase the torque while λ < λ_d − band_low
    band_high: float = 0.03  # release while λ > λ_d + band_high; hold in between
    rate_first: float = 15000.0  # N m/s, first application (until λ first reaches λ_d − band_low)
    rate_up: float = 3000.0  # N m/s, later increases
    rate_down: float = 15000.0  # N m/s, release
    u_cutoff: float = 2.0  # m/s, below: ABS off, the driver demand passes (the env stops at u_stop)
    t_lead: float = 0.03  # s, thresholds act on the slip extrapolated by t_lead (slip-rate lead)


class OnOffABS(_SlipController):
    """Rule-based ABS modulator: increase / hold / release the torque on slip thresholds.

    Reads slip, target, applied torque and driver demand only (no model beyond the shared
    actuator-lag compensation).  The thresholds act on the slip extrapolated ``t_lead`` ahead
    with the measured slip rate (the role of the wheel-deceleration thresholds of a production
    ABS).  The first application ramps at ``rate_first``; afterwards the torque rises slowly
    (``rate_up``) while the slip is below the band, holds inside it and falls fast
    (``rate_down``, from the applied torque) above it.  Below ``u_cutoff`` the modulator is off
    (low-speed cut-off).
    """

    name = "onoff-abs"

    def __init__(self, gains: OnOffGains | None = None) -> None:
        super().__init__()
        self.gains = gains or OnOffGains()

    def reset(self, env) -> None:
        super().reset(env)
        self._T: np.ndarray | None = None
        self._first = np.ones(self._nw, bool)
        self._lam_prev: np.ndarray | None = None

    def act(self, obs):
        g = self.gains
        u, lam, lam_d, T_d, T_b = self._read(obs)
        if u < g.u_cutoff:
            return self._action(T_d, T_d)
        if self._T is None:
            self._T = T_b.copy()
        rate = np.zeros(self._nw) if self._lam_prev is None else (lam - self._lam_prev) / self._dt
        self._lam_prev = lam.copy()
        lam_x = lam + g.t_lead * rate
        self._first &= lam_x < lam_d - g.band_low
        release = lam_x > lam_d + g.band_high
        apply = lam_x < lam_d - g.band_low
        up = np.where(self._first, g.rate_first, g.rate_up) * self._dt
        T = np.where(
            release,
            np.minimum(self._T, T_b) - g.rate_down * self._dt,
            np.where(apply, self._T + up, self._T),
        )
        self._T = np.clip(T, 0.0, T_d)
        return self._action(self._T, T_d, T_b)


@dataclass(frozen=True)
class PIDGains:
    K_p: float = 60.0  # 1/s, proportional gain in slip-rate units (scaled by I_w u / R_e)
    K_i: float = 700.0  # 1/s², integral gain (scaled by I_w u / R_e)
    K_d: float = 0.0  # -, derivative gain on the slip (scaled by I_w u / R_e)


class SlipPIDController(_SlipController):
    """PI(D) slip control with speed-scheduled gains (SURVEY §5: fixed gains lock at low speed).

    ``T = I + s(u) (K_p e + K_d ė)``, ``I += s(u) K_i e dt`` with ``s(u) = I_w u / R_e``: the
    plant's torque-to-slip-rate gain is R_e/(I_w u), so scaling by s(u) keeps the loop gain
    constant as the vehicle slows.  The integrator holds a torque (the equilibrium torque
    does not depend on u) and stops integrating while the command saturates (anti-windup).
    """

    name = "pid"

    def __init__(self, gains: PIDGains | None = None) -> None:
        super().__init__()
        self.gains = gains or PIDGains()

    def reset(self, env) -> None:
        super().reset(env)
        self._I = np.zeros(self._nw)
        self._e_prev = None

    def act(self, obs):
        g = self.gains
        u, lam, lam_d, T_d, T_b = self._read(obs)
        e = lam_d - lam
        s = self._I_w * u / self._R_e
        de = np.zeros(self._nw) if self._e_prev is None else (e - self._e_prev) / self._dt
        self._e_prev = e
        T_unsat = self._I + s * (g.K_p * e + g.K_d * de)
        hi = min(T_d, self._Tmax)
        I_new = np.clip(self._I + s * g.K_i * e * self._dt, 0.0, hi)
        ok = ((T_unsat < hi) | (e < 0)) & ((T_unsat > 0) | (e > 0))
        self._I = np.where(ok, I_new, self._I)
        return self._action(T_unsat, T_d, T_b)


@dataclass(frozen=True)
class SlipMPCConfig:
    """Weights and horizons of :class:`SlipMPCController` (all [GUESS], tuned on the emergency stop).

    Cost per sample: ``(λ − λ_d)² / slip_tol² + (ΔT / move_tol)²`` (a 0.01 slip error weighs as
    much as a 200 N m torque move).  ``slip_max``: soft upper slip bound (lock-up guard).
    """

    Hp: int = 15
    Hc: int = 4
    slip_tol: float = 0.01
    move_tol: float = 200.0
    slip_max: float = 0.3
    slip_max_margin: float = 0.1  # the soft bound is max(slip_max, λ_d + slip_max_margin)
    disturbance_filter: float = 0.5  # weight of the newest one-step prediction error
    friction: str = "measured"  # "measured": μ = −accel/g, slope 0; "nominal": μ_n(λ0), μ_n'(λ0)
    backend: Literal["osqp", "daqp"] = "daqp"


class SlipMPCController(_SlipController):
    """Linear slip MPC on the shared :class:`~vehgym.baselines.linear_mpc.LinearMPC` core.

    The MPC plans the *torque at the end of each period*, T_b[k+1] = v[k]; the actuator lag is
    inverted by the shared compensator (:class:`_SlipController`), and the nominal actuator's
    rate limit R becomes the MPC's hard move bound |v[k] − v[k−1]| ≤ R dt, so the plan knows how
    fast the torque can actually fall.  Slip model, re-linearised every step at the measured
    slip λ0, applied torque T0 and speed u (nominal vehicle; spec Eq. 2.2.6)::

        dλ/dt = a (λ − λ0) + b (T_b − T0) + f(λ0, T0) + δ/dt
        a = −(F_z/u) [k(λ0) μ'(λ0) − μ(λ0)/m_c],   b = R_e / (I_w u)
        f(λ, T) = −(1/u) k(λ) F_z μ(λ) + b T

    with the friction μ(λ0) = −accel/g measured by the accelerometer and the slope μ' = 0
    (``friction="measured"``, default: no assumption about the road), or the nominal surface's
    μ_n(λ0), μ_n'(λ0) (``friction="nominal"``: overshoots badly on snow with a dry-asphalt
    nominal road).  Discretised exactly in λ with the torque taken as the mean
    (T_b[k] + T_b[k+1])/2 over the period (the new torque for the whole period with an ideal
    actuator).  State [λ, T_b], input v, output λ.  ``δ`` is an offset-free disturbance estimate
    (the filtered one-step prediction error of the slip).  Bounds: 0 ≤ v ≤ min(T_bD, T_max)
    (hard), λ ≤ ``slip_max`` (soft).  The QP is rebuilt every step (about 1 ms with DAQP; one
    MPC per wheel on the half car); solver failures fall back to the shifted plan as
    :mod:`~vehgym.baselines.linear_mpc` documents, and are counted in ``stats``.
    """

    name = "mpc"

    def __init__(self, config: SlipMPCConfig | None = None) -> None:
        super().__init__()
        self.config = config or SlipMPCConfig()

    def reset(self, env) -> None:
        super().reset(env)
        if self.config.friction not in ("measured", "nominal"):
            raise ValueError(
                f"SlipMPCConfig.friction must be 'measured' or 'nominal', got {self.config.friction!r}"
            )
        act = self.env.model.nominal.actuator
        self._rate_step = (
            float(act.rate_max) * self._dt if math.isfinite(act.rate_max) else self._Tmax
        )
        # An ideal actuator applies the new torque for the whole period; a lagged, rate-limited
        # one (with the lag compensator) moves roughly linearly: mean of old and new.
        self._w_new = 1.0 if act.is_ideal else 0.5
        self._delta = np.zeros(self._nw)
        self._pred: np.ndarray | None = None
        self._n_fallback = 0
        self._n_solves = 0

    def _friction(self, j, lam0, mu_meas):
        """(μ(λ0), μ'(λ0)) of the prediction model for wheel ``j`` (see the class docstring;
        the ABS variant overrides it with the estimated curve)."""
        if self.config.friction == "measured":
            return mu_meas, 0.0
        return float(bk.mu_signed(lam0, self._surf)), float(bk.dmu_signed(lam0, self._surf))

    def _build(self, j, u, lam0, T0, delta, mu_meas, lam_d=0.1):
        from .linear_mpc import LinearModel, LinearMPC, MPCConfig

        cfg = self.config
        mu0, dmu0 = self._friction(j, lam0, mu_meas)
        m_c, F_z, I_w = float(self._m_c[j]), float(self._F_z[j]), float(self._I_w[j])
        k0 = (1.0 - lam0) / m_c + self._R_e**2 / I_w
        a = -(F_z / u) * (k0 * dmu0 - mu0 / m_c)
        b = self._R_e / (I_w * u)
        f0 = -k0 * F_z * mu0 / u + b * T0
        dt = self._dt
        ead = math.exp(a * dt)
        phi = (ead - 1.0) / a if abs(a * dt) > 1e-9 else dt
        c0 = f0 - a * lam0 - b * T0
        w = self._w_new  # share of the period during which the new torque acts
        A = np.array([[ead, (1.0 - w) * phi * b], [0.0, 0.0]])
        B = np.array([[w * phi * b], [1.0]])
        e = np.array([phi * c0 + delta, 0.0])
        model = LinearModel(A=A, B=B, C=np.array([[1.0, 0.0]]), e=e)
        r = self._rate_step
        mcfg = MPCConfig(
            Hp=cfg.Hp,
            Hc=cfg.Hc,
            Q=[1.0 / cfg.slip_tol**2],
            R_du=[1.0 / cfg.move_tol**2],
            u_min=[0.0],
            u_max=[self._Tmax],
            du_min=[-r],
            du_max=[r],
            # The lock-up guard sits at least slip_max_margin above the target (a target
            # near a high peak, e.g. cobblestone's 0.40, would otherwise be cut off).
            y_max=[max(cfg.slip_max, lam_d + cfg.slip_max_margin)],
            backend=cfg.backend,
            slack_l1=1e5,
            slack_l2=1e6,
        )
        return LinearMPC(model, mcfg), model

    def act(self, obs):
        u, lam, lam_d, T_d, T_b = self._read(obs)
        if self._pred is not None:
            self._delta = self._delta + self.config.disturbance_filter * (lam - self._pred)
        mu_meas = max(-float(np.asarray(obs)[self._i_acc]) / self._g, 0.0)
        hi = min(T_d, self._Tmax)
        v = np.empty(self._nw)
        pred = np.empty(self._nw)
        lam_ds = np.broadcast_to(np.asarray(lam_d, dtype=float), (self._nw,))
        for j in range(self._nw):
            lam0 = min(max(float(lam[j]), 0.0), 0.95)
            ld = float(lam_ds[j])
            mpc, model = self._build(j, u, lam0, float(T_b[j]), float(self._delta[j]), mu_meas, ld)
            x0 = np.array([float(lam[j]), float(T_b[j])])
            sol = mpc.solve(
                x0, [float(T_b[j])], np.full(self.config.Hp, ld), u_bounds=([0.0], [hi])
            )
            self._n_solves += 1
            self._n_fallback += int(sol.used_fallback)
            v[j] = float(sol.u0[0])
            pred[j] = float((model.A @ x0 + model.B[:, 0] * v[j] + model.e)[0])
        self._pred = pred
        return self._action(v, T_d, T_b)

    def stats(self) -> dict[str, float]:
        s = super().stats()
        s["qp_solves"] = float(self._n_solves)
        s["qp_fallbacks"] = float(self._n_fallback)
        return s


def register() -> None:
    """Register the controllers for WheelSlip-v0 in the baselines registry."""
    from . import register_controller

    register_controller(ENV_ID, "open-loop", OpenLoopBraking)
    register_controller(ENV_ID, "exact-cancellation", ExactCancellationController)
    register_controller(ENV_ID, "adaptive", AdaptiveSlipController)
    register_controller(ENV_ID, "onoff-abs", OnOffABS)
    register_controller(ENV_ID, "pid", SlipPIDController)
    register_controller(ENV_ID, "mpc", SlipMPCController)
    from .wheel_slip_abs import register as _register_abs  # surface-adaptive variants

    _register_abs()

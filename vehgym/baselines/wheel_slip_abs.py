"""Surface-adaptive ABS for ``WheelSlip-v0``: the thesis slip laws tracking an estimated peak.

The thesis laws (:mod:`vehgym.baselines.wheel_slip_controllers`, spec §3) hold the fixed slip
target λ_d = 0.1 (spec §4.3).  That is below the peak on dry and wet asphalt, beyond it on snow,
and far below it on cobblestone (peak 0.40), where holding it stops longer than a locked wheel.
The controllers here replace the fixed target by the **estimated peak slip** of the road under
each wheel, identified online by :class:`~vehgym.baselines.friction_estimation.FrictionCurveEstimator`
(multiple-model RLS on the Burckhardt curve, Tanelli et al. 2009) from what the observation
gives; the slip law underneath is unchanged.

| name | slip law (spec §3) | friction model of the law |
|---|---|---|
| ``abs-pid`` | speed-scheduled PI (``pid``) | none |
| ``abs-adaptive`` | certainty-equivalence adaptive, Eqs. 3.3.1/3.3.5 (``adaptive``) | θ̂ = μ F_z adapted |
| ``abs-mpc`` | linear slip MPC (``mpc``) | estimated μ̂(λ0), μ̂'(λ0) (instead of μ = −a/g, slope 0) |
| ``abs-exact-cancellation`` | feedback linearisation, Eq. 3.2.2 | estimated curve μ̂(λ) (instead of the nominal surface) |
| ``abs`` | alias of the best one on the emergency stops (``abs-exact-cancellation``) | |

Friction samples (never the true road)
--------------------------------------
Every period the estimator gets one (slip, friction) pair, the slip being the mean of the last
two observed slips (the measurement is a mean over the period):

* quarter car: ``μ = −accel / g`` from the measured vehicle deceleration (exact for spec §2.2);
* half car: per wheel from the wheel torque balance (spec Eq. 2.2.1),
  ``μ_i = (T̄_b,i + I_w Δω_i/dt) / (R_e F_z,i)`` with the mean applied torque of the period, the
  observed wheel speeds, and the nominal quasi-static load F_z,i at the measured acceleration
  (Eq. 2.2.9): the vehicle deceleration alone cannot separate a front and a rear road.

Target supervisor (safe fallback)
---------------------------------
Per wheel, every period (λ_d: the scenario's conservative target from the observation; λ̂*:
the estimated peak; [λ_lo, λ_hi]: the slip range of the estimator's recent samples):

* no sample yet: goal = λ_d;
* **confident** (rising branch seen and data past λ̂*, see the estimator):
  goal = ``peak_fraction`` · λ̂* (1.0: the peak itself);
* **not confident, rising branch seen**: the goal steps up from λ_d towards the estimate,
  ``min((1 + probe) λ̂*, max(λ_d, λ_hi (1 + explore_rel) + explore_abs))``: a trust region
  around the explored data, so the slip only goes where the rising branch has been seen to keep
  rising, and a probe 10 % past the estimated peak so that the data can show it;
* **not confident, only the flat part beyond a peak seen** (after a change to a
  lower-friction road the slip jumps past the new peak): the goal steps *down*,
  ``λ_lo (1 − explore_down)``, until the rising branch appears (or the floor is reached);
* the target follows the goal at most ``target_rate`` per second and stays in
  [``lam_floor``, ``lam_ceiling``].

**Excitation and the slope test** (once confident).  A held slip carries no information about
the shape of μ(λ): after a change to a road that gives the same friction at the held slip
(snow → cobblestone at λ ≈ 0.03-0.05: the torque, hence μ, stays, only the slip moves), the
a-priori error stays inside the noise, the CUSUM never fires and the RLS bends its curve until
the held slip *is* its peak (random seed 1005: 1.33× the open-loop locked-wheel stop).  So a
square wave of ``dither_abs`` = 0.01 absolute slip (half period ``dither_half_period`` = 6
samples) rides on the target, and a model-free test reads the local slope of the last
``slope_window`` = 24 (λ, μ) samples as an elasticity ``(dμ/dλ) λ̄/μ̄``: about 0 at a peak,
about 1 on the near-linear start of a curve; above ``slope_elasticity`` = 0.5 the estimator
re-identifies (:meth:`FrictionCurveEstimator.reidentify`) and the exploration above runs again.
An absolute amplitude costs ½|μ''| A² at the peak, 0.05 % (dry) to 0.15 % (snow) of μ_max; a
relative one (``dither``, default 0) is too small on snow to show the slope.  ``abs-adaptive``
uses half the amplitude (its θ̂ adaptation follows the square wave and loses more on snow).

So while not confident the target is never below the conservative law's λ_d where the data say
the friction still rises beyond it, and never jumps to an extrapolated peak; end to end every
``abs-*`` variant stops no longer than the fixed-target law it wraps on the four surfaces
(tests/test_wheel_slip_abs.py).

After a detected surface change (CUSUM or slope test) the estimator drops its confidence and
the target moves from where it is inside the trust region again (re-identification).

Exposing the estimate
---------------------
The env never reads controller internals.  Each controller keeps a per-step :attr:`trace`
(``t``, ``peak_slip``, ``target``, ``confident`` per wheel, lists) and its ``stats()`` adds the
final estimate, the number of detected changes and the time to the first confident estimate;
``vehgym.plots.wheel_slip.figure_peak_estimates`` plots the trace against the true peak.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .friction_estimation import (
    FrictionCurveEstimator,
    FrictionEstimatorConfig,
    mu_from_accel,
    mu_from_wheel_torque,
)
from .wheel_slip_controllers import (
    AdaptiveSlipController,
    ExactCancellationController,
    SlipMPCController,
    SlipPIDController,
    _SlipController,
)

__all__ = [
    "ABSConfig",
    "PeakSeekingABSMixin",
    "ABSPIDController",
    "ABSAdaptiveController",
    "ABSMPCController",
    "ABSExactCancellationController",
    "register",
]

ENV_ID = "WheelSlip-v0"


@dataclass(frozen=True)
class ABSConfig:
    """Target supervisor settings ([GUESS], tuned on the emergency stops)."""

    peak_fraction: float = 1.0  # target = fraction · estimated peak once confident
    explore_rel: float = 1.0  # trust region while not confident: λ_hi (1 + rel) + abs
    explore_abs: float = 0.03
    probe: float = 0.1  # while not confident, probe up to (1 + probe) λ̂* (data past the peak)
    explore_down: float = 0.3  # beyond-peak data only: step to λ_lo (1 − down)
    target_rate: float = 5.0  # 1/s, largest target slew
    lam_floor: float = 0.02  # target range
    lam_ceiling: float = 0.6
    dither: float = 0.0  # relative square-wave dither on the target (0: off; see docstring)
    dither_half_period: int = 6  # samples per half period of the dither
    dither_abs: float = 0.01  # absolute square-wave dither on the slip target once confident
    slope_window: int = 24  # samples (two dither periods) of the local slope test
    slope_elasticity: float = 0.5  # (dμ/dλ) λ/μ above this while confident: not at a peak
    u_min: float = 3.0  # m/s: below this the estimator is frozen (slip is ill-conditioned)
    measurement: str = "auto"  # "accel", "wheel-torque" or "auto" (accel: quarter car)
    estimator: FrictionEstimatorConfig = field(default_factory=FrictionEstimatorConfig)

    def __post_init__(self) -> None:
        if self.measurement not in ("auto", "accel", "wheel-torque"):
            raise ValueError(
                f"ABSConfig.measurement must be 'auto', 'accel' or 'wheel-torque', got {self.measurement!r}"
            )
        if not 0.0 < self.peak_fraction <= 1.5:
            raise ValueError(
                f"ABSConfig.peak_fraction must be in (0, 1.5], got {self.peak_fraction!r}"
            )
        if not 0.0 < self.lam_floor < self.lam_ceiling < 1.0:
            raise ValueError("ABSConfig: need 0 < lam_floor < lam_ceiling < 1")


class PeakSeekingABSMixin(_SlipController):
    """Estimator + target supervisor in front of a slip law (see the module docstring).

    Mixed in before a :class:`~vehgym.baselines.wheel_slip_controllers._SlipController`
    subclass; overrides its ``_slip_target`` hook with the per-wheel estimated-peak target.
    """

    abs_config: ABSConfig

    #: Per-law overrides of the ABSConfig defaults (tuned on the emergency stops, README).
    abs_defaults: dict = {}

    def __init__(self, abs_config: ABSConfig | None = None, **kw) -> None:
        super().__init__(**kw)
        self.abs_config = abs_config or ABSConfig(**self.abs_defaults)

    def reset(self, env) -> None:
        super().reset(env)
        cfg = self.abs_config
        e = self.env
        sfx = getattr(e, "wheel_suffixes", ("",))
        self._i_w = [e.obs_index["wheel_speed" + s] for s in sfx]
        self.estimators = [FrictionCurveEstimator(cfg.estimator) for _ in range(self._nw)]
        m = cfg.measurement
        self._measure = ("accel" if self._nw == 1 else "wheel-torque") if m == "auto" else m
        if self._measure == "accel" and self._nw != 1:
            raise ValueError("ABSConfig.measurement='accel' needs the quarter car (one wheel)")
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._lam_ref: np.ndarray | None = None
        self._ref_base: np.ndarray = np.zeros(self._nw)
        self._t = 0.0
        self._t_conf = np.full(self._nw, np.nan)
        self.trace: dict[str, list] = {"t": [], "peak_slip": [], "target": [], "confident": []}
        self._local: list[list[tuple[float, float]]] = [[] for _ in range(self._nw)]

    # --------------------------------------------------------------- hooks of the slip laws
    def _slip_target(self, obs):
        if self._lam_ref is None:
            return float(obs[self._i_tgt])
        return self._lam_ref.copy()

    # --------------------------------------------------------------- estimation and target
    def _samples(self, o: np.ndarray, lam: np.ndarray, T: np.ndarray, w: np.ndarray):
        """Friction sample per wheel for the period that just ended (see the module docstring)."""
        if self._measure == "accel":
            return np.array([mu_from_accel(o[self._i_acc], self._g)])
        assert self._prev is not None
        _lam0, T0, w0 = self._prev
        return np.array(
            [
                mu_from_wheel_torque(
                    0.5 * (T[j] + T0[j]),
                    (w[j] - w0[j]) / self._dt,
                    self._I_w[j],
                    self._R_e,
                    self._F_z[j],
                )
                for j in range(self._nw)
            ]
        )

    def _update(self, obs) -> None:
        cfg = self.abs_config
        o = np.asarray(obs, dtype=float)
        self._read(o)  # refresh the nominal wheel loads at the measured acceleration
        lam = o[self._i_slip].copy()
        T = o[self._i_T] * self._Tmax
        w = o[self._i_w].copy()
        u = float(o[self._i_u])
        lam_d = float(o[self._i_tgt])
        if self._prev is not None and u > cfg.u_min:
            mus = self._samples(o, lam, T, w)
            lam_mid = 0.5 * (lam + self._prev[0])
            for j, est in enumerate(self.estimators):
                est.update(float(lam_mid[j]), float(mus[j]))
                self._slope_test(j, float(lam_mid[j]), float(mus[j]))
        self._prev = (lam, T, w)
        ref = np.full(self._nw, lam_d) if self._lam_ref is None else self._ref_base
        new = np.empty(self._nw)
        step = cfg.target_rate * self._dt
        for j, est in enumerate(self.estimators):
            peak = est.peak_slip
            if est.confident:
                goal = cfg.peak_fraction * peak
                if np.isnan(self._t_conf[j]):
                    self._t_conf[j] = self._t
            elif est.n_samples == 0:
                goal = lam_d
            elif not est.rising_seen and est.explored[0] > cfg.lam_floor * 1.25:
                # Only the flat part beyond a peak has been seen: step down below the data.
                goal = est.explored[0] * (1.0 - cfg.explore_down)
            elif not est.rising_seen:
                goal = peak  # explored down to the floor: the peak is in the data
            else:
                # Rising branch seen: step up towards the estimated peak, within the trust region.
                hi = est.explored[1]
                goal = min(
                    peak * (1.0 + cfg.probe),
                    max(lam_d, hi * (1.0 + cfg.explore_rel) + cfg.explore_abs),
                )
            goal = min(max(goal, cfg.lam_floor), cfg.lam_ceiling)
            new[j] = ref[j] + min(max(goal - ref[j], -step), step)
        self._ref_base = new
        # Persistent excitation: a square-wave dither on the target keeps the local slope
        # visible to the estimator, so a change to a road that is indistinguishable at the
        # current slip (e.g. snow -> cobblestone at λ ≈ 0.03) is still re-identified.
        k = int(round(self._t / self._dt))
        sq = 1.0 if (k // cfg.dither_half_period) % 2 == 0 else -1.0
        conf = np.array([est.confident for est in self.estimators])
        self._lam_ref = new * (1.0 + cfg.dither * sq) + np.where(conf, cfg.dither_abs * sq, 0.0)
        tr = self.trace
        tr["t"].append(self._t)
        tr["peak_slip"].append([est.peak_slip for est in self.estimators])
        tr["target"].append(new.tolist())
        tr["confident"].append([est.confident for est in self.estimators])
        self._t += self._dt

    def _slope_test(self, j: int, lam: float, mu: float) -> None:
        """Model-free check of a confident estimate: the local slope of the recent (λ, μ)
        samples (the dither spreads them), as an elasticity (dμ/dλ) λ̄/μ̄.  At a peak it is
        about 0; well below a peak, on the near-linear start of a curve, about 1.  Above
        ``slope_elasticity`` the wheel is held on a rising branch the estimate took for a peak
        (after a change to a road that gives the same friction at the held slip, e.g.
        snow -> cobblestone at λ ≈ 0.03), so the estimator re-identifies."""
        cfg = self.abs_config
        buf = self._local[j]
        est = self.estimators[j]
        if not est.confident or cfg.dither_abs <= 0.0:
            buf.clear()
            return
        buf.append((lam, mu))
        if len(buf) < cfg.slope_window:
            return
        if len(buf) > cfg.slope_window:
            del buf[0]
        a = np.asarray(buf)
        lam_m, mu_m = a.mean(axis=0)
        var = float(np.var(a[:, 0]))
        if var < (0.25 * cfg.dither_abs) ** 2 or mu_m <= 0.0:
            return  # the slip did not move enough to read a slope
        slope = float(np.mean((a[:, 0] - lam_m) * (a[:, 1] - mu_m))) / var
        if slope * lam_m / mu_m > cfg.slope_elasticity:
            est.reidentify()
            buf.clear()

    def act(self, obs):
        self._update(obs)
        return super().act(obs)

    def stats(self) -> dict[str, float]:
        s = super().stats()
        for j, est in enumerate(getattr(self, "estimators", [])):
            sfx = "" if self._nw == 1 else ("_front", "_rear")[j]
            s["peak_slip_est" + sfx] = float(est.peak_slip)
            s["friction_resets" + sfx] = float(est.resets)
            s["time_to_confident_s" + sfx] = float(self._t_conf[j])
        return s

    # estimated friction of each wheel at its slip (for the laws that use a friction model)
    def _mu_est(self, lam) -> np.ndarray:
        lam = np.broadcast_to(np.asarray(lam, dtype=float), (self._nw,))
        return np.array(
            [float(est.mu(float(l))) for est, l in zip(self.estimators, lam, strict=True)]
        )


class ABSPIDController(PeakSeekingABSMixin, SlipPIDController):
    """``pid`` (speed-scheduled PI) tracking the estimated peak slip."""

    name = "abs-pid"
    # The PI law overshoots a fast-moving target (locks briefly on cobblestone with the
    # wider trust region): the narrower one and the larger probe.
    abs_defaults = {"explore_rel": 0.5, "probe": 0.2}


class ABSAdaptiveController(PeakSeekingABSMixin, AdaptiveSlipController):
    """``adaptive`` (spec Eqs. 3.3.1/3.3.5) tracking the estimated peak slip."""

    name = "abs-adaptive"
    # The adaptive law follows the dither through θ̂ and loses more on snow: half the dither.
    abs_defaults = {"dither_abs": 0.005}


class ABSExactCancellationController(PeakSeekingABSMixin, ExactCancellationController):
    """Exact cancellation (spec Eq. 3.2.2) with the *estimated* curve, tracking its peak."""

    name = "abs-exact-cancellation"

    def _mu_model(self, lam):
        # The estimator's curve is for λ in [0, 1]; odd extension as the plant (spec §8.4).
        lam = np.asarray(lam, dtype=float)
        return np.sign(lam) * self._mu_est(np.minimum(np.abs(lam), 1.0))


class ABSMPCController(PeakSeekingABSMixin, SlipMPCController):
    """Slip MPC with the estimated curve's μ̂(λ0), μ̂'(λ0), tracking its peak."""

    name = "abs-mpc"

    def _friction(self, j, lam0, mu_meas):
        est = self.estimators[j]
        c1, c2, c3 = est.params
        lam0 = min(max(lam0, 0.0), 1.0)
        return float(est.mu(lam0)), float(c1 * c2 * np.exp(-c2 * lam0) - c3)


def register() -> None:
    """Register the ABS controllers for WheelSlip-v0."""
    from . import register_controller

    register_controller(ENV_ID, "abs-pid", ABSPIDController)
    register_controller(ENV_ID, "abs-adaptive", ABSAdaptiveController)
    register_controller(ENV_ID, "abs-mpc", ABSMPCController)
    register_controller(ENV_ID, "abs-exact-cancellation", ABSExactCancellationController)
    register_controller(ENV_ID, "abs", ABSExactCancellationController)

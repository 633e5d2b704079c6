"""Online identification of a tyre-road friction curve μ(λ) and its peak slip (generic).

Method: **multiple-model recursive least squares on the Burckhardt curve** (after Tanelli,
Piroddi & Savaresi, "Real-time identification of tyre-road friction conditions", IET Control
Theory & Applications 3(7), 2009, which identify linear-in-the-parameters approximations of the
Burckhardt model by RLS with forgetting, and Burckhardt's own model, spec §2.3 Eq. 2.2.5 [EXT]).

The Burckhardt curve ``μ(λ) = c1 (1 − e^{−c2 λ}) − c3 λ`` is linear in (c1, c3) once the shape
rate c2 is fixed.  The estimator therefore runs a bank of ``M`` RLS filters, one per fixed c2 on
a log-spaced grid (default 4 … 160, independent of the four Table 2.1 surfaces), each with
regressor ``φ = [1 − e^{−c2 λ}, −λ]`` and parameters ``θ = [c1, c3]``, exponential forgetting
ρ and a bounded covariance (so that it does not wind up while the slip is held constant).
The bank member with the smallest exponentially weighted *a-priori* prediction error is the
estimate; its peak comes from the closed form of spec §2.3, ``λ* = ln(c1 c2 / c3) / c2``,
clipped to ``[lam_min, lam_max]``.

Two extra pieces make the estimate usable for control:

* **Bracketing / confidence.**  A peak extrapolated from data that all lie on one side of it
  (e.g. only the rising branch seen during brake application) is a guess: the slope-only data
  of the rising branch cannot tell c3, and on a flat road (cobblestone) λ* moves by 0.15 per
  factor e in c3.  The estimate is called *confident* once, since the last reset, (i) the
  recent data show the rising branch (:attr:`FrictionCurveEstimator.rising_seen`: the fitted
  friction at the lowest recent slip is ``rising_drop`` = 3 % below the fitted peak), (ii) they
  reach ``bracket_margin`` = 10 % *past* the estimated peak (or the peak sits at ``lam_max``),
  (iii) at least ``n_min`` samples have been used and (iv) the winning model's a-priori error
  RMS is below ``confidence_rms``.  Confidence is latched until the next reset
  (``latch_confidence=False`` re-checks it every sample: periodic re-probing, measured to cost
  0.3-1 % of stopping distance, off by default).  A controller uses the explored range
  (:attr:`FrictionCurveEstimator.explored`) and ``rising_seen`` to decide where to probe (see
  :mod:`vehgym.baselines.wheel_slip_abs`).
* **Change detection.**  A one-sided CUSUM on the normalised a-priori error of the winning
  model (``g ← max(0, g + |e|/σ − κ)``, alarm at ``g > h``) detects a surface change; the
  estimator then resets every covariance to ``p0`` (keeping θ as the prior), clears the
  explored range and the model errors, and drops its confidence, so the curve is re-identified
  from the data after the change.

All quantities are dimensionless (slip λ, friction μ).  :func:`mu_from_accel` and
:func:`mu_from_wheel_torque` turn what an ABS measures (vehicle deceleration; brake torque and
wheel deceleration) into friction samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "FrictionEstimatorConfig",
    "FrictionCurveEstimator",
    "burckhardt_peak",
    "mu_from_accel",
    "mu_from_wheel_torque",
]


def burckhardt_peak(
    c1: float, c2: float, c3: float, lam_min: float = 0.0, lam_max: float = 1.0
) -> float:
    """Peak slip ``ln(c1 c2 / c3) / c2`` of a Burckhardt curve (spec §2.3), clipped.

    ``c3 <= 0`` (no decrease: the curve rises over the whole range) gives ``lam_max``;
    ``c1 c2 <= c3`` (never rises) gives ``lam_min``.
    """
    if c3 <= 0.0:
        return lam_max
    if c1 * c2 <= c3:
        return lam_min
    return min(max(math.log(c1 * c2 / c3) / c2, lam_min), lam_max)


def mu_from_accel(accel: float, g: float) -> float:
    """Friction used by a single corner from its measured acceleration: ``μ = −a / g``.

    Exact for the quarter car of spec §2.2 (``m_c du/dt = −μ F_z`` with ``F_z = m_c g``, no
    drag); ``accel`` in m/s² (negative when braking), ``g`` in m/s².
    """
    return -float(accel) / float(g)


def mu_from_wheel_torque(
    torque: float, wheel_accel: float, I_w: float, R_e: float, F_z: float
) -> float:
    """Friction of one wheel from its torque balance (spec Eq. 2.2.1, sign fix §7 item 3).

    ``I_w dω/dt = −T_b + R_e μ F_z``  ⇒  ``μ = (T_b + I_w dω/dt) / (R_e F_z)``.
    ``torque``: applied brake torque over the sample, N m; ``wheel_accel``: dω/dt over the
    sample, rad/s²; ``I_w`` kg m², ``R_e`` m, ``F_z`` N.
    """
    return (float(torque) + float(I_w) * float(wheel_accel)) / (float(R_e) * float(F_z))


def _default_grid() -> tuple[float, ...]:
    return tuple(float(x) for x in np.geomspace(4.0, 160.0, 25))


@dataclass(frozen=True)
class FrictionEstimatorConfig:
    """Settings of :class:`FrictionCurveEstimator` (dimensionless unless stated).

    Defaults were tuned on the WheelSlip-v0 emergency stops (10 ms samples); they are
    [GUESS] engineering values, not from the thesis.
    """

    c2_grid: tuple[float, ...] = field(default_factory=_default_grid)  # shape rates of the bank
    forgetting: float = 0.985  # RLS forgetting per sample: memory 1/(1 − ρ) ≈ 67 samples
    error_forgetting: float = 0.9  # model-selection memory ≈ 10 samples
    theta0: tuple[float, float] = (1.0, 0.3)  # prior (c1, c3)
    p0: float = 100.0  # initial / reset covariance (per parameter)
    p_max: float = 1e4  # bound on the covariance trace (anti wind-up)
    noise_std: float = 0.03  # expected friction-sample noise σ (sets the CUSUM scale)
    lam_min: float = 0.02  # peak clip range
    lam_max: float = 0.6
    n_min: int = 5  # samples since reset before the estimate may be confident
    confidence_rms: float = 0.05  # winning model's a-priori error RMS for confidence
    bracket_margin: float = 0.1  # relative: data up to (1 + margin) λ* pass the peak
    rising_drop: float = 0.03  # relative friction drop that counts as the rising branch
    cusum_drift: float = 3.0  # κ, in σ
    cusum_threshold: float = 25.0  # h, in σ
    window: int = 40  # samples kept for the explored slip range
    latch_confidence: bool = True  # False: re-checked every sample (periodic re-probing)

    def __post_init__(self) -> None:
        if len(self.c2_grid) < 1 or any(not (c > 0 and math.isfinite(c)) for c in self.c2_grid):
            raise ValueError(f"c2_grid must be positive finite numbers, got {self.c2_grid!r}")
        for name in ("forgetting", "error_forgetting"):
            v = getattr(self, name)
            if not 0.0 < v <= 1.0:
                raise ValueError(f"FrictionEstimatorConfig.{name} must be in (0, 1], got {v!r}")
        for name in ("p0", "p_max", "noise_std", "confidence_rms", "cusum_threshold"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"FrictionEstimatorConfig.{name} must be > 0, got {v!r}")
        if not 0.0 <= self.lam_min < self.lam_max <= 1.0:
            raise ValueError("FrictionEstimatorConfig: need 0 <= lam_min < lam_max <= 1")
        if self.window < 2 or self.n_min < 1:
            raise ValueError("FrictionEstimatorConfig: window >= 2 and n_min >= 1 required")


class FrictionCurveEstimator:
    """Bank of fixed-c2 RLS filters on the Burckhardt curve (see the module docstring).

    ``update(lam, mu)`` takes one (slip, friction) sample; the estimate is read from
    :attr:`params` (c1, c2, c3), :attr:`peak_slip`, :attr:`peak_mu`, :attr:`confident`,
    :attr:`explored` (min, max slip of the recent samples) and :attr:`resets`.
    """

    def __init__(self, config: FrictionEstimatorConfig | None = None) -> None:
        self.config = config or FrictionEstimatorConfig()
        self._c2 = np.asarray(self.config.c2_grid, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Forget everything (new episode)."""
        c = self.config
        m = self._c2.size
        self._theta = np.tile(np.asarray(c.theta0, dtype=float), (m, 1))
        self._restart()
        self.resets = 0
        self.n_samples = 0

    def reidentify(self) -> None:
        """Restart the identification (a change detected outside, e.g. by a slope test):
        covariances back to p0, θ kept as the prior, confidence dropped; counted in resets."""
        self._restart()
        self.resets += 1

    def _restart(self) -> None:
        """Re-identification after a detected change: covariances back to p0, θ kept."""
        c = self.config
        m = self._c2.size
        self._P = np.tile(np.eye(2) * c.p0, (m, 1, 1))
        self._J = np.zeros(m)
        self._best = 0
        self._n = 0
        self._lams: list[float] = []
        self._cusum = 0.0
        self._rms = math.inf
        self.confident = False

    # ------------------------------------------------------------------ estimate
    @property
    def params(self) -> tuple[float, float, float]:
        """(c1, c2, c3) of the winning bank member (c3 clipped at >= 0)."""
        c1, c3 = self._theta[self._best]
        return float(max(c1, 1e-3)), float(self._c2[self._best]), float(max(c3, 0.0))

    @property
    def peak_slip(self) -> float:
        """Estimated peak slip λ*, clipped to [lam_min, lam_max]."""
        c1, c2, c3 = self.params
        return burckhardt_peak(c1, c2, c3, self.config.lam_min, self.config.lam_max)

    @property
    def peak_mu(self) -> float:
        """Estimated friction at the estimated peak slip."""
        return float(self.mu(self.peak_slip))

    def mu(self, lam) -> float | np.ndarray:
        """Estimated friction μ̂(λ) of the winning model (vectorized in ``lam``)."""
        c1, c2, c3 = self.params
        lam_a = np.asarray(lam, dtype=float)
        out = c1 * (1.0 - np.exp(-c2 * lam_a)) - c3 * lam_a
        return float(out) if out.ndim == 0 else out

    @property
    def explored(self) -> tuple[float, float]:
        """(min, max) slip of the samples kept since the last reset (0, 0 if none)."""
        if not self._lams:
            return 0.0, 0.0
        return min(self._lams), max(self._lams)

    @property
    def error_rms(self) -> float:
        """A-priori prediction error RMS of the winning model (inf before any sample)."""
        return self._rms

    # ------------------------------------------------------------------ update
    def update(self, lam: float, mu: float) -> bool:
        """Use one sample (slip ``lam``, friction ``mu``); returns True if it triggered a reset."""
        c = self.config
        lam = float(lam)
        mu = float(mu)
        if not (math.isfinite(lam) and math.isfinite(mu)):
            return False
        phi = np.stack([1.0 - np.exp(-self._c2 * lam), np.full(self._c2.size, -lam)], axis=1)
        e = mu - np.einsum("mi,mi->m", phi, self._theta)  # a-priori errors, (M,)
        # Change detection on the winning model's a-priori error (before this update).
        alarm = False
        if self._n >= c.n_min:
            z = abs(float(e[self._best])) / c.noise_std
            self._cusum = max(0.0, self._cusum + z - c.cusum_drift)
            if self._cusum > c.cusum_threshold:
                alarm = True
        if alarm:
            self._restart()
            self.resets += 1
        # RLS with forgetting, all models at once.
        rho = c.forgetting
        Pphi = np.einsum("mij,mj->mi", self._P, phi)
        den = rho + np.einsum("mi,mi->m", phi, Pphi)
        K = Pphi / den[:, None]
        self._theta += K * e[:, None]
        self._P = (self._P - np.einsum("mi,mj->mij", K, Pphi)) / rho
        tr = self._P[:, 0, 0] + self._P[:, 1, 1]
        over = tr > c.p_max
        if np.any(over):
            self._P[over] *= (c.p_max / tr[over])[:, None, None]
        self._theta[:, 0] = np.maximum(self._theta[:, 0], 1e-3)  # c1 > 0 (projection)
        self._theta[:, 1] = np.maximum(self._theta[:, 1], 0.0)  # c3 >= 0
        a = c.error_forgetting
        self._J = a * self._J + e**2
        self._best = int(np.argmin(self._J))
        self._rms = math.sqrt(float(self._J[self._best]) * (1.0 - a) / (1.0 - a ** (self._n + 1)))
        self._n += 1
        self.n_samples += 1
        self._lams.append(lam)
        if len(self._lams) > c.window:
            del self._lams[0]
        self._update_confidence(lam)
        return alarm

    @property
    def rising_seen(self) -> bool:
        """True when the recent data show the rising branch below the estimated peak.

        The fitted friction at the lowest recent slip is at least ``rising_drop`` (relative)
        below the fitted peak friction.  Data only on the flat part beyond a peak (after a
        change to a lower-friction road the slip jumps past the new peak) fail this: every bank
        member fits them and the peak is not identified."""
        if not self._lams:
            return False
        lo = min(self._lams)
        peak = self.peak_slip
        if lo >= peak:
            return False
        top = float(self.mu(peak))
        return top > 0.0 and top - float(self.mu(lo)) >= self.config.rising_drop * top

    def _update_confidence(self, lam: float) -> None:
        c = self.config
        if self.confident and c.latch_confidence:
            return
        self.confident = False
        peak = self.peak_slip
        hi = self.explored[1]
        if (
            self._n >= c.n_min
            and (hi >= peak * (1.0 + c.bracket_margin) or peak >= c.lam_max)
            and self.rising_seen
            and self._rms <= c.confidence_rms
        ):
            self.confident = True

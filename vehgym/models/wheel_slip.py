"""Wheel-slip braking plants: single corner (quarter car) and double corner (half car).

Source: specs/wheel-slip.md (Talukdar 2012), §2.2 (single corner), §2.4 (equilibria and
linearisation), §2.5 (double corner), §4.1 (vehicle values), §7 (ambiguities), §8.1 (defaults).

Equations
=========

Sign convention (spec §7 item 3, the fix the spec prescribes): the longitudinal tyre force
``F_x`` is **forward-positive** in the wheel frame, so braking gives ``F_x = -mu(lambda) F_z < 0``
and the wheel equation reads ``I_w domega/dt = T_d - T_b - R_e F_x`` with ``T_d = 0`` (braking
only, spec §1.1 item 4).  This is the same physics as the thesis's single-corner form
(2.2.1)-(2.2.2), ``I_w domega/dt = R_e F_x' - T_b``, ``m_c du/dt = -F_x'`` written with a
braking-positive ``F_x' = -F_x``.

Single corner (spec §2.2, Eqs. 2.2.1-2.2.4)::

    lambda   = (u - R_e omega) / max(u, u_guard)                       slip, -
    F_x      = -mu(lambda) F_z,            F_z = m_c g                 N
    m_c du/dt     = F_x                                                 (2.2.2)
    I_w domega/dt = -T_b - R_e F_x            (omega > 0)               (2.2.1)
    ds/dt    = u                                                        distance, m

Double corner (spec §2.5, Eqs. 2.2.8-2.2.9) with quasi-static load transfer::

    F_zf = m g b/(2l) - m h a_x/(2l),   F_zr = m g a/(2l) + m h a_x/(2l),   a_x = du/dt
    (m/2) du/dt = F_xf + F_xr,          I_wi domega_i/dt = -T_bi - R_e F_xi

The algebraic loop through ``a_x`` is solved exactly: ``mu_f, mu_r`` depend on the slips only,
so ``a_x = -g (mu_f b + mu_r a) / (l - h (mu_f - mu_r))`` (closed form, no iteration).

Modelling choices beyond the thesis (each is documented where it is implemented)
================================================================================

* **Low-speed slip guard.**  The slip denominator is ``max(u, u_guard)`` with
  ``u_guard = 1 m/s`` (placeholder, numerical).  The slip dynamics have a pole near
  ``-(F_z/u) mu'(lambda) ((1-lambda)/m_c + R_e^2/I_w)`` (spec §2.4), about ``-1932/u`` 1/s on dry
  asphalt at lambda = 0: it grows without bound as u -> 0.  The guard caps it at ~1.9e3 1/s, keeps
  lambda finite at standstill and makes the tyre force vanish smoothly as u -> 0 (a locked wheel
  then gives ``lambda = u/u_guard -> 0``), so the vehicle stops instead of reversing.  Above
  ``u_guard`` the model is exactly the thesis's; the guard sits below the spec's ABS cut-off
  ``u_stop = 2 m/s`` (spec §8.1) so it never changes a paper-scenario episode.
* **Friction for lambda outside [0, 1]**: odd extension with clipping (spec §8.4), see
  :func:`vehgym.models.burckhardt.mu_signed`.
* **Brake = friction element.**  A brake torque opposes rotation; it can stop the wheel but not
  turn it backwards.  At ``omega <= 0`` the wheel is locked and stays locked while the road
  torque ``-R_e F_x`` does not exceed ``T_b`` (static friction of the brake); otherwise it spins
  up.  The kernels clamp ``omega >= 0`` after every substep.  The thesis's model lets
  ``omega`` go negative under a constant T_b, which has no physical meaning.
* **Brake actuator** (the thesis has none, spec §1.2 / §2.8): a first-order lag with a torque
  rate limit and saturation, ``dT_b/dt = clip((clip(T_cmd, 0, T_max) - T_b)/tau, -R, R)``.
  ``tau = 20 ms`` and ``T_max = 3000 N m`` are the spec's own optional values (spec §8.1,
  "flag as non-faithful"); the rate limit ``R = 15 kN m/s`` is a placeholder, see
  :class:`BrakeActuatorParams`.  :data:`IDEAL_ACTUATOR` (``tau = 0``, ``R = inf``) reproduces the
  thesis's instantaneous torque.

Integration
===========

The compiled kernels (:func:`quarter_car_step_kernel`, :func:`half_car_step_kernel`) integrate
one control period with the command held (zero-order hold) by ``n_substeps`` classical RK4
steps on (u, omega, s).  The actuator torque is not integrated: for a held command the lag +
rate-limit ODE has a closed-form solution (a ramp at rate R, then an exponential), which the
kernels evaluate at every RK4 stage time, so the actuator is exact and its rate-limit kink costs
no accuracy.  The default ``n_substeps = 20`` (0.5 ms at the 10 ms control period) keeps
``h * |pole| <= 1`` down to ``u_guard`` (RK4's real-axis stability limit is 2.785).  Against a
hybrid Radau reference (rtol 1e-9, atol 1e-10, wheel lock/unlock as events) on emergency stops
from 20 m/s on dry asphalt (tests/test_wheel_slip_model.py), the largest error in u, omega and s,
relative to each signal's maximum, was 2e-10 with a smooth torque command and 3e-7 (lagged
actuator) / 4e-6 (ideal actuator) with a bang-bang command that locks and releases the wheel
repeatedly; 10 substeps (1 ms) gave 5e-9 / 2e-6 / 5e-5.

``integrator="etdrk4"`` (the WheelSlip-v0 env's default; the functions here default to
``"rk4"``) is the exponential integrator of :mod:`vehgym.models.wheel_slip_etd`: the slip pole
of each wheel integrated exactly in its linear part, 5 ms base sub-steps shortened where a pole
moves or a wheel locks; 5-7x less CPU per control period at the same 1e-3 bound.

The plain numpy functions :func:`quarter_car_deriv` / :func:`half_car_deriv` are the reference
right-hand sides (batched on axis 0, state on the last axis) for ``scipy.integrate.solve_ivp``.

Units: SI throughout (m, s, kg, N, N m, rad/s).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from functools import lru_cache
from typing import Any

import numba
import numpy as np

from vehgym.models import burckhardt as _bk
from vehgym.models._provenance import documented as _p
from vehgym.models.burckhardt import DRY_ASPHALT, BurckhardtParams, mu_signed

__all__ = [
    "BrakeActuatorParams",
    "DEFAULT_ACTUATOR",
    "IDEAL_ACTUATOR",
    "QuarterCarParams",
    "HalfCarParams",
    "QC_STATE_NAMES",
    "HC_STATE_NAMES",
    "DEFAULT_DT_CONTROL",
    "DEFAULT_N_SUBSTEPS",
    "slip_ratio",
    "actuator_torque",
    "quarter_car_deriv",
    "half_car_deriv",
    "half_car_loads",
    "slip_rate",
    "equilibrium_torque",
    "slip_equilibria",
    "max_equilibrium_torque",
    "slip_pole",
    "pack_quarter_car",
    "pack_half_car",
    "check_half_car",
    "quarter_car_step_kernel",
    "quarter_car_step_batch_kernel",
    "quarter_car_rollout_kernel",
    "half_car_step_kernel",
    "half_car_step_batch_kernel",
    "half_car_rollout_kernel",
    "step_quarter_car",
    "step_half_car",
    "rollout_quarter_car",
    "rollout_half_car",
    "quarter_car_initial_state",
    "half_car_initial_state",
]

#: Quarter-car state: vehicle speed u (m/s), wheel speed omega (rad/s), applied brake torque
#: T_b (N m), distance travelled s (m).
QC_STATE_NAMES = ("u", "omega", "T_b", "s")
#: Half-car state: u (m/s), omega_f, omega_r (rad/s), T_bf, T_br (N m), s (m).
HC_STATE_NAMES = ("u", "omega_f", "omega_r", "T_bf", "T_br", "s")

#: Control period of the future WheelSlip-v0 env, s (placeholder: the thesis gives no sample
#: time, spec §4.3; 10 ms is a typical ABS ECU cycle and the env's design target).
DEFAULT_DT_CONTROL = 0.01
#: RK4 substeps per control period (0.5 ms at 10 ms), chosen from the Radau comparison and the
#: stability bound in the module docstring.
DEFAULT_N_SUBSTEPS = 20


def _check_number(
    cls: str, name: str, v, *, positive=False, nonneg=False, allow_inf=False
) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise ValueError(f"{cls}.{name} must be a real number, got {v!r}")
    v = float(v)
    if math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0)):
        raise ValueError(f"{cls}.{name} must be finite, got {v!r}")
    if positive and not v > 0.0:
        raise ValueError(f"{cls}.{name} must be > 0, got {v!r}")
    if nonneg and not v >= 0.0:
        raise ValueError(f"{cls}.{name} must be >= 0, got {v!r}")
    return v


class _Params:
    """Shared helpers for the frozen parameter dataclasses."""

    def replace(self, **changes: Any) -> Any:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]  # subclasses are dataclasses

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        """Provenance string of every field."""
        return {f.name: f.metadata.get("doc", "") for f in fields(cls)}  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------------
# Parameters
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BrakeActuatorParams(_Params):
    """Brake actuator: saturation, first-order lag and torque-rate limit.

    ``dT_b/dt = clip((clip(T_cmd, 0, torque_max) - T_b) / tau, -rate_max, rate_max)``.
    With ``tau = 0`` the torque follows the (saturated) command at rate ``rate_max``; with
    ``tau = 0`` and ``rate_max = inf`` it follows it instantly (the thesis, spec §2.8).
    """

    tau: float = _p(
        0.02,
        "lag time constant, s [spec §8.1 [GUESS]: 'optional first-order lag tau = 20 ms' "
        "(non-faithful; the thesis has an ideal actuator, spec §2.8); 10-30 ms is the usual "
        "range quoted for hydraulic brake pressure build-up]",
    )
    rate_max: float = _p(
        15000.0,
        "torque rate limit, N m/s [placeholder: not in the thesis.  Order of magnitude of a "
        "hydraulic ABS modulator, ~1000 bar/s pressure gradient times ~15 N m/bar caliper "
        "gain; brings 0 -> 616 N m (the dry-asphalt lock threshold, spec §2.4) in ~41 ms; inf "
        "disables it]",
    )
    torque_max: float = _p(
        3000.0,
        "brake torque saturation, N m [spec §8.1 [GUESS]: T_b in [0, 3000] N m]",
    )

    def __post_init__(self) -> None:
        c = "BrakeActuatorParams"
        object.__setattr__(self, "tau", _check_number(c, "tau", self.tau, nonneg=True))
        object.__setattr__(
            self,
            "rate_max",
            _check_number(c, "rate_max", self.rate_max, positive=True, allow_inf=True),
        )
        object.__setattr__(
            self, "torque_max", _check_number(c, "torque_max", self.torque_max, positive=True)
        )

    @property
    def is_ideal(self) -> bool:
        """True when the torque follows the saturated command instantly (thesis actuator)."""
        return self.tau == 0.0 and math.isinf(self.rate_max)


#: Default actuator (lag 20 ms, 15 kN m/s, 3000 N m), see :class:`BrakeActuatorParams`.
DEFAULT_ACTUATOR = BrakeActuatorParams()
#: The thesis's instantaneous brake torque (spec §1.2 / §2.8), saturated at 3000 N m (spec §8.1).
IDEAL_ACTUATOR = BrakeActuatorParams(tau=0.0, rate_max=math.inf, torque_max=3000.0)


@dataclass(frozen=True)
class QuarterCarParams(_Params):
    """Single-corner (quarter-car) braking model parameters, SI units (spec §2.2, §4.1).

    The normal load is ``F_z = m_c g`` (spec §2.4 [GUESS]; no load transfer in the single
    corner, spec §2.2).
    """

    m_c: float = _p(
        186.75,
        "corner mass, kg [spec §7 item 11 [GUESS]: m/4 with m = 747 kg (spec §4.1); reproduces "
        "the two-equilibria claim at 600 N m, spec §2.4]",
    )
    g: float = _p(
        9.81, "gravitational acceleration, m/s^2 [spec §4.1 derived values use g = 9.81 [GUESS]]"
    )
    R_e: float = _p(0.25, "effective wheel radius, m [spec §4.1]")
    I_w: float = _p(2.1, "wheel spin inertia, kg m^2 [spec §4.1]")
    u_guard: float = _p(
        1.0,
        "low-speed slip guard, m/s: lambda = (u - R_e omega)/max(u, u_guard) [placeholder, "
        "numerical: caps the slip pole at ~1.9e3 1/s, below the ABS cut-off u_stop = 2 m/s of "
        "spec §8.1; see module docstring]",
    )
    actuator: BrakeActuatorParams = _p(DEFAULT_ACTUATOR, "brake actuator, see BrakeActuatorParams")

    def __post_init__(self) -> None:
        c = "QuarterCarParams"
        for name in ("m_c", "g", "R_e", "I_w", "u_guard"):
            object.__setattr__(
                self, name, _check_number(c, name, getattr(self, name), positive=True)
            )
        if not isinstance(self.actuator, BrakeActuatorParams):
            raise ValueError(f"{c}.actuator must be a BrakeActuatorParams, got {self.actuator!r}")

    @property
    def F_z(self) -> float:
        """Normal load m_c g, N (spec §2.4: 1832.0 N with the defaults)."""
        return self.m_c * self.g


@dataclass(frozen=True)
class HalfCarParams(_Params):
    """Double-corner (half-car) braking model parameters, SI units (spec §2.5, §4.1).

    One front and one rear wheel carry half the vehicle (mass m/2, spec §7 item 14), with
    quasi-static longitudinal load transfer (Eq. 2.2.9).  Static loads with the defaults:
    2289.4 N front, 1374.6 N rear (spec §4.1 [DERIVED]).
    """

    m: float = _p(
        747.0, "vehicle mass, kg [spec §4.1]; the half car carries m/2 [spec §2.5, §7 item 14]"
    )
    a: float = _p(0.8066, "CG to front axle, m [spec §4.1]")
    b: float = _p(1.3434, "CG to rear axle, m [spec §4.1]")
    h: float = _p(0.490, "CG height, m [spec §4.1]")
    g: float = _p(
        9.81, "gravitational acceleration, m/s^2 [spec §4.1 derived values use g = 9.81 [GUESS]]"
    )
    R_e: float = _p(0.25, "effective wheel radius (front and rear), m [spec §4.1]")
    I_wf: float = _p(2.1, "front wheel spin inertia, kg m^2 [spec §4.1]")
    I_wr: float = _p(2.1, "rear wheel spin inertia, kg m^2 [spec §4.1]")
    u_guard: float = _p(
        1.0, "low-speed slip guard, m/s [placeholder, numerical; as QuarterCarParams]"
    )
    actuator: BrakeActuatorParams = _p(
        DEFAULT_ACTUATOR, "brake actuator, same for both wheels, see BrakeActuatorParams"
    )

    def __post_init__(self) -> None:
        c = "HalfCarParams"
        for name in ("m", "a", "b", "g", "R_e", "I_wf", "I_wr", "u_guard"):
            object.__setattr__(
                self, name, _check_number(c, name, getattr(self, name), positive=True)
            )
        object.__setattr__(self, "h", _check_number(c, "h", self.h, nonneg=True))
        if not isinstance(self.actuator, BrakeActuatorParams):
            raise ValueError(f"{c}.actuator must be a BrakeActuatorParams, got {self.actuator!r}")

    @property
    def l(self) -> float:  # noqa: E743 - the thesis's symbol
        """Wheelbase a + b, m (2.15 m, spec §4.1)."""
        return self.a + self.b

    @property
    def static_loads(self) -> tuple[float, float]:
        """Static (F_zf, F_zr) = (m g b/(2l), m g a/(2l)), N (spec §4.1 [DERIVED])."""
        return (
            self.m * self.g * self.b / (2.0 * self.l),
            self.m * self.g * self.a / (2.0 * self.l),
        )


# ------------------------------------------------------------------------------------------------
# numpy reference functions (batched on axis 0; state on the last axis)
# ------------------------------------------------------------------------------------------------


def slip_ratio(u, omega, R_e: float = 0.25, u_guard: float = 1.0):
    """Guarded braking slip ``(u - R_e omega) / max(u, u_guard)``, dimensionless (spec §2.2)."""
    u = np.asarray(u, dtype=float)
    return (u - R_e * np.asarray(omega, dtype=float)) / np.maximum(u, u_guard)


def actuator_torque(T0, torque_cmd, t, act: BrakeActuatorParams = DEFAULT_ACTUATOR):
    """Closed-form actuator torque ``t`` seconds after a command step, N m (vectorized).

    Solution of ``dT/dt = clip((c - T)/tau, -R, R)`` from ``T(0) = T0`` for a held command
    ``c = clip(torque_cmd, 0, torque_max)``: a ramp at rate R while ``|c - T| > R tau``, then an
    exponential with time constant tau.  This is what the compiled kernels evaluate.
    """
    T0 = np.asarray(T0, dtype=float)
    c = np.clip(np.asarray(torque_cmd, dtype=float), 0.0, act.torque_max)
    t = np.asarray(t, dtype=float)
    d0 = c - T0
    sgn = np.where(d0 >= 0.0, 1.0, -1.0)
    ad = np.abs(d0)
    R, tau = act.rate_max, act.tau
    if tau > 0.0:
        thr = R * tau
        t1 = np.maximum(ad - thr, 0.0) / R if math.isfinite(R) else np.zeros_like(ad)
        ramp = T0 + sgn * R * np.minimum(t, t1) if math.isfinite(R) else T0
        d1 = np.minimum(ad, thr)  # |c - T| when the exponential phase starts
        expo = c - sgn * d1 * np.exp(-np.maximum(t - t1, 0.0) / tau)
        return np.where(t <= t1, ramp, expo)
    if math.isinf(R):
        return c + 0.0 * T0 + 0.0 * t
    return np.where(t >= ad / R, c, T0 + sgn * R * t)


def _actuator_ode(T, c, act: BrakeActuatorParams):
    """(applied torque, dT/dt) of the actuator ODE (see :func:`quarter_car_deriv`)."""
    if act.tau > 0.0:
        return T, np.clip((c - T) / act.tau, -act.rate_max, act.rate_max)
    if math.isinf(act.rate_max):
        return c + 0.0 * T, np.zeros_like(T)
    return T, act.rate_max * np.sign(c - T)


def _wheel_accel(omega, net, T, I_w, wheel_locked):
    """Wheel acceleration with the brake as a friction element (module docstring), rad/s^2."""
    rolling = (net - T) / I_w
    stuck = np.maximum(net - T, 0.0) / I_w
    locked = omega <= 0.0 if wheel_locked is None else np.asarray(wheel_locked, dtype=bool)
    return np.where(locked, stuck, rolling)


def quarter_car_deriv(
    x,
    torque_cmd,
    params: QuarterCarParams = QuarterCarParams(),
    mu_params: BurckhardtParams = DRY_ASPHALT,
    wheel_locked=None,
):
    """Right-hand side of the single-corner model with actuator (reference, numpy).

    Parameters
    ----------
    x : array (..., 4)
        State [u (m/s), omega (rad/s), T_b (N m), s (m)], batch on the leading axes.
    torque_cmd : array (...) or float
        Commanded brake torque, N m (saturated to [0, torque_max] here).
    params, mu_params
        Vehicle/actuator parameters and road surface.
    wheel_locked : None, bool or bool array
        None: the wheel counts as locked where ``omega <= 0`` (the kernels' rule).  True/False
        force the stick / rolling branch, for hybrid (event-based) reference integration.

    Returns
    -------
    dx : array (..., 4)
        [du/dt (m/s^2), domega/dt (rad/s^2), dT_b/dt (N m/s), ds/dt (m/s)].  With an ideal
        actuator (tau = 0, R = inf) the applied torque is the saturated command and
        dT_b/dt = 0 (the state's T_b is then ignored); with tau = 0 and finite R it is the
        non-smooth ``R sign(c - T_b)``.
    """
    p, act = params, params.actuator
    x = np.asarray(x, dtype=float)
    u, w, T = x[..., 0], x[..., 1], x[..., 2]
    c = np.clip(np.asarray(torque_cmd, dtype=float), 0.0, act.torque_max)
    T_app, dT = _actuator_ode(T, c, act)
    lam = slip_ratio(u, w, p.R_e, p.u_guard)
    F_x = -mu_signed(lam, mu_params) * p.F_z  # forward-positive (spec §7 item 3)
    du = F_x / p.m_c  # (2.2.2)
    dw = _wheel_accel(w, -p.R_e * F_x, T_app, p.I_w, wheel_locked)  # (2.2.1), sign fixed
    return np.stack(np.broadcast_arrays(du, dw, dT, u), axis=-1)


def half_car_loads(mu_f, mu_r, params: HalfCarParams = HalfCarParams()):
    """(F_zf, F_zr, a_x) for friction coefficients mu_f, mu_r (signed, forward force = -mu F_z).

    Solves Eq. (2.2.9) with ``a_x = du/dt`` in closed form (module docstring).  Units N, N, m/s^2.
    """
    p = params
    l = p.l
    mu_f = np.asarray(mu_f, dtype=float)
    mu_r = np.asarray(mu_r, dtype=float)
    a_x = -p.g * (mu_f * p.b + mu_r * p.a) / (l - p.h * (mu_f - mu_r))
    F_zf = p.m * p.g * p.b / (2 * l) - p.m * p.h * a_x / (2 * l)
    F_zr = p.m * p.g * p.a / (2 * l) + p.m * p.h * a_x / (2 * l)
    return F_zf, F_zr, a_x


def half_car_deriv(
    x,
    torque_cmd,
    params: HalfCarParams = HalfCarParams(),
    mu_front: BurckhardtParams = DRY_ASPHALT,
    mu_rear: BurckhardtParams | None = None,
    wheel_locked=None,
):
    """Right-hand side of the double-corner model with actuators (reference, numpy).

    ``x``: (..., 6) state [u, omega_f, omega_r, T_bf, T_br, s]; ``torque_cmd``: (..., 2)
    commanded [T_bf, T_br], N m; ``mu_rear`` defaults to ``mu_front``; ``wheel_locked``: None
    or (..., 2) bools (see :func:`quarter_car_deriv`).  Returns dx (..., 6) in SI units.
    """
    p, act = params, params.actuator
    mu_rear = mu_front if mu_rear is None else mu_rear
    x = np.asarray(x, dtype=float)
    cmd = np.clip(np.asarray(torque_cmd, dtype=float), 0.0, act.torque_max)
    u, wf, wr, Tf, Tr = (x[..., i] for i in range(5))
    Tf_app, dTf = _actuator_ode(Tf, cmd[..., 0], act)
    Tr_app, dTr = _actuator_ode(Tr, cmd[..., 1], act)
    muf = mu_signed(slip_ratio(u, wf, p.R_e, p.u_guard), mu_front)
    mur = mu_signed(slip_ratio(u, wr, p.R_e, p.u_guard), mu_rear)
    F_zf, F_zr, a_x = half_car_loads(muf, mur, p)
    F_xf, F_xr = -muf * F_zf, -mur * F_zr
    lk_f = lk_r = None
    if wheel_locked is not None:
        wl = np.asarray(wheel_locked, dtype=bool)
        lk_f, lk_r = wl[..., 0], wl[..., 1]
    dwf = _wheel_accel(wf, -p.R_e * F_xf, Tf_app, p.I_wf, lk_f)
    dwr = _wheel_accel(wr, -p.R_e * F_xr, Tr_app, p.I_wr, lk_r)
    return np.stack(np.broadcast_arrays(a_x, dwf, dwr, dTf, dTr, u), axis=-1)


# ------------------------------------------------------------------------------------------------
# single-corner analysis (spec §2.4)
# ------------------------------------------------------------------------------------------------


def slip_rate(lam, u, T_b, params: QuarterCarParams = QuarterCarParams(), mu_params=DRY_ASPHALT):
    """d(lambda)/dt of Eq. (2.2.6), 1/s, for u > 0 (unguarded; rolling wheel).

    ``-(1/u) ((1-lambda)/m_c + R_e^2/I_w) F_z mu(lambda) + R_e T_b / (I_w u)``.
    """
    p = params
    lam = np.asarray(lam, dtype=float)
    u = np.asarray(u, dtype=float)
    k = (1.0 - lam) / p.m_c + p.R_e**2 / p.I_w
    return -k * p.F_z * _bk.mu(lam, mu_params) / u + p.R_e * np.asarray(T_b, dtype=float) / (
        p.I_w * u
    )


def equilibrium_torque(lam, params: QuarterCarParams = QuarterCarParams(), mu_params=DRY_ASPHALT):
    """Brake torque holding slip ``lam`` constant (spec §2.4), N m (independent of u).

    ``T_b = (I_w/R_e) (R_e^2/I_w + (1-lambda)/m_c) F_z mu(lambda)``.
    """
    p = params
    lam = np.asarray(lam, dtype=float)
    return (
        (p.I_w / p.R_e) * (p.R_e**2 / p.I_w + (1.0 - lam) / p.m_c) * p.F_z * _bk.mu(lam, mu_params)
    )


def slip_pole(lam, u, params: QuarterCarParams = QuarterCarParams(), mu_params=DRY_ASPHALT):
    """Exact pole of the linearised slip dynamics at slip ``lam`` and speed ``u``, 1/s (spec §2.4).

    ``d(lambda_dot)/d(lambda) = -(F_z/u) [mu'(lam) ((1-lam)/m_c + R_e^2/I_w) - mu(lam)/m_c]``;
    positive (unstable) slightly before the friction peak and beyond it.
    """
    p = params
    lam = np.asarray(lam, dtype=float)
    k = (1.0 - lam) / p.m_c + p.R_e**2 / p.I_w
    return -(p.F_z / np.asarray(u, dtype=float)) * (
        _bk.dmu(lam, mu_params) * k - _bk.mu(lam, mu_params) / p.m_c
    )


def max_equilibrium_torque(params: QuarterCarParams = QuarterCarParams(), mu_params=DRY_ASPHALT):
    """(T_max, lambda at T_max): the largest torque with a slip equilibrium, N m and - (spec §2.4)."""
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(
        lambda l: -float(equilibrium_torque(l, params, mu_params)),
        bounds=(0.0, 1.0),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return float(-res.fun), float(res.x)


def slip_equilibria(
    T_b: float, params: QuarterCarParams = QuarterCarParams(), mu_params=DRY_ASPHALT
):
    """Slip equilibria lambda in (0, 1] for brake torque ``T_b`` (N m), ascending (spec §2.4).

    Roots of ``equilibrium_torque(lambda) = T_b`` found by bracketing on a fine grid and Brent's
    method.  Their stability follows from the sign of :func:`slip_pole`.
    """
    from scipy.optimize import brentq

    grid = np.linspace(1e-9, 1.0, 4001)
    f = equilibrium_torque(grid, params, mu_params) - float(T_b)
    roots = []
    for i in np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) <= 0)[0]:
        lo, hi = grid[i], grid[i + 1]
        if f[i] == 0.0:
            r = lo
        elif f[i + 1] == 0.0:
            continue  # picked up as the next interval's left end (or the end of the grid)
        else:
            r = brentq(
                lambda l: float(equilibrium_torque(l, params, mu_params)) - float(T_b),
                lo,
                hi,
                xtol=1e-14,
                rtol=1e-14,
            )
        roots.append(r)
    if f[-1] == 0.0:
        roots.append(1.0)
    return np.array(sorted(set(roots)))


# ------------------------------------------------------------------------------------------------
# compiled kernels
# ------------------------------------------------------------------------------------------------

# Packed parameter layout (float64 vectors) for the kernels.
QC_M_C, QC_G, QC_RE, QC_IW, QC_UG, QC_TAU, QC_RATE, QC_TMAX, QC_C1, QC_C2, QC_C3 = range(11)
QC_N_PARAMS = 11
(
    HC_M,
    HC_A,
    HC_B,
    HC_H,
    HC_G,
    HC_RE,
    HC_IWF,
    HC_IWR,
    HC_UG,
    HC_TAU,
    HC_RATE,
    HC_TMAX,
    HC_C1F,
    HC_C2F,
    HC_C3F,
    HC_C1R,
    HC_C2R,
    HC_C3R,
) = range(18)
HC_N_PARAMS = 18


@lru_cache(maxsize=256)
def pack_quarter_car(
    params: QuarterCarParams = QuarterCarParams(), mu_params=DRY_ASPHALT
) -> np.ndarray:
    """Read-only float64 parameter vector for the quarter-car kernels (cached per pair)."""
    a = params.actuator
    v = np.array(
        [
            params.m_c,
            params.g,
            params.R_e,
            params.I_w,
            params.u_guard,
            a.tau,
            a.rate_max,
            a.torque_max,
            mu_params.c1,
            mu_params.c2,
            mu_params.c3,
        ],
        dtype=np.float64,
    )
    v.flags.writeable = False
    return v


def check_half_car(
    params: HalfCarParams, mu_front: BurckhardtParams, mu_rear: BurckhardtParams
) -> None:
    """Raise ValueError if load transfer can make a normal load negative for these surfaces.

    The closed-form a_x is linear-fractional in (mu_f, mu_r); checking the corners of the box
    |mu_f| <= mu_max,f, |mu_r| <= mu_max,r covers every slip.
    """
    Mf, Mr = float(_bk.peak_mu(mu_front)), float(_bk.peak_mu(mu_rear))
    for sf in (-1.0, 0.0, 1.0):
        for sr in (-1.0, 0.0, 1.0):
            mf, mr = sf * Mf, sr * Mr
            den = params.l - params.h * (mf - mr)
            if den <= 0:
                raise ValueError(
                    f"HalfCarParams: h = {params.h} m too high for these surfaces "
                    f"(load transfer diverges at mu_f = {mf:.3f}, mu_r = {mr:.3f})"
                )
            F_zf, F_zr, _ = half_car_loads(mf, mr, params)
            if F_zf < 0 or F_zr < 0:
                raise ValueError(
                    f"HalfCarParams: a wheel lifts off (F_zf = {float(F_zf):.1f} N, "
                    f"F_zr = {float(F_zr):.1f} N at mu_f = {mf:.3f}, mu_r = {mr:.3f}); lower h"
                )


@lru_cache(maxsize=256)
def pack_half_car(
    params: HalfCarParams = HalfCarParams(),
    mu_front: BurckhardtParams = DRY_ASPHALT,
    mu_rear: BurckhardtParams | None = None,
) -> np.ndarray:
    """Read-only float64 parameter vector for the half-car kernels (validated, cached)."""
    mu_rear = mu_front if mu_rear is None else mu_rear
    check_half_car(params, mu_front, mu_rear)
    a = params.actuator
    v = np.array(
        [
            params.m,
            params.a,
            params.b,
            params.h,
            params.g,
            params.R_e,
            params.I_wf,
            params.I_wr,
            params.u_guard,
            a.tau,
            a.rate_max,
            a.torque_max,
            *mu_front.as_tuple(),
            *mu_rear.as_tuple(),
        ],
        dtype=np.float64,
    )
    v.flags.writeable = False
    return v


@numba.njit(cache=True)
def _mu_nb(lam, c1, c2, c3):
    """mu_signed for scalars (odd extension, |lambda| clipped at 1)."""
    a = abs(lam)
    if a > 1.0:
        a = 1.0
    m = -c1 * math.expm1(-c2 * a) - c3 * a  # expm1: no cancellation at tiny slip
    return m if lam >= 0.0 else -m


@numba.njit(cache=True)
def _act_nb(T0, c, tau, R, t):
    """Closed-form actuator torque t seconds after the (held) command c (see actuator_torque)."""
    d0 = c - T0
    sgn = 1.0 if d0 >= 0.0 else -1.0
    ad = abs(d0)
    if tau > 0.0:
        thr = R * tau  # inf when R = inf
        if ad > thr:
            t1 = (ad - thr) / R
            if t <= t1:
                return T0 + sgn * R * t
            return c - sgn * thr * math.exp(-(t - t1) / tau)
        return c - d0 * math.exp(-t / tau)
    if R == math.inf:
        return c
    if t * R >= ad:
        return c
    return T0 + sgn * R * t


@numba.njit(cache=True)
def _wheel_nb(w, net, T, I_w):
    """Wheel acceleration, brake as a friction element (stick while locked and net <= T)."""
    d = net - T
    if w <= 0.0 and d < 0.0:
        return 0.0
    return d / I_w


@numba.njit(cache=True)
def _qc_rhs(u, w, T, m_c, F_z, R_e, I_w, ug, c1, c2, c3):
    den = u if u > ug else ug
    lam = (u - R_e * w) / den
    F_x = -_mu_nb(lam, c1, c2, c3) * F_z
    return F_x / m_c, _wheel_nb(w, -R_e * F_x, T, I_w)


@numba.njit(cache=True)
def _qc_step_into(state, cmd, dt, n_sub, p, out):
    m_c, R_e, I_w, ug = p[QC_M_C], p[QC_RE], p[QC_IW], p[QC_UG]
    F_z = m_c * p[QC_G]
    tau, R, Tmax = p[QC_TAU], p[QC_RATE], p[QC_TMAX]
    c1, c2, c3 = p[QC_C1], p[QC_C2], p[QC_C3]
    c = cmd
    if c < 0.0:
        c = 0.0
    elif c > Tmax:
        c = Tmax
    u, w, T0, s = state[0], state[1], state[2], state[3]
    h = dt / n_sub
    for k in range(n_sub):
        t0 = k * h
        Ta = _act_nb(T0, c, tau, R, t0)
        Tm = _act_nb(T0, c, tau, R, t0 + 0.5 * h)
        Tb = _act_nb(T0, c, tau, R, t0 + h)
        du1, dw1 = _qc_rhs(u, w, Ta, m_c, F_z, R_e, I_w, ug, c1, c2, c3)
        u2, w2 = u + 0.5 * h * du1, w + 0.5 * h * dw1
        du2, dw2 = _qc_rhs(u2, w2, Tm, m_c, F_z, R_e, I_w, ug, c1, c2, c3)
        u3, w3 = u + 0.5 * h * du2, w + 0.5 * h * dw2
        du3, dw3 = _qc_rhs(u3, w3, Tm, m_c, F_z, R_e, I_w, ug, c1, c2, c3)
        u4, w4 = u + h * du3, w + h * dw3
        du4, dw4 = _qc_rhs(u4, w4, Tb, m_c, F_z, R_e, I_w, ug, c1, c2, c3)
        s += h / 6.0 * (u + 2.0 * u2 + 2.0 * u3 + u4)
        u += h / 6.0 * (du1 + 2.0 * du2 + 2.0 * du3 + du4)
        w += h / 6.0 * (dw1 + 2.0 * dw2 + 2.0 * dw3 + dw4)
        if w < 0.0:  # the brake can stop the wheel, not reverse it
            w = 0.0
        if u < 0.0:  # the tyre force vanishes at u = 0 (slip guard); never reverse
            u = 0.0
    out[0] = u
    out[1] = w
    out[2] = _act_nb(T0, c, tau, R, dt)
    out[3] = s


@numba.njit(cache=True)
def quarter_car_step_kernel(state, cmd, dt, n_sub, p):
    """One control period of the quarter car (compiled).

    ``state``: float64[4] [u, omega, T_b, s]; ``cmd``: commanded brake torque (N m, held over
    the period); ``dt``: control period (s); ``n_sub``: RK4 substeps; ``p``: vector from
    :func:`pack_quarter_car`.  Returns a new float64[4] state.
    """
    out = np.empty(4)
    _qc_step_into(state, cmd, dt, n_sub, p, out)
    return out


@numba.njit(cache=True)
def quarter_car_step_batch_kernel(states, cmds, dt, n_sub, P):
    """Batched control period: ``states`` (N, 4), ``cmds`` (N,), ``P`` (N, 11) packed params."""
    n = states.shape[0]
    out = np.empty((n, 4))
    for i in range(n):
        _qc_step_into(states[i], cmds[i], dt, n_sub, P[i], out[i])
    return out


@numba.njit(cache=True)
def quarter_car_rollout_kernel(x0, cmds, dt, n_sub, p):
    """Open-loop rollout: ``cmds`` (K,) held per period; returns states (K+1, 4)."""
    K = cmds.shape[0]
    traj = np.empty((K + 1, 4))
    traj[0, :] = x0
    for k in range(K):
        _qc_step_into(traj[k], cmds[k], dt, n_sub, p, traj[k + 1])
    return traj


@numba.njit(cache=True)
def _hc_rhs(u, wf, wr, Tf, Tr, p):
    m, a, b, hcg, g = p[HC_M], p[HC_A], p[HC_B], p[HC_H], p[HC_G]
    R_e, ug = p[HC_RE], p[HC_UG]
    l = a + b
    den = u if u > ug else ug
    muf = _mu_nb((u - R_e * wf) / den, p[HC_C1F], p[HC_C2F], p[HC_C3F])
    mur = _mu_nb((u - R_e * wr) / den, p[HC_C1R], p[HC_C2R], p[HC_C3R])
    a_x = -g * (muf * b + mur * a) / (l - hcg * (muf - mur))
    F_zf = m * g * b / (2.0 * l) - m * hcg * a_x / (2.0 * l)
    F_zr = m * g * a / (2.0 * l) + m * hcg * a_x / (2.0 * l)
    dwf = _wheel_nb(wf, R_e * muf * F_zf, Tf, p[HC_IWF])
    dwr = _wheel_nb(wr, R_e * mur * F_zr, Tr, p[HC_IWR])
    return a_x, dwf, dwr


@numba.njit(cache=True)
def _hc_step_into(state, cf, cr, dt, n_sub, p, out):
    tau, R, Tmax = p[HC_TAU], p[HC_RATE], p[HC_TMAX]
    cf = min(max(cf, 0.0), Tmax)
    cr = min(max(cr, 0.0), Tmax)
    u, wf, wr, Tf0, Tr0, s = state[0], state[1], state[2], state[3], state[4], state[5]
    h = dt / n_sub
    for k in range(n_sub):
        t0 = k * h
        Tfa = _act_nb(Tf0, cf, tau, R, t0)
        Tfm = _act_nb(Tf0, cf, tau, R, t0 + 0.5 * h)
        Tfb = _act_nb(Tf0, cf, tau, R, t0 + h)
        Tra = _act_nb(Tr0, cr, tau, R, t0)
        Trm = _act_nb(Tr0, cr, tau, R, t0 + 0.5 * h)
        Trb = _act_nb(Tr0, cr, tau, R, t0 + h)
        du1, df1, dr1 = _hc_rhs(u, wf, wr, Tfa, Tra, p)
        u2, f2, r2 = u + 0.5 * h * du1, wf + 0.5 * h * df1, wr + 0.5 * h * dr1
        du2, df2, dr2 = _hc_rhs(u2, f2, r2, Tfm, Trm, p)
        u3, f3, r3 = u + 0.5 * h * du2, wf + 0.5 * h * df2, wr + 0.5 * h * dr2
        du3, df3, dr3 = _hc_rhs(u3, f3, r3, Tfm, Trm, p)
        u4, f4, r4 = u + h * du3, wf + h * df3, wr + h * dr3
        du4, df4, dr4 = _hc_rhs(u4, f4, r4, Tfb, Trb, p)
        s += h / 6.0 * (u + 2.0 * u2 + 2.0 * u3 + u4)
        u += h / 6.0 * (du1 + 2.0 * du2 + 2.0 * du3 + du4)
        wf += h / 6.0 * (df1 + 2.0 * df2 + 2.0 * df3 + df4)
        wr += h / 6.0 * (dr1 + 2.0 * dr2 + 2.0 * dr3 + dr4)
        if wf < 0.0:
            wf = 0.0
        if wr < 0.0:
            wr = 0.0
        if u < 0.0:
            u = 0.0
    out[0] = u
    out[1] = wf
    out[2] = wr
    out[3] = _act_nb(Tf0, cf, tau, R, dt)
    out[4] = _act_nb(Tr0, cr, tau, R, dt)
    out[5] = s


@numba.njit(cache=True)
def half_car_step_kernel(state, cmd, dt, n_sub, p):
    """One control period of the half car: ``state`` float64[6], ``cmd`` float64[2] (N m)."""
    out = np.empty(6)
    _hc_step_into(state, cmd[0], cmd[1], dt, n_sub, p, out)
    return out


@numba.njit(cache=True)
def half_car_step_batch_kernel(states, cmds, dt, n_sub, P):
    """Batched half car: ``states`` (N, 6), ``cmds`` (N, 2), ``P`` (N, 18)."""
    n = states.shape[0]
    out = np.empty((n, 6))
    for i in range(n):
        _hc_step_into(states[i], cmds[i, 0], cmds[i, 1], dt, n_sub, P[i], out[i])
    return out


@numba.njit(cache=True)
def half_car_rollout_kernel(x0, cmds, dt, n_sub, p):
    """Open-loop half-car rollout: ``cmds`` (K, 2); returns states (K+1, 6)."""
    K = cmds.shape[0]
    traj = np.empty((K + 1, 6))
    traj[0, :] = x0
    for k in range(K):
        _hc_step_into(traj[k], cmds[k, 0], cmds[k, 1], dt, n_sub, p, traj[k + 1])
    return traj


# ------------------------------------------------------------------------------------------------
# Python-facing wrappers
# ------------------------------------------------------------------------------------------------


def _etd() -> Any:
    """The exponential integrator's module (it imports this one's kernels, so it is loaded on
    first use)."""
    from . import wheel_slip_etd

    return wheel_slip_etd


def _integrator_code(integrator: str) -> int:
    return _etd().integrator_code(integrator)


def _check_step_args(dt_control, n_substeps):
    if not (
        isinstance(dt_control, (int, float, np.floating))
        and math.isfinite(dt_control)
        and dt_control > 0
    ):
        raise ValueError(f"dt_control must be a finite number > 0 s, got {dt_control!r}")
    if (
        isinstance(n_substeps, bool)
        or not isinstance(n_substeps, (int, np.integer))
        or n_substeps < 1
    ):
        raise ValueError(f"n_substeps must be an integer >= 1, got {n_substeps!r}")


def step_quarter_car(
    state,
    torque_cmd,
    dt_control: float = DEFAULT_DT_CONTROL,
    n_substeps: int = DEFAULT_N_SUBSTEPS,
    params: QuarterCarParams = QuarterCarParams(),
    mu_params: BurckhardtParams = DRY_ASPHALT,
    integrator: str = "rk4",
) -> np.ndarray:
    """Advance the quarter car by one control period (compiled, closed-form actuator).

    ``state``: (4,) or (N, 4) [u (m/s), omega (rad/s), T_b (N m), s (m)]; ``torque_cmd``: brake
    torque command, N m, scalar or (N,), held over ``dt_control`` seconds.  ``integrator``:
    ``"rk4"`` (``n_substeps`` RK4 steps) or ``"etdrk4"`` (base sub-step ``dt_control /
    n_substeps``, :mod:`vehgym.models.wheel_slip_etd`).  Returns the new state with the shape
    of ``state``.
    """
    _check_step_args(dt_control, n_substeps)
    method = _integrator_code(integrator)
    p = pack_quarter_car(params, mu_params)
    x = np.ascontiguousarray(state, dtype=np.float64)
    if x.ndim == 1:
        if x.shape[0] != 4:
            raise ValueError(
                f"quarter-car state must have 4 entries {QC_STATE_NAMES}, got {x.shape}"
            )
        if method != 0:
            return _etd().qc_rollout(
                x, np.array([float(torque_cmd)]), float(dt_control), int(n_substeps), p, method
            )[1]
        return quarter_car_step_kernel(x, float(torque_cmd), float(dt_control), int(n_substeps), p)
    if x.ndim != 2 or x.shape[1] != 4:
        raise ValueError(f"quarter-car states must have shape (N, 4), got {x.shape}")
    cmds = np.ascontiguousarray(
        np.broadcast_to(np.asarray(torque_cmd, dtype=np.float64), (x.shape[0],))
    )
    if method != 0:
        return np.stack(
            [
                _etd().qc_rollout(
                    x[i], cmds[i : i + 1], float(dt_control), int(n_substeps), p, method
                )[1]
                for i in range(x.shape[0])
            ]
        )
    P = np.broadcast_to(p, (x.shape[0], QC_N_PARAMS))
    return quarter_car_step_batch_kernel(x, cmds, float(dt_control), int(n_substeps), P)


def step_half_car(
    state,
    torque_cmd,
    dt_control: float = DEFAULT_DT_CONTROL,
    n_substeps: int = DEFAULT_N_SUBSTEPS,
    params: HalfCarParams = HalfCarParams(),
    mu_front: BurckhardtParams = DRY_ASPHALT,
    mu_rear: BurckhardtParams | None = None,
    integrator: str = "rk4",
) -> np.ndarray:
    """Advance the half car by one control period (``integrator`` as :func:`step_quarter_car`).

    ``state``: (6,) or (N, 6) [u, omega_f, omega_r, T_bf, T_br, s]; ``torque_cmd``: (2,) or
    (N, 2) commanded [T_bf, T_br], N m.  Returns the new state, same shape as ``state``.
    """
    _check_step_args(dt_control, n_substeps)
    method = _integrator_code(integrator)
    p = pack_half_car(params, mu_front, mu_rear)
    x = np.ascontiguousarray(state, dtype=np.float64)
    cmd = np.asarray(torque_cmd, dtype=np.float64)
    if x.ndim == 1:
        if x.shape[0] != 6 or cmd.shape != (2,):
            raise ValueError(
                f"half-car state must have 6 entries {HC_STATE_NAMES} and the command 2 "
                f"(T_bf, T_br); got {x.shape}, {cmd.shape}"
            )
        if method != 0:
            return _etd().hc_rollout(
                x, cmd.reshape(1, 2), float(dt_control), int(n_substeps), p, method
            )[1]
        return half_car_step_kernel(
            x, np.ascontiguousarray(cmd), float(dt_control), int(n_substeps), p
        )
    if x.ndim != 2 or x.shape[1] != 6:
        raise ValueError(f"half-car states must have shape (N, 6), got {x.shape}")
    cmds = np.ascontiguousarray(np.broadcast_to(cmd, (x.shape[0], 2)))
    if method != 0:
        return np.stack(
            [
                _etd().hc_rollout(
                    x[i], cmds[i : i + 1], float(dt_control), int(n_substeps), p, method
                )[1]
                for i in range(x.shape[0])
            ]
        )
    P = np.broadcast_to(p, (x.shape[0], HC_N_PARAMS))
    return half_car_step_batch_kernel(x, cmds, float(dt_control), int(n_substeps), P)


def rollout_quarter_car(
    x0,
    torque_cmds,
    dt_control: float = DEFAULT_DT_CONTROL,
    n_substeps: int = DEFAULT_N_SUBSTEPS,
    params: QuarterCarParams = QuarterCarParams(),
    mu_params: BurckhardtParams = DRY_ASPHALT,
    integrator: str = "rk4",
) -> np.ndarray:
    """Open-loop rollout of a command sequence (K,), N m; returns states (K+1, 4)
    (``integrator`` as :func:`step_quarter_car`)."""
    _check_step_args(dt_control, n_substeps)
    method = _integrator_code(integrator)
    if method != 0:
        return _etd().qc_rollout(
            np.ascontiguousarray(x0, dtype=np.float64),
            np.ascontiguousarray(torque_cmds, dtype=np.float64).reshape(-1),
            float(dt_control),
            int(n_substeps),
            pack_quarter_car(params, mu_params),
            method,
        )
    return quarter_car_rollout_kernel(
        np.ascontiguousarray(x0, dtype=np.float64),
        np.ascontiguousarray(torque_cmds, dtype=np.float64).reshape(-1),
        float(dt_control),
        int(n_substeps),
        pack_quarter_car(params, mu_params),
    )


def rollout_half_car(
    x0,
    torque_cmds,
    dt_control: float = DEFAULT_DT_CONTROL,
    n_substeps: int = DEFAULT_N_SUBSTEPS,
    params: HalfCarParams = HalfCarParams(),
    mu_front: BurckhardtParams = DRY_ASPHALT,
    mu_rear: BurckhardtParams | None = None,
    integrator: str = "rk4",
) -> np.ndarray:
    """Open-loop half-car rollout of commands (K, 2), N m; returns states (K+1, 6)
    (``integrator`` as :func:`step_quarter_car`)."""
    _check_step_args(dt_control, n_substeps)
    method = _integrator_code(integrator)
    if method != 0:
        return _etd().hc_rollout(
            np.ascontiguousarray(x0, dtype=np.float64),
            np.ascontiguousarray(torque_cmds, dtype=np.float64).reshape(-1, 2),
            float(dt_control),
            int(n_substeps),
            pack_half_car(params, mu_front, mu_rear),
            method,
        )
    return half_car_rollout_kernel(
        np.ascontiguousarray(x0, dtype=np.float64),
        np.ascontiguousarray(torque_cmds, dtype=np.float64).reshape(-1, 2),
        float(dt_control),
        int(n_substeps),
        pack_half_car(params, mu_front, mu_rear),
    )


def quarter_car_initial_state(
    u0: float = 20.0, params: QuarterCarParams = QuarterCarParams()
) -> np.ndarray:
    """Free-rolling state at speed u0 (m/s): omega = u0/R_e, T_b = 0, s = 0 (spec §8.1)."""
    return np.array([u0, u0 / params.R_e, 0.0, 0.0])


def half_car_initial_state(u0: float = 20.0, params: HalfCarParams = HalfCarParams()) -> np.ndarray:
    """Free-rolling half-car state at speed u0 (m/s)."""
    return np.array([u0, u0 / params.R_e, u0 / params.R_e, 0.0, 0.0, 0.0])

"""WheelSlip-v0: anti-lock braking of a single corner (quarter car) on Burckhardt road surfaces.

## Description

A quarter car (one wheel carrying a quarter of the 747 kg vehicle of specs/wheel-slip.md §4.1)
brakes in a straight line.  The agent sets the **brake torque** every 10 ms.  Too little torque
wastes road friction; too much pushes the slip λ = (u − R_e ω)/u beyond the peak of the
friction curve μ(λ), where the slip dynamics are open-loop unstable (spec §2.4) and the wheel
locks (λ = 1), which lengthens the stop and, in a real car, kills the lateral force.  The task
is the thesis's wheel-slip control problem (spec §3.1-3.2): hold λ near the target λ_d while
stopping as short as possible, on a road whose surface the agent does not observe.

The plant is :mod:`vehgym.models.wheel_slip`: the single-corner model of spec §2.2 (Eqs.
2.2.1-2.2.4, sign fix of spec §7 item 3) with the Burckhardt friction of spec §2.3 (Table 2.1),
a brake actuator with a 20 ms lag, a 15 kN m/s rate limit and 3000 N m saturation (spec §8.1's
optional non-faithful actuator; ``actuator="ideal"`` gives the thesis's instantaneous torque),
integrated by the compiled RK4 kernel with 20 substeps per 10 ms period (proved against Radau in
``tests/test_wheel_slip_model.py``).

``model="half-car"`` swaps in the double-corner plant of spec §2.5 (one front and one rear wheel
carrying half the car, quasi-static longitudinal load transfer, Eqs. 2.2.8-2.2.9): two brake
torques, per-wheel observations (suffixes ``_front`` / ``_rear``).  The front wheel meets a new
surface ``a`` = 0.81 m before the CG, the rear ``b`` = 1.34 m after it; the stopping-distance
bounds and ``surface_index`` refer to the CG.

## Action space

``Box(-1, 1, (1,), float32)`` (half car: ``(2,)``, front then rear): the commanded brake torque,
held over the control period,

    T_cmd = (a + 1) / 2 · T_max,        T_max = 3000 N m (the actuator saturation)

so ``a = -1`` releases the brake, ``a = 0`` commands half of T_max (1500 N m, far above the
≈ 616 N m dry-asphalt lock threshold of spec §2.4) and ``a = +1`` full torque.  The applied
command is ``min(T_cmd, T_bD(t))``: like a real ABS the policy can only reduce the driver's
demand T_bD (full authority, T_max, in the "emergency" scenario; the thesis's ramp in "paper").  Out-of-range
actions are clipped and counted in ``info["action_clipped"]``; NaN/inf raise ``ValueError``.

## Observation space

``Box(float32)`` with finite bounds; values outside are clipped and counted
(``info["obs_clipped"]``).  Indices by name: ``OBS_INDEX[name]``.

| name | unit | bounds | meaning |
|---|---|---|---|
| speed | m/s | [0, 60] | vehicle speed u (the rows below up to prev_torque_cmd are per wheel) |
| wheel_speed | rad/s | [0, 240] | wheel angular speed ω |
| slip | - | [-1, 1] | λ = (u − R_e ω)/max(u, u_guard) (spec §2.2; u_guard = 1 m/s) |
| brake_torque | - | [0, 1] | applied (actuator) torque T_b / T_max |
| prev_torque_cmd | - | [-1, 1] | previous action (normalized command) |
| target_slip | - | [0, 1] | slip set-point λ_d of the scenario |
| driver_torque | - | [0, 1] | driver demand T_bD(t) / T_max (1 = full authority) |
| accel | m/s² | [-30, 10] | measured vehicle acceleration over the last period, Δu/dt (+ noise with ``accel_noise``) |

Half car (``HALF_CAR_OBS_NAMES``): speed, then wheel_speed_front, wheel_speed_rear, slip_front,
slip_rear, brake_torque_front, brake_torque_rear, prev_torque_cmd_front, prev_torque_cmd_rear,
then target_slip, driver_torque, accel (the driver demand applies to each wheel).

The road surface and its friction curve are **not** observed (the adaptive baseline has to
estimate them).  ``accel`` is what an accelerometer measures; it tells how much friction is
being used at the current slip, not the shape of μ(λ).

## Reward

Stage cost, every step, all terms ≥ 0 (documented scales, kwargs):

    cost = slip_weight · ((λ − λ_d) / slip_scale)² + distance_weight · Δs
    (half car: the slip term is the mean over the two wheels)
    reward = −cost

with ``slip_weight = 0.01`` and ``slip_scale = 0.1`` (a 0.1 slip error costs 0.01 per step; a
locked wheel, λ − λ_d ≈ 0.9, costs 0.81 per step) and ``distance_weight = 0.1`` per metre
travelled in the step, so the distance terms of an episode sum to 0.1 × the stopping distance.
Stopping short is therefore rewarded (fewer metres, fewer steps) and lock-up is not (a large
slip error for every locked step *and* a longer stop).  The episode only ends by stopping the
vehicle, which every policy has to pay for in distance and steps, so termination is never
cheaper than continuing to brake well; a policy that does not brake pays 0.1 per metre until
truncation.

## Episode end

* ``terminated``: the vehicle has stopped, ``u < u_stop`` (2 m/s, spec §8.1: the low-speed ABS
  cut-off).  That step's ``info`` adds ``stopping_distance`` (m, interpolated to the instant
  u = u_stop), ``stopping_time`` (s) and ``distance_ratio`` (stopping distance / ideal).
* ``truncated``: ``max_episode_steps`` = 3000 (30 s at 10 ms; the longest stop, a locked wheel on
  snow from 30 m/s, takes 23.5 s).
* Stopping-distance bounds, in every ``info``: ``ideal_distance`` = (v0² − u_stop²)/(2 μ_max g)
  and ``locked_distance`` = (v0² − u_stop²)/(2 μ(1) g), piecewise over the scenario's surfaces
  (measured to u_stop, not to standstill, SURVEY §5).

## Info (plain floats)

``t``, ``speed``, ``wheel_speed``, ``wheel_speed_linear`` (R_e ω), ``slip``, ``target_slip``
(and its alias ``slip_ref`` for the plots),
``slip_error`` (λ − λ_d), ``wheel_locked`` (1.0 when λ ≥ 0.95), ``lock_time`` (s locked so
far), ``brake_torque`` (applied, N m), ``brake_torque_cmd`` (N m), ``driver_torque`` (N m),
``distance`` (m), ``accel`` (m/s²), ``mu_peak`` (peak friction of the road under the wheel,
for plots only), ``surface_index``, ``ideal_distance``, ``locked_distance``, ``stage_cost``,
``action_clipped``, ``action_clipped_total``, ``obs_clipped``, and at the end
``stopping_distance``, ``stopping_time``, ``distance_ratio``.  Half car: ``slip`` is the larger
of the two slips (the wheel closest to locking), ``slip_error`` the larger-magnitude error,
``brake_torque`` / ``brake_torque_cmd`` the sums, ``wheel_speed`` the front wheel; per-wheel
values are in ``wheel_speed_front``, ``slip_rear``, ``brake_torque_cmd_front``, ...

## Arguments

``gym.make("WheelSlip-v0", scenario="emergency", surface=None, v0=None, target_slip=None,
model="quarter-car", actuator="lagged", params=None, nominal_params=None,
nominal_surface="dry-asphalt", dt=0.01, n_substeps=None, u_stop=2.0, slip_weight=0.01,
slip_scale=0.1, distance_weight=0.1, accel_noise=0.0, integrator="etdrk4", render_mode=None)``

* ``integrator``: the plant's integrator, ``"etdrk4"`` (default: the exponential integrator of
  :mod:`vehgym.models.wheel_slip_etd`, base sub-step ``dt / n_substeps``, 5 ms by default,
  shortened where a slip pole moves or a wheel locks) or ``"rk4"`` (``n_substeps`` classical
  RK4 steps per control period, 20 by default; the plant before the default changed, bit for
  bit).  Both stay within 1e-3 of a Radau reference (tests/test_wheel_slip_etd.py); the
  exponential one costs 4-7x less CPU per step.  ``n_substeps=None``: the integrator's default.

* ``scenario``: ``"emergency"``, ``"paper"``, ``"mu-jump"``, ``"random"`` (redrawn at every reset
  from ``np_random``) or a :class:`~vehgym.envs.wheel_slip_scenarios.WheelSlipScenario`.
* ``surface`` (one of ``"dry-asphalt"``, ``"wet-asphalt"``, ``"cobblestone"``, ``"snow"``),
  ``v0`` (m/s), ``target_slip``: override the scenario's road (the whole road), initial speed
  and slip target.
* ``model``: ``"quarter-car"`` (default) or ``"half-car"``.
* ``actuator``: ``"lagged"`` (default actuator above), ``"ideal"`` (thesis) or a
  :class:`~vehgym.models.wheel_slip.BrakeActuatorParams`.
* ``params`` / ``nominal_params``: :class:`~vehgym.models.wheel_slip.QuarterCarParams` (half car:
  :class:`~vehgym.models.wheel_slip.HalfCarParams`) or a dict of overrides for the true plant /
  what controllers see (default: equal).
* ``accel_noise``: standard deviation (m/s², ≥ 0, ≤ 5) of white Gaussian noise added to the
  *observed* ``accel`` (an accelerometer's noise), drawn every step from ``np_random``; 0
  (default) draws nothing, so the random stream and every trajectory are unchanged.
  ``info["accel"]`` stays the true Δu/dt.
* ``nominal_surface``: the road controllers may assume (``env.unwrapped.model.nominal_surface``);
  the true road comes from the scenario and is never exposed to controllers.

## Reference controllers

``vehgym.baselines.available("WheelSlip-v0")``: ``open-loop`` (the driver's demand, locks),
``exact-cancellation`` (spec Eq. 3.2.2), ``adaptive`` (Eqs. 3.3.1/3.3.5), ``onoff-abs``,
``pid`` and ``mpc`` (:mod:`vehgym.baselines.wheel_slip_controllers`), and their
surface-adaptive variants ``abs-pid``, ``abs-adaptive``, ``abs-mpc``,
``abs-exact-cancellation`` (= ``abs``), which estimate the road's peak slip online from the
observation (:mod:`vehgym.baselines.wheel_slip_abs`).  Stopping distances per
surface against both bounds: ``python benchmarks/wheel_slip_stopping_table.py``.  On dry asphalt
from 20 m/s the best reference controllers stop within 8-9 % of the ideal bound (holding
λ_d = 0.1 instead of the peak 0.17 costs 5.4 %, the torque ramp about 3 %).  On cobblestone the
thesis's λ_d = 0.1 lies far below the peak (0.40): holding it stops longer than a locked wheel.

## Version history

* v0: first release (quarter car and half car).  Integration default changed from 20 RK4
  sub-steps to ``integrator="etdrk4"`` (issue 11): trajectories differ from the RK4 ones by at
  most the integration error of either (<= 1.1e-3 of a state's range on the Radau cases, mostly
  < 3e-5); ``integrator="rk4"`` reproduces the earlier plant bit for bit.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..models import wheel_slip as wsm
from ..models import wheel_slip_etd as wse
from ..models.burckhardt import BurckhardtParams
from ..models.jacobian import central_jacobians
from ..models.wheel_slip import BrakeActuatorParams, HalfCarParams, QuarterCarParams
from ._rendering import RenderMixin
from ._validation import (
    Bound,
    bounds_table,
    check_action,
    check_bounds,
    check_choice,
    check_int,
    check_number,
    coerce_dataclass,
    episode_steps,
    reject_unknown_kwargs,
    require,
)
from .wheel_slip_scenarios import WheelSlipScenario, make_scenario, surface_key, surface_params
from .wheel_slip_step import (
    TERMINAL_KEYS,
    WheelSlipRows,
    WheelSlipStepConfig,
    info_keys,
    observe_rows,
    step_rows,
)

__all__ = [
    "WheelSlipEnv",
    "WheelSlipModel",
    "OBS_NAMES",
    "OBS_INDEX",
    "HALF_CAR_OBS_NAMES",
    "ENV_ID",
    "LOCK_SLIP",
    "obs_layout",
]

ENV_ID = "WheelSlip-v0"
#: (name, low, high) per wheel-independent / per-wheel observation (per wheel: suffixed).
_OBS_COMMON = (("speed", 0.0, 60.0),)
_OBS_WHEEL = (
    ("wheel_speed", 0.0, 240.0),
    ("slip", -1.0, 1.0),
    ("brake_torque", 0.0, 1.0),
    ("prev_torque_cmd", -1.0, 1.0),
)
_OBS_TAIL = (("target_slip", 0.0, 1.0), ("driver_torque", 0.0, 1.0), ("accel", -30.0, 10.0))
#: Wheel-name suffixes of the per-wheel observations, per model.
WHEEL_SUFFIXES = {"quarter-car": ("",), "half-car": ("_front", "_rear")}


def obs_layout(model: str = "quarter-car"):
    """(names, low, high) of the observation vector for ``model``."""
    rows = list(_OBS_COMMON)
    for name, lo, hi in _OBS_WHEEL:
        rows += [(name + sfx, lo, hi) for sfx in WHEEL_SUFFIXES[model]]
    rows += list(_OBS_TAIL)
    return (
        tuple(r[0] for r in rows),
        np.array([r[1] for r in rows], np.float32),
        np.array([r[2] for r in rows], np.float32),
    )


OBS_NAMES, _OBS_LOW, _OBS_HIGH = obs_layout("quarter-car")
OBS_INDEX = {n: i for i, n in enumerate(OBS_NAMES)}
HALF_CAR_OBS_NAMES = obs_layout("half-car")[0]
LOCK_SLIP = 0.95  # slip at/above which a wheel counts as locked (info["wheel_locked"])
_ROW0 = np.zeros(1, dtype=np.int64)  # the single env is row 0 of its step arrays
_MODELS = ("quarter-car", "half-car")


class WheelSlipModel:
    """The env's model object (DESIGN): named states/inputs, nominal and true parameters.

    ``nominal`` (:class:`QuarterCarParams` or :class:`HalfCarParams`) and ``nominal_surface``
    (:class:`BurckhardtParams`) are what controllers may read; ``true`` is the vehicle the plant
    integrates.  The true road is a disturbance ``d = (c1, c2, c3)`` (half car: front then rear,
    six entries) that changes along the track (scenario), so it is not a model attribute.
    """

    disturbance_names: tuple[str, ...] = ("c1", "c2", "c3")

    def __init__(
        self,
        nominal,
        true,
        nominal_surface: BurckhardtParams,
        dt: float,
        n_substeps: int,
        kind: str = "quarter-car",
        integrator: str = "rk4",
    ) -> None:
        self.kind = kind
        self.integrator = integrator
        self.nominal = nominal
        self.true = nominal if true is None else true
        self.nominal_surface = nominal_surface
        self.dt = float(dt)
        self.n_substeps = int(n_substeps)
        self.state_names: tuple[str, ...]
        self.input_names: tuple[str, ...]
        if kind == "half-car":
            self.state_names = wsm.HC_STATE_NAMES
            self.input_names = ("T_cmd_front", "T_cmd_rear")
            self.disturbance_names = (
                "c1_front",
                "c2_front",
                "c3_front",
                "c1_rear",
                "c2_rear",
                "c3_rear",
            )
        else:
            self.state_names = wsm.QC_STATE_NAMES
            self.input_names = ("T_cmd",)

    @property
    def n_wheels(self) -> int:
        return 2 if self.kind == "half-car" else 1

    def _surfaces(self, d):
        """(front, rear) Burckhardt parameters from d (None: nominal surface)."""
        if d is None:
            return self.nominal_surface, self.nominal_surface
        if isinstance(d, BurckhardtParams):
            return d, d
        c = np.asarray(d, dtype=float).ravel()
        f = BurckhardtParams(float(c[0]), float(c[1]), float(c[2]))
        r = BurckhardtParams(float(c[3]), float(c[4]), float(c[5])) if c.size >= 6 else f
        return f, r

    def f(self, x, u, d=None, p=None) -> np.ndarray:
        """ẋ for command(s) ``u`` (N m) on road ``d`` (default: nominal surface), parameters
        ``p`` (default: true)."""
        sf, sr = self._surfaces(d)
        p = self.true if p is None else p
        if self.kind == "half-car":
            return wsm.half_car_deriv(x, u, p, sf, sr)
        return wsm.quarter_car_deriv(x, u, p, sf)

    def step(self, x, u, d=None, dt: float | None = None, p=None) -> np.ndarray:
        """One zero-order-hold period (the env's compiled integrator), default true parameters,
        nominal road."""
        sf, sr = self._surfaces(d)
        p = self.true if p is None else p
        dt = self.dt if dt is None else dt
        if self.kind == "half-car":
            return wsm.step_half_car(x, u, dt, self.n_substeps, p, sf, sr, self.integrator)
        return wsm.step_quarter_car(x, u, dt, self.n_substeps, p, sf, self.integrator)

    def linearize(self, x, u, d=None, p=None, eps: float = 1e-6):
        """Central-difference Jacobians (A, B, B_d) of ``f`` (default: nominal parameters)."""
        p = self.nominal if p is None else p
        x = np.asarray(x, dtype=float)
        u = np.atleast_1d(np.asarray(u, dtype=float))
        sf, sr = self._surfaces(d)
        dvec = np.array(sf.as_tuple() + (sr.as_tuple() if self.kind == "half-car" else ()))

        def fx(xx, uu, dd):
            return self.f(xx, uu if self.kind == "half-car" else uu[0], dd, p)

        return central_jacobians(fx, x, u, dvec, eps)


#: Documented physical ranges of the parameter overrides (``params`` / ``nominal_params``),
#: checked at construction.  Passenger-car corners (spec §4.1: a 747 kg car) up to a heavy SUV.
QUARTER_CAR_PARAM_BOUNDS: dict[str, Bound] = {
    "m_c": Bound(50.0, 800.0, "kg", "corner mass: a quarter of a 200 kg to 3.2 t vehicle"),
    "g": Bound(9.7, 9.9, "m/s^2", "gravity on the Earth's surface"),
    "R_e": Bound(0.15, 0.5, "m", "effective wheel radius (passenger-car wheels ~0.3 m)"),
    "I_w": Bound(0.3, 10.0, "kg m^2", "wheel spin inertia (spec §4.1: 2.1)"),
    "u_guard": Bound(0.2, 2.0, "m/s", "slip denominator floor (numerical)"),
}
HALF_CAR_PARAM_BOUNDS: dict[str, Bound] = {
    "m": Bound(200.0, 3200.0, "kg", "vehicle mass (spec §4.1: 747 kg)"),
    "a": Bound(0.3, 3.0, "m", "CG to front axle"),
    "b": Bound(0.3, 3.0, "m", "CG to rear axle"),
    "h": Bound(0.0, 1.5, "m", "CG height (both wheels must stay loaded: checked per surface)"),
    "g": Bound(9.7, 9.9, "m/s^2", "gravity on the Earth's surface"),
    "R_e": Bound(0.15, 0.5, "m", "effective wheel radius"),
    "I_wf": Bound(0.3, 10.0, "kg m^2", "front wheel spin inertia"),
    "I_wr": Bound(0.3, 10.0, "kg m^2", "rear wheel spin inertia"),
    "u_guard": Bound(0.2, 2.0, "m/s", "slip denominator floor (numerical)"),
}
ACTUATOR_BOUNDS: dict[str, Bound] = {
    "tau": Bound(0.0, 0.2, "s", "brake lag (hydraulic: 10-30 ms)"),
    "rate_max": Bound(100.0, None, "N m/s", "torque rate limit; inf disables it", allow_inf=True),
    "torque_max": Bound(100.0, 10000.0, "N m", "brake torque saturation (spec §8.1: 3000)"),
}
#: RK4's stability interval on the negative real axis is about [-2.785, 0]: the sub-step h
#: must keep h * |fastest slip pole| below this (with a margin).
_RK4_STABLE = 2.5


def _fastest_slip_pole(params, half: bool) -> float:
    """Largest stable-side |pole| (1/s) of the slip dynamics over every Table 2.1 surface, at
    the slip guard speed u_guard (the slowest speed the slip denominator sees, so the fastest
    pole) and the largest wheel load (half car: the whole half-car weight on one wheel)."""
    from ..models.burckhardt import SURFACES

    lam = np.linspace(0.0, 1.0, 401)
    if half:
        corners = [
            QuarterCarParams(
                m_c=0.5 * params.m, g=params.g, R_e=params.R_e, I_w=I_w, u_guard=params.u_guard
            )
            for I_w in (params.I_wf, params.I_wr)
        ]
    else:
        corners = [params]
    worst = 0.0
    for qc in corners:
        for surf in SURFACES.values():
            pole = wsm.slip_pole(lam, qc.u_guard, qc, surf)
            worst = max(worst, float(-np.min(pole)))
    return worst


def _check_substep(params, half: bool, h: float, dt: float, n_substeps: int) -> None:
    """Refuse sub-steps the compiled RK4 cannot integrate stably for these parameters."""
    pole = _fastest_slip_pole(params, half)
    if h * pole > _RK4_STABLE:
        need = int(math.ceil(dt * pole / _RK4_STABLE))
        raise ValueError(
            f"{ENV_ID}: n_substeps = {n_substeps} (sub-step {h * 1e3:.3g} ms) is too coarse for "
            f"these parameters: the fastest slip pole is {pole:.0f} 1/s and RK4 needs "
            f"h * |pole| <= {_RK4_STABLE}; use n_substeps >= {need} (or a larger I_w / smaller "
            "load)"
        )


class WheelSlipEnv(RenderMixin, gym.Env):
    """Quarter-car (or half-car) anti-lock braking on Burckhardt surfaces (see the module docstring)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}
    ENV_ID = ENV_ID

    def __init__(
        self,
        render_mode: str | None = None,
        scenario: str | WheelSlipScenario = "emergency",
        surface: str | None = None,
        v0: float | None = None,
        target_slip: float | None = None,
        model: str = "quarter-car",
        actuator: str | BrakeActuatorParams = "lagged",
        params: QuarterCarParams | HalfCarParams | dict | None = None,
        nominal_params: QuarterCarParams | HalfCarParams | dict | None = None,
        nominal_surface: str = "dry-asphalt",
        dt: float = wsm.DEFAULT_DT_CONTROL,
        n_substeps: int | None = None,
        u_stop: float = 2.0,
        slip_weight: float = 0.01,
        slip_scale: float = 0.1,
        distance_weight: float = 0.1,
        accel_noise: float = 0.0,
        integrator: str = "etdrk4",
        **unknown: Any,
    ) -> None:
        reject_unknown_kwargs(ENV_ID, unknown, _VALID_KWARGS)
        require(
            ENV_ID,
            render_mode is None or render_mode in self.metadata["render_modes"],
            f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}",
        )
        if isinstance(model, str):
            model = model.replace("_", "-")
        require(ENV_ID, model in _MODELS, f"unknown model {model!r}; valid: {list(_MODELS)}")
        # Numbers: type, then finiteness, then range, each named (docs/bad-input.md).
        dt = check_number(ENV_ID, "dt", dt, 1e-3, 0.1, unit="s")
        integrator = check_choice(ENV_ID, "integrator", integrator, sorted(wse.INTEGRATORS))
        if n_substeps is None:
            n_substeps = wse.default_substeps(integrator, dt)
        n_substeps = check_int(ENV_ID, "n_substeps", n_substeps, 1, 1000)
        u_stop = check_number(ENV_ID, "u_stop", u_stop, 0.5, 10.0, unit="m/s")
        slip_weight = check_number(ENV_ID, "slip_weight", slip_weight, 0.0, 1e6)
        distance_weight = check_number(ENV_ID, "distance_weight", distance_weight, 0.0, 1e6)
        slip_scale = check_number(ENV_ID, "slip_scale", slip_scale, 0.0, 1.0, low_open=True)
        accel_noise = check_number(ENV_ID, "accel_noise", accel_noise, 0.0, 5.0, unit="m/s^2")
        if isinstance(scenario, str):
            from .wheel_slip_scenarios import SCENARIOS

            require(
                ENV_ID,
                scenario in SCENARIOS,
                f"unknown scenario {scenario!r}; valid: {sorted(SCENARIOS)} or a WheelSlipScenario",
            )
        elif not isinstance(scenario, WheelSlipScenario):
            raise ValueError(
                f"{ENV_ID}: scenario must be a name or a WheelSlipScenario, got {type(scenario).__name__}"
            )
        try:
            if surface is not None:
                surface = surface_key(surface)
            nominal_surface_p = surface_params(nominal_surface)
        except ValueError as e:
            raise ValueError(f"{ENV_ID}: {e}") from None
        if v0 is not None:
            v0 = check_number(ENV_ID, "v0", v0, 2.0, 50.0, unit="m/s", low_open=True)
            require(ENV_ID, v0 > u_stop, f"v0 ({v0}) must exceed u_stop ({u_stop})")
        if target_slip is not None:
            target_slip = check_number(
                ENV_ID, "target_slip", target_slip, 0.0, 1.0, low_open=True, high_open=True
            )
        if isinstance(actuator, str):
            acts = {"lagged": wsm.DEFAULT_ACTUATOR, "ideal": wsm.IDEAL_ACTUATOR}
            require(
                ENV_ID,
                actuator in acts,
                f"unknown actuator {actuator!r}; valid: {sorted(acts)} or a BrakeActuatorParams",
            )
            act = acts[actuator]
        elif isinstance(actuator, BrakeActuatorParams):
            act = actuator
        else:
            raise ValueError(
                f"{ENV_ID}: actuator must be 'lagged', 'ideal' or a BrakeActuatorParams, got {actuator!r}"
            )
        half = model == "half-car"
        pcls = HalfCarParams if half else QuarterCarParams
        bounds = HALF_CAR_PARAM_BOUNDS if half else QUARTER_CAR_PARAM_BOUNDS
        true_p = coerce_dataclass(ENV_ID, params, pcls, pcls(actuator=act), "params", bounds)
        if params is None or isinstance(params, dict) and "actuator" not in params:
            true_p = true_p.replace(actuator=act)
        nominal_p = coerce_dataclass(ENV_ID, nominal_params, pcls, true_p, "nominal_params", bounds)
        for pp, what in ((true_p, "params"), (nominal_p, "nominal_params")):
            check_bounds(f"{ENV_ID} {what}.actuator", pp.actuator, ACTUATOR_BOUNDS)
        if integrator == "rk4":  # the exponential integrator has no stability bound
            _check_substep(true_p, half, dt / n_substeps, dt, n_substeps)
        if (
            half
        ):  # load transfer must keep both wheels on the ground on every surface (fail at make)
            from ..models.burckhardt import SURFACES

            for hp, what in ((true_p, "params"), (nominal_p, "nominal_params")):
                for surf in SURFACES.values():
                    try:
                        wsm.check_half_car(hp, surf, surf)
                    except ValueError as e:
                        raise ValueError(f"{ENV_ID}: {what}: {e}") from None

        self.render_mode = render_mode
        self.scenario_spec = scenario
        self._overrides: dict[str, Any] = {"surface": surface, "v0": v0, "target_slip": target_slip}
        self.model_kind = model
        self.n_wheels = 2 if half else 1
        self.wheel_suffixes = WHEEL_SUFFIXES[model]
        self.dt = float(dt)
        self.n_substeps = int(n_substeps)
        self.integrator = integrator
        self.u_stop = float(u_stop)
        self.slip_weight = float(slip_weight)
        self.slip_scale = float(slip_scale)
        self.distance_weight = float(distance_weight)
        self.accel_noise = float(accel_noise)
        self.model = WheelSlipModel(
            nominal_p, true_p, nominal_surface_p, self.dt, self.n_substeps, model, integrator
        )
        self.torque_max = float(true_p.actuator.torque_max)
        names, low, high = obs_layout(model)
        self.obs_names = names
        self.obs_index = {n: i for i, n in enumerate(names)}
        self._obs_low, self._obs_high = low, high
        self.observation_space = spaces.Box(low.copy(), high.copy(), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.n_wheels,), dtype=np.float32)
        # Half car: the front / rear wheel sits a / b ahead of / behind the CG (road lookup).
        self._wheel_offsets = (true_p.a, -true_p.b) if half else (0.0,)
        self._R_e = true_p.R_e
        self._u_guard = true_p.u_guard

        self.scenario: WheelSlipScenario | None = None
        self._renderer = None
        # The step's arrays (one row: this env) and configuration, shared with the native
        # vector env through the compiled step kernel (wheel_slip_step.py).
        packed = (
            wsm.pack_quarter_car(true_p, nominal_surface_p)
            if not half
            else wsm.pack_half_car(true_p, nominal_surface_p, nominal_surface_p)
        )
        self._rows = WheelSlipRows.zeros(1, self.n_wheels, len(packed))
        self._step_cfg = WheelSlipStepConfig(
            n_wheels=self.n_wheels,
            dt=self.dt,
            n_sub=self.n_substeps,
            method=wse.integrator_code(integrator),
            u_stop=self.u_stop,
            slip_weight=self.slip_weight,
            slip_scale=self.slip_scale,
            distance_weight=self.distance_weight,
            torque_max=self.torque_max,
            R_e=self._R_e,
            u_guard=self._u_guard,
            lock_slip=LOCK_SLIP,
            wheel_offsets=np.array(self._wheel_offsets + (0.0,) * (2 - self.n_wheels)),
            obs_low=self._obs_low,
            obs_high=self._obs_high,
        )
        self._info_keys = info_keys(self.wheel_suffixes)
        self._done = False
        self._history: deque = deque(maxlen=2000)  # render history, recorded in step

    # ------------------------------------------------------------------ helpers
    # views of the step's row arrays (renderer, tests)
    @property
    def _x(self) -> np.ndarray:
        return self._rows.X[0]

    @property
    def _k(self) -> int:
        return int(self._rows.K[0])

    @property
    def _lam(self) -> tuple[float, ...]:
        return self._slips()

    @property
    def _cmd(self) -> tuple[float, ...]:
        return tuple(float(c) for c in self._rows.CMD[0])

    @property
    def _drv(self) -> float:
        return float(self._rows.DRV[0, self._k])

    @property
    def _seg(self) -> int:
        return int(self._rows.SEG[0])

    def _packed(self) -> np.ndarray:
        """Kernel parameters for every (front segment, rear segment) pair of this episode's road
        (quarter car: shape (segments, 1, n))."""
        segs, true = self._seg_params, self.model.true
        if self.n_wheels == 1:
            return np.stack([wsm.pack_quarter_car(true, s) for s in segs])[:, None, :]
        return np.stack([np.stack([wsm.pack_half_car(true, f, r) for r in segs]) for f in segs])

    def _info_dict(self, columns: np.ndarray, stopped: bool) -> dict[str, float]:
        keys = self._info_keys if stopped else self._info_keys[: -len(TERMINAL_KEYS)]
        return dict(zip(keys, columns[: len(keys)].tolist(), strict=True))

    @property
    def state(self) -> np.ndarray:
        """Copy of the true state: quarter car [u, ω, T_b, s]; half car [u, ω_f, ω_r, T_bf, T_br, s]
        (m/s, rad/s, N m, m)."""
        return self._x.copy()

    @property
    def time(self) -> float:
        return self._k * self.dt

    def action_to_torque(self, a):
        """Commanded brake torque(s), N m, of a normalized action (clipped to [-1, 1]).

        Quarter car: a float; half car: an array (front, rear)."""
        T = (
            (np.clip(np.asarray(a, dtype=float).ravel()[: self.n_wheels], -1.0, 1.0) + 1.0)
            * 0.5
            * self.torque_max
        )
        return float(T[0]) if self.n_wheels == 1 else T

    def torque_to_action(self, torque) -> np.ndarray:
        """Normalized action (float32, shape (n_wheels,)) commanding ``torque`` N m (clipped)."""
        a = (
            2.0
            * np.broadcast_to(np.asarray(torque, dtype=float), (self.n_wheels,))
            / self.torque_max
            - 1.0
        )
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def preview(self, steps: int) -> dict[str, np.ndarray]:
        """Scenario signals a controller may use at t_k..t_{k+steps}: ``t`` (s),
        ``driver_torque`` (N m) and ``target_slip`` (-).  The road is not previewed."""
        sc = self._active_scenario()
        t = (self._k + np.arange(steps + 1)) * self.dt
        return {
            "t": t,
            "driver_torque": sc.driver_demand(t, self.torque_max),
            "target_slip": np.full(t.shape, sc.target_slip),
        }

    def _active_scenario(self) -> WheelSlipScenario:
        if self.scenario is None:
            raise RuntimeError(f"{ENV_ID}: call reset() first")
        return self.scenario

    # state accessors (quarter car: 1 wheel)
    def _wheel_speeds(self):
        return (self._x[1],) if self.n_wheels == 1 else (self._x[1], self._x[2])

    def _torques(self):
        return (self._x[2],) if self.n_wheels == 1 else (self._x[3], self._x[4])

    def _slips(self):
        u = self._x[0]
        den = u if u > self._u_guard else self._u_guard
        return tuple((u - self._R_e * w) / den for w in self._wheel_speeds())

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        spec = self.scenario_spec
        if options:
            reject_unknown_kwargs(
                f"{ENV_ID} reset options",
                {k: v for k, v in options.items() if k != "scenario"},
                ["scenario"],
            )
            spec = options.get("scenario", spec)
        try:
            self.scenario = make_scenario(spec, self.np_random, **self._overrides)
        except ValueError as e:
            raise ValueError(f"{ENV_ID}: {e}") from None
        if self.scenario.v0 <= self.u_stop:
            raise ValueError(
                f"{ENV_ID}: scenario v0 ({self.scenario.v0}) must exceed u_stop ({self.u_stop})"
            )
        sc = self.scenario
        self._max_steps = episode_steps(f"{ENV_ID} scenario", sc.duration, self.dt)
        self._done = False
        segs = sc.segments
        self._seg_params = [p for _, p in segs]
        self._switch = sc.switch_distances
        self._mu_peaks = [p.mu_max for p in self._seg_params]
        g = self.model.true.g
        self._ideal = float(sc.ideal_distance(self.u_stop, g))
        self._locked = float(sc.locked_distance(self.u_stop, g))
        if self.n_wheels == 1:
            x0 = wsm.quarter_car_initial_state(sc.v0, self.model.true)
        else:
            x0 = wsm.half_car_initial_state(sc.v0, self.model.true)
        self._rows.start(
            0,
            x0,
            self._packed(),
            tuple(self._switch),
            list(self._mu_peaks),
            np.asarray(sc.driver_demand(np.arange(self._max_steps + 1) * self.dt, self.torque_max)),
            float(sc.target_slip),
            self._ideal,
            self._locked,
            self._max_steps,
        )
        obs, info = observe_rows(self._rows, _ROW0, self._step_cfg, len(self._info_keys))
        self._record_history()
        if self.render_mode == "human":
            self.render()
        return obs[0], self._info_dict(info[0], stopped=False)

    def step(self, action):
        if self.scenario is None:
            raise RuntimeError(f"{ENV_ID}: call reset() before step()")
        if self._done:
            raise RuntimeError(
                f"{ENV_ID}: the episode has ended (stopped or truncated at the scenario's end, "
                f"t = {self.time:.2f} s); call reset()"
            )
        check_action(ENV_ID, action, (self.n_wheels,))  # shape, finiteness; the kernel clips
        # An anti-lock system only modulates the driver's brake demand down: the kernel applies
        # min(T_cmd, T_bD) (spec's rule T = min(driver demand, controller torque)), so no policy
        # can brake earlier or harder than the driver asks.  The accelerometer noise (on the
        # observation only) is drawn here, from this env's generator.
        noise = None
        if self.accel_noise > 0.0:
            noise = np.array([self.accel_noise * float(self.np_random.standard_normal())])
        obs, info, reward, term, trunc = step_rows(
            self._rows,
            np.asarray(action, dtype=np.float64)[None, :],
            _ROW0,
            self._step_cfg,
            len(self._info_keys),
            ENV_ID,
            noise,
        )
        terminated, truncated = bool(term[0]), bool(trunc[0])
        # The env ends the episode at the scenario's duration itself (not only via TimeLimit).
        self._done = terminated or truncated
        self._record_history()
        if self.render_mode == "human":
            self.render()
        return (
            obs[0],
            float(reward[0]),
            terminated,
            truncated,
            self._info_dict(info[0], stopped=terminated),
        )

    def _make_renderer(self):
        from .wheel_slip_render import WheelSlipRenderer

        return WheelSlipRenderer(render_fps=self.metadata["render_fps"])

    def _draw(self, renderer) -> np.ndarray:
        # Every wheel is drawn (half car: front and rear gauges side by side).
        return renderer.render_frame(
            t=self.time,
            speed=float(self._x[0]),
            wheel_speed_linear=[float(w * self._R_e) for w in self._wheel_speeds()],
            slip=[float(x) for x in self._lam],
            target_slip=float(self._active_scenario().target_slip),
            torque=[float(T) for T in self._torques()],
            torque_cmd=[float(c) for c in self._cmd],
            driver_torque=float(self._drv),
            torque_max=self.torque_max,
            v0=float(self._active_scenario().v0),
            distance=float(self._x[-1]),
            surfaces=self._active_scenario().surfaces,
            switch_distances=self._active_scenario().switch_distances,
            surface_index=self._seg,
            ideal_distance=self._ideal,
            locked_distance=self._locked,
            history=self._history,
        )

    def _record_history(self) -> None:
        """(t, λ_d, mean T_b / T_max, λ per wheel) for the render's history panel, every step."""
        if self.render_mode is None:
            return
        if self._k == 0:
            self._history.clear()
        Ts = self._torques()
        self._history.append(
            (
                self.time,
                float(self._active_scenario().target_slip),
                float(sum(Ts)) / (self.torque_max * len(Ts)),
                *(float(x) for x in self._lam),
            )
        )


_VALID_KWARGS = (
    "render_mode",
    "scenario",
    "surface",
    "v0",
    "target_slip",
    "model",
    "actuator",
    "params",
    "nominal_params",
    "nominal_surface",
    "dt",
    "n_substeps",
    "u_stop",
    "slip_weight",
    "slip_scale",
    "distance_weight",
    "accel_noise",
    "integrator",
)


def fuzz_kwargs(rng: np.random.Generator) -> dict[str, Any]:
    """Random ``gym.make`` kwargs inside the documented ranges (benchmarks/fuzz_envs.py and the
    Hypothesis tests): model, actuator, road, speeds, costs, integration settings, a random or
    fully random scenario and parameter overrides.  Draws that break a documented rule (e.g.
    ``n_substeps`` too coarse for the drawn wheel inertia, a half car whose wheel would lift)
    are refused with ``ValueError`` at construction."""
    from .wheel_slip_scenarios import SURFACE_NAMES

    half = bool(rng.uniform() < 0.4)
    u_stop = float(rng.uniform(0.5, 5.0))
    kw: dict[str, Any] = {
        "model": "half-car" if half else "quarter-car",
        "dt": float(rng.choice([0.002, 0.005, 0.01, 0.02])),
        "n_substeps": int(rng.choice([8, 10, 20, 40, 80])),
        "u_stop": u_stop,
        "slip_weight": float(rng.uniform(0.0, 1.0)),
        "distance_weight": float(rng.uniform(0.0, 1.0)),
        "slip_scale": float(rng.uniform(0.01, 1.0)),
        "nominal_surface": str(rng.choice(SURFACE_NAMES)),
    }
    r = rng.uniform()
    if r < 0.3:
        kw["actuator"] = "ideal"
    elif r < 0.6:
        kw["actuator"] = BrakeActuatorParams(
            tau=float(rng.uniform(0.0, 0.2)),
            rate_max=float(rng.choice([math.inf, rng.uniform(100.0, 1e5)])),
            torque_max=float(rng.uniform(100.0, 10000.0)),
        )
    r = rng.uniform()
    if r < 0.4:
        kw["scenario"] = "random"
    elif r < 0.6:
        kw["scenario"] = str(rng.choice(["emergency", "paper", "mu-jump"]))
    else:
        n = int(rng.integers(1, 4))
        d = np.sort(rng.uniform(0.5, 200.0, size=n - 1))
        kw["scenario"] = WheelSlipScenario(
            name="fuzz",
            v0=float(rng.uniform(max(u_stop, 2.0) + 0.1, 50.0)),
            surfaces=tuple(str(x) for x in rng.choice(SURFACE_NAMES, size=n)),
            switch_distances=tuple(float(x) for x in d),
            target_slip=float(rng.uniform(0.01, 0.99)),
            driver_torque=float(rng.choice([math.inf, rng.uniform(0.0, 1e4)])),
            driver_ramp_time=float(rng.uniform(0.0, 3.0)),
            driver_onset=float(rng.uniform(0.0, 2.0)),
            duration=float(rng.uniform(0.5, 60.0)),
        )
    if rng.uniform() < 0.3:
        kw["surface"] = str(rng.choice(SURFACE_NAMES))
    if rng.uniform() < 0.3:
        kw["v0"] = float(rng.uniform(max(u_stop, 2.0) + 0.1, 50.0))
    if rng.uniform() < 0.3:
        kw["target_slip"] = float(rng.uniform(0.01, 0.99))
    if rng.uniform() < 0.5:
        kw["integrator"] = "rk4"
    if rng.uniform() < 0.5:
        bounds = HALF_CAR_PARAM_BOUNDS if half else QUARTER_CAR_PARAM_BOUNDS
        names = list(bounds)
        picks = rng.choice(len(names), size=int(rng.integers(1, 3)), replace=False)
        params: dict[str, float] = {}
        for j in picks:
            lo, hi = bounds[names[j]].low, bounds[names[j]].high
            assert lo is not None and hi is not None  # every parameter range is closed
            params[names[j]] = float(rng.uniform(lo, hi))
        kw["params"] = params
    return kw


__doc__ = (
    (__doc__ or "")
    + "\n## Parameter ranges\n\nOverrides in ``params`` / ``nominal_params`` must lie in "
    + 'these ranges, and with ``integrator="rk4"`` the sub-step ``dt / n_substeps`` must resolve '
    + "the fastest slip pole (h |pole| <= 2.5; checked at construction).\n\nQuarter car:\n\n"
    + bounds_table(QUARTER_CAR_PARAM_BOUNDS)
    + "\n\nHalf car:\n\n"
    + bounds_table(HALF_CAR_PARAM_BOUNDS)
    + "\n\nActuator (``actuator=BrakeActuatorParams(...)`` or ``params['actuator']``):\n\n"
    + bounds_table(ACTUATOR_BOUNDS)
    + "\n"
)

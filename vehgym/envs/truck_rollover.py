"""TruckRollover-v0: a heavy truck's panic lane change under wind gust and driver steer.

## Description

A single-unit heavy truck at 15 m/s must move 10 m sideways (an obstacle ahead) while a side-wind
gust hits it and the driver jerks the front wheels 10° — the scenario of the explicit-MPC
rollover paper (specs/truck-rollover.md §6).  The agent commands **active rear steering** and
**rear differential braking**; it must track the lateral reference without lifting the wheels
of one side (load transfer ratio |LTR| < 1, the rollover threshold) and keep yaw stability.

The plant is the 12-state nonlinear yaw-roll double-track model of spec §2 (Magic-Formula tires
with friction ellipse, four wheel-spin states, lateral load transfer with wheel lift), integrated
by a compiled exponential Runge–Kutta method (ETDRK4-B: the stiff 1–2 ms wheel-spin modes
exactly, the body as RK4, 4 ms sub-steps shortened where a wheel locks or spins up; within 1e-3 of
Radau in the tests, ``integrator="rk4"`` selects classical RK4 at 1 ms).  The parameter set is
the spec's §5.3 **placeholder vehicle** (the paper's Table 1 is lost; see
:mod:`vehgym.models.truck_params`).

## Action space

``Box(-1, 1, (3,), float32)``, mapped to physical inputs held over the control period ``dt``:

| index | action | physical input | map |
|---|---|---|---|
| 0 | rear steer | δ_r, rad | a · δ_r,max (δ_r,max = 15°, spec §9: ≥ 10° is needed to hold the crab) |
| 1 | brake rear-left | T_b,rl, N m | max(a, 0) · T_b,max (T_b,max = 20 kN m ≈ μ F_z,static r_w) |
| 2 | brake rear-right | T_b,rr, N m | max(a, 0) · T_b,max |

Zero action is the uncontrolled truck.  Out-of-range actions are clipped and counted in
``info["action_clipped"]``; NaN/inf raise ``ValueError``.

## Observation space

``Box(float32)`` with finite bounds; values outside are clipped and counted
(``info["obs_clipped"]``).  Indices by name: ``OBS_INDEX[name]``.

| name | unit | bounds | meaning |
|---|---|---|---|
| v_x, v_y | m/s | [0, 40], [-20, 20] | body-frame velocity |
| yaw_rate | rad/s | [-3, 3] | ψ̇ |
| psi | rad | [-π, π] | heading (wrapped) |
| phi, roll_rate | rad, rad/s | [-0.5, 0.5], [-3, 3] | sprung-mass roll |
| a_y | m/s² | [-30, 30] | lateral acceleration |
| ltr | - | [-2, 2] | load transfer ratio, Eq. 14 (unclipped: > 1 means a side is lifted) |
| lateral_error | m | [-100, 100] | Y − Y_ref(t) |
| delta_f | rad | [-0.6, 0.6] | driver front steer (measured disturbance) |
| yaw_rate_limit | rad/s | [0, 10] | μ_nominal g / v_x (Eq. 8) |
| prev_delta_r, prev_brake_rl, prev_brake_rr | - | [-1, 1] | previously applied normalized inputs |
| y_ref_rel_i (i = 1..P) | m | [-100, 100] | Y_ref(t + i τ) − Y, the lane-change preview |
| delta_f_preview_i (i = 1..P) | rad | [-0.6, 0.6] | δ_f(t + i τ) |

τ = ``preview_horizon`` / P (defaults 1.5 s and P = 5).  The wind is unmeasured (spec §1, A9)
and not observed.

**Sensor noise** (``sensor_noise``, default 0: none).  Zero-mean white Gaussian noise, drawn from
``np_random`` at every observation, is added to the measured channels with the standard
deviations of :data:`SENSOR_NOISE_STD` times ``sensor_noise`` (``sensor_noise=1`` is the
documented level: an automotive-grade IMU and RTK-GNSS/INS, the paper's sensing remark of spec
§2.7), then the observation is clipped to its bounds again:

| channel | σ at ``sensor_noise=1`` | sensor |
|---|---|---|
| v_x, v_y | 0.05 m/s | wheel speeds / GNSS-INS velocity |
| yaw_rate, roll_rate | 0.005 rad/s (0.3 °/s) | MEMS gyro |
| psi, phi | 0.005 rad (0.3°) | GNSS-INS attitude |
| a_y | 0.05 m/s² | MEMS accelerometer |
| ltr | 0.01 | load estimate |
| lateral_error | 0.02 m | RTK-GNSS position (one draw also enters every ``y_ref_rel_i`` with the opposite sign, since they are Y_ref − Y) |
| delta_f | 0.001 rad | steering-angle sensor |

The previously applied inputs, the yaw-rate limit and the δ_f preview are known, not measured
(no noise).  A dict ``{channel: σ}`` sets absolute standard deviations of the listed channels
instead.  ``info`` always reports the true values.

## Reward

``reward = -min(ℓ / cost_scale, cost_cap) - lift_penalty · [a side lifted]`` with the stage cost
ℓ of :class:`~vehgym.envs.truck_cost.TruckCostWeights` (spec §3.4 Eq. 23: lateral error, LTR,
input moves, plus the braking level and the soft LTR band, as the reference MPC): a 10 m
lateral error costs −1 per step.  On termination
the remaining steps of the episode are charged at the maximum per-step penalty, so failing is
never cheaper than continuing.  Safety and performance numbers are reported separately in
``info`` (plain floats).

## Episode end

* ``terminated``: **rollover** — one side's wheels lifted (|LTR| >= 1) continuously for
  ``rollover_lift_time`` (0.5 s): the model's roll stops being valid once a side lifts, and at
  these lateral accelerations (above the static rollover threshold t_w / 2h_cg ≈ 0.47 g) a
  sustained lift is a rollover; **road departure** — |Y − Y_ref| > ``max_lateral_error``
  (30 m; the paper's "collision"); **stall** — v_x < 2 m/s (the truck spun out or was braked
  to a stop).  ``info["rollover"]`` etc. tell which.
* ``truncated``: the 15 s horizon (``max_episode_steps`` = 750 at dt = 0.02 s); pass
  ``max_episode_steps`` to ``gym.make`` when changing ``dt``.

## Arguments

``gym.make("TruckRollover-v0", scenario="paper", dt=0.02, params=None, nominal_params=None,
param_randomization=0.0, sensor_noise=0.0, cost=None, preview_horizon=1.5, preview_points=5,
delta_r_max_deg=15.0, brake_torque_max=20000.0, rollover_lift_time=0.5,
max_lateral_error=30.0, max_substep=None, integrator="etdrk4", render_mode=None)``

* ``scenario``: ``"paper"``, ``"benign"``, ``"dbc"`` (paper manoeuvre at μ = 0.35; pass
  ``nominal_params={"mu": 0.35}`` so controllers know the road), ``"random"`` (redrawn at every
  reset from ``np_random``) or a :class:`~vehgym.envs.truck_scenarios.TruckScenario`.
* ``params`` / ``nominal_params``: :class:`~vehgym.models.truck_params.TruckParams` or a dict of
  overrides for the true plant / what controllers see (default: equal).
* ``param_randomization``: ε ≥ 0; at each reset m_s, h, I_xx, k_φ, C_f, C_r of the true plant are
  scaled by U(1 − ε, 1 + ε) (nominal unchanged).
* ``sensor_noise``: a scale in [0, 10] of :data:`SENSOR_NOISE_STD` or a dict of per-channel σ
  (see "Sensor noise" above).
* ``cost``: :class:`~vehgym.envs.truck_cost.TruckCostWeights` or a dict of overrides.
* ``integrator``: the plant's integrator (:data:`vehgym.models.truck.INTEGRATORS`).
  ``"etdrk4"`` (default): Krogstad's exponential RK4 (ETDRK4-B) with the wheel-spin Jacobian
  diagonal as its linear part, 4 ms base sub-step, a sub-step shortened (down to 0.25 ms) where a
  wheel's Jacobian moves by more than 0.15 / h across it; max relative state error vs Radau
  9e-6 on the paper case and 3.7e-4 on the worst of 20 random-action episodes (bound 1e-3).
  ``"rk4"``: classical RK4 at 1 ms (2.3e-7 on the paper case; the cross-check), about 2x slower.
* ``max_substep``: the largest integration sub-step in s; ``None`` (default): the integrator's
  proved one (4 ms ``etdrk4``, 1 ms ``rk4``); allowed [1e-4, 4e-3] (``etdrk4``) or [1e-4, 1e-3]
  (``rk4``: unstable on the wheel modes above ~1 ms).

## Version history

* v0: first release.  Integration default changed from RK4 at 1 ms to ``integrator="etdrk4"``
  (issue 11): trajectories differ from the RK4 ones by at most ~4e-4 of a state's range (the
  integration error of either); ``integrator="rk4"`` reproduces the earlier plant bit for bit.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..models import truck as tm
from ..models.truck_params import TruckParams
from ._batch import step_buffers
from ._rendering import RenderMixin
from ._validation import (
    Bound,
    bounds_table,
    check_action,
    check_choice,
    check_int,
    check_number,
    coerce_dataclass,
    episode_steps,
    reject_unknown_kwargs,
    require,
)
from .truck_cost import TruckCostWeights
from .truck_scenarios import SCENARIOS, TruckScenario, make_scenario
from .truck_step import INFO_KEYS, TruckRows, TruckStepConfig, observe_rows, step_rows

__all__ = ["TruckRolloverEnv", "OBS_NAMES", "OBS_INDEX", "SENSOR_NOISE_STD"]

ENV_ID = "TruckRollover-v0"
_BASE_OBS = (
    ("v_x", 0.0, 40.0),
    ("v_y", -20.0, 20.0),
    ("yaw_rate", -3.0, 3.0),
    ("psi", -math.pi, math.pi),
    ("phi", -0.5, 0.5),
    ("roll_rate", -3.0, 3.0),
    ("a_y", -30.0, 30.0),
    ("ltr", -2.0, 2.0),
    ("lateral_error", -100.0, 100.0),
    ("delta_f", -0.6, 0.6),
    ("yaw_rate_limit", 0.0, 10.0),
    ("prev_delta_r", -1.0, 1.0),
    ("prev_brake_rl", -1.0, 1.0),
    ("prev_brake_rr", -1.0, 1.0),
)
_RANDOMIZED = ("m_s", "h", "I_xx", "k_phi", "C_f", "C_r")
#: Standard deviation of the observation noise per channel at ``sensor_noise=1`` (module doc).
SENSOR_NOISE_STD: dict[str, float] = {
    "v_x": 0.05,
    "v_y": 0.05,
    "yaw_rate": 0.005,
    "psi": 0.005,
    "phi": 0.005,
    "roll_rate": 0.005,
    "a_y": 0.05,
    "ltr": 0.01,
    "lateral_error": 0.02,
    "delta_f": 0.001,
}

#: Documented physical range of each truck parameter an override may set (``params`` /
#: ``nominal_params``), checked at construction together with TruckParams' own consistency
#: checks (mass sum, static roll stability).  The ranges span light to heavy single-unit trucks
#: and keep the 1 ms RK4 sub-step stable (benchmarks/fuzz_envs.py draws inside them).
PARAM_BOUNDS: dict[str, Bound] = {
    "m": Bound(3000.0, 40000.0, "kg", "light truck to a 40 t gross vehicle"),
    "m_s": Bound(2000.0, 38000.0, "kg", "sprung mass, below m"),
    "m_uf": Bound(200.0, 3000.0, "kg", "front axle unsprung mass"),
    "m_ur": Bound(200.0, 4000.0, "kg", "rear axle unsprung mass"),
    "h": Bound(0.3, 2.5, "m", "sprung CG above the roll axis"),
    "h_u": Bound(0.2, 1.2, "m", "unsprung CG / roll centre height"),
    "I_xx": Bound(2e3, 2e5, "kg m^2", "sprung roll inertia"),
    "I_xz": Bound(-2e4, 2e4, "kg m^2", "roll-yaw product of inertia"),
    "I_zz": Bound(5e3, 5e5, "kg m^2", "yaw inertia"),
    "l_f": Bound(0.8, 6.0, "m", "CG to front axle"),
    "l_r": Bound(0.8, 6.0, "m", "CG to rear axle"),
    "t_w": Bound(1.5, 2.55, "m", "track width (2.55 m is the legal vehicle width in the EU)"),
    "k_phi": Bound(1e5, 1e7, "N m/rad", "total roll stiffness (must also exceed m_s g h)"),
    "b_phi": Bound(1e4, 2e6, "N m s/rad", "total roll damping"),
    "C_f": Bound(1e5, 3e6, "N/rad", "front axle cornering stiffness"),
    "C_r": Bound(1e5, 3e6, "N/rad", "rear axle cornering stiffness"),
    "E_y": Bound(-2.0, 0.5, "-", "Magic Formula curvature (E < 1; spec §2.5 uses 0)"),
    "E_x": Bound(-2.0, 0.5, "-", "Magic Formula curvature (E < 1)"),
    "kx_per_load": Bound(5.0, 20.0, "-", "slip stiffness per load (PAC2002 truck tire: 14.8)"),
    "mu": Bound(0.1, 1.2, "-", "road adhesion the model assumes (the plant's is the scenario's)"),
    "r_w": Bound(0.35, 0.6, "m", "truck wheel rolling radius (22.5 in rims: ~0.5 m)"),
    "J_w": Bound(
        5.0, 40.0, "kg m^2", "wheel + brake spin inertia; below 5 the 1 ms RK4 is unstable"
    ),
    "b_w": Bound(0.0, 50.0, "N m s", "wheel viscous friction"),
    "brake_omega_eps": Bound(1.0, 10.0, "rad/s", "brake fade speed (numerical)"),
    "speed_hold_gain": Bound(0.0, 5.0, "1/s", "driver speed holding"),
    "rho_air": Bound(0.0, 1.5, "kg/m^3", "air density (sea level 1.225)"),
    "C_side": Bound(0.0, 2.0, "-", "side-force coefficient"),
    "A_side": Bound(0.0, 40.0, "m^2", "lateral projected area"),
    "e_w": Bound(-3.0, 3.0, "m", "aerodynamic centre ahead of the CG"),
    "g": Bound(9.7, 9.9, "m/s^2", "gravity on the Earth's surface"),
    "v_min": Bound(0.5, 2.0, "m/s", "speed floor of the slip denominators"),
}
_AUX = {name: i for i, name in enumerate(tm.AUX_NAMES)}
_ROW0 = np.zeros(1, dtype=np.int64)  # the single env is row 0 of its step arrays


def _obs_layout(points: int) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    rows = list(_BASE_OBS)
    rows += [(f"y_ref_rel_{i}", -100.0, 100.0) for i in range(1, points + 1)]
    rows += [(f"delta_f_preview_{i}", -0.6, 0.6) for i in range(1, points + 1)]
    names = tuple(r[0] for r in rows)
    return (
        names,
        np.array([r[1] for r in rows], np.float32),
        np.array([r[2] for r in rows], np.float32),
    )


OBS_NAMES, _, _ = _obs_layout(5)
OBS_INDEX = {name: i for i, name in enumerate(OBS_NAMES)}


class TruckRolloverEnv(RenderMixin, gym.Env):
    """Heavy-truck rollover avoidance with rear steer and rear differential braking (see module doc)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}
    ENV_ID = ENV_ID

    def __init__(
        self,
        render_mode: str | None = None,
        scenario: str | TruckScenario = "paper",
        dt: float = 0.02,
        params: TruckParams | dict | None = None,
        nominal_params: TruckParams | dict | None = None,
        param_randomization: float = 0.0,
        sensor_noise: float | dict[str, float] = 0.0,
        cost: TruckCostWeights | dict | None = None,
        preview_horizon: float = 1.5,
        preview_points: int = 5,
        delta_r_max_deg: float = 15.0,
        brake_torque_max: float = 20000.0,
        rollover_lift_time: float = 0.5,
        max_lateral_error: float = 30.0,
        max_substep: float | None = None,
        integrator: str = "etdrk4",
        **unknown: Any,
    ) -> None:
        reject_unknown_kwargs(ENV_ID, unknown, _VALID_KWARGS)
        require(
            ENV_ID,
            render_mode is None or render_mode in self.metadata["render_modes"],
            f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}",
        )
        # Numbers: type, then finiteness, then range, each named (docs/bad-input.md).
        dt = check_number(ENV_ID, "dt", dt, 0.001, 0.2, unit="s")
        preview_points = check_int(ENV_ID, "preview_points", preview_points, 1, 50)
        preview_horizon = check_number(
            ENV_ID, "preview_horizon", preview_horizon, 0.0, 5.0, unit="s", low_open=True
        )
        delta_r_max_deg = check_number(
            ENV_ID, "delta_r_max_deg", delta_r_max_deg, 0.0, 30.0, unit="deg", low_open=True
        )
        brake_torque_max = check_number(
            ENV_ID, "brake_torque_max", brake_torque_max, 0.0, 1e5, unit="N m"
        )
        param_randomization = check_number(
            ENV_ID, "param_randomization", param_randomization, 0.0, 0.5, high_open=True
        )
        rollover_lift_time = check_number(
            ENV_ID, "rollover_lift_time", rollover_lift_time, 0.0, 15.0, unit="s"
        )
        max_lateral_error = check_number(
            ENV_ID, "max_lateral_error", max_lateral_error, 0.0, 100.0, unit="m", low_open=True
        )
        # The integrator's default sub-step is the one proved against Radau
        # (tests/test_truck_integration.py): 2 ms for ETDRK4-B, 1 ms for RK4, whose wheel-spin
        # modes need <= 1 ms; below 0.1 ms a step only costs time (10x at 0.1 ms).
        check_choice(ENV_ID, "integrator", integrator, sorted(tm.INTEGRATORS))
        method, default_substep, largest_substep = tm.INTEGRATORS[integrator]
        if max_substep is None:
            max_substep = default_substep
        max_substep = check_number(
            ENV_ID, "max_substep", max_substep, 1e-4, largest_substep, unit="s"
        )
        noise_std = _sensor_noise_std(sensor_noise)
        if isinstance(scenario, str):
            check_choice(ENV_ID, "scenario", scenario, sorted(SCENARIOS))
        elif not isinstance(scenario, TruckScenario):
            raise ValueError(
                f"{ENV_ID}: scenario must be one of {sorted(SCENARIOS)} or a TruckScenario, "
                f"got {type(scenario).__name__}"
            )
        # The true road adhesion is a property of the scenario (TruckScenario.mu; "random" draws
        # it), so a params override of mu would never reach the plant: refuse it (issue 8 item 1).
        if (isinstance(params, dict) and "mu" in params) or (
            isinstance(params, TruckParams) and params.mu != TruckParams().mu
        ):
            raise ValueError(
                f"{ENV_ID}: params.mu is not used: the plant's road adhesion comes from the "
                "scenario (TruckScenario.mu, e.g. scenario=TruckScenario(mu=0.3)); to make the "
                "controllers assume another mu, pass nominal_params={'mu': ...}"
            )
        base_true = coerce_dataclass(
            ENV_ID, params, TruckParams, TruckParams(), "params", PARAM_BOUNDS
        )
        base_nominal = coerce_dataclass(
            ENV_ID, nominal_params, TruckParams, base_true, "nominal_params", PARAM_BOUNDS
        )
        self.cost = coerce_dataclass(ENV_ID, cost, TruckCostWeights, TruckCostWeights(), "cost")

        self.render_mode = render_mode
        self.scenario_spec = scenario
        self.dt = float(dt)
        self.base_params = base_true
        self.param_randomization = float(param_randomization)
        self.delta_r_max = math.radians(delta_r_max_deg)
        self.brake_torque_max = float(brake_torque_max)
        self.rollover_lift_time = float(rollover_lift_time)
        self.max_lateral_error = float(max_lateral_error)
        self.preview_points = preview_points
        self.preview_stride = max(1, int(round(preview_horizon / preview_points / self.dt)))
        self.integrator = integrator
        self.model = tm.TruckModel(
            nominal=base_nominal, true=base_true, max_substep=max_substep, integrator=integrator
        )
        self._nsub = max(1, int(math.ceil(self.dt / max_substep - 1e-9)))
        self._h = self.dt / self._nsub

        names, low, high = _obs_layout(preview_points)
        self.obs_names = names
        self.obs_index = {n: i for i, n in enumerate(names)}
        self.sensor_noise_std = noise_std  # per channel name, absolute
        self._noise = np.zeros(len(names))
        for n, sd in noise_std.items():
            self._noise[self.obs_index[n]] = sd
        self._noisy = bool(np.any(self._noise > 0))
        self._obs_low, self._obs_high = low, high
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)

        self.scenario: TruckScenario | None = None
        self._renderer = None
        self._history: deque = deque(maxlen=2000)  # (t, LTR, r / r_lim) for the render strip
        self._done = False
        # The step's arrays (one row: this env) and configuration, shared with the native
        # vector env through the compiled step kernel (truck_step.py).
        self._rows = TruckRows.zeros(1)
        nom = self.model.nominal
        self._step_cfg = TruckStepConfig(
            dt=self.dt,
            h=self._h,
            n_sub=self._nsub,
            delta_r_max=self.delta_r_max,
            brake_torque_max=self.brake_torque_max,
            rollover_lift_time=self.rollover_lift_time,
            max_lateral_error=self.max_lateral_error,
            preview_stride=self.preview_stride,
            preview_points=self.preview_points,
            obs_low=low,
            obs_high=high,
            nominal=np.array([nom.mu, nom.g, nom.v_min]),
            weights=self.cost.as_vector(),
            method=method,
        )
        # the step kernel's info / reward / flag outputs, reused: step() returns only copies of
        # them (the info dict, float, bool), so fresh arrays per step would be pure cost
        _, info, rew, term, trunc = step_buffers(1, len(low), len(INFO_KEYS))
        self._out = (info, rew, term, trunc)

    # ------------------------------------------------------------------ helpers
    @property
    def max_steps(self) -> int:
        """Steps in the scenario's horizon (15 s / dt for the paper); the env truncates there."""
        return self._max_steps if self.scenario else 0

    # views of the step's row arrays (renderer, controllers' helpers, tests)
    @property
    def _x(self) -> np.ndarray:
        return self._rows.X

    @property
    def _u(self) -> np.ndarray:
        return self._rows.U

    @property
    def _aux(self) -> np.ndarray:
        return self._rows.AUX

    @property
    def _P(self) -> np.ndarray:
        return self._rows.P

    @property
    def _k(self) -> int:
        return int(self._rows.K[0])

    @property
    def state(self) -> np.ndarray:
        """Copy of the true 12-state vector (see :data:`vehgym.models.truck.STATE_NAMES`)."""
        return self._x[0].copy()

    @property
    def time(self) -> float:
        return self._k * self.dt

    def preview(self, steps: int) -> dict[str, np.ndarray]:
        """Scenario signals at t_k, t_{k+1}, ..., t_{k+steps} (the same grid the plant uses).

        Keys: ``t`` (s), ``y_ref`` (m), ``delta_f`` (rad), ``disturbance`` ((steps+1, 4)).
        """
        sc = self._active_scenario()
        t = (self._k + np.arange(steps + 1)) * self.dt
        return {
            "t": t,
            "y_ref": sc.y_ref(t),
            "delta_f": sc.delta_f(t),
            "disturbance": sc.disturbance(t, self._true_params),
        }

    def _active_scenario(self) -> TruckScenario:
        if self.scenario is None:
            raise RuntimeError("TruckRollover-v0: call reset() first")
        return self.scenario

    def _sample_params(self) -> TruckParams:
        p = self.base_params.replace(mu=self._active_scenario().mu)
        eps = self.param_randomization
        if eps > 0:
            scale = self.np_random.uniform(1 - eps, 1 + eps, size=len(_RANDOMIZED))
            changes = {n: getattr(p, n) * s for n, s in zip(_RANDOMIZED, scale, strict=True)}
            changes["m"] = changes["m_s"] + p.m_uf + p.m_ur
            p = p.replace(**changes)
        return p

    def _precompute_signals(self) -> None:
        n = self.max_steps + self.preview_stride * self.preview_points + 2
        t = np.arange(n) * self.dt
        sc = self._active_scenario()
        self._t_grid = t
        self._yref_grid = sc.y_ref(t)
        self._df_grid = sc.delta_f(t)
        self._d_grid = np.ascontiguousarray(sc.disturbance(t, self._true_params))

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            reject_unknown_kwargs(
                f"{ENV_ID} reset options",
                {k: v for k, v in options.items() if k != "scenario"},
                ["scenario"],
            )
        spec = options.get("scenario", self.scenario_spec) if options else self.scenario_spec
        self.scenario = make_scenario(spec, self.np_random)
        self._max_steps = episode_steps(f"{ENV_ID} scenario", self.scenario.duration, self.dt)
        self._true_params = self._sample_params()
        self.model.set_true(self._true_params)
        self._precompute_signals()
        self._rows.start(
            0,
            tm.initial_state(self.scenario.v0, self._true_params),
            self._true_params.to_array(),
            self._d_grid,
            self._yref_grid,
            self._df_grid,
            self._max_steps,
            self._max_steps,
        )
        obs, info = observe_rows(self._rows, _ROW0, self._step_cfg)
        self._reset_cols = info[0]  # the vector env reads the reset info as this array
        self._done = False
        self._record_history()
        if self.render_mode == "human":
            self.render()
        return self.add_sensor_noise(obs[0]), dict(zip(INFO_KEYS, info[0].tolist(), strict=True))

    def step(self, action):
        if self.scenario is None:
            raise RuntimeError(f"{ENV_ID}: call reset() before step()")
        if self._done:
            raise RuntimeError(
                f"{ENV_ID}: the episode has ended (terminated or truncated at the scenario's end, "
                f"t = {self.time:.2f} s); call reset()"
            )
        # Shape here; finiteness, clipping and counting in the kernel (check_action's messages).
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != (3,):
            check_action(ENV_ID, action, (3,))  # raises, naming the problem
            raise AssertionError("unreachable")  # pragma: no cover
        obs, info, reward, term, trunc = step_rows(
            self._rows, a[None, :], _ROW0, self._step_cfg, ENV_ID, self._out
        )
        terminated, truncated = bool(term[0]), bool(trunc[0])
        # The env ends the episode at the scenario's end itself (it has precomputed the signals
        # up to there), with or without a TimeLimit wrapper: TRUNC_STEPS = the scenario's steps.
        self._done = terminated or truncated
        self._record_history()
        if self.render_mode == "human":
            self.render()
        return (
            self.add_sensor_noise(obs[0]),
            float(reward[0]),
            terminated,
            truncated,
            dict(zip(INFO_KEYS, info[0].tolist(), strict=True)),
        )

    def add_sensor_noise(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` plus this step's sensor noise (module doc), clipped to the bounds; unchanged
        (no draw, so the noise-free RNG stream stays as it was) when ``sensor_noise`` is 0."""
        if not self._noisy:
            return obs
        n = self.np_random.normal(size=obs.size) * self._noise
        p0 = len(_BASE_OBS)
        n[p0 : p0 + self.preview_points] = -n[self.obs_index["lateral_error"]]
        out = np.clip(obs + n, self._obs_low, self._obs_high)
        return out.astype(np.float32)

    def _record_history(self) -> None:
        """Append (t, LTR, ψ̇ / ψ̇_lim) to the history strip the renderer draws (every step, so
        the strip is complete however often ``render()`` is called)."""
        if self.render_mode is None:
            return
        if self._k == 0:
            self._history.clear()
        r_lim = self._true_params.yaw_rate_limit(self._x[0, 0])
        self._history.append(
            (
                self.time,
                float(np.clip(self._aux[0, _AUX["ltr_force"]], -1.0, 1.0)),
                float(self._x[0, 5] / r_lim) if r_lim > 0 else 0.0,
            )
        )

    def _make_renderer(self):
        from .truck_render import TruckRenderer

        return TruckRenderer(self.model.true, render_fps=self.metadata["render_fps"])

    def _draw(self, renderer) -> np.ndarray:
        x = self._x[0]
        aux = dict(zip(tm.AUX_NAMES, self._aux[0].tolist(), strict=True))
        aux["delta_f"] = float(self._df_grid[self._k])
        aux["yaw_rate_limit"] = self._true_params.yaw_rate_limit(x[0])
        lo = max(self._k - 150, 0)
        hi = min(self._k + 150, len(self._t_grid))
        # Reference drawn at the positions the truck would have at constant speed.
        X_path = x[2] + (self._t_grid[lo:hi] - self.time) * max(x[0], 1.0)
        path = np.stack([X_path, self._yref_grid[lo:hi]], axis=1)
        return renderer.render_frame(
            x, aux, path, self.time, self._u[0].copy(), history=self._history
        )


def _sensor_noise_std(spec: Any) -> dict[str, float]:
    """Validated ``sensor_noise`` (scale of :data:`SENSOR_NOISE_STD`, or {channel: σ}) as σ per channel."""
    if isinstance(spec, dict):
        reject_unknown_kwargs(
            f"{ENV_ID} sensor_noise",
            {k: v for k, v in spec.items() if k not in SENSOR_NOISE_STD},
            SENSOR_NOISE_STD,
        )
        return {
            k: check_number(ENV_ID, f"sensor_noise[{k!r}]", v, 0.0, 10.0) for k, v in spec.items()
        }
    scale = check_number(ENV_ID, "sensor_noise", spec, 0.0, 10.0)
    return {k: scale * v for k, v in SENSOR_NOISE_STD.items()}


_VALID_KWARGS = (
    "render_mode",
    "scenario",
    "dt",
    "params",
    "nominal_params",
    "param_randomization",
    "sensor_noise",
    "cost",
    "preview_horizon",
    "preview_points",
    "delta_r_max_deg",
    "brake_torque_max",
    "rollover_lift_time",
    "max_lateral_error",
    "max_substep",
    "integrator",
)


def _uniform_in(rng: np.random.Generator, b: Bound, default: float) -> float:
    lo = b.low if b.low is not None else default
    hi = b.high if b.high is not None else default * 2 + 1
    return float(rng.uniform(lo, hi))


def fuzz_kwargs(rng: np.random.Generator) -> dict[str, Any]:
    """Random ``gym.make`` kwargs inside the documented ranges (benchmarks/fuzz_envs.py and the
    Hypothesis tests): arguments, a random or fully random scenario, up to 3 parameter
    overrides.  Some draws break a consistency rule (e.g. sprung mass above total mass) and are
    refused with ``ValueError`` at construction, as documented."""
    from .truck_scenarios import SCENARIO_BOUNDS

    kw: dict[str, Any] = {
        "dt": float(rng.choice([0.005, 0.01, 0.02, 0.04, 0.1, 0.2])),
        "preview_points": int(rng.integers(1, 51)),
        "preview_horizon": float(rng.uniform(0.05, 5.0)),
        "delta_r_max_deg": float(rng.uniform(0.5, 30.0)),
        "brake_torque_max": float(rng.uniform(0.0, 1e5)),
        "param_randomization": float(rng.uniform(0.0, 0.49)),
        "rollover_lift_time": float(rng.uniform(0.0, 15.0)),
        "max_lateral_error": float(rng.uniform(1.0, 100.0)),
        "max_substep": float(10 ** rng.uniform(-4, -3)),
        "integrator": str(rng.choice(["rk4", "etdrk4"])),
    }
    if rng.uniform() < 0.5:
        kw["scenario"] = "random"
    else:
        duration = float(rng.uniform(0.5, 30.0))
        fields: dict[str, Any] = {"duration": duration}
        for name, b in SCENARIO_BOUNDS.items():
            if name == "duration":
                continue
            if name.endswith(("_time", "_onset")):
                fields[name] = float(rng.uniform(0.0, duration))
            else:
                fields[name] = _uniform_in(rng, b, 1.0)
        kw["scenario"] = TruckScenario(name="fuzz", **fields)
    if rng.uniform() < 0.5:
        names = list(PARAM_BOUNDS)
        picks = rng.choice(len(names), size=int(rng.integers(1, 4)), replace=False)
        over = {names[j]: _uniform_in(rng, PARAM_BOUNDS[names[j]], 1.0) for j in picks}
        mu = over.pop("mu", None)
        kw["params"] = over
        if mu is not None:
            kw["nominal_params"] = {"mu": mu}
    return kw


__doc__ = (
    (__doc__ or "")
    + "\n## Parameter ranges\n\nOverrides in ``params`` / ``nominal_params`` must lie in "
    + "(:data:`PARAM_BOUNDS`; ``params`` cannot set ``mu``: the plant's road comes from the "
    + "scenario):\n\n"
    + bounds_table(PARAM_BOUNDS)
    + "\n"
)

"""Platoon-v0: centralized control of a vehicle platoon — string stability and formation.

## Description

N vehicles on a straight multi-lane road.  Two scenario families share this env id:

* **string** scenarios (textbook Example 19.2 and §19.3, specs/platoon-string.md): vehicle 0
  is the platoon **leader**, its motion prescribed by the scenario (the textbook's virtual
  leader made a physical vehicle); followers 1..N−1 drive in one lane and the agent commands
  each follower's acceleration.  The task: hold the spacing policy (constant gap L, or time
  gap L + h v) with small spacing errors that do not grow along the string, and never collide,
  including when the leader brakes hard to a stop.
* **formation** scenarios (the flocking formation paper's §6, specs/platoon-formation.md):
  vehicles A–E start in different lanes at 18/25/24/22/27 m/s and must form a single-lane
  platoon in the middle lane at 23 m/s with 10 m centre-to-centre spacing; the agent commands
  acceleration and front steer of every vehicle, and should keep each yaw rate inside the
  stability boundary |γ| <= 0.34 g/v_x (paper Eq. 21).

The plant (:mod:`vehgym.models.platoon`) is nonlinear: planar single-track bodies with
saturating Dugoff tires and friction-limited axle forces (Table 1 parameters, rear-tire sign
fix), aerodynamic drag and rolling resistance, a first-order powertrain lag τ between commanded
and actual acceleration with actuator limits, integrated by compiled RK4 (10 ms sub-steps, proved
against Radau).  On a straight run the low-level drag compensation makes it *exactly* the
textbook's linear lag model τ ȧ + a = u (tests/test_platoon_model.py), so the textbook's
string-stability results apply to it.

## Scenarios

``scenario=`` one of :data:`~vehgym.envs.platoon_scenarios.SCENARIO_NAMES` or a
:class:`~vehgym.envs.platoon_scenarios.PlatoonScenario` (documented in
:mod:`vehgym.envs.platoon_scenarios`): ``"string"`` (default; N = 6: leader + the textbook's 5
followers, 1 m/s² leader pulse for 2 s, constant 1 m gaps, 10 s, τ = 0.1 s, dt = 10 ms),
``"string-timegap"`` (h = 1 s), ``"brake"`` / ``"brake-timegap"`` (N = 10, the leader brakes at
−6 m/s² from 25 m/s to a stop), ``"formation"`` (N = 5, 30 s, dt = 50 ms, the initial layout
documented in the scenarios module), ``"formation-random"`` (its randomized family) and
``"random"`` (the string training family: τ, μ, spacing policy, gaps, leader profiles with
hard braking; N is the env's).  The scenario kind (string or formation) is fixed at
construction: ``reset(options={"scenario": ...})`` accepts another scenario of the same kind
and N.

## Action space

``Box(-1, 1, (n_act,), float32)``.  String kind: one entry per follower (n_act = N − 1), the
commanded acceleration.  Formation kind: two entries per vehicle (n_act = 2N),
``[accel_0, steer_0, accel_1, steer_1, ...]``.  Map (physical limits from
:class:`~vehgym.models.platoon_params.PlatoonVehicleParams`, documented there):

| entry | physical input | map |
|---|---|---|
| accel | commanded acceleration u, m/s² | a · u_max for a >= 0 (u_max = 4), a · |u_min| for a < 0 (u_min = −8) |
| steer | front steer δ, rad | a · δ_max (δ_max = 0.35 rad) |

Zero action is zero commanded acceleration (the resistance is compensated: the vehicle
coasts at constant speed) and straight wheels.  The tires limit what the commands achieve
(μ g at most).  Out-of-range actions are clipped and counted in ``info["action_clipped"]``;
NaN/inf raise ``ValueError``; use :meth:`PlatoonEnv.action_from_physical` for the inverse map.

## Observation space

Flat ``Box(float32)``; names in ``env.unwrapped.obs_names`` / ``obs_index`` (module-level
:data:`OBS_NAMES` / :data:`OBS_INDEX` are those of the default ``"string"`` env, N = 6).
Values outside the finite bounds are clipped and counted (``info["obs_clipped"]``).
A 4-entry global block, then one 16-entry block per controlled vehicle ``i`` (string: the
followers 1..N−1, formation: every vehicle 0..N−1), named ``<field>_<i>``:

| name | unit | bounds | meaning |
|---|---|---|---|
| tau | s | [0, 1] | powertrain lag of the vehicles (nominal) |
| time_gap | s | [0, 3] | h of the spacing policy (0: constant spacing) |
| standstill_gap | m | [0, 100] | L of the spacing policy (formation: centre spacing − length) |
| time_fraction | - | [0, 1] | t / scenario duration |
| gap_error_i | m | [-500, 500] | (X_pred − X_i) − desired centre distance (> 0: too far back) |
| pred_dx_i | m | [-1000, 1000] | X_pred − X_i, centre to centre |
| pred_dv_i | m/s | [-60, 60] | v_pred − v_i |
| pred_a_i | m/s² | [-20, 20] | predecessor's longitudinal acceleration |
| lead_dx_i | m | [-3000, 3000] | X_leader − X_i |
| lead_dv_i | m/s | [-60, 60] | v_leader − v_i |
| lead_a_i | m/s² | [-20, 20] | leader's acceleration |
| v_i | m/s | [0, 60] | own longitudinal speed v_x |
| a_i | m/s² | [-20, 20] | own longitudinal acceleration v̇_x |
| u_prev_i | m/s² | [-10, 10] | own previous acceleration command |
| y_i | m | [-20, 20] | Y_i − Y of the target lane centre |
| psi_i | rad | [-π, π] | heading (wrapped) |
| v_y_i | m/s | [-30, 30] | lateral body velocity |
| yaw_rate_i | rad/s | [-5, 5] | γ |
| pred_dy_i | m | [-40, 40] | Y_pred − Y_i |
| delta_prev_i | rad | [-0.5, 0.5] | own previous steer command |

The **communication topology** (textbook §19.2, Fig. 19.8a): each follower gets its
predecessor's and the leader's position, speed and acceleration, plus its own motion.  The
predecessor is the vehicle directly ahead in X (string: vehicle i − 1; formation: it emerges,
and the front vehicle's predecessor is the virtual leader).  The leader is vehicle 0 (string) or
the virtual navigational target moving at 23 m/s along the target lane, 10 m ahead of A at
t = 0 (formation).  In formation every vehicle's block holds its own pose relative to the
virtual leader, so the centralized controller has every neighbour's relative position
(X_j − X_i = lead_dx_i − lead_dx_j) as the distance-based flocking topology needs.  In string
scenarios the lateral entries are exactly 0 (no steering, no lateral disturbance).

## Reward

``reward = −dt · mean_i min(ℓ_i, cost_cap)`` over the controlled vehicles, with the stage cost
(physical units, :class:`PlatoonCost`; the ``mpc`` reference controller minimizes its
longitudinal part):

ℓ_i = q_gap e_i² + q_speed (v_i − v_L)² + q_lat y_i² + q_heading ψ_i² + r_u u_i² + r_jerk j_i²
+ r_steer_rate δ̇_i²

e_i the spacing error (not for the front vehicle of a formation, which has no real
predecessor), v_L the leader's speed (formation: 23 m/s), j_i = Δa_p/dt the powertrain jerk,
δ̇_i = Δδ/dt.  Scales: 0.5 m of spacing error, 1 m/s of speed error, 0.5 m of lane offset, 0.1
rad of heading, 4 m/s² of command, 10 m/s³ of jerk and 0.2 rad/s of steer rate each cost 1 per
second.  On **collision** or **road departure** the episode terminates with
``−collision_penalty`` (100) minus the cost cap for every remaining step, so failing is never
cheaper than continuing.

## Episode end

* ``terminated``: **collision** — two footprints (4.6 m × 1.8 m oriented rectangles, any pair)
  overlap; **road departure** — a footprint corner beyond a road edge (3 lanes of 3.75 m:
  |Y| > 5.625 m).  ``info["collision"]`` / ``info["road_departure"]`` tell which.
* ``truncated``: the scenario's end (t = duration), by the env itself (no TimeLimit needed).
* After either, ``step`` raises ``RuntimeError`` until ``reset``.

## Info (plain floats)

``t``; per rank k = 1..N−1 in the current X order (string: vehicle k) ``spacing_error_k``
(m, as gap_error), ``gap_k`` (bumper-to-bumper gap, m), ``spacing_k`` (centre to centre, m);
per vehicle i = 0..N−1: ``speed_i``, ``accel_i`` (v̇_x), ``u_i`` (applied command),
``delta_i``, ``lateral_error_i``, ``yaw_rate_i``, ``yaw_rate_limit_i`` (0.34 g / v_x, paper
Eq. 21); aggregates: ``min_gap`` / ``min_spacing`` (now), ``min_gap_episode`` (running
minimum), ``spacing_error_max`` (max |e_k|), ``speed_error_max``, ``lateral_error_max``,
``yaw_rate_ratio_max`` (max |γ|/γ_max), ``yaw_rate_violations`` (vehicles outside),
``accel_window_min`` / ``accel_window_max`` (the paper's Eq. 25 window ±g sqrt(μ² − 0.16)),
``accel_window_violations``, ``inverse_ttc_max`` (max closing speed / gap, 1/s),
``effort`` (RMS over the controlled vehicles of the acceleration command, m/s²),
``collision``, ``road_departure``, ``stage_cost``, ``action_clipped``,
``action_clipped_total``, ``obs_clipped``.

## What a controller may read (DESIGN: never the true state beyond the observation)

* ``env.unwrapped.model.nominal`` — :class:`~vehgym.models.platoon_params.PlatoonVehicleParams`
  the controller designs with (τ equals the scenario's; μ the nominal 0.8, not the road's);
* ``env.unwrapped.scenario`` — the :class:`~vehgym.envs.platoon_scenarios.PlatoonScenario`
  (kind, spacing policy, ``desired_distance``, lanes, v_ref, leader profile);
* ``env.unwrapped.preview(steps)`` — the leader's x/v/a on the grid t_k..t_{k+steps};
* ``env.unwrapped.dt``, ``n_vehicles``, ``n_controlled``, ``controlled`` (vehicle indices),
  ``obs_index``, ``action_from_physical``, ``u_limits`` (u_min, u_max), ``delta_max``.

## Arguments

``gym.make("Platoon-v0", scenario="string", n_vehicles=None, tau=None, dt=None, params=None,
nominal_params=None, cost=None, max_substep=0.01, difficulty=1.0, render_mode=None)``

* ``n_vehicles``: N in [2, 32] including the leader (default: the scenario's; formation: 5).
* ``tau``: powertrain lag in [0.05, 1] s overriding the scenario's (textbook: 0.1 or 0.5).
* ``dt``: control period in [0.001, 0.1] s (default: the scenario's, 10 ms string, 50 ms
  formation and random).
* ``params`` / ``nominal_params``: vehicle parameters or dicts of overrides (true plant /
  what controllers see).  ``cost``: :class:`PlatoonCost` or a dict of overrides.
* ``difficulty``: curriculum scale d in [0, 1] of the ``"random"`` family (initial errors,
  leader accelerations and braking deceleration times d; 1, the default, is the full family
  that evaluate.py scores; :meth:`PlatoonEnv.set_difficulty` changes it between episodes, as
  train.py's ``curriculum`` config entry does).  Other scenarios ignore it.

## Vectorized

``gym.make_vec("Platoon-v0", num_envs=N, vectorization_mode="vector_entry_point",
**kwargs)`` steps N sub-envs as one batch (:mod:`vehgym.envs.platoon_batch`) through the same
compiled step kernel this env uses with one row, so both give the same numbers.

## Version history

* v0: first release.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..models import platoon as pm
from ..models.platoon_params import PlatoonVehicleParams
from ._batch import step_buffers
from ._rendering import RenderMixin
from ._validation import (
    check_action,
    coerce_dataclass,
    episode_steps,
    reject_unknown_kwargs,
    require,
)
from .platoon_scenarios import SCENARIO_NAMES, SCENARIOS, PlatoonScenario, make_scenario
from .platoon_step import (
    N_SC,
    SC_AWIN_HI,
    SC_AWIN_LO,
    SC_CENTRE,
    SC_DURATION,
    SC_GAP0,
    SC_H,
    SC_LENGTH,
    SC_ROAD_HALF,
    SC_STANDSTILL,
    SC_TARGET_Y,
    SC_TAU,
    SC_WIDTH,
    PlatoonRows,
    PlatoonStepConfig,
    info_keys,
    observe_rows,
    step_rows,
)

__all__ = ["PlatoonEnv", "PlatoonCost", "OBS_NAMES", "OBS_INDEX", "VEHICLE_FIELDS", "obs_layout"]

ENV_ID = "Platoon-v0"
_ROW0 = np.zeros(1, dtype=np.int64)  # the single env is row 0 of its one-row table
_GLOBAL = (
    ("tau", 0.0, 1.0),
    ("time_gap", 0.0, 3.0),
    ("standstill_gap", 0.0, 100.0),  # L <= 50 m; formation spacing - length <= 95.4 m
    ("time_fraction", 0.0, 1.0),
)
_VEHICLE = (
    ("gap_error", -500.0, 500.0),
    ("pred_dx", -1000.0, 1000.0),
    ("pred_dv", -60.0, 60.0),
    ("pred_a", -20.0, 20.0),
    ("lead_dx", -3000.0, 3000.0),
    ("lead_dv", -60.0, 60.0),
    ("lead_a", -20.0, 20.0),
    ("v", 0.0, 60.0),
    ("a", -20.0, 20.0),
    ("u_prev", -10.0, 10.0),
    ("y", -20.0, 20.0),
    ("psi", -math.pi, math.pi),
    ("v_y", -30.0, 30.0),
    ("yaw_rate", -5.0, 5.0),
    ("pred_dy", -40.0, 40.0),
    ("delta_prev", -0.5, 0.5),
)
VEHICLE_FIELDS = tuple(r[0] for r in _VEHICLE)


def obs_layout(
    vehicles: list[int] | tuple[int, ...],
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Observation names and bounds for the controlled vehicle indices ``vehicles``."""
    rows = list(_GLOBAL) + [(f"{n}_{i}", lo, hi) for i in vehicles for n, lo, hi in _VEHICLE]
    names = tuple(r[0] for r in rows)
    return (
        names,
        np.array([r[1] for r in rows], np.float32),
        np.array([r[2] for r in rows], np.float32),
    )


OBS_NAMES, _, _ = obs_layout(list(range(1, 6)))
OBS_INDEX = {name: i for i, name in enumerate(OBS_NAMES)}


@dataclass(frozen=True)
class PlatoonCost:
    """Stage-cost weights (per second; see the module doc) and the safety penalties."""

    q_gap: float = 4.0  # 1/(0.5 m)^2
    q_speed: float = 1.0  # 1/(1 m/s)^2
    q_lat: float = 4.0  # 1/(0.5 m)^2
    q_heading: float = 100.0  # 1/(0.1 rad)^2
    r_u: float = 1.0 / 16.0  # 1/(4 m/s^2)^2
    r_jerk: float = 0.01  # 1/(10 m/s^3)^2
    r_steer_rate: float = 25.0  # 1/(0.2 rad/s)^2
    cost_cap: float = 100.0  # per vehicle and second
    collision_penalty: float = 100.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"PlatoonCost.{f.name} must be a finite number >= 0, got {v!r}")


class PlatoonEnv(RenderMixin, gym.Env):
    """Centralized platoon control: string stability and formation (see module doc)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}
    ENV_ID = ENV_ID

    def __init__(
        self,
        render_mode: str | None = None,
        scenario: str | PlatoonScenario = "string",
        n_vehicles: int | None = None,
        tau: float | None = None,
        dt: float | None = None,
        params: PlatoonVehicleParams | dict | None = None,
        nominal_params: PlatoonVehicleParams | dict | None = None,
        cost: PlatoonCost | dict | None = None,
        max_substep: float = 1e-2,
        difficulty: float = 1.0,
        **unknown: Any,
    ) -> None:
        reject_unknown_kwargs(ENV_ID, unknown, _VALID_KWARGS)
        require(
            ENV_ID,
            render_mode is None or render_mode in self.metadata["render_modes"],
            f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}",
        )
        if isinstance(scenario, str):
            require(
                ENV_ID,
                scenario in SCENARIO_NAMES,
                f"unknown scenario {scenario!r}; valid: {sorted(SCENARIO_NAMES)} or a PlatoonScenario",
            )
        else:
            require(
                ENV_ID,
                isinstance(scenario, PlatoonScenario),
                f"scenario must be a name or a PlatoonScenario, got {type(scenario).__name__}",
            )
        if n_vehicles is not None:
            require(
                ENV_ID,
                isinstance(n_vehicles, (int, np.integer))
                and not isinstance(n_vehicles, bool)
                and 2 <= n_vehicles <= 32,
                f"n_vehicles must be an int in [2, 32], got {n_vehicles!r}",
            )
            n_vehicles = int(n_vehicles)
        if tau is not None:
            require(
                ENV_ID,
                isinstance(tau, (int, float)) and math.isfinite(tau) and 0.05 <= tau <= 1.0,
                f"tau must be in [0.05, 1] s, got {tau!r}",
            )
        if dt is not None:
            require(
                ENV_ID,
                isinstance(dt, (int, float)) and math.isfinite(dt) and 0.001 <= dt <= 0.1,
                f"dt must be in [0.001, 0.1] s, got {dt!r}",
            )
        require(
            ENV_ID,
            isinstance(max_substep, (int, float)) and 0 < max_substep <= 0.01,
            f"max_substep must be in (0, 0.01] s, got {max_substep!r}",
        )
        self.set_difficulty(difficulty)
        template = self._template(scenario, n_vehicles)
        if template.kind == "formation":
            require(
                ENV_ID,
                n_vehicles is None or n_vehicles == template.n_vehicles,
                f"the formation scenarios have {template.n_vehicles} vehicles (A-E); got n_vehicles={n_vehicles}",
            )
        base_true = coerce_dataclass(
            ENV_ID, params, PlatoonVehicleParams, PlatoonVehicleParams(), "params"
        )
        base_nominal = coerce_dataclass(
            ENV_ID, nominal_params, PlatoonVehicleParams, base_true, "nominal_params"
        )
        self.cost = coerce_dataclass(ENV_ID, cost, PlatoonCost, PlatoonCost(), "cost")

        self.render_mode = render_mode
        self.scenario_spec = scenario
        self.kind = template.kind
        self.n_vehicles = template.n_vehicles
        self.tau_override = None if tau is None else float(tau)
        self.dt = float(dt) if dt is not None else float(template.dt)
        self._base_true = base_true
        self._base_nominal = base_nominal
        self.model = pm.PlatoonModel(nominal=base_nominal, true=base_true, max_substep=max_substep)
        self._nsub = max(1, int(math.ceil(self.dt / max_substep - 1e-9)))
        self._h = self.dt / self._nsub

        first = 1 if template.prescribed_leader else 0
        self.controlled = tuple(range(first, self.n_vehicles))
        self.n_controlled = len(self.controlled)
        self._ctrl = np.array(self.controlled, dtype=np.intp)
        self._steer = template.controls_steering
        n_act = self.n_controlled * (2 if self._steer else 1)
        names, low, high = obs_layout(self.controlled)
        self.obs_names = names
        self.obs_index = {n: i for i, n in enumerate(names)}
        self._obs_low, self._obs_high = low, high
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        self._n_act = n_act

        self.scenario: PlatoonScenario | None = None
        self._sc: PlatoonScenario = template  # the active scenario once reset (internal alias)
        self._done = False
        self._renderer = None
        self._last_info: dict[str, float] = {}
        # The state lives in a one-row table stepped by the kernel the vector env also uses
        # (platoon_step.py: one definition of the step).
        self._rows = PlatoonRows.zeros(1, self.n_vehicles)
        self._info_keys = info_keys(self.n_vehicles)
        c = self.cost
        self._step_cfg = PlatoonStepConfig(
            dt=self.dt,
            h=self._h,
            n_sub=self._nsub,
            prescribed=template.prescribed_leader,
            steer=self._steer,
            ctrl=self._ctrl.astype(np.int64),
            u_min=float(base_true.u_min),
            u_max=float(base_true.u_max),
            delta_max=float(base_true.delta_max),
            weights=np.array(
                [
                    c.q_gap,
                    c.q_speed,
                    c.q_lat,
                    c.q_heading,
                    c.r_u,
                    c.r_jerk,
                    c.r_steer_rate,
                    c.cost_cap,
                ],
                dtype=np.float64,
            ),
            collision_penalty=float(c.collision_penalty),
            obs_low=low,
            obs_high=high,
            n_info=len(self._info_keys),
            n_vehicles=self.n_vehicles,
        )
        # the step kernel's info / reward / flag outputs, reused: step() returns only copies
        # of them (the info dict, float, bool), so fresh arrays per step would be pure cost
        _, cols, rew, term, trunc = step_buffers(1, len(low), len(self._info_keys))
        self._out = (cols, rew, term, trunc)

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _template(scenario: str | PlatoonScenario, n_vehicles: int | None) -> PlatoonScenario:
        """The scenario that fixes the spaces (random families: their first-draw shape)."""
        if isinstance(scenario, PlatoonScenario):
            if n_vehicles is not None and n_vehicles != scenario.n_vehicles:
                raise ValueError(
                    f"{ENV_ID}: n_vehicles={n_vehicles} disagrees with the scenario's {scenario.n_vehicles}"
                )
            return scenario
        if scenario == "random":
            return PlatoonScenario.sample(np.random.default_rng(0), n_vehicles or 6)
        if scenario == "formation-random":
            return PlatoonScenario.sample_formation(np.random.default_rng(0))
        sc = SCENARIOS[scenario]
        assert sc is not None
        if n_vehicles is not None and sc.kind == "string":
            sc = dataclasses.replace(sc, n_vehicles=n_vehicles)
        return sc

    # ------------------------------------------------------------------ public helpers
    def set_difficulty(self, difficulty: float) -> None:
        """Curriculum scale d in [0, 1] of the ``"random"`` family, used from the next reset
        (:meth:`~vehgym.envs.platoon_scenarios.PlatoonScenario.sample`; 1 = the full family;
        other scenarios ignore it).  train.py's ``curriculum`` config entry calls this."""
        require(
            ENV_ID,
            isinstance(difficulty, (int, float, np.floating))
            and not isinstance(difficulty, bool)
            and 0.0 <= float(difficulty) <= 1.0,
            f"difficulty must be a number in [0, 1], got {difficulty!r}",
        )
        self.difficulty = float(difficulty)

    @property
    def max_steps(self) -> int:
        """Steps in the scenario's horizon."""
        return episode_steps(ENV_ID, self.scenario.duration, self.dt) if self.scenario else 0

    @property
    def state(self) -> np.ndarray:
        """Copy of the true states (N, 7) (see :data:`vehgym.models.platoon.STATE_NAMES`)."""
        return self._x.copy()

    @property
    def time(self) -> float:
        return self._k * self.dt

    # the single env's state: views of its kernel row
    @property
    def _x(self) -> np.ndarray:
        return self._rows.X[0]

    @property
    def _u(self) -> np.ndarray:
        return self._rows.U[0]

    @property
    def _k(self) -> int:
        return int(self._rows.K[0])

    @property
    def u_limits(self) -> tuple[float, float]:
        """(u_min, u_max) of the acceleration command, m/s² (nominal = the action map)."""
        return self._base_true.u_min, self._base_true.u_max

    @property
    def delta_max(self) -> float:
        """Steer limit of the action map, rad."""
        return self._base_true.delta_max

    def action_from_physical(
        self, accel: np.ndarray, steer: np.ndarray | None = None
    ) -> np.ndarray:
        """Normalized action for physical commands per controlled vehicle (inverse of the map)."""
        umin, umax = self.u_limits
        acc = np.asarray(accel, dtype=float).reshape(self.n_controlled)
        a = np.where(acc >= 0, acc / umax, acc / -umin)
        if not self._steer:
            return np.clip(a, -1, 1).astype(np.float32)
        st = np.zeros(self.n_controlled) if steer is None else np.asarray(steer, float).reshape(-1)
        out = np.empty(2 * self.n_controlled)
        out[0::2] = a
        out[1::2] = st / self.delta_max
        return np.clip(out, -1, 1).astype(np.float32)

    def preview(self, steps: int) -> dict[str, np.ndarray]:
        """Leader signals at t_k, t_{k+1}, ..., t_{k+steps} (the grid the plant uses).

        Keys: ``t`` (s), ``x`` (m), ``v`` (m/s), ``a`` (m/s²).
        """
        if self.scenario is None:
            raise RuntimeError(f"{ENV_ID}: call reset() before preview()")
        t = (self._k + np.arange(int(steps) + 1)) * self.dt
        x, v, a = self.scenario.leader_state(t)
        return {"t": t, "x": x, "v": v, "a": a}

    # ------------------------------------------------------------------ internals
    def _leader_now(self) -> tuple[float, float, float]:
        k = self._k
        return float(self._lx[k]), float(self._lv[k]), float(self._la[k])

    def _info(self, row: np.ndarray) -> dict[str, float]:
        info = dict(zip(self._info_keys, row.tolist(), strict=True))
        self._last_info = info
        return info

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
        if isinstance(spec, str) and spec not in SCENARIO_NAMES:
            raise ValueError(
                f"{ENV_ID}: unknown scenario {spec!r}; valid: {sorted(SCENARIO_NAMES)} or a PlatoonScenario"
            )
        sc = make_scenario(spec, self.np_random, self.n_vehicles, self.difficulty)
        if sc.kind != self.kind or sc.n_vehicles != self.n_vehicles:
            raise ValueError(
                f"{ENV_ID}: scenario {sc.name!r} ({sc.kind}, N = {sc.n_vehicles}) does not fit this "
                f"env's spaces ({self.kind}, N = {self.n_vehicles})"
            )
        self.scenario = sc
        self._sc = sc
        tau = self.tau_override if self.tau_override is not None else sc.tau
        self._true = self._base_true.replace(tau=tau, mu=sc.mu)
        self.model.set_true(self._true)
        self.model.nominal = self._base_nominal.replace(tau=tau)
        self._P = np.ascontiguousarray(self._true.to_array()[None, :])
        self._length, self._width = self._true.length, self._true.width
        self._road_half = sc.road_half_width
        self._awin = np.array(self._true.accel_window)
        self._standstill_gap = (
            sc.centre_spacing - self._length if sc.centre_spacing > 0 else sc.standstill_gap
        )
        self._n_steps = episode_steps(ENV_ID, sc.duration, self.dt)
        self._lx, self._lv, self._la = sc.leader_state(np.arange(self._n_steps + 2) * self.dt)
        lay = sc.initial_layout(self.n_vehicles, self._length)
        x = np.zeros((self.n_vehicles, pm.N_STATES))
        x[:, 0], x[:, 1], x[:, 3] = lay[:, 0], lay[:, 1], lay[:, 2]
        u = np.zeros((self.n_vehicles, pm.N_INPUTS))
        if sc.prescribed_leader:  # the leader at t = 0 of its profile
            x[0] = [self._lx[0], sc.target_lane_y, 0.0, self._lv[0], 0.0, 0.0, self._la[0]]
            u[0] = [self._la[0], 0.0]
        h = sc.time_gap if sc.spacing == "timegap" else 0.0
        scal = np.zeros(N_SC)
        scal[SC_TARGET_Y], scal[SC_CENTRE] = sc.target_lane_y, sc.centre_spacing
        scal[SC_LENGTH], scal[SC_WIDTH] = self._length, self._width
        scal[SC_GAP0], scal[SC_H], scal[SC_ROAD_HALF] = sc.standstill_gap, h, self._road_half
        scal[SC_AWIN_LO], scal[SC_AWIN_HI] = self._awin[0], self._awin[1]
        scal[SC_TAU], scal[SC_STANDSTILL] = self.model.nominal.tau, self._standstill_gap
        scal[SC_DURATION] = sc.duration
        self._rows.start(
            0,
            x,
            u,
            self._P[0],
            (self._lx, self._lv, self._la),
            scal,
            self._n_steps,
            self._n_steps,
        )
        self._done = False
        obs, cols = observe_rows(self._rows, _ROW0, self._step_cfg)
        info = self._info(cols[0])  # before rendering: the frame shows its min_gap
        self._reset_cols = cols[0]  # the vector env reads the reset info as this array
        if self.render_mode == "human":
            self.render()
        return obs[0], info

    def step(self, action):
        if self.scenario is None:
            raise RuntimeError(f"{ENV_ID}: call reset() before step()")
        if self._done:
            raise RuntimeError(
                f"{ENV_ID}: the episode has ended (terminated or truncated at the scenario's end, "
                f"t = {self.time:.2f} s); call reset()"
            )
        check_action(ENV_ID, action, (self._n_act,))  # shape, finiteness; the kernel clips
        a = np.asarray(action, dtype=np.float64).reshape(1, self._n_act)
        obs, cols, reward, term, trunc = step_rows(
            self._rows, a, _ROW0, self._step_cfg, ENV_ID, self._out
        )
        info = self._info(cols[0])  # before rendering: the frame shows its min_gap
        self._done = bool(term[0] or trunc[0])
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(term[0]), bool(trunc[0]), info

    # ------------------------------------------------------------------ rendering
    def _make_renderer(self):
        from .platoon_render import PlatoonRenderer

        return PlatoonRenderer(render_fps=self.metadata["render_fps"])

    def _draw(self, renderer) -> np.ndarray:
        sc = self._sc
        return renderer.render_frame(
            self._x.copy(),
            length=self._length,
            width=self._width,
            lane_centres=sc.lane_centres,
            lane_width=sc.lane_width,
            controlled=self.controlled,
            t=self.time,
            title=f"Platoon-v0 [{sc.name}]",
            min_gap=float(self._last_info["min_gap"]),
        )


_VALID_KWARGS = (
    "render_mode",
    "scenario",
    "n_vehicles",
    "tau",
    "dt",
    "params",
    "nominal_params",
    "cost",
    "max_substep",
    "difficulty",
)


# Vehicle parameters the fuzzer scales (PlatoonVehicleParams documents only > 0 for these):
# half to twice the Table 1 value.
_FUZZ_PARAM_SCALES = (
    "M",
    "I_z",
    "l_f",
    "l_r",
    "h_g",
    "C_f",
    "C_r",
    "k_r",
    "k_d",
    "length",
    "width",
)


def _fuzz_params(rng: np.random.Generator) -> dict[str, float]:
    base = PlatoonVehicleParams()
    picks = rng.choice(len(_FUZZ_PARAM_SCALES), size=int(rng.integers(1, 4)), replace=False)
    over = {
        _FUZZ_PARAM_SCALES[j]: float(getattr(base, _FUZZ_PARAM_SCALES[j]) * rng.uniform(0.5, 2.0))
        for j in picks
    }
    r = rng.uniform()
    if r < 0.2:
        over["u_min"] = float(rng.uniform(-15.0, -1.0))
        over["u_max"] = float(rng.uniform(0.5, 8.0))
    elif r < 0.4:
        over["drag_compensation"] = float(rng.uniform(0.0, 1.0))
        over["jerk_max"] = float(10 ** rng.uniform(0.0, 9.0))
    elif r < 0.6:
        over["mu"] = float(rng.uniform(0.1, 1.2))
        over["delta_max"] = float(rng.uniform(0.05, 0.6))
    return over


def _fuzz_scenario(rng: np.random.Generator) -> PlatoonScenario:
    """A fully random scenario inside :data:`SCENARIO_BOUNDS` (string or formation kind)."""
    duration = float(rng.uniform(0.5, 60.0))
    v_max = float(rng.uniform(1.0, 50.0))
    v0 = float(rng.uniform(0.0, min(v_max, 40.0)))
    n_lanes = int(rng.integers(1, 8))
    lane_width = float(rng.uniform(2.5, 5.0))
    common: dict[str, Any] = {
        "name": "fuzz",
        "duration": duration,
        "dt": float(rng.choice([0.005, 0.01, 0.02, 0.05, 0.1])),
        "tau": float(rng.uniform(0.05, 1.0)),
        "mu": float(rng.uniform(0.1, 1.2)),
        "spacing": str(rng.choice(["constant", "timegap"])),
        "standstill_gap": float(rng.uniform(0.0, 50.0)),
        "time_gap": float(rng.uniform(0.0, 3.0)),
        "v0": v0,
        "v_max": v_max,
        "target_lane_y": float(rng.uniform(-20.0, 20.0)),
        "n_lanes": n_lanes,
        "lane_width": lane_width,
    }
    if rng.uniform() < 0.7:
        n = int(rng.integers(2, 33))
        times = np.unique(np.round(np.sort(rng.uniform(0.0, duration, int(rng.integers(0, 6)))), 6))
        return PlatoonScenario(
            kind="string",
            n_vehicles=n,
            leader_accel=tuple((float(t), float(rng.uniform(-15.0, 15.0))) for t in times),
            gap_offsets=tuple(float(g) for g in rng.uniform(-3.0, 10.0, n - 1)),
            speed_offsets=tuple(float(s) for s in rng.uniform(-5.0, 5.0, n - 1)),
            leader_x0=float(rng.uniform(-1e4, 1e4)),
            **common,
        )
    n = int(rng.integers(2, 9))
    half = 0.5 * n_lanes * lane_width
    y0 = common["target_lane_y"]
    layout = tuple(
        (float(-12.0 * i + rng.uniform(-3.0, 3.0)), float(y0 + rng.uniform(-half, half)), float(v))
        for i, v in enumerate(rng.uniform(0.0, 40.0, n))
    )
    return PlatoonScenario(
        kind="formation",
        n_vehicles=n,
        leader_accel=(),
        centre_spacing=float(rng.uniform(0.0, 100.0)),
        layout=layout,
        v_ref=float(rng.uniform(0.0, 40.0)),
        leader_x0=float(rng.uniform(-50.0, 100.0)),
        **common,
    )


def fuzz_kwargs(rng: np.random.Generator) -> dict[str, Any]:
    """Random ``gym.make`` kwargs inside the documented ranges (benchmarks/fuzz_envs.py and the
    Hypothesis tests): a named, random-family or fully random scenario (string kind with 2-32
    vehicles and any leader profile up to ±15 m/s², or formation kind with 2-8 vehicles
    anywhere on the road), N, τ, dt and sub-step overrides, cost weights and true/nominal
    vehicle-parameter overrides.  Draws that break a documented rule (e.g. ``n_vehicles`` for
    a formation scenario) are refused with ``ValueError`` at construction."""
    kw: dict[str, Any] = {}
    r = rng.uniform()
    if r < 0.35:
        kw["scenario"] = "random"
    elif r < 0.6:
        kw["scenario"] = str(rng.choice([s for s in SCENARIO_NAMES if s != "random"]))
    else:
        kw["scenario"] = _fuzz_scenario(rng)
    if isinstance(kw["scenario"], str) and rng.uniform() < 0.5:
        kw["n_vehicles"] = int(rng.integers(2, 33))
    if rng.uniform() < 0.5:
        kw["tau"] = float(rng.uniform(0.05, 1.0))
    if rng.uniform() < 0.5:
        kw["dt"] = float(rng.choice([0.001, 0.005, 0.01, 0.02, 0.05, 0.1]))
    if rng.uniform() < 0.3:
        kw["max_substep"] = float(10 ** rng.uniform(-3.0, -2.0))
    if rng.uniform() < 0.4:
        names = [f.name for f in dataclasses.fields(PlatoonCost)]
        picks = rng.choice(len(names), size=int(rng.integers(1, 4)), replace=False)
        kw["cost"] = {
            names[j]: float(getattr(PlatoonCost(), names[j]) * rng.uniform(0.0, 10.0))
            for j in picks
        }
    for key in ("params", "nominal_params"):
        if rng.uniform() < 0.4:
            kw[key] = _fuzz_params(rng)
    return kw

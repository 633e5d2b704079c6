"""LateralTracking-v0: highway path tracking at constant speed with the paper's safety and comfort
constraints.

## Description

A passenger car (the paper's Table 1 car, 2164 kg) drives at a constant 75 km/h along a highway
path of bounded curvature; the agent commands the **front steering rate**.  The task is to keep
the path-relative errors small *and* never leave the constraint box of spec §2.6: |e_y| ≤ 0.2 m,
|v_y| ≤ 0.4 m/s, |e_ψ| ≤ 5°, |ψ̇| ≤ a_y,max / v_x (3 m/s² comfort), |δ| ≤ 2.5°, |δ̇| ≤ 0.05 rad/s.
This is the setting of Ni, Gupta, Falcone, Johannesson, "Vehicle Lateral Motion Control with
Performance and Safety Guarantees", IFAC-PapersOnLine 49-11 (2016) (specs/lateral-tracking.md),
whose clipped-LQR baseline becomes unstable on the default road while an MPC with a robust
invariant terminal set keeps every bound.

The plant is **nonlinear** (:mod:`vehgym.models.lateral`): single-track dynamics in path
coordinates with the exact curvilinear kinematics, saturating Magic-Formula axle tires whose
initial slopes are the paper's C_f, C_r and whose peak is μ F_z, and the steering angle as the
integrator of the commanded rate; compiled RK4 at 5 ms sub-steps, proved against Radau.  Its
linearization at straight running is the paper's model (4) (tests/test_lateral_plant.py).  The
road is a :class:`~vehgym.envs.lateral_roads.LateralScenario` (arcs and clothoids in true arc
length).

## Action space

``Box(-1, 1, (1,), float32)``: a = δ̇ / ``delta_rate_max`` (``delta_rate_max`` = 0.05 rad/s by
default, the paper's δ̇ bound), held over ``dt``.  Out-of-range actions are clipped and counted in
``info["action_clipped"]`` (and flag ``info["delta_rate_violated"]``); NaN/inf raise
``ValueError``.  The steering angle δ itself is *not* clipped (spec §3.3: only δ̇ is): leaving
|δ| ≤ δ_max is a constraint violation the agent must avoid.

## Observation space

``Box(float32)``, finite bounds; values outside are clipped and counted (``info["obs_clipped"]``).
Indices by name: ``OBS_INDEX[name]`` (``env.unwrapped.obs_index`` when ``preview_points`` differs
from 20).  States in the paper's order and signs (spec READ FIRST #1, §2.1).

| name | unit | bounds | meaning |
|---|---|---|---|
| e_y | m | [-5, 5] | path offset relative to the vehicle (> 0: path to the vehicle's left) |
| v_y | m/s | [-10, 10] | lateral velocity, body frame |
| e_psi | rad | [-π, π] | heading error ψ_des − ψ |
| yaw_rate | rad/s | [-3, 3] | ψ̇ |
| delta | rad | [-1, 1] | front road-wheel angle |
| gamma | 1/m | [-0.2, 0.2] | road curvature at the vehicle's position |
| gamma_preview_j (j = 1..N) | 1/m | [-0.2, 0.2] | curvature held over control interval j − 1 ahead |

``gamma_preview_j`` is the mean curvature over the arc [s + (j−1)·τ·v_x, s + j·τ·v_x] with
τ = ``preview_stride`` · dt (the heading change of the road over that stretch divided by its
length: exactly the held disturbance of the ZOH model); ``env.unwrapped.preview(n)`` returns the
same quantity on the control grid (stride 1) for any n.  N = ``preview_points`` (default 20,
0.5 s: the MPC horizon of spec §3.1).

## Reward

``reward = −min(ℓ / ℓ_ref, cost_cap) − violation_penalty · [any §2.6 state bound violated]`` with
the MPC stage cost ℓ = xᵀQx + R u² of spec §3.1 in SI units, Q = diag(40, 1, 1, 1, 20) on
[e_y, v_y, e_ψ, ψ̇, δ], R = 2 on u = δ̇, and ℓ_ref = 40 · e_y,max² (1.6 at the default 0.2 m:
ℓ of sitting on the e_y bound): a policy on the lateral bound earns about −1 per step.  Defaults: cost_cap = 10,
violation_penalty = 1.  On termination the remaining steps of the episode are charged at
``cost_cap + violation_penalty`` each, so failing is never cheaper than continuing.

## Constraint reporting (``info``)

For every constraint c of spec §2.6 (``e_y``, ``v_y``, ``e_psi``, ``yaw_rate``, ``delta``,
``delta_rate``): ``info[c]`` (value), ``info[c + "_bound"]`` (half-width) and
``info[c + "_violated"]`` (0/1), plus ``a_y`` (v̇_y + v_x ψ̇, the exact lateral acceleration),
``a_y_paper`` (v_x ψ̇, the paper's approximation, spec A9), ``a_y_bound``, ``a_y_violated``,
``constraint_violated`` (any state bound), ``max_constraint_ratio`` (max |x_i| / bound_i over the
states), ``sat_f``/``sat_r`` (friction utilisation of each axle), ``gamma``, ``s``, ``t``,
``stage_cost``, ``off_track``, ``spin``.  All plain floats.

## Episode end

* ``terminated``: **off track** — |e_y| > ``termination_multiple`` × e_y,max (default 5 × 0.2 m =
  1 m: the wheels of a 1.8 m wide car in a 3.5 m lane reach the marking at ≈ 0.85 m); **spin** —
  the rear axle passes its force peak (|α_r| > α_r,peak of the Magic Formula: its lateral force
  then falls as slip grows, the yaw motion diverges) or |e_ψ| > π/2.  ``info["off_track"]``,
  ``info["spin"]`` tell which.
* ``truncated``: the scenario's end (30 s = 1200 steps for ``"paper"``), decided by the env
  itself; ``max_episode_steps`` of the registration is a safety net of the same length.

## Arguments

``gym.make("LateralTracking-v0", scenario="paper", v_x=75/3.6, mu=1.0, dt=0.025, params=None,
nominal_params=None, bounds=None, preview_points=20, preview_stride=1, termination_multiple=5.0,
curvature_scale=1.0, cost_cap=10.0, violation_penalty=1.0, max_substep=5e-3, render_mode=None)``

* ``scenario``: ``"paper"`` (the spec §5 S-curve, ±0.0025 1/m steps at 2, 10, 18 s, 30 s),
  ``"step"``, ``"clothoid"``, ``"random"`` (curvature levels |γ| ≤ ``gamma_max`` with jumps;
  redrawn at every reset from ``np_random``), ``"random-clothoid"`` (the same levels joined by
  clothoids with |dγ/ds| ≤ 5e-5 1/m²: the roads the MPC guarantee covers) or a
  :class:`~vehgym.envs.lateral_roads.LateralScenario` (e.g. from
  :func:`~vehgym.envs.lateral_roads.from_highway_env_lane`); see
  :mod:`vehgym.envs.lateral_roads`.
* ``v_x``: constant speed, m/s, in [5, 40] (the paper: 75 km/h).  ``mu``: road adhesion in
  [0.1, 1.2] (sets the tire peak; the a_y bound is capped at 0.8 μ g).
* ``params`` / ``nominal_params``: :class:`~vehgym.models.lateral_params.LateralParams` or a dict
  of overrides for the true plant / what controllers read (default: equal).
* ``bounds``: dict overriding the §2.6 bounds (keys ``e_y_max``, ``v_y_max``, ``e_psi_max``,
  ``a_y_max``, ``delta_max``, ``delta_rate_max``, ``gamma_max``); the yaw-rate bound is always
  recomputed as a_y,max / v_x.
* ``curvature_scale``: the ``"random"`` roads draw |γ| ≤ scale × ``gamma_max``; > 1 is outside
  the bound the guarantee assumes (``info["outside_guarantee"]`` = 1).

Controllers read ``env.unwrapped.dt`` (s), ``.v_x`` (m/s), ``.model.nominal`` (LateralParams),
``.constraints`` (LateralConstraints), ``.delta_rate_max`` (rad/s), ``.preview(n)`` (1/m) and
``.state`` (the true 6-state vector, for analysis only).

## Vectorized

``gym.make_vec("LateralTracking-v0", num_envs=N, vectorization_mode="vector_entry_point",
**kwargs)`` steps N sub-envs as one batch (:mod:`vehgym.envs.lateral_batch`) through the same
compiled step kernel this env uses with one row, so both give the same numbers.

## Version history

* v0: first release.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..models import lateral as lm
from ..models.lateral_params import PAPER_SPEED, LateralConstraints, LateralParams
from ..models.road_path import mean_curvature_grid
from ._batch import step_buffers
from ._rendering import RenderMixin
from ._validation import (
    check_action,
    check_choice,
    check_int,
    check_number,
    coerce_dataclass,
    episode_steps,
    reject_unknown_kwargs,
    require,
)
from .lateral_roads import SCENARIOS, LateralScenario, make_scenario
from .lateral_step import (
    INFO_KEYS,
    PAPER_Q,
    PAPER_R,
    LateralRows,
    LateralStepConfig,
    observe_rows,
    step_rows,
)

__all__ = ["LateralTrackingEnv", "OBS_NAMES", "OBS_INDEX", "PAPER_Q", "PAPER_R", "ENV_ID"]

ENV_ID = "LateralTracking-v0"
_STATE_OBS = (
    ("e_y", -5.0, 5.0),
    ("v_y", -10.0, 10.0),
    ("e_psi", -math.pi, math.pi),
    ("yaw_rate", -3.0, 3.0),
    ("delta", -1.0, 1.0),
    ("gamma", -0.2, 0.2),
)
_BOUND_KEYS = (
    "e_y_max",
    "v_y_max",
    "e_psi_max",
    "a_y_max",
    "delta_max",
    "delta_rate_max",
    "gamma_max",
)


def _obs_layout(points: int) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    rows = list(_STATE_OBS) + [(f"gamma_preview_{j}", -0.2, 0.2) for j in range(1, points + 1)]
    return (
        tuple(r[0] for r in rows),
        np.array([r[1] for r in rows], np.float32),
        np.array([r[2] for r in rows], np.float32),
    )


OBS_NAMES, _, _ = _obs_layout(20)
OBS_INDEX = {name: i for i, name in enumerate(OBS_NAMES)}


_INFO_KEYS = INFO_KEYS
_ROW0 = np.zeros(1, dtype=np.int64)  # the single env is row 0 of its one-row table
_I_GAMMA = INFO_KEYS.index("gamma")


class LateralTrackingEnv(RenderMixin, gym.Env):
    """Constant-speed highway path tracking with the paper's constraint box (see module doc)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 40}
    ENV_ID = ENV_ID

    def __init__(
        self,
        render_mode: str | None = None,
        scenario: str | LateralScenario = "paper",
        v_x: float = PAPER_SPEED,
        mu: float = 1.0,
        dt: float = 0.025,
        params: LateralParams | dict | None = None,
        nominal_params: LateralParams | dict | None = None,
        bounds: dict | None = None,
        preview_points: int = 20,
        preview_stride: int = 1,
        termination_multiple: float = 5.0,
        curvature_scale: float = 1.0,
        cost_cap: float = 10.0,
        violation_penalty: float = 1.0,
        max_substep: float = 5e-3,
        **unknown: Any,
    ) -> None:
        reject_unknown_kwargs(ENV_ID, unknown, _VALID_KWARGS)
        modes = self.metadata["render_modes"]
        require(
            ENV_ID,
            render_mode is None or render_mode in modes,
            f"render_mode must be one of {modes} or None, got {render_mode!r}",
        )
        # Each argument: type, then finiteness, then its documented range (_validation).
        v_x = check_number(ENV_ID, "v_x", v_x, 5.0, 40.0, unit="m/s")
        mu = check_number(ENV_ID, "mu", mu, 0.1, 1.2)
        dt = check_number(ENV_ID, "dt", dt, 0.005, 0.1, unit="s")
        termination_multiple = check_number(
            ENV_ID, "termination_multiple", termination_multiple, 1.0, 25.0
        )
        curvature_scale = check_number(ENV_ID, "curvature_scale", curvature_scale, 0.0, 20.0)
        cost_cap = check_number(ENV_ID, "cost_cap", cost_cap, 0.0, 1e6, low_open=True)
        violation_penalty = check_number(ENV_ID, "violation_penalty", violation_penalty, 0.0, 1e6)
        max_substep = check_number(ENV_ID, "max_substep", max_substep, 1e-4, 0.05, unit="s")
        preview_points = check_int(ENV_ID, "preview_points", preview_points, 1, 200)
        preview_stride = check_int(ENV_ID, "preview_stride", preview_stride, 1, 40)
        if not isinstance(scenario, LateralScenario):
            check_choice(ENV_ID, "scenario", scenario, SCENARIOS)
        if bounds is not None:
            require(
                ENV_ID,
                isinstance(bounds, dict),
                f"bounds must be a dict or None, got {type(bounds).__name__}",
            )
            reject_unknown_kwargs(
                f"{ENV_ID} bounds",
                {k: v for k, v in bounds.items() if k not in _BOUND_KEYS},
                _BOUND_KEYS,
            )
            bounds = {
                k: check_number(ENV_ID, f"bounds[{k!r}]", v, 0.0, None) for k, v in bounds.items()
            }

        base_true = coerce_dataclass(ENV_ID, params, LateralParams, LateralParams(), "params")
        base_nominal = coerce_dataclass(
            ENV_ID, nominal_params, LateralParams, base_true, "nominal_params"
        )
        try:
            true_p = base_true.replace(mu=float(mu))
            nominal_p = base_nominal.replace(mu=float(mu))
            self.constraints = LateralConstraints.from_params(
                nominal_p, float(v_x), **{k: float(v) for k, v in (bounds or {}).items()}
            )
        except ValueError as e:
            raise ValueError(f"{ENV_ID}: {e}") from None

        self.render_mode = render_mode
        self.scenario_spec = scenario
        self.v_x = float(v_x)
        self.mu = float(mu)
        self.dt = float(dt)
        self.delta_rate_max = self.constraints.delta_rate_max
        self.termination_multiple = float(termination_multiple)
        self.curvature_scale = float(curvature_scale)
        self.cost_cap = float(cost_cap)
        self.violation_penalty = float(violation_penalty)
        self.preview_points = int(preview_points)
        self.preview_stride = int(preview_stride)
        self.cost_ref = float(PAPER_Q[0] * self.constraints.e_y_max**2)
        self.model = lm.LateralModel(
            self.v_x, nominal=nominal_p, true=true_p, max_substep=float(max_substep)
        )
        self._nsub = max(1, int(math.ceil(self.dt / float(max_substep) - 1e-9)))
        self._h = self.dt / self._nsub
        self._P = np.ascontiguousarray(true_p.to_array())
        self._alpha_r_peak = true_p.peak_slip[1]
        self._xmax = self.constraints.x_max

        names, low, high = _obs_layout(self.preview_points)
        self.obs_names = names
        self.obs_index = {n: i for i, n in enumerate(names)}
        self._obs_low, self._obs_high = low, high
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

        self.scenario: LateralScenario | None = None
        self._steps_for: float | None = None  # the duration self._max_steps was counted for
        self._renderer = None
        self._term_ey = self.termination_multiple * self.constraints.e_y_max
        # The state lives in a one-row table stepped by the kernel the vector env also uses
        # (lateral_step.py: one definition of the step).
        self._rows = LateralRows.zeros(1)
        self._step_cfg = LateralStepConfig(
            v_x=self.v_x,
            dt=self.dt,
            h=self._h,
            n_sub=self._nsub,
            preview_ds=self.v_x * self.dt * self.preview_stride,
            term_ey=self._term_ey,
            alpha_r_peak=float(self._alpha_r_peak),
            a_y_max=float(self.constraints.a_y_max),
            delta_rate_max=float(self.delta_rate_max),
            cost_ref=self.cost_ref,
            cost_cap=self.cost_cap,
            violation_penalty=self.violation_penalty,
            x_max=np.ascontiguousarray(self._xmax, dtype=np.float64),
            obs_low=low,
            obs_high=high,
        )
        self._ib = np.zeros(len(_INFO_KEYS))
        self._a = np.zeros((1, 1))  # the action as the kernel takes it
        # the step kernel's info / reward / flag outputs, reused: step() returns only copies
        # of them (the info dict, float, bool), so fresh arrays per step would be pure cost
        _, info, rew, term, trunc = step_buffers(1, len(low), len(_INFO_KEYS))
        self._out = (info, rew, term, trunc)

    # ------------------------------------------------------------------ what controllers read
    @property
    def max_steps(self) -> int:
        """Control steps in the scenario (30 s / dt for the paper)."""
        return self._max_steps if self.scenario else 0

    @property
    def state(self) -> np.ndarray:
        """Copy of the true 6-state vector [e_y, v_y, e_ψ, ψ̇, δ, s]."""
        return self._x.copy()

    @property
    def time(self) -> float:
        return self._k * self.dt

    # the single env's state: views of its kernel row
    @property
    def _x(self) -> np.ndarray:
        return self._rows.X[0]

    @property
    def _aux(self) -> np.ndarray:
        return self._rows.AUX[0]

    @property
    def _u(self) -> float:
        return float(self._rows.U[0])

    @property
    def _k(self) -> int:
        return int(self._rows.K[0])

    @property
    def _clipped_total(self) -> int:
        return int(self._rows.CLIPPED[0])

    def preview(self, n: int) -> np.ndarray:
        """Curvature (1/m) held over each of the next ``n`` control intervals, the current one first.

        Entry j is the mean curvature over [s + j v_x dt, s + (j+1) v_x dt] (nominal progress):
        the disturbance w_{k+j|k} of the ZOH model (10).
        """
        if self.scenario is None:
            raise RuntimeError(f"{ENV_ID}: call reset() before preview()")
        out = np.empty(int(n))
        mean_curvature_grid(*self._arrays, float(self._x[5]), self.v_x * self.dt, int(n), out)
        return out

    # ------------------------------------------------------------------ internals
    def _observe(self, n_clipped: int = 0) -> np.ndarray:
        """Observation (and the info buffer) at the current state, as at a reset (one compiled
        call; ``n_clipped`` must be 0: a step's clip count comes from the step kernel)."""
        if n_clipped:
            raise ValueError("_observe reports a reset; a step's clipping comes from step_rows")
        obs, info = observe_rows(self._rows, _ROW0, self._step_cfg)
        self._ib = info[0]
        return obs[0]

    def _info(self) -> dict[str, float]:
        return dict(zip(_INFO_KEYS, self._ib.tolist(), strict=True))

    @property
    def _gamma(self) -> float:
        return float(self._ib[_I_GAMMA])

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs = self._start(seed, options)
        if self.render_mode == "human":
            self.render()
        return obs, self._info()

    def _start(self, seed: int | None, options: dict | None) -> np.ndarray:
        """:meth:`reset` without its info dict and rendering: the new episode's observation
        (its info columns in ``self._ib``).  The native vector env starts sub-envs with it: it
        reads the columns, so building the dict would be ~10 % of a sub-env's reset for
        nothing."""
        super().reset(seed=seed)
        if options:
            reject_unknown_kwargs(
                f"{ENV_ID} reset options",
                {k: v for k, v in options.items() if k not in ("scenario", "state")},
                ["scenario", "state"],
            )
        spec = options.get("scenario", self.scenario_spec) if options else self.scenario_spec
        self.scenario = make_scenario(
            spec, self.np_random, self.v_x, self.constraints.gamma_max, self.curvature_scale
        )
        self._arrays = self.scenario.path.kernel_arrays
        d = self.scenario.duration
        if d != self._steps_for:  # every random road lasts the same: its count is known
            self._max_steps = episode_steps(ENV_ID, d, self.dt)
            self._steps_for = d
        x = np.zeros(lm.N_STATES)
        if options and "state" in options:
            x0 = np.asarray(options["state"], dtype=float).ravel()
            require(
                ENV_ID,
                x0.shape == (5,) and bool(np.all(np.isfinite(x0))),
                f"reset option 'state' must be 5 finite numbers [e_y, v_y, e_psi, yaw_rate, delta], got {options['state']!r}",
            )
            x[:5] = x0
        self._rows.start(
            0,
            x,
            self._P,
            self._arrays,
            self.scenario.outside_guarantee,
            self._max_steps,
            self._max_steps,
        )
        return self._observe()

    def step(self, action):
        if self.scenario is None:
            raise RuntimeError(f"{ENV_ID}: call reset() before step()")
        # Fast path for the common case (a finite (1,) array); everything else, and every error
        # message, goes through the shared validation.  The kernel clips and counts.
        if type(action) is np.ndarray and action.shape == (1,) and math.isfinite(action[0]):
            self._a[0, 0] = action[0]
        else:
            check_action(ENV_ID, action, (1,))
            self._a[0, 0] = np.asarray(action, dtype=np.float64)[0]
        obs, info, reward, term, trunc = step_rows(
            self._rows, self._a, _ROW0, self._step_cfg, ENV_ID, self._out
        )
        self._ib = info[0]
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(term[0]), bool(trunc[0]), self._info()

    # ------------------------------------------------------------------ rendering
    def _make_renderer(self):
        from .lateral_render import LateralRenderer

        assert self.model.true is not None  # LateralModel.__post_init__ fills it
        return LateralRenderer(
            self.model.true, self.constraints, render_fps=self.metadata["render_fps"]
        )

    def _draw(self, renderer) -> np.ndarray:
        return renderer.render_frame(self.scenario, self._x, self._aux, self._u, self.time)


_VALID_KWARGS = (
    "render_mode",
    "scenario",
    "v_x",
    "mu",
    "dt",
    "params",
    "nominal_params",
    "bounds",
    "preview_points",
    "preview_stride",
    "termination_multiple",
    "curvature_scale",
    "cost_cap",
    "violation_penalty",
    "max_substep",
)


# Parameter overrides the fuzzer draws, as factors of the Table 1 value (LateralParams has no
# documented ranges beyond > 0: half to twice the car's value covers light cars to vans).
_FUZZ_PARAM_SCALES = ("m", "I_z", "l_f", "l_r", "C_f", "C_r")


def fuzz_kwargs(rng: np.random.Generator) -> dict[str, Any]:
    """Random ``gym.make`` kwargs inside the documented ranges (benchmarks/fuzz_envs.py and the
    Hypothesis tests): speed, road μ, control period, preview, termination and cost settings,
    constraint-box overrides, parameter overrides (true and nominal apart) and a named or fully
    random road (piecewise-constant curvature up to 0.02 1/m, R = 50 m).  Every draw is inside
    the ranges the constructor checks; none is refused."""
    from ..models.lateral_params import LateralConstraints
    from ..models.road_path import RoadPath

    v_x = float(rng.uniform(5.0, 40.0))
    kw: dict[str, Any] = {
        "v_x": v_x,
        "mu": float(rng.uniform(0.1, 1.2)),
        "dt": float(rng.choice([0.005, 0.01, 0.025, 0.05, 0.1])),
        "preview_points": int(rng.integers(1, 61)),
        "preview_stride": int(rng.integers(1, 41)),
        "termination_multiple": float(rng.uniform(1.0, 25.0)),
        "curvature_scale": float(rng.uniform(0.0, 3.0)),
        "cost_cap": float(10 ** rng.uniform(-2, 3)),
        "violation_penalty": float(rng.uniform(0.0, 100.0)),
        "max_substep": float(10 ** rng.uniform(-3.3, -1.31)),
    }
    r = rng.uniform()
    if r < 0.6:
        kw["scenario"] = str(rng.choice(SCENARIOS))
    else:
        duration = float(rng.uniform(0.5, 40.0))
        n = int(rng.integers(1, 6))
        times = np.concatenate([[0.0], np.sort(rng.uniform(0.1, duration, n - 1))])
        times = np.unique(times)
        values = rng.uniform(-0.02, 0.02, times.size)
        path = RoadPath.piecewise_constant(
            times * v_x, values, (duration + 10.0) * v_x + float(rng.uniform(1.0, 50.0))
        )
        kw["scenario"] = LateralScenario("fuzz", path, duration, float(np.max(np.abs(values))))
    if rng.uniform() < 0.5:
        defaults = LateralConstraints(v_x=PAPER_SPEED)
        picks = rng.choice(len(_BOUND_KEYS), size=int(rng.integers(1, 4)), replace=False)
        kw["bounds"] = {
            _BOUND_KEYS[j]: float(getattr(defaults, _BOUND_KEYS[j]) * rng.uniform(0.3, 3.0))
            for j in picks
        }
    for key in ("params", "nominal_params"):
        if rng.uniform() < 0.4:
            picks = rng.choice(len(_FUZZ_PARAM_SCALES), size=int(rng.integers(1, 4)), replace=False)
            over: dict[str, float] = {
                _FUZZ_PARAM_SCALES[j]: float(
                    getattr(LateralParams(), _FUZZ_PARAM_SCALES[j]) * rng.uniform(0.5, 2.0)
                )
                for j in picks
            }
            if rng.uniform() < 0.3:
                over["C_tire"] = float(rng.uniform(1.01, 1.99))
                over["E_tire"] = float(rng.uniform(-5.0, 1.0))
            kw[key] = over
    return kw

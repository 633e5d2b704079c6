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

## Version history

* v0: first release.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium import spaces

from ..models import lateral as lm
from ..models.lateral_params import PAPER_SPEED, STATE_NAMES, LateralConstraints, LateralParams
from ..models.road_path import curvature_at, mean_curvature_grid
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

__all__ = ["LateralTrackingEnv", "OBS_NAMES", "OBS_INDEX", "PAPER_Q", "PAPER_R", "ENV_ID"]

ENV_ID = "LateralTracking-v0"
#: Stage weights (spec §3.1), order [e_y, v_y, e_ψ, ψ̇, δ]; R on δ̇.
PAPER_Q = np.array([40.0, 1.0, 1.0, 1.0, 20.0])
PAPER_R = 2.0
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
_AUX = {name: i for i, name in enumerate(lm.AUX_NAMES)}
_CONSTRAINED = STATE_NAMES  # e_y, v_y, e_psi, yaw_rate, delta (+ delta_rate, the input)


def _obs_layout(points: int) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    rows = list(_STATE_OBS) + [(f"gamma_preview_{j}", -0.2, 0.2) for j in range(1, points + 1)]
    return (
        tuple(r[0] for r in rows),
        np.array([r[1] for r in rows], np.float32),
        np.array([r[2] for r in rows], np.float32),
    )


OBS_NAMES, _, _ = _obs_layout(20)
OBS_INDEX = {name: i for i, name in enumerate(OBS_NAMES)}


_INFO_KEYS = (
    "t",
    "s",
    "gamma",
    *(f"{n}{suffix}" for n in _CONSTRAINED for suffix in ("", "_bound", "_violated")),
    "delta_rate",
    "delta_rate_bound",
    "delta_rate_violated",
    "a_y",
    "a_y_paper",
    "a_y_bound",
    "a_y_violated",
    "constraint_violated",
    "max_constraint_ratio",
    "sat_f",
    "sat_r",
    "alpha_r",
    "stage_cost",
    "off_track",
    "spin",
    "outside_guarantee",
    "action_clipped",
    "action_clipped_total",
    "obs_clipped",
)
_II = {k: i for i, k in enumerate(_INFO_KEYS)}
_I_T, _I_S, _I_GAMMA = _II["t"], _II["s"], _II["gamma"]
_I_DR, _I_DR_BOUND, _I_DR_VIOL = (
    _II["delta_rate"],
    _II["delta_rate_bound"],
    _II["delta_rate_violated"],
)
_I_AY, _I_AYP, _I_AYB, _I_AYV = _II["a_y"], _II["a_y_paper"], _II["a_y_bound"], _II["a_y_violated"]
_I_VIOL, _I_RATIO, _I_COST = (
    _II["constraint_violated"],
    _II["max_constraint_ratio"],
    _II["stage_cost"],
)
_I_SATF, _I_SATR, _I_ALPHAR = _II["sat_f"], _II["sat_r"], _II["alpha_r"]
_I_OFF, _I_SPIN = _II["off_track"], _II["spin"]
_I_OUTSIDE, _I_CLIP = _II["outside_guarantee"], _II["action_clipped"]
_I_CLIP_TOTAL, _I_OBSCLIP = _II["action_clipped_total"], _II["obs_clipped"]
_I_X0 = _II["e_y"]
_A_AY, _A_SATF, _A_SATR, _A_ALPHAR = _AUX["a_y"], _AUX["sat_f"], _AUX["sat_r"], _AUX["alpha_r"]
_Q0, _Q1, _Q2, _Q3, _Q4 = (float(q) for q in PAPER_Q)


@numba.njit(cache=True)
def _observe_kernel(
    x,
    u,
    vx,
    p,
    seg_s,
    seg_k,
    seg_dk,
    ds,
    xmax,
    lo,
    hi,
    term_ey,
    alpha_r_peak,
    ay_max,
    dx,
    aux,
    pv,
    obs,
    ib,
):
    """Plant outputs, preview, clipped observation and the info numbers at state ``x``."""
    gamma = curvature_at(seg_s, seg_k, seg_dk, x[5])
    lm._deriv(x, u, gamma, vx, p, dx, aux)
    mean_curvature_grid(seg_s, seg_k, seg_dk, x[5], ds, pv.shape[0], pv)
    nclip = 0
    for i in range(obs.shape[0]):
        if i < 5:
            v = x[i]
        elif i == 5:
            v = gamma
        else:
            v = pv[i - 6]
        if v < lo[i]:
            obs[i] = lo[i]
            nclip += 1
        elif v > hi[i]:
            obs[i] = hi[i]
            nclip += 1
        else:
            obs[i] = v
    ib[_I_S] = x[5]
    ib[_I_GAMMA] = gamma
    ratio = 0.0
    for i in range(5):
        r = abs(x[i]) / xmax[i]
        if r > ratio:
            ratio = r
        ib[_I_X0 + 3 * i] = x[i]
        ib[_I_X0 + 3 * i + 1] = xmax[i]
        ib[_I_X0 + 3 * i + 2] = 1.0 if r > 1.0 else 0.0
    ib[_I_DR] = u
    ay = aux[_A_AY]
    ib[_I_AY] = ay
    ib[_I_AYP] = vx * x[3]
    ib[_I_AYB] = ay_max
    ib[_I_AYV] = 1.0 if abs(ay) > ay_max else 0.0
    ib[_I_VIOL] = 1.0 if ratio > 1.0 else 0.0
    ib[_I_RATIO] = ratio
    ib[_I_SATF] = aux[_A_SATF]
    ib[_I_SATR] = aux[_A_SATR]
    ib[_I_ALPHAR] = aux[_A_ALPHAR]
    cost = (
        _Q0 * x[0] * x[0]
        + _Q1 * x[1] * x[1]
        + _Q2 * x[2] * x[2]
        + _Q3 * x[3] * x[3]
        + _Q4 * x[4] * x[4]
        + PAPER_R * u * u
    )
    for i in range(6):
        if not math.isfinite(x[i]):
            cost = math.nan
    ib[_I_COST] = cost
    ib[_I_OFF] = 1.0 if abs(x[0]) > term_ey else 0.0
    ib[_I_SPIN] = 1.0 if (abs(aux[_A_ALPHAR]) > alpha_r_peak or abs(x[2]) > 0.5 * math.pi) else 0.0
    ib[_I_OBSCLIP] = nclip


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
        self._renderer = None
        self._x = np.zeros(lm.N_STATES)
        self._aux = np.zeros(lm.N_AUX)
        self._dx = np.zeros(lm.N_STATES)
        self._pv = np.zeros(self.preview_points)
        self._obs_buf = np.zeros(6 + self.preview_points, np.float32)
        self._ib = np.zeros(len(_INFO_KEYS))
        self._term_ey = self.termination_multiple * self.constraints.e_y_max
        self._clipped_total = 0
        self._u = 0.0
        self._k = 0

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
    def _observe(self, n_clipped: int) -> np.ndarray:
        """Fill the observation and the info buffer from the current state (one compiled call)."""
        _observe_kernel(
            self._x,
            self._u,
            self.v_x,
            self._P,
            *self._arrays,
            self.v_x * self.dt * self.preview_stride,
            self._xmax,
            self._obs_low,
            self._obs_high,
            self._term_ey,
            self._alpha_r_peak,
            self.constraints.a_y_max,
            self._dx,
            self._aux,
            self._pv,
            self._obs_buf,
            self._ib,
        )
        ib = self._ib
        ib[_I_T] = self._k * self.dt
        ib[_I_DR_BOUND] = self.delta_rate_max
        ib[_I_DR_VIOL] = float(n_clipped > 0)
        assert self.scenario is not None  # reset() sets it before any observation
        ib[_I_OUTSIDE] = float(self.scenario.outside_guarantee)
        ib[_I_CLIP] = float(n_clipped)
        ib[_I_CLIP_TOTAL] = float(self._clipped_total)
        return self._obs_buf.copy()

    def _info(self) -> dict[str, float]:
        return dict(zip(_INFO_KEYS, self._ib.tolist(), strict=True))

    @property
    def _gamma(self) -> float:
        return float(self._ib[_I_GAMMA])

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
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
        self._max_steps = episode_steps(ENV_ID, self.scenario.duration, self.dt)
        self._x = np.zeros(lm.N_STATES)
        if options and "state" in options:
            x0 = np.asarray(options["state"], dtype=float).ravel()
            require(
                ENV_ID,
                x0.shape == (5,) and bool(np.all(np.isfinite(x0))),
                f"reset option 'state' must be 5 finite numbers [e_y, v_y, e_psi, yaw_rate, delta], got {options['state']!r}",
            )
            self._x[:5] = x0
        self._u = 0.0
        self._k = 0
        self._clipped_total = 0
        obs = self._observe(0)
        if self.render_mode == "human":
            self.render()
        return obs, self._info()

    def step(self, action):
        if self.scenario is None:
            raise RuntimeError(f"{ENV_ID}: call reset() before step()")
        # Fast path for the common case (a finite (1,) array); everything else, and every error
        # message, goes through the shared validation.
        if type(action) is np.ndarray and action.shape == (1,) and math.isfinite(action[0]):
            a0 = float(action[0])
            n_clipped = int(a0 > 1.0 or a0 < -1.0)
            a0 = 1.0 if a0 > 1.0 else (-1.0 if a0 < -1.0 else a0)
        else:
            a, n_clipped = check_action(ENV_ID, action, (1,))
            a0 = float(a[0])
        self._clipped_total += n_clipped
        self._u = a0 * self.delta_rate_max
        lm._step_one(self._x, self._u, self.v_x, self._P, *self._arrays, self._h, self._nsub)
        self._k += 1
        obs = self._observe(n_clipped)
        ib = self._ib
        if not math.isfinite(ib[_I_COST]):
            raise FloatingPointError(
                f"{ENV_ID}: plant state became non-finite at t = {self.time:.3f} s: {self._x}"
            )
        reward = (
            -min(ib[_I_COST] / self.cost_ref, self.cost_cap) - self.violation_penalty * ib[_I_VIOL]
        )
        terminated = bool(ib[_I_OFF] or ib[_I_SPIN])
        truncated = (not terminated) and self._k >= self.max_steps
        if terminated:
            remaining = max(self.max_steps - self._k, 0)
            reward -= (self.cost_cap + self.violation_penalty) * remaining
        info = self._info()
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), terminated, bool(truncated), info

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

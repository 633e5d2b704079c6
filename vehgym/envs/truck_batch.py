"""Native batched ``TruckRollover-v0``: all sub-envs in one array step (``gym.make_vec(...,
vectorization_mode="vector_entry_point")``).

Each sub-env keeps a single :class:`~vehgym.envs.truck_rollover.TruckRolloverEnv` for what only
happens at a reset (argument validation, the scenario draw from its own generator, parameter
randomization, the precomputed signal grids, the initial observation and info), so a sub-env
starts exactly as a single env with the same seed does.  Every step then runs batched: one
compiled RK4 call over all active sub-envs, and the observation, stage cost, reward,
termination, truncation and ``info`` as array expressions of the single env's definitions
(`truck_rollover.py` module docstring).  ``tests/test_vector_envs.py`` checks that N sub-envs
equal N single envs, step for step, across autoresets.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ..models import truck as tm
from ._batch import BatchedVectorEnv
from .truck_rollover import _AUX, ENV_ID, TruckRolloverEnv

__all__ = ["TruckRolloverBatch", "TruckRolloverVectorEnv"]

_INFO_KEYS: tuple[str, ...] = (
    "t",
    "ltr",
    "ltr_force",
    "lateral_error",
    "y",
    "y_ref",
    "yaw_rate",
    "yaw_rate_limit",
    "a_y",
    "roll_angle",
    "speed",
    "delta_f",
    "delta_r",
    "brake_torque_rl",
    "brake_torque_rr",
    "wheel_lift_fl",
    "wheel_lift_fr",
    "wheel_lift_rl",
    "wheel_lift_rr",
    "side_lifted",
    "lift_time",
    "rollover",
    "road_departure",
    "stalled",
    "action_clipped",
    "action_clipped_total",
    "obs_clipped",
    "stage_cost",
)


class TruckRolloverBatch:
    """:class:`~vehgym.envs._batch.BatchCore` of ``TruckRollover-v0`` (``num_envs`` sub-envs)."""

    env_id = ENV_ID

    def __init__(
        self, num_envs: int, max_episode_steps: int | None = None, **env_kwargs: Any
    ) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"{ENV_ID}: num_envs must be an int >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (
            not isinstance(max_episode_steps, int) or max_episode_steps < 1
        ):
            raise ValueError(
                f"{ENV_ID}: max_episode_steps must be an int >= 1 or None, got {max_episode_steps!r}"
            )
        # gym.make's TimeLimit for single envs; the vector env truncates at it itself
        self._time_limit = max_episode_steps
        self.num_envs = n = num_envs
        self._rows = [TruckRolloverEnv(**env_kwargs) for _ in range(n)]
        e = self._rows[0]
        self.single_observation_space = e.observation_space
        self.single_action_space = e.action_space
        self.reset_info_keys: tuple[str, ...] = _INFO_KEYS
        self.dt, self._h, self._nsub = e.dt, e._h, e._nsub
        self.cost = e.cost
        self._stride, self._points = e.preview_stride, e.preview_points
        self._obs_low, self._obs_high = e._obs_low, e._obs_high
        self._nominal = e.model.nominal
        self._delta_r_max, self._brake_max = e.delta_r_max, e.brake_torque_max
        self._lift_limit, self._max_lat = e.rollover_lift_time, e.max_lateral_error
        n_obs = len(e.obs_names)
        self._X = np.zeros((n, tm.N_STATES))
        self._U = np.zeros((n, 3))
        self._AUX = np.zeros((n, tm.N_AUX))
        self._P = np.zeros((n, len(e.base_params.to_array())))
        self._true = np.zeros((n, 4))  # mu, g, v_min, r_w of each sub-env's true parameters
        self._D = np.zeros((n, 1, 4))  # disturbance grids, padded to the longest episode
        self._YREF = np.zeros((n, 1))
        self._DF = np.zeros((n, 1))
        self._K = np.zeros(n, dtype=np.int64)
        self._max_steps = np.zeros(n, dtype=np.int64)  # scenario steps (termination charge)
        self._trunc_steps = np.zeros(n, dtype=np.int64)  # scenario end or time limit
        self._prev = np.zeros((n, 3))
        self._lift = np.zeros(n)
        self._clipped_total = np.zeros(n)
        self._obs = np.zeros((n, n_obs), dtype=np.float32)
        self._info = {k: np.zeros(n) for k in _INFO_KEYS}

    # ------------------------------------------------------------------ reset (per sub-env)
    def _fit_grids(self, length: int) -> None:
        if length <= self._D.shape[1]:
            return
        pad = length - self._D.shape[1]
        self._D = np.pad(self._D, ((0, 0), (0, pad), (0, 0)), mode="edge")
        self._YREF = np.pad(self._YREF, ((0, 0), (0, pad)), mode="edge")
        self._DF = np.pad(self._DF, ((0, 0), (0, pad)), mode="edge")

    def reset_rows(
        self, rows: np.ndarray, seeds: Sequence[int | None], options: dict | None
    ) -> None:
        for i, seed in zip(rows, seeds, strict=True):
            env = self._rows[i]
            obs, info = env.reset(seed=seed, options=options)
            self._fit_grids(len(env._t_grid))
            m = len(env._t_grid)
            self._D[i, :m] = env._d_grid
            self._D[i, m:] = env._d_grid[-1]
            self._YREF[i, :m], self._YREF[i, m:] = env._yref_grid, env._yref_grid[-1]
            self._DF[i, :m], self._DF[i, m:] = env._df_grid, env._df_grid[-1]
            p = env._true_params
            self._P[i] = env._P[0]
            self._true[i] = (p.mu, p.g, p.v_min, p.r_w)
            self._X[i], self._U[i], self._AUX[i] = env._x[0], env._u[0], env._aux[0]
            self._K[i] = 0
            self._max_steps[i] = env.max_steps
            limit = env.max_steps if self._time_limit is None else self._time_limit
            self._trunc_steps[i] = min(env.max_steps, limit)
            self._prev[i] = 0.0
            self._lift[i] = 0.0
            self._clipped_total[i] = 0.0
            self._obs[i] = obs
            for k in _INFO_KEYS:
                self._info[k][i] = info[k]

    # ------------------------------------------------------------------ step (batched)
    def step_rows(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        full = rows.size == self.num_envs
        sel: Any = slice(None) if full else rows
        a = np.clip(actions, -1.0, 1.0)
        n_clipped = np.count_nonzero(a != actions, axis=1)
        brake = np.maximum(a[:, 1:], 0.0)
        u_new = np.column_stack(
            [
                a[:, 0] * self._delta_r_max,
                brake[:, 0] * self._brake_max,
                brake[:, 1] * self._brake_max,
            ]
        )
        du = u_new - self._U[sel]
        K = self._K[sel]
        X = np.ascontiguousarray(self._X[sel])
        D_now = self._D[rows, K]
        P = self._P if full else np.ascontiguousarray(self._P[sel])
        tm._rk4_batch(X, u_new, D_now, P, self._h, self._nsub)
        K = K + 1
        if not np.all(np.isfinite(X)):
            bad = rows[~np.isfinite(X).all(axis=1)]
            raise FloatingPointError(
                f"{ENV_ID} (vector): plant state became non-finite in sub-envs {bad.tolist()}"
            )
        D_next = self._D[rows, K]
        AUX = np.empty((rows.size, tm.N_AUX))
        tm._deriv_batch(X, u_new, D_next, P, np.empty_like(X), AUX)

        # observation (TruckRolloverEnv._obs)
        yref = self._YREF[rows, K]
        df = self._DF[rows, K]
        pv = K[:, None] + self._stride * np.arange(1, self._points + 1)[None, :]
        r2 = rows[:, None]
        vx = X[:, 0]
        nom = self._nominal
        prev = np.column_stack([a[:, 0], brake[:, 0], brake[:, 1]])
        base = np.column_stack(
            [
                vx,
                X[:, 1],
                X[:, 5],
                (X[:, 4] + np.pi) % (2 * np.pi) - np.pi,
                X[:, 6],
                X[:, 7],
                AUX[:, _AUX["a_y"]],
                AUX[:, _AUX["ltr_dynamic"]],
                X[:, 3] - yref,
                df,
                nom.mu * nom.g / np.maximum(np.abs(vx), nom.v_min),
                prev,
            ]
        )
        obs = np.concatenate(
            [base, self._YREF[r2, pv] - X[:, 3:4], self._DF[r2, pv]], axis=1
        ).astype(np.float32)
        clipped = np.clip(obs, self._obs_low, self._obs_high)
        obs_clipped = np.count_nonzero(clipped != obs, axis=1)

        # stage cost, reward, termination (TruckRolloverEnv.step, truck_cost.stage_cost)
        c = self.cost
        true = self._true[sel]
        r_w = true[:, 3]
        ltr = AUX[:, _AUX["ltr_dynamic"]]
        lat_err = X[:, 3] - yref
        over = np.abs(ltr) - c.ltr_band
        cost = (
            c.q_y * lat_err**2
            + c.q_ltr * ltr**2
            + c.r_delta_r * du[:, 0] ** 2
            + c.r_rho * ((du[:, 1] / r_w) ** 2 + (du[:, 2] / r_w) ** 2)
            + c.u_rho * ((u_new[:, 1] / r_w) ** 2 + (u_new[:, 2] / r_w) ** 2)
            + np.where(over > 0, c.band_weight * over * over, 0.0)
        )
        fz = AUX[:, 0:4]
        lifted = fz <= 0.0
        side = (lifted[:, 0] & lifted[:, 2]) | (lifted[:, 1] & lifted[:, 3])
        lift = np.where(side, self._lift[sel] + self.dt, 0.0)
        reward = -np.minimum(cost / c.cost_scale, c.cost_cap) - c.lift_penalty * side
        rollover = side & (lift >= self._lift_limit - 1e-9)
        departure = np.abs(lat_err) > self._max_lat
        stalled = X[:, 0] < 2.0
        terminated = rollover | departure | stalled
        max_steps = self._max_steps[sel]
        reward = reward - np.where(
            terminated, c.max_step_penalty * np.maximum(max_steps - K, 0), 0.0
        )
        truncated = ~terminated & (K >= self._trunc_steps[sel])

        # write back
        self._X[sel], self._U[sel], self._AUX[sel], self._K[sel] = X, u_new, AUX, K
        self._prev[sel], self._lift[sel] = prev, lift
        self._clipped_total[sel] += n_clipped
        self._obs[sel] = clipped
        info = self._info
        t = K * self.dt
        values = {
            "t": t,
            "ltr": ltr,
            "ltr_force": AUX[:, _AUX["ltr_force"]],
            "lateral_error": lat_err,
            "y": X[:, 3],
            "y_ref": yref,
            "yaw_rate": X[:, 5],
            "yaw_rate_limit": true[:, 0] * true[:, 1] / np.maximum(np.abs(vx), true[:, 2]),
            "a_y": AUX[:, _AUX["a_y"]],
            "roll_angle": X[:, 6],
            "speed": vx,
            "delta_f": df,
            "delta_r": u_new[:, 0],
            "brake_torque_rl": u_new[:, 1],
            "brake_torque_rr": u_new[:, 2],
            "wheel_lift_fl": lifted[:, 0],
            "wheel_lift_fr": lifted[:, 1],
            "wheel_lift_rl": lifted[:, 2],
            "wheel_lift_rr": lifted[:, 3],
            "side_lifted": side,
            "lift_time": lift,
            "rollover": rollover,
            "road_departure": departure,
            "stalled": stalled,
            "action_clipped": n_clipped,
            "action_clipped_total": self._clipped_total[sel],
            "obs_clipped": obs_clipped,
            "stage_cost": cost,
        }
        for k, v in values.items():
            info[k][sel] = v
        return reward, terminated, truncated

    def observations(self) -> np.ndarray:
        return self._obs.copy()

    def infos(self) -> dict[str, np.ndarray]:
        return {k: v.copy() for k, v in self._info.items()}


class TruckRolloverVectorEnv(BatchedVectorEnv):
    """``gym.make_vec("TruckRollover-v0", N, vectorization_mode="vector_entry_point",
    autoreset_mode=..., **env_kwargs)``: N sub-envs stepped as one batch (module docstring)."""

    def __init__(
        self,
        num_envs: int,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        super().__init__(TruckRolloverBatch(num_envs, **env_kwargs), autoreset_mode, render_mode)

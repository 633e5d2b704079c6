"""Native batched ``WheelSlip-v0``: all sub-envs in one array step (``gym.make_vec(...,
vectorization_mode="vector_entry_point")``).

Each sub-env keeps a single :class:`~vehgym.envs.wheel_slip.WheelSlipEnv` for what only happens
at a reset (argument validation, the scenario draw from its own generator, the road segments,
the ideal and locked-wheel distances, the initial observation and info), so a sub-env starts
exactly as a single env with the same seed does; its steps then run through the compiled step
kernel ``wheel_slip_step.step_rows`` that the single env also uses (road lookup, driver cap,
plant, observation, cost, termination, truncation and ``info``, one loop over all active
sub-envs).  With
``accel_noise > 0`` each sub-env's noise is drawn from its own generator, in the single env's
order.  ``tests/test_vector_envs.py`` checks that N sub-envs equal N single envs, step for step,
across autoresets.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ._batch import BatchedVectorEnv, check_batch_size
from .wheel_slip import ENV_ID, WheelSlipEnv
from .wheel_slip_step import TERMINAL_KEYS, WheelSlipRows, info_keys, step_rows

__all__ = ["WheelSlipBatch", "WheelSlipVectorEnv"]


class WheelSlipBatch:
    """:class:`~vehgym.envs._batch.BatchCore` of ``WheelSlip-v0`` (``num_envs`` sub-envs)."""

    env_id = ENV_ID

    def __init__(
        self, num_envs: int, max_episode_steps: int | None = None, **env_kwargs: Any
    ) -> None:
        check_batch_size(ENV_ID, num_envs, max_episode_steps)
        self._time_limit = max_episode_steps  # gym.make's TimeLimit, applied here
        self.num_envs = n = num_envs
        self._envs = [WheelSlipEnv(**env_kwargs) for _ in range(n)]
        e = self._envs[0]
        self.single_observation_space = e.observation_space
        self.single_action_space = e.action_space
        self._keys = info_keys(e.wheel_suffixes)
        self.reset_info_keys: tuple[str, ...] = tuple(
            k for k in self._keys if k not in TERMINAL_KEYS
        )
        self._terminal_cols = [self._keys.index(k) for k in TERMINAL_KEYS]
        self._cfg = e._step_cfg
        self._noise = float(getattr(e, "accel_noise", 0.0))
        self._rows = WheelSlipRows.zeros(n, e.n_wheels, e._rows.PT.shape[-1])
        self._obs = np.zeros((n, len(e.obs_names)), dtype=np.float32)
        self._info = np.zeros((n, len(self._keys)))
        self._stopped = np.zeros(n, dtype=bool)  # rows whose last step stopped (terminal info)

    def reset_rows(
        self, rows: np.ndarray, seeds: Sequence[int | None], options: dict | None
    ) -> None:
        for i, seed in zip(rows, seeds, strict=True):
            env = self._envs[i]
            obs, info = env.reset(seed=seed, options=options)
            self._rows.copy_row(i, env._rows, 0)
            if self._time_limit is not None:
                self._rows.TRUNC_STEPS[i] = min(env._max_steps, self._time_limit)
            self._obs[i] = obs
            self._info[i] = [info.get(k, np.nan) for k in self._keys]
            self._stopped[i] = False

    def step_rows(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        noise = None
        if self._noise > 0.0:  # each sub-env's accelerometer noise from its own generator
            noise = np.array(
                [self._noise * float(self._envs[i].np_random.standard_normal()) for i in rows]
            )
        obs, info, reward, terminated, truncated = step_rows(
            self._rows,
            actions,
            rows.astype(np.int64),
            self._cfg,
            len(self._keys),
            f"{ENV_ID} (vector)",
            noise,
        )
        self._obs[rows] = obs
        self._info[rows] = info
        self._stopped[rows] = terminated
        return reward, terminated, truncated

    def observations(self) -> np.ndarray:
        return self._obs.copy()

    def infos(self) -> dict[str, np.ndarray]:
        return {k: self._info[:, c].copy() for c, k in enumerate(self._keys)}

    def info_masks(self) -> dict[str, np.ndarray]:
        """The stopping entries exist only for sub-envs that stopped at this step."""
        return {k: self._stopped.copy() for k in TERMINAL_KEYS}


class WheelSlipVectorEnv(BatchedVectorEnv):
    """``gym.make_vec("WheelSlip-v0", N, vectorization_mode="vector_entry_point",
    autoreset_mode=..., **env_kwargs)``: N sub-envs stepped as one batch (module docstring)."""

    def __init__(
        self,
        num_envs: int,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        super().__init__(WheelSlipBatch(num_envs, **env_kwargs), autoreset_mode, render_mode)

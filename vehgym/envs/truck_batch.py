"""Native batched ``TruckRollover-v0``: all sub-envs in one array step (``gym.make_vec(...,
vectorization_mode="vector_entry_point")``).

Each sub-env keeps a single :class:`~vehgym.envs.truck_rollover.TruckRolloverEnv` for what only
happens at a reset (argument validation, the scenario draw from its own generator, parameter
randomization, the precomputed signal grids, the initial observation and info), so a sub-env
starts exactly as a single env with the same seed does.  Every step then runs all active
sub-envs through the compiled step kernel the single env also uses (``truck_step.py``: plant,
observation, cost, reward, termination, truncation and ``info`` in one loop over rows).
``tests/test_vector_envs.py`` checks that N sub-envs equal N single envs, step for step, across
autoresets.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ._batch import BatchedVectorEnv, check_batch_size
from .truck_rollover import ENV_ID, TruckRolloverEnv
from .truck_step import INFO_KEYS, TruckRows, step_rows

__all__ = ["TruckRolloverBatch", "TruckRolloverVectorEnv"]


class TruckRolloverBatch:
    """:class:`~vehgym.envs._batch.BatchCore` of ``TruckRollover-v0`` (``num_envs`` sub-envs)."""

    env_id = ENV_ID

    def __init__(
        self, num_envs: int, max_episode_steps: int | None = None, **env_kwargs: Any
    ) -> None:
        check_batch_size(ENV_ID, num_envs, max_episode_steps)
        # gym.make's TimeLimit for single envs; the vector env truncates at it itself
        self._time_limit = max_episode_steps
        self.num_envs = n = num_envs
        self._envs = [TruckRolloverEnv(**env_kwargs) for _ in range(n)]
        e = self._envs[0]
        self.single_observation_space = e.observation_space
        self.single_action_space = e.action_space
        self.reset_info_keys: tuple[str, ...] = INFO_KEYS
        self._cfg = e._step_cfg
        self._rows = TruckRows.zeros(n)
        self._obs = np.zeros((n, len(e.obs_names)), dtype=np.float32)
        self._info = np.zeros((n, len(INFO_KEYS)))

    def reset_rows(
        self, rows: np.ndarray, seeds: Sequence[int | None], options: dict | None
    ) -> None:
        for i, seed in zip(rows, seeds, strict=True):
            env = self._envs[i]
            obs, info = env.reset(seed=seed, options=options)
            self._rows.copy_row(i, env._rows, 0)
            if self._time_limit is not None:
                self._rows.TRUNC_STEPS[i] = min(env.max_steps, self._time_limit)
            self._obs[i] = obs
            self._info[i] = [info[k] for k in INFO_KEYS]

    def step_rows(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        obs, info, reward, terminated, truncated = step_rows(
            self._rows, actions, rows.astype(np.int64), self._cfg, f"{ENV_ID} (vector)"
        )
        self._obs[rows] = obs
        if self._envs[0]._noisy:  # every sub-env has the same kwargs: noisy all or none
            for i in rows:  # sensor noise (issue 12) from each sub-env's own generator
                self._obs[i] = self._envs[i].add_sensor_noise(self._obs[i])
        self._info[rows] = info
        return reward, terminated, truncated

    def observations(self) -> np.ndarray:
        return self._obs.copy()

    def infos(self) -> dict[str, np.ndarray]:
        return {k: self._info[:, c].copy() for c, k in enumerate(INFO_KEYS)}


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

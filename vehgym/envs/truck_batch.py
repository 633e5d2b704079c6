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

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ._batch import BatchedVectorEnv, RowEnvBatch
from .truck_rollover import ENV_ID, TruckRolloverEnv
from .truck_step import INFO_KEYS, TruckRows, step_rows

__all__ = ["TruckRolloverBatch", "TruckRolloverVectorEnv"]


class TruckRolloverBatch(RowEnvBatch):
    """:class:`~vehgym.envs._batch.BatchCore` of ``TruckRollover-v0`` (``num_envs`` sub-envs)."""

    env_id = ENV_ID
    env_cls = TruckRolloverEnv

    def _make_rows(self, env: TruckRolloverEnv, n: int) -> TruckRows:
        return TruckRows.zeros(n)

    def _info_keys(self, env: TruckRolloverEnv) -> tuple[str, ...]:
        return INFO_KEYS

    def _reset_info_column(self, env: TruckRolloverEnv, info: dict[str, Any]) -> np.ndarray:
        return (
            env._reset_cols
        )  # the reset's info columns, in INFO_KEYS order (truck_rollover.reset)

    def _kernel(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        out = step_rows(self._rows, actions, rows, self._cfg, f"{ENV_ID} (vector)")
        if self._envs[0]._noisy:  # every sub-env has the same kwargs: noisy all or none
            obs = out[0]
            for j, i in enumerate(rows):  # sensor noise (issue 12) from each sub-env's generator
                obs[j] = self._envs[i].add_sensor_noise(obs[j])
        return out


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

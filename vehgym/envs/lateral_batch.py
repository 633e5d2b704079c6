"""Native batched ``LateralTracking-v0``: all sub-envs in one array step (``gym.make_vec(...,
vectorization_mode="vector_entry_point")``).

Each sub-env keeps a single :class:`~vehgym.envs.lateral_tracking.LateralTrackingEnv` for what
only happens at a reset (argument validation, the road drawn from its own generator, the
initial state option, the initial observation and info), so a sub-env starts exactly as a single
env with the same seed does; every step then runs all active sub-envs through the compiled step
kernel the single env also uses (``lateral_step.py``: action clipping, plant, observation with
the curvature preview of each sub-env's own road, reward, termination, truncation and ``info``
in one loop over rows).  ``tests/test_vector_envs.py`` checks that N sub-envs equal N single
envs, step for step, across autoresets.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ._batch import BatchedVectorEnv, RowEnvBatch
from .lateral_step import INFO_KEYS, LateralRows, step_rows
from .lateral_tracking import ENV_ID, LateralTrackingEnv

__all__ = ["LateralTrackingBatch", "LateralTrackingVectorEnv"]


class LateralTrackingBatch(RowEnvBatch):
    """:class:`~vehgym.envs._batch.BatchCore` of ``LateralTracking-v0`` (``num_envs``
    sub-envs)."""

    env_id = ENV_ID
    env_cls = LateralTrackingEnv

    def _make_rows(self, env: LateralTrackingEnv, n: int) -> LateralRows:
        return LateralRows.zeros(n)

    def _info_keys(self, env: LateralTrackingEnv) -> tuple[str, ...]:
        return INFO_KEYS

    def _reset_env(
        self, env: LateralTrackingEnv, seed: int | None, options: dict | None
    ) -> tuple[np.ndarray, None]:
        return env._start(seed, options), None  # reset() without its info dict

    def _reset_info_column(self, env: LateralTrackingEnv, info: Any) -> np.ndarray:
        return env._ib  # the reset's info columns, in INFO_KEYS order (its _observe at reset)

    def _kernel(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        return step_rows(self._rows, actions, rows, self._cfg, f"{ENV_ID} (vector)")


class LateralTrackingVectorEnv(BatchedVectorEnv):
    """``gym.make_vec("LateralTracking-v0", N, vectorization_mode="vector_entry_point",
    autoreset_mode=..., **env_kwargs)``: N sub-envs stepped as one batch (module docstring)."""

    def __init__(
        self,
        num_envs: int,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        super().__init__(LateralTrackingBatch(num_envs, **env_kwargs), autoreset_mode, render_mode)

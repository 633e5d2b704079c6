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

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ._batch import BatchedVectorEnv, RowEnvBatch
from .wheel_slip import ENV_ID, WheelSlipEnv
from .wheel_slip_step import TERMINAL_KEYS, WheelSlipRows, info_keys, step_rows

__all__ = ["WheelSlipBatch", "WheelSlipVectorEnv"]


class WheelSlipBatch(RowEnvBatch):
    """:class:`~vehgym.envs._batch.BatchCore` of ``WheelSlip-v0`` (``num_envs`` sub-envs); the
    stopping entries (``TERMINAL_KEYS``) exist only for sub-envs that stopped at this step."""

    env_id = ENV_ID
    terminal_info_keys = TERMINAL_KEYS
    env_cls = WheelSlipEnv

    def _make_env(self, **env_kwargs: Any) -> WheelSlipEnv:
        env = super()._make_env(**env_kwargs)
        self._noise = float(getattr(env, "accel_noise", 0.0))
        return env

    def _make_rows(self, env: WheelSlipEnv, n: int) -> WheelSlipRows:
        return WheelSlipRows.zeros(n, env.n_wheels, env._rows.PT.shape[-1])

    def _info_keys(self, env: WheelSlipEnv) -> tuple[str, ...]:
        return info_keys(env.wheel_suffixes)

    def _kernel(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        noise = None
        if self._noise > 0.0:  # each sub-env's accelerometer noise from its own generator
            noise = np.array(
                [self._noise * float(self._envs[i].np_random.standard_normal()) for i in rows]
            )
        return step_rows(
            self._rows,
            actions,
            rows,
            self._cfg,
            len(self.info_keys),
            f"{ENV_ID} (vector)",
            noise,
        )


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

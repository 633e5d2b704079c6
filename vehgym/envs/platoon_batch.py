"""Native batched ``Platoon-v0``: all sub-envs in one array step (``gym.make_vec(...,
vectorization_mode="vector_entry_point")``).

A sub-env is a whole platoon; its row in the kernel holds all ``n_vehicles`` vehicles.  Each
sub-env keeps a single :class:`~vehgym.envs.platoon.PlatoonEnv` for what only happens at a
reset (argument validation, the scenario draw from its own generator: τ, μ, spacing policy,
gaps, leader profile, layout; the leader's precomputed grid; the initial observation and info),
so a sub-env starts exactly as a single env with the same seed does; every step then runs all
active sub-envs through the compiled step kernel the single env also uses
(``platoon_step.py``: action map, plant of every vehicle, prescribed leader, observation, stage
cost, collision and road-departure checks, reward, termination, truncation and ``info``, in one
loop over rows).  ``tests/test_vector_envs.py`` checks that N sub-envs equal N single envs,
step for step, across autoresets.

**What batches**: the sub-envs share the env kwargs, so they share the observation and action
spaces — the same ``n_vehicles`` and the same scenario *kind* (string: the leader is
prescribed and the followers are controlled; formation: every vehicle is controlled and
steers) — and the same ``dt``.  Within that, every sub-env draws its own scenario (a
``"random"`` or ``"formation-random"`` family member, with its own τ, μ, spacing policy,
gaps, leader profile and duration).  A reset option ``scenario`` of another kind or size is
refused by the sub-env's own reset (``ValueError``: it would not fit the spaces), and so is a
sub-env table of another platoon size.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ._batch import BatchedVectorEnv, RowEnvBatch
from .platoon import ENV_ID, PlatoonEnv
from .platoon_step import PlatoonRows, step_rows

__all__ = ["PlatoonBatch", "PlatoonVectorEnv"]


class PlatoonBatch(RowEnvBatch):
    """:class:`~vehgym.envs._batch.BatchCore` of ``Platoon-v0`` (``num_envs`` platoons of the
    same size and scenario kind; see the module docstring)."""

    env_id = ENV_ID
    env_cls = PlatoonEnv

    def _make_rows(self, env: PlatoonEnv, n: int) -> PlatoonRows:
        self.n_vehicles = env.n_vehicles
        self.kind = env.kind
        return PlatoonRows.zeros(n, env.n_vehicles)

    def _info_keys(self, env: PlatoonEnv) -> tuple[str, ...]:
        return env._info_keys

    def _reset_info_column(self, env: PlatoonEnv, info: dict[str, Any]) -> np.ndarray:
        return env._reset_cols  # the reset's info columns, in env._info_keys order (platoon.reset)

    def _kernel(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        return step_rows(self._rows, actions, rows, self._cfg, f"{ENV_ID} (vector)")


class PlatoonVectorEnv(BatchedVectorEnv):
    """``gym.make_vec("Platoon-v0", N, vectorization_mode="vector_entry_point",
    autoreset_mode=..., **env_kwargs)``: N platoons stepped as one batch (module docstring)."""

    def __init__(
        self,
        num_envs: int,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        super().__init__(PlatoonBatch(num_envs, **env_kwargs), autoreset_mode, render_mode)

    def set_difficulty(self, difficulty: float) -> None:
        """Curriculum scale d in [0, 1] of the ``"random"`` family for every sub-env, used from
        each sub-env's next reset (:meth:`~vehgym.envs.platoon.PlatoonEnv.set_difficulty`,
        checked there; train.py's ``curriculum`` and SB3's ``env_method`` call this)."""
        self.call("set_difficulty", difficulty)

    @property
    def difficulty(self) -> float | tuple[float, ...]:
        """The sub-envs' curriculum scale (one float when they agree, else one per sub-env)."""
        values = self.get_attr("difficulty")
        return values[0] if len(set(values)) == 1 else values

"""A Stable-Baselines3 ``VecEnv`` over a Gymnasium ``VectorEnv`` (vehgym's native batched envs).

SB3 drives its own vector-env interface (``step_async``/``step_wait``, a list of per-env info
dicts, same-step autoreset with ``info["terminal_observation"]``).  :class:`GymnasiumVecEnv`
adapts any Gymnasium 1.x ``VectorEnv`` built with ``autoreset_mode=SAME_STEP`` to it, so
``train.py --vec-env native`` trains on ``gym.make_vec(id, n, vectorization_mode=
"vector_entry_point", autoreset_mode=SAME_STEP)`` with one array step for all sub-envs::

    from gymnasium.vector import AutoresetMode
    venv = gym.make_vec("TruckRollover-v0", 64, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP)
    model = PPO("MlpPolicy", VecMonitor(GymnasiumVecEnv(venv)))

Per-env info dicts carry only what SB3 reads (``terminal_observation``,
``TimeLimit.truncated``) plus the ``info_keywords`` asked for (e.g. for ``VecMonitor``), since
building every entry for every sub-env each step would cost more than the step itself.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

__all__ = ["GymnasiumVecEnv"]


class GymnasiumVecEnv(VecEnv):
    """SB3 ``VecEnv`` view of a same-step-autoreset Gymnasium ``VectorEnv``."""

    def __init__(self, venv: gym.vector.VectorEnv, info_keywords: Iterable[str] = ()) -> None:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                "GymnasiumVecEnv needs a VectorEnv with autoreset_mode=AutoresetMode.SAME_STEP "
                f"(SB3's convention), got {mode!r}"
            )
        self.venv = venv
        self.info_keywords = tuple(info_keywords)
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and self._options[0] else None
        # VectorEnv.reset accepts a seed per sub-env (its annotation says int only)
        obs, _ = self.venv.reset(seed=seeds, options=options)  # type: ignore[arg-type]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        assert self._actions is not None, "step_async() first"
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for k in self.info_keywords:
            if k in info:
                for i in np.flatnonzero(info.get("_" + k, np.ones(self.num_envs, bool))):
                    infos[i][k] = info[k][i]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # Attribute access: the sub-envs live inside one batched core, so attributes are the
    # vector env's own (the same value for every index).
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

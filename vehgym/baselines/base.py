"""The controller protocol every acting thing in vehgym follows (DESIGN "Controllers").

``reset(env)`` binds a controller to the env's *nominal* model and scenario (never the true
parameters) for one episode, after ``env.reset()``; ``predict`` has the Stable-Baselines3
signature, so SB3 models and model-based controllers run through the same evaluation code;
``stats`` returns plain numbers.

Misuse is answered here, once, for every controller (docs/bad-input.md):

* ``reset(x)`` with something that is not a Gymnasium env, or an env of another id than the
  controller's :attr:`Controller.env_ids`: ``ValueError`` naming what was expected;
* ``predict`` before ``reset(env)``, or before the env's own ``reset()``, or (for designs built
  from the episode's scenario, :attr:`Controller.needs_reset_env`) after a ``reset(env)`` that
  came before the env's ``reset()``: ``RuntimeError`` saying the order;
* an observation of the wrong shape, non-numeric or with NaN/inf entries: ``ValueError`` naming
  the controller, the env and the offending entries (by observation name), before any law runs.

:func:`env_id_of` resolves an env's id from its spec (``gym.make``) or, for an env built
directly (``TruckRolloverEnv()``), from the class's ``ENV_ID``.
"""

from __future__ import annotations

import time
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

__all__ = ["Policy", "Controller", "ZeroController", "env_id_of", "unwrap_env"]


@runtime_checkable
class Policy(Protocol):
    """Anything with SB3's ``predict`` (an SB3 model satisfies this)."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


def unwrap_env(env: Any, who: str = "controller") -> gym.Env:
    """``env.unwrapped`` of a Gymnasium env or wrapper; ``ValueError`` for anything else.

    ``who`` names the caller in the message (e.g. ``"controller 'mpc'"``).
    """
    if (
        env is None
        or isinstance(env, str)
        or not isinstance(getattr(env, "unwrapped", None), gym.Env)
    ):
        raise ValueError(
            f"{who}: expected a Gymnasium env (from gym.make(...) or an env instance), "
            f"got {type(env).__name__} {env!r}"
        )
    return env.unwrapped


def env_id_of(env: Any) -> str | None:
    """The registered id of ``env``: its spec's id, else its class's ``ENV_ID`` (None if neither).

    An env built without ``gym.make`` (``TruckRolloverEnv()``) has no spec; vehgym envs carry
    their id as the class attribute ``ENV_ID`` for this case.
    """
    u = getattr(env, "unwrapped", env)
    spec = getattr(u, "spec", None)
    if spec is not None and getattr(spec, "id", None):
        return str(spec.id)
    env_id = getattr(type(u), "ENV_ID", None)
    return env_id if isinstance(env_id, str) else None


class Controller:
    """Base class: checks its inputs, times every ``predict`` call; subclasses implement ``act``.

    ``env_ids``: the env ids the controller is designed for (``None``: any env, e.g. the zero
    action).  ``act(obs)`` only ever sees a float64 observation of the bound env's observation
    shape with finite entries.
    """

    name = "controller"
    env_ids: tuple[str, ...] | None = None
    #: True for designs built from the episode's scenario (e.g. an MPC at the scenario speed):
    #: such a controller must be bound with reset(env) *after* env.reset().
    needs_reset_env = False

    def __init__(self) -> None:
        self._times: list[float] = []
        self._env: Any = None
        self.env_id: str | None = None
        self._bound_ready = False

    @property
    def env(self) -> Any:
        """The bound env (``env.unwrapped``); typed ``Any`` as each design reads its own env's
        attributes (``model.nominal``, ``scenario``, ``obs_index``, ``dt``)."""
        if self._env is None:
            raise RuntimeError(
                f"controller {self.name!r}: call reset(env) after env.reset() before using it "
                "(vehgym.baselines.make(name, env) does it)"
            )
        return self._env

    def reset(self, env: Any) -> None:
        """Bind to ``env`` (a Gymnasium env or wrapper) for a new episode, after ``env.reset()``."""
        u = unwrap_env(env, f"controller {self.name!r}.reset")
        env_id = env_id_of(u)
        if self.env_ids is not None and env_id not in self.env_ids:
            raise ValueError(
                f"controller {self.name!r} is for {list(self.env_ids)}, got an env of id "
                f"{env_id!r} ({type(u).__name__}); build it with vehgym.baselines.make(name, env) "
                f"and vehgym.baselines.available(env_id) lists the controllers of an env"
            )
        self._env = u
        self.env_id = env_id
        # Envs expose their scenario once reset; a controller bound before that has not seen
        # the episode it will act in (scenario-scheduled designs would be stale).
        self._bound_ready = getattr(u, "scenario", True) is not None
        self._times.clear()

    def act(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def check_observation(self, observation: Any) -> np.ndarray:
        """``observation`` as float64 after checking it is numeric, of the bound env's shape and
        finite; ``ValueError`` naming the controller, the env and the bad entries otherwise."""
        who = f"controller {self.name!r} ({self.env_id})"
        try:
            obs = np.asarray(observation, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"{who}: observation must be a numeric array, got {type(observation).__name__}"
            ) from None
        shape = self.env.observation_space.shape
        if obs.shape != shape:
            raise ValueError(
                f"{who}: observation must have shape {shape}, got {obs.shape} (one observation, "
                "not a batch: controllers act on a single env)"
            )
        bad = ~np.isfinite(obs)
        if bad.any():
            names = getattr(self.env, "obs_names", None)
            idx = np.flatnonzero(bad).tolist()
            where = [names[i] for i in idx] if names is not None else idx
            raise ValueError(
                f"{who}: observation has non-finite entries {where}: {obs[idx].tolist()}"
            )
        return obs

    def _check_ready(self) -> None:
        if self._env is None:
            raise RuntimeError(
                f"controller {self.name!r}: predict() before reset(env); call "
                "controller.reset(env) after env.reset() (vehgym.baselines.make(name, env) does it)"
            )
        if getattr(self.env, "scenario", True) is None:
            raise RuntimeError(
                f"controller {self.name!r}: the env has not been reset; call env.reset() first"
            )
        if self.needs_reset_env and not self._bound_ready:
            raise RuntimeError(
                f"controller {self.name!r} was bound before the env's reset() and is built from "
                "the episode's scenario; call controller.reset(env) after env.reset()"
            )

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3 signature: (action, state).  Checks the observation before the law runs."""
        self._check_ready()
        obs = self.check_observation(observation)
        t0 = time.perf_counter()
        action = np.asarray(self.act(obs), dtype=np.float32)
        self._times.append(time.perf_counter() - t0)
        return action, state

    def stats(self) -> dict[str, float]:
        """Per-step controller time (ms) quantiles and call count."""
        t = np.asarray(self._times) * 1e3
        if t.size == 0:
            return {"calls": 0.0}
        return {
            "calls": float(t.size),
            "time_ms_p50": float(np.percentile(t, 50)),
            "time_ms_p99": float(np.percentile(t, 99)),
            "time_ms_max": float(t.max()),
        }


class ZeroController(Controller):
    """The uncontrolled system: zero normalized action every step."""

    name = "none"

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros(self.env.action_space.shape, dtype=np.float32)

"""The controller protocol every acting thing in vehgym follows (DESIGN "Controllers").

``reset(env)`` binds a controller to the env's *nominal* model and scenario (never the true
parameters); ``predict`` has the Stable-Baselines3 signature, so SB3 models and model-based
controllers run through the same evaluation code; ``stats`` returns plain numbers.
"""

from __future__ import annotations

import time
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Policy", "Controller", "ZeroController"]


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


class Controller:
    """Base class: times every ``predict`` call and counts calls; subclasses implement ``act``."""

    name = "controller"

    def __init__(self) -> None:
        self._times: list[float] = []
        self._env: Any = None

    @property
    def env(self) -> Any:
        """The bound env (``env.unwrapped``); typed ``Any`` as each design reads its own env's
        attributes (``model.nominal``, ``scenario``, ``obs_index``, ``dt``)."""
        if self._env is None:
            raise RuntimeError(
                f"{type(self).__name__}: call reset(env) before using the controller"
            )
        return self._env

    def reset(self, env: Any) -> None:
        """Bind to ``env`` (a Gymnasium env or wrapper) for a new episode."""
        self._env = env.unwrapped
        self._times.clear()

    def act(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        t0 = time.perf_counter()
        action = np.asarray(self.act(np.asarray(observation)), dtype=np.float32)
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

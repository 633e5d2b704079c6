"""The render()/close() protocol shared by vehgym envs; each env only draws its frame."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["RenderMixin"]


class RenderMixin:
    """Gymnasium rendering around ``_make_renderer()`` and ``_draw(renderer) -> frame``.

    ``render_mode="rgb_array"`` returns the frame, ``"human"`` shows it in the shared pygame
    window; the renderer is created on first use and closed by :meth:`close`.  The renderer
    is left out of the pickled state, so an env can be pickled or deep-copied after rendering.
    """

    _renderer: Any = None
    ENV_ID = "vehgym env"
    # provided by the env class this is mixed into
    render_mode: str | None
    scenario: Any

    def _make_renderer(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _draw(self, renderer) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                f"{self.ENV_ID}: render() called without a render_mode; pass render_mode to gym.make"
            )
            return None
        if self.scenario is None:
            raise RuntimeError(f"{self.ENV_ID}: call reset() before render()")
        if self._renderer is None:
            self._renderer = self._make_renderer()
        frame = self._draw(self._renderer)
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def __getstate__(self) -> dict:
        """Pickle / deepcopy without the renderer (it holds pygame modules and surfaces); a copy
        creates its own on its first ``render()``."""
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

"""The ``render_mode="human"`` window shared by every vehgym renderer (pygame)."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["PygameWindow"]


class PygameWindow:
    """Shows RGB frames in a pygame window opened on first use, at most ``fps`` frames per second.

    If the user closes the window, later frames are dropped.  Another env's window may have quit
    the shared pygame display; the window then reopens.
    """

    def __init__(self, pygame_module, caption: str, fps: int) -> None:
        self._pg = pygame_module
        self.caption = caption
        self.fps = int(fps)
        self._window: Any = None  # pygame Surface once opened
        self._clock: Any = None
        self.closed_by_user = False

    def show(self, frame: np.ndarray) -> None:
        pg = self._pg
        if self.closed_by_user:
            return
        frame = np.asarray(frame, dtype=np.uint8)
        h, w = frame.shape[:2]
        if self._window is None or not pg.display.get_init() or pg.display.get_surface() is None:
            pg.display.init()
            self._window = pg.display.set_mode((w, h))
            pg.display.set_caption(self.caption)
            self._clock = pg.time.Clock()
        self._window.blit(
            pg.surfarray.make_surface(np.transpose(frame[..., :3], (1, 0, 2))), (0, 0)
        )
        for event in pg.event.get():
            if event.type == pg.QUIT:
                self.close()
                self.closed_by_user = True
                return
        pg.display.flip()
        if self.fps > 0:
            self._clock.tick(self.fps)

    def close(self) -> None:
        """Close the window if one is open (idempotent)."""
        if self._window is not None:
            self._pg.display.quit()
            self._window = None
            self._clock = None

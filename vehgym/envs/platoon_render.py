"""Pygame top-view renderer for ``Platoon-v0``: the road with its lanes and every footprint.

The view follows the platoon: it spans the vehicles' X range (plus margins) at a scale that
fits the width; the lateral scale is at least 10 px per metre (stretched when the platoon is
long) so the lanes stay readable.  The leader is drawn orange (prescribed, string scenarios), controlled
vehicles blue with their index.  pygame is imported lazily (``pip install "vehgym[render]"``).
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..models.platoon import footprint_corners
from ._pygame_window import PygameWindow

__all__ = ["PlatoonRenderer"]

_BG = (34, 110, 50)
_ROAD = (70, 72, 78)
_MARK = (235, 235, 235)
_TEXT = (240, 240, 240)
_LEADER = (255, 150, 40)
_CTRL = (70, 150, 255)


class PlatoonRenderer:
    """Draws a frame of lanes and vehicle footprints (off-screen; a window only in human mode)."""

    def __init__(self, width: int = 800, height: int = 240, render_fps: int = 20) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                'PlatoonRenderer needs pygame, which is not installed; install it with: pip install "vehgym[render]"'
            ) from exc
        self._pg = pygame
        self.width, self.height = int(width), int(height)
        if not pygame.font.get_init():
            pygame.font.init()
        self._font = pygame.font.Font(None, 20)
        self._small = pygame.font.Font(None, 15)
        self._surface = pygame.Surface((self.width, self.height))
        self._window = PygameWindow(pygame, "vehgym Platoon-v0", render_fps)

    def render_frame(
        self,
        x: np.ndarray,
        *,
        length: float,
        width: float,
        lane_centres: np.ndarray,
        lane_width: float,
        controlled: tuple[int, ...],
        t: float,
        title: str,
        min_gap: float,
    ) -> np.ndarray:
        pg, surf = self._pg, self._surface
        surf.fill(_BG)
        X = x[:, 0]
        x_lo, x_hi = float(X.min()) - 2 * length, float(X.max()) + 2 * length
        sx = max((self.width - 20) / max(x_hi - x_lo, 1.0), 0.5)
        road_lo = float(np.min(lane_centres)) - lane_width / 2
        road_hi = float(np.max(lane_centres)) + lane_width / 2
        # lateral scale: at least 10 px/m (lanes readable for long platoons), road fits
        sy = min((self.height - 70) / (road_hi - road_lo), max(sx, 10.0))
        y_mid = 0.5 * (road_lo + road_hi)

        def px(xw: float, yw: float) -> tuple[int, int]:
            # Y to the left (ISO) is up on the screen.
            return (
                int(round(10 + (xw - x_lo) * sx)),
                int(round(self.height / 2 + 20 - (yw - y_mid) * sy)),
            )

        top = px(x_lo, road_hi)[1]
        bot = px(x_lo, road_lo)[1]
        pg.draw.rect(surf, _ROAD, (0, top, self.width, bot - top))
        pg.draw.line(surf, _MARK, (0, top), (self.width, top), 2)
        pg.draw.line(surf, _MARK, (0, bot), (self.width, bot), 2)
        dash = 3.0  # m
        for k in range(1, len(lane_centres)):
            yb = float(np.sort(lane_centres)[k]) - lane_width / 2
            start = math.floor(x_lo / (4 * dash)) * 4 * dash
            xd = start
            while xd < x_hi:
                pg.draw.line(surf, _MARK, px(xd, yb), px(xd + dash, yb), 1)
                xd += 4 * dash
        ctrl = set(controlled)
        for i in range(x.shape[0]):
            corners = footprint_corners(x[i, 0], x[i, 1], x[i, 2], length, width)
            pts = [px(float(c[0]), float(c[1])) for c in corners]
            col = _CTRL if i in ctrl else _LEADER
            pg.draw.polygon(surf, col, pts)
            pg.draw.polygon(surf, (20, 20, 20), pts, 1)
            cx, cy = px(float(x[i, 0]), float(x[i, 1]))
            img = self._small.render(str(i), True, _TEXT)
            surf.blit(img, (cx - img.get_width() // 2, cy - 22))
        head = f"{title}   t = {t:5.2f} s   v0 = {x[0, 3]:5.2f} m/s   min gap = {min_gap:6.2f} m"
        surf.blit(self._font.render(head, True, _TEXT), (8, 6))
        return np.transpose(pg.surfarray.array3d(surf), (1, 0, 2)).copy()

    def show(self, frame: np.ndarray) -> None:
        self._window.show(frame)

    def close(self) -> None:
        self._window.close()

"""Pygame renderer for ``LateralTracking-v0``.

Frame layout (default 640 x 400 px)::

    +--------------------------------------------------------------+
    | header: t, s, speed, curvature, steering                       |
    +--------------------------------------------------------------+
    | top view, true scale, road ahead aligned with the screen's x:  |
    | lane (3.5 m), centre line, ±e_y,max corridor, the car          |
    +----------------------------------+---------------------------+
    | constraint use |x_i| / bound_i   | e_y history (last 6 s)    |
    | (bars, red when > 1)             | against ±e_y,max          |
    +----------------------------------+---------------------------+

pygame is imported lazily (``pip install "vehgym[render]"``); a window opens only in ``human``
mode (the shared :class:`~vehgym.envs._pygame_window.PygameWindow`).
"""

from __future__ import annotations

import math
import os
from collections import deque
from typing import Any

import numpy as np

from ..models import lateral as lm
from ..models.lateral_params import LateralConstraints, LateralParams
from ._pygame_window import PygameWindow

__all__ = ["LateralRenderer"]

_BG = (28, 30, 36)
_ROAD = (70, 72, 80)
_MARK = (235, 235, 235)
_CENTRE = (255, 210, 70)
_BAND = (60, 140, 90)
_CAR = (80, 170, 255)
_BAD = (235, 60, 60)
_OK = (80, 200, 110)
_TEXT = (230, 232, 236)
_DIM = (150, 155, 166)
_PANEL = (40, 43, 52)
_LANE = 3.5  # m
_HIST_S = 6.0
_AUX = {n: i for i, n in enumerate(lm.AUX_NAMES)}


class LateralRenderer:
    """Draws ``LateralTracking-v0`` frames from the scenario, the state and the plant outputs."""

    def __init__(
        self,
        params: LateralParams,
        constraints: LateralConstraints,
        width: int = 640,
        height: int = 400,
        render_fps: int = 40,
    ) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                'LateralRenderer needs pygame; install it with: pip install "vehgym[render]"'
            ) from exc
        self._pg = pygame
        self.width, self.height = int(width), int(height)
        if self.width < 320 or self.height < 200:
            raise ValueError(f"render size too small: {self.width} x {self.height} (min 320 x 200)")
        self.params = params
        self.constraints = constraints
        if not pygame.font.get_init():
            pygame.font.init()
        k = min(self.width / 640.0, self.height / 400.0)
        self._k = k
        self._font = pygame.font.Font(None, max(12, int(round(20 * k))))
        self._small = pygame.font.Font(None, max(10, int(round(16 * k))))
        self._surface = pygame.Surface((self.width, self.height))
        self._human = PygameWindow(pygame, "vehgym LateralTracking-v0", int(render_fps))
        self._hist: deque = deque(maxlen=4000)
        self._last_t = -math.inf
        self._samples_for: Any = None
        self._samples: dict[str, np.ndarray] = {}

    def _text(self, s: str, pos, colour=_TEXT, font=None, anchor: str = "topleft") -> None:
        img = (font or self._font).render(s, True, colour)
        rect = img.get_rect(**{anchor: (int(pos[0]), int(pos[1]))})
        self._surface.blit(img, rect)

    def render_frame(
        self, scenario, x: np.ndarray, aux: np.ndarray, u: float, t: float
    ) -> np.ndarray:
        """One frame as an ``(height, width, 3)`` uint8 RGB array."""
        pg = self._pg
        surf = self._surface
        W, H, k = self.width, self.height, self._k
        c = self.constraints
        if scenario is not self._samples_for:
            self._samples = scenario.path.sample(ds=0.5, s_end=scenario.path.length + 200.0)
            self._samples_for = scenario
            self._hist.clear()
        if t < self._last_t - 1e-9:
            self._hist.clear()
        self._last_t = t
        e_y, e_psi, s = float(x[0]), float(x[2]), float(x[5])
        if not self._hist or t > self._hist[-1][0] + 1e-9:
            self._hist.append((t, e_y))
        gamma = float(scenario.curvature(s))

        surf.fill(_BG)
        self._text(
            f"t = {t:5.2f} s   s = {s:7.1f} m   v_x = {c.v_x * 3.6:5.1f} km/h   "
            f"gamma = {gamma * 1e3:+.2f} 1/km",
            (10 * k, 8 * k),
        )
        self._text(
            f"delta = {math.degrees(float(x[4])):+5.2f} deg   delta_rate = {u:+.3f} rad/s   "
            f"a_y = {float(aux[_AUX['a_y']]):+5.2f} m/s^2",
            (10 * k, 28 * k),
            _DIM,
            self._small,
        )

        # ---- top view: path frame at the car's s, tangent along the screen's +x
        view = pg.Rect(int(10 * k), int(48 * k), W - int(20 * k), int(190 * k))
        pg.draw.rect(surf, _PANEL, view)
        ppm = view.width / 60.0  # 60 m across
        smp = self._samples
        x0 = float(np.interp(s, smp["s"], smp["x"]))
        y0 = float(np.interp(s, smp["s"], smp["y"]))
        th0 = float(scenario.path.heading(s))
        ct, st = math.cos(th0), math.sin(th0)
        origin = (view.left + 0.2 * view.width, view.centery)

        def to_px(X: np.ndarray, Y: np.ndarray) -> list[tuple[int, int]]:
            dx, dy = X - x0, Y - y0
            lx = ct * dx + st * dy
            ly = -st * dx + ct * dy
            return [
                (int(round(origin[0] + a * ppm)), int(round(origin[1] - b * ppm)))
                for a, b in zip(lx, ly, strict=True)
            ]

        sel = (smp["s"] >= s - 25.0) & (smp["s"] <= s + 85.0)
        Xs, Ys, ths = smp["x"][sel], smp["y"][sel], smp["heading"][sel]
        if Xs.size >= 2:
            nx, ny = -np.sin(ths), np.cos(ths)
            left = to_px(Xs + nx * _LANE / 2, Ys + ny * _LANE / 2)
            right = to_px(Xs - nx * _LANE / 2, Ys - ny * _LANE / 2)
            pg.draw.polygon(surf, _ROAD, left + right[::-1])
            band = c.e_y_max
            bl = to_px(Xs + nx * band, Ys + ny * band)
            br = to_px(Xs - nx * band, Ys - ny * band)
            pg.draw.polygon(surf, _BAND, bl + br[::-1])
            pg.draw.lines(surf, _MARK, False, left, 2)
            pg.draw.lines(surf, _MARK, False, right, 2)
            pg.draw.lines(surf, _CENTRE, False, to_px(Xs, Ys), 1)
        # the car: CoG at lateral offset n = −e_y, heading θ = −e_ψ relative to the tangent
        n = -e_y
        th = -e_psi
        lf, lr, half_w = self.params.l_f + 0.9, self.params.l_r + 1.0, 0.9
        corners = [(lf, half_w), (lf, -half_w), (-lr, -half_w), (-lr, half_w)]
        pts = []
        for a, b in corners:
            px = origin[0] + (a * math.cos(th) - b * math.sin(th)) * ppm
            py = origin[1] - (n + a * math.sin(th) + b * math.cos(th)) * ppm
            pts.append((int(round(px)), int(round(py))))
        violated = abs(e_y) > c.e_y_max
        pg.draw.polygon(surf, _BAD if violated else _CAR, pts)
        # front wheel direction
        fx = origin[0] + self.params.l_f * math.cos(th) * ppm
        fy = origin[1] - (n + self.params.l_f * math.sin(th)) * ppm
        ang = th + float(x[4])
        pg.draw.line(
            surf,
            (20, 20, 22),
            (int(fx - 0.5 * ppm * math.cos(ang)), int(fy + 0.5 * ppm * math.sin(ang))),
            (int(fx + 0.5 * ppm * math.cos(ang)), int(fy - 0.5 * ppm * math.sin(ang))),
            max(2, int(3 * k)),
        )
        self._text("10 m", (view.right - 6, view.bottom - 4), _DIM, self._small, "bottomright")
        pg.draw.line(
            surf,
            _DIM,
            (view.right - 6 - int(10 * ppm), view.bottom - 20 * k),
            (view.right - 6, view.bottom - 20 * k),
            2,
        )

        # ---- constraint bars
        names = ("e_y", "v_y", "e_psi", "yaw_rate", "delta", "delta_rate")
        vals = [*(abs(float(v)) for v in x[:5]), abs(float(u))]
        bounds = [*c.x_max.tolist(), c.u_max]
        top = view.bottom + int(28 * k)
        bh = H - top - int(24 * k)
        bw = int(30 * k)
        for i, (nm, v, b) in enumerate(zip(names, vals, bounds, strict=True)):
            r = pg.Rect(int(20 * k) + i * int(48 * k), top, bw, bh)
            pg.draw.rect(surf, _PANEL, r)
            frac = v / b
            h = int(round(r.height * min(frac, 1.5) / 1.5))
            col = _BAD if frac > 1.0 else _OK
            if h > 0:
                pg.draw.rect(surf, col, pg.Rect(r.left, r.bottom - h, r.width, h))
            ylim = r.bottom - int(round(r.height / 1.5))
            pg.draw.line(surf, _MARK, (r.left - 3, ylim), (r.right + 3, ylim), 2)
            self._text(nm, (r.centerx, r.bottom + 2), _DIM, self._small, "midtop")
        self._text("|x| / bound", (int(20 * k), top - 4), _DIM, self._small, "bottomleft")

        # ---- e_y history against the bound
        hx = int(20 * k) + 6 * int(48 * k) + int(10 * k)
        hr = pg.Rect(hx, top, W - hx - int(12 * k), bh)
        pg.draw.rect(surf, _PANEL, hr)
        self._text(
            "e_y (last 6 s), bounds +-e_y,max",
            (hr.left, hr.top - 4),
            _DIM,
            self._small,
            "bottomleft",
        )
        span = 2.0 * c.e_y_max
        for sign in (1.0, -1.0):
            yb = hr.centery - int(round(sign * c.e_y_max / span * hr.height / 2))
            pg.draw.line(surf, _BAD, (hr.left, yb), (hr.right, yb), 1)
        pts_h = [h for h in self._hist if h[0] >= t - _HIST_S]
        if len(pts_h) >= 2:
            line = [
                (
                    int(round(hr.right - (t - tt) / _HIST_S * hr.width)),
                    int(round(hr.centery - max(min(v / span, 1.0), -1.0) * hr.height / 2)),
                )
                for tt, v in pts_h
            ]
            pg.draw.lines(surf, _TEXT, False, line, 2)

        frame = pg.surfarray.array3d(surf)
        return np.ascontiguousarray(np.transpose(frame, (1, 0, 2)), dtype=np.uint8)

    def show(self, frame: np.ndarray) -> None:
        """Show ``frame`` in a window (opened on first call)."""
        self._human.show(frame)

    def close(self) -> None:
        """Close the window if one was opened (idempotent)."""
        self._human.close()

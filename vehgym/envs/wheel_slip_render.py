"""Pygame renderer for ``WheelSlip-v0`` (quarter-car anti-lock braking).

Frame layout (default 640 x 360 px)::

    +--------------------------------------------------------------+
    | header: t, speed, distance, surface, bounds                   |
    +--------------------------------------------------------------+
    | road strip: surfaces along the track, car position, ideal /   |
    | locked stopping points                                        |
    +-----------+-----------+-----------+--------------------------+
    | speed u & | slip λ vs | torque:   | history (last 3 s):      |
    | R_e ω     | target    | applied,  | slip (white), target     |
    | (bars)    | (bar)     | cmd, drv  | (cyan), torque/T_max     |
    +-----------+-----------+-----------+--------------------------+

pygame is imported lazily in :class:`WheelSlipRenderer` so that the environment itself does not
need it (``pip install "vehgym[render]"``); drawing uses an off-screen surface, a window opens
only in ``human`` mode.
"""

from __future__ import annotations

import math
import os
from collections import deque

import numpy as np

from ._pygame_window import PygameWindow

__all__ = ["WheelSlipRenderer"]

_BG = (28, 30, 36)
_PANEL = (40, 43, 52)
_TEXT = (230, 232, 236)
_DIM = (150, 155, 166)
_BAR_BG = (60, 64, 74)
_SPEED = (80, 170, 255)
_WHEEL = (255, 200, 80)
_SLIP_OK = (80, 200, 110)
_SLIP_BAD = (235, 60, 60)
_TARGET = (40, 220, 255)
_TORQUE = (255, 140, 60)
_CMD = (255, 255, 255)
_DRIVER = (200, 120, 255)
_SURF_COL = {
    "dry-asphalt": (90, 92, 100),
    "wet-asphalt": (52, 70, 110),
    "cobblestone": (130, 105, 80),
    "snow": (225, 230, 240),
}
_HIST_S = 3.0


def _f(v, default=0.0) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


class WheelSlipRenderer:
    """Draws ``WheelSlip-v0`` frames: bar gauges, road strip and a short slip/torque history."""

    def __init__(self, width: int = 640, height: int = 360, render_fps: int = 50):
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                'WheelSlipRenderer needs pygame, which is not installed; install it with: pip install "vehgym[render]"'
            ) from exc
        self._pg = pygame
        self.width, self.height = int(width), int(height)
        if self.width < 320 or self.height < 180:
            raise ValueError(f"render size too small: {self.width} x {self.height} (min 320 x 180)")
        self.render_fps = int(render_fps)
        if not pygame.font.get_init():
            pygame.font.init()
        k = min(self.width / 640.0, self.height / 360.0)
        self._k = k
        self._font = pygame.font.Font(None, max(12, int(round(20 * k))))
        self._small = pygame.font.Font(None, max(10, int(round(16 * k))))
        self._surface = pygame.Surface((self.width, self.height))
        self._human = PygameWindow(pygame, "vehgym WheelSlip-v0", self.render_fps)
        self._hist: deque = deque(maxlen=2000)
        self._last_t = -math.inf

    def reset(self) -> None:
        self._hist.clear()
        self._last_t = -math.inf

    # ------------------------------------------------------------------ drawing
    def _text(self, s, pos, colour=_TEXT, font=None, anchor="topleft"):
        img = (font or self._font).render(s, True, colour)
        rect = img.get_rect(**{anchor: (int(pos[0]), int(pos[1]))})
        self._surface.blit(img, rect)

    def _vbar(self, rect, frac, colour, label, value_text, markers=()):
        pg = self._pg
        surf = self._surface
        pg.draw.rect(surf, _BAR_BG, rect)
        frac = min(max(frac, 0.0), 1.0)
        h = int(round(rect.height * frac))
        if h > 0:
            pg.draw.rect(surf, colour, pg.Rect(rect.left, rect.bottom - h, rect.width, h))
        for mfrac, mcol in markers:
            y = rect.bottom - int(round(rect.height * min(max(mfrac, 0.0), 1.0)))
            pg.draw.line(surf, mcol, (rect.left - 4, y), (rect.right + 4, y), 2)
        self._text(label, (rect.centerx, rect.bottom + 3), _DIM, self._small, "midtop")
        self._text(value_text, (rect.centerx, rect.top - 3), _TEXT, self._small, "midbottom")

    def _bars(self, x, top, bw, gh, fracs, colours, label, values, markers=()):
        """One gauge per wheel side by side (quarter car: one bar), group label below."""
        n = len(fracs)
        w = bw if n == 1 else max(4, (bw * 3) // 4)
        gap = int(4 * self._k)
        for j in range(n):
            rect = self._pg.Rect(x + j * (w + gap), top, w, gh)
            lab = label if n == 1 else ("F", "R")[j] if j < 2 else str(j)
            self._vbar(rect, fracs[j], colours[j], lab, values[j], markers[j] if markers else ())
        if n > 1:
            cx = x + (n * w + (n - 1) * gap) // 2
            self._text(label, (cx, top + gh + int(14 * self._k)), _DIM, self._small, "midtop")

    def render_frame(
        self,
        *,
        t,
        speed,
        wheel_speed_linear,
        slip,
        target_slip,
        torque,
        torque_cmd,
        driver_torque,
        torque_max,
        v0,
        distance,
        surfaces,
        switch_distances,
        surface_index,
        ideal_distance,
        locked_distance,
        history=None,
    ) -> np.ndarray:
        """Draw one frame; returns an ``(height, width, 3)`` ``uint8`` RGB array.

        ``history``: (t, target, T_b/T_max, slip per wheel...) samples recorded by the env at
        every step; without it the history panel shows the frames rendered so far.

        ``wheel_speed_linear``, ``slip``, ``torque`` and ``torque_cmd`` are a number (quarter
        car) or one value per wheel (half car: front, rear); every wheel gets its own gauges.
        """
        pg = self._pg
        surf = self._surface
        W, H, k = self.width, self.height, self._k

        def per_wheel(v):
            return [_f(x) for x in np.atleast_1d(np.asarray(v, dtype=float)).ravel()]

        wls, slips = per_wheel(wheel_speed_linear), per_wheel(slip)
        Ts, Tcs = per_wheel(torque), per_wheel(torque_cmd)
        t, speed = _f(t), _f(speed)
        target, Td = _f(target_slip), _f(driver_torque)
        Tm, v0, s = max(_f(torque_max, 1.0), 1.0), max(_f(v0, 1.0), 1.0), _f(distance)
        ideal, locked = _f(ideal_distance), _f(locked_distance)
        worst = max(slips)
        if t < self._last_t - 1e-9:
            self.reset()
        self._last_t = t
        if not self._hist or t > self._hist[-1][0] + 1e-9:
            self._hist.append((t, target, sum(Ts) / (Tm * len(Ts)), *slips))
        if history is not None:
            self._hist = deque(history, maxlen=self._hist.maxlen)

        surf.fill(_BG)
        # header
        names = list(surfaces) or ["dry-asphalt"]
        si = min(max(int(surface_index), 0), len(names) - 1)
        self._text(
            f"t = {t:5.2f} s   u = {speed:5.2f} m/s   s = {s:6.2f} m   road: {names[si]}",
            (10 * k, 8 * k),
        )
        self._text(
            f"ideal {ideal:6.2f} m   locked {locked:6.2f} m", (10 * k, 30 * k), _DIM, self._small
        )

        # road strip: 0 .. max(locked, s) * 1.1 m
        top, sh = int(52 * k), int(46 * k)
        span = max(locked, ideal, s, 1.0) * 1.1
        x0, x1 = int(10 * k), W - int(10 * k)

        def sx(d):
            return x0 + int(round((x1 - x0) * min(max(d / span, 0.0), 1.0)))

        starts = [0.0, *switch_distances]
        for i, name in enumerate(names):
            a = sx(starts[i])
            b = sx(starts[i + 1]) if i + 1 < len(starts) else x1
            pg.draw.rect(surf, _SURF_COL.get(name, _PANEL), pg.Rect(a, top, max(b - a, 1), sh))
        for d, col in ((ideal, _SLIP_OK), (locked, _SLIP_BAD)):
            pg.draw.line(surf, col, (sx(d), top - 4), (sx(d), top + sh + 4), 2)
        cx = sx(s)
        car = pg.Rect(0, 0, int(26 * k), int(14 * k))
        car.center = (cx, top + sh // 2)
        pg.draw.rect(
            surf, (200, 40, 40) if worst >= 0.95 else (240, 240, 245), car, border_radius=3
        )
        # wheels (half car: the rear wheel is the left one, the car drives to +x)
        wheel_x = [car.right - int(6 * k), car.left + int(6 * k)]
        for j in range(2):
            locked_j = slips[min(j, len(slips) - 1)] >= 0.95
            col = (220, 50, 50) if locked_j and len(slips) > 1 else (20, 20, 22)
            pg.draw.circle(surf, col, (wheel_x[j], car.bottom), max(2, int(4 * k)))

        # gauges
        gtop = top + sh + int(34 * k)
        gh = H - gtop - int(26 * k) - (int(14 * k) if len(slips) > 1 else 0)
        bw = int(26 * k)
        gx = int(24 * k)
        umax = v0 * 1.05
        self._vbar(pg.Rect(gx, gtop, bw, gh), speed / umax, _SPEED, "u", f"{speed:4.1f}")
        self._bars(
            gx + int(40 * k),
            gtop,
            bw,
            gh,
            [w / umax for w in wls],
            [_WHEEL] * len(wls),
            "R_e w",
            [f"{w:4.1f}" for w in wls],
        )
        self._bars(
            gx + int(100 * k),
            gtop,
            bw,
            gh,
            slips,
            [_SLIP_BAD if x >= 0.95 else _SLIP_OK for x in slips],
            "slip",
            [f"{x:4.2f}" for x in slips],
            markers=[((target, _TARGET),)] * len(slips),
        )
        self._bars(
            gx + int(160 * k),
            gtop,
            bw,
            gh,
            [T / Tm for T in Ts],
            [_TORQUE] * len(Ts),
            "T_b",
            [f"{T:4.0f}" for T in Ts],
            markers=[((Tc / Tm, _CMD), (Td / Tm, _DRIVER)) for Tc in Tcs],
        )

        # history
        hx = gx + int(215 * k)
        hr = pg.Rect(hx, gtop, W - hx - int(12 * k), gh)
        pg.draw.rect(surf, _PANEL, hr)
        label = (
            "slip / target / T_b/T_max (3 s)"
            if len(slips) == 1
            else "slip F (white), R (grey) / target / T_b/T_max (3 s)"
        )
        self._text(label, (hr.left + 4, hr.top - 3), _DIM, self._small, "bottomleft")
        pts = [h for h in self._hist if h[0] >= t - _HIST_S and len(h) == 3 + len(slips)]
        if len(pts) >= 2:

            def to_px(tt, v):
                px = hr.right - (t - tt) / _HIST_S * hr.width
                py = hr.bottom - min(max(v, 0.0), 1.0) * hr.height
                return int(round(px)), int(round(py))

            traces = [(1, _TARGET), (2, _TORQUE)]
            traces += [(3 + j, (_TEXT, _DIM)[min(j, 1)]) for j in range(len(slips))]
            for idx, col in traces:
                pg.draw.lines(surf, col, False, [to_px(h[0], h[idx]) for h in pts], 2)

        frame = pg.surfarray.array3d(surf)
        return np.ascontiguousarray(np.transpose(frame, (1, 0, 2)), dtype=np.uint8)

    def show(self, frame: np.ndarray) -> None:
        """Show ``frame`` in a window (opened on first call), pump events, keep ``render_fps``."""
        self._human.show(frame)

    def close(self) -> None:
        """Close the window if one was opened (idempotent; render_frame keeps working)."""
        self._human.close()

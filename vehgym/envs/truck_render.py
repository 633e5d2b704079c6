"""Pygame renderer for ``TruckRollover-v0`` (heavy truck lane change, rollover risk).

Frame layout (default 800 x 450 px)::

    +------------------------------------------+----------------------+
    | header: t, speed, a_y, steer, LTR, r     |  rear view (roll phi)|
    +------------------------------------------+  wheels: slot = tire,|
    | top view: road, lanes at Y = 0 and 10 m, |  fill = normal load  |
    | reference path, trail, truck (8 px/m)    |             LTR gauge|
    +-------------------+----------------------+                      |
    | zoom: truck in its| history: LTR and     |  loads per wheel, kN |
    | body frame, loads | r / r_lim (last 8 s) |                      |
    +-------------------+----------------------+----------------------+

Colour code for wheels (all views): red = lifted (F_z = 0), orange/yellow = braked (rear
wheels, T_b > 0), otherwise shaded by F_z / static load (orange = light, grey = static,
blue = heavy).

pygame is imported lazily in :class:`TruckRenderer` so that the environment itself does not need
it; install it with ``pip install "vehgym[render]"``.  Drawing uses an off-screen
``pygame.Surface`` (no display needed for ``rgb_array``); :meth:`TruckRenderer.show` opens a
window only in ``human`` mode.
"""

from __future__ import annotations

import math
import os
from collections import deque

import numpy as np

from ._pygame_window import PygameWindow

__all__ = ["TruckRenderer"]

# ----------------------------------------------------------------------------- palette
_BG = (28, 30, 36)
_PANEL = (36, 39, 46)
_DIVIDER = (78, 82, 94)
_TEXT = (230, 232, 236)
_TEXT_DIM = (150, 155, 166)
_GRASS = (74, 110, 66)
_ASPHALT = (72, 74, 80)
_ASPHALT_GAP = (88, 90, 96)
_LANE_EDGE = (235, 235, 235)
_LANE_CENTER = (232, 200, 70)
_PATH = (40, 210, 255)
_TRAIL = (205, 205, 215)
_BODY = (222, 226, 234)
_BODY_EDGE = (20, 22, 26)
_CAB = (62, 112, 200)
_WHEEL = (22, 22, 24)
_LIFTED = (235, 45, 45)
_BRAKE = (255, 176, 0)
_OK = (80, 200, 110)
_WARN = (255, 170, 40)
_GROUND = (62, 60, 58)
_SKY = (44, 48, 58)
_CG = (255, 90, 200)
_YAW = (190, 130, 255)

_LANE_WIDTH = 3.7
_LANE_CENTERS = (0.0, 10.0)
_DASH, _GAP = 3.0, 6.0  # centre-line dash pattern in world metres (moves with the road)
_HIST_SECONDS = 8.0
_BRAKE_EPS = 1.0  # N m: brake torque above which a wheel counts as braked


def _lerp(c0, c1, a):
    a = min(max(a, 0.0), 1.0)
    return tuple(int(round(u + (v - u) * a)) for u, v in zip(c0, c1, strict=True))


def _load_colour(ratio: float):
    """Fill colour for a wheel carrying ``ratio`` x its static load (> 0)."""
    light, static, heavy = (255, 150, 60), (120, 124, 132), (70, 130, 255)
    if ratio <= 1.0:
        return _lerp(light, static, ratio)
    return _lerp(static, heavy, (ratio - 1.0) / 1.0)


def _finite(v, default=0.0) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


class TruckRenderer:
    """Draws ``TruckRollover-v0`` frames (top view, rear roll view, LTR gauge, history).

    Parameters
    ----------
    params : vehgym.models.truck_params.TruckParams
        Geometry used for drawing (``l_f``, ``l_r``, ``t_w``, ``h``, ``h_u``, ``r_w``) and the
        static wheel loads used to shade the wheels.
    width, height : int
        Frame size in pixels; the layout scales with it (top view 8 px/m at 800 x 450).
    render_fps : int
        Frame rate :meth:`show` keeps to in ``human`` mode.

    The renderer keeps a short history (trail of positions, LTR and yaw-rate traces); it is
    cleared automatically when ``t`` goes backwards (a new episode) or by :meth:`reset`.
    """

    def __init__(self, params, width: int = 800, height: int = 450, render_fps: int = 50):
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
            import pygame.gfxdraw
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                "TruckRenderer needs pygame, which is not installed; install the rendering "
                'extras with: pip install "vehgym[render]"'
            ) from exc
        self._pg = pygame
        self._gfx = pygame.gfxdraw
        if params is None:
            from vehgym.models.truck_params import TruckParams

            params = TruckParams()
        self.params = params
        self.width = int(width)
        self.height = int(height)
        if self.width < 200 or self.height < 120:
            raise ValueError(f"render size too small: {self.width} x {self.height} (min 200 x 120)")
        self.render_fps = int(render_fps)

        if not pygame.font.get_init():
            pygame.font.init()
        k = min(self.width / 800.0, self.height / 450.0)
        self._k = k
        self._font = pygame.font.Font(None, max(12, int(round(21 * k))))
        self._font_small = pygame.font.Font(None, max(10, int(round(17 * k))))
        self._font_big = pygame.font.Font(None, max(14, int(round(26 * k))))

        self._surface = pygame.Surface((self.width, self.height))
        self._human = PygameWindow(pygame, "vehgym TruckRollover-v0", self.render_fps)

        # geometry (m)
        p = params
        self._l_f, self._l_r, self._t_w = float(p.l_f), float(p.l_r), float(p.t_w)
        self._h, self._h_u, self._r_w = float(p.h), float(p.h_u), float(p.r_w)
        self._body_len = self._l_f + self._l_r + 2.0
        self._body_wid = self._t_w + 0.5
        fz_f, fz_r = p.static_wheel_loads
        self._fz_static = (float(fz_f), float(fz_f), float(fz_r), float(fz_r))

        # layout (px)
        W, H = self.width, self.height
        self._left_w = int(round(0.65 * W))
        self._header_h = int(round(52 * k))
        self._top_scale = 8.0 * k  # px/m
        self._road_h = int(round(25.0 * self._top_scale))  # 25 m of Y: about -7.5 .. +17.5 m
        self._road_rect = pygame.Rect(0, self._header_h, self._left_w, self._road_h)
        self._y_center = 5.0
        bottom_top = self._header_h + self._road_h
        inset_w = int(round(0.37 * self._left_w))
        self._inset_rect = pygame.Rect(0, bottom_top, inset_w, H - bottom_top)
        self._hist_rect = pygame.Rect(inset_w, bottom_top, self._left_w - inset_w, H - bottom_top)
        self._right_rect = pygame.Rect(self._left_w, 0, W - self._left_w, H)

        gap = 16 * k
        cols = [8 * k]
        # Widest value each column can show (t up to 600 s, |a_y| up to 30 m/s^2), so a long
        # number never runs into the next column.
        templates = (
            ("t = 888.88 s", "LTR = +8.88"),
            ("v = 88.88 m/s",),
            ("a_y = +88.88 m/s\u00b2",),
        )
        for tmpls in templates:
            cols.append(cols[-1] + max(self._font.size(tm)[0] for tm in tmpls) + gap)
        self._header_cols = [int(c) for c in cols]

        self._trail: deque = deque(maxlen=600)
        self._hist: deque = deque(maxlen=2000)
        self._last_t = -math.inf

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget the trail and the history traces."""
        self._trail.clear()
        self._hist.clear()
        self._last_t = -math.inf

    def render_frame(
        self,
        x: np.ndarray,
        aux: dict,
        path: np.ndarray,
        t: float,
        action: np.ndarray,
        history=None,
    ) -> np.ndarray:
        """Draw one frame and return it as an ``(height, width, 3)`` ``uint8`` RGB array.

        ``history``: (t, LTR, r / r_lim) samples for the history strip, recorded by the env at
        every step; without it the strip shows the frames rendered so far.
        """
        x = np.nan_to_num(np.asarray(x, dtype=float).ravel(), nan=0.0, posinf=0.0, neginf=0.0)
        if x.size < 12:
            raise ValueError(f"state x must have 12 entries, got {x.size}")
        aux = aux or {}
        t = _finite(t)
        act = np.zeros(3)
        if action is not None:
            a = np.nan_to_num(np.asarray(action, dtype=float).ravel())
            act[: min(3, a.size)] = a[:3]
        st = self._state(x, aux, t, act)
        self._update_history(st)
        if history is not None:
            self._hist = deque(history, maxlen=self._hist.maxlen)

        surf = self._surface
        surf.fill(_BG)
        self._draw_header(surf, st)
        self._draw_top_view(surf, st, path)
        self._draw_inset(surf, st)
        self._draw_history(surf, st)
        self._draw_rear_view(surf, st)
        # panel dividers
        pg = self._pg
        pg.draw.line(surf, _DIVIDER, (self._left_w, 0), (self._left_w, self.height), 2)
        pg.draw.line(surf, _DIVIDER, self._inset_rect.topright, self._inset_rect.bottomright, 1)
        frame = pg.surfarray.array3d(surf)
        return np.ascontiguousarray(np.transpose(frame, (1, 0, 2)), dtype=np.uint8)

    def show(self, frame: np.ndarray) -> None:
        """Show ``frame`` in a window (opened on first call), pump events, keep ``render_fps``."""
        self._human.show(frame)

    def close(self) -> None:
        """Close the window if one was opened (idempotent; render_frame keeps working)."""
        self._human.close()

    # ------------------------------------------------------------------ state digest
    def _state(self, x, aux, t, act):
        fz = []
        for i, key in enumerate(("Fz_fl", "Fz_fr", "Fz_rl", "Fz_rr")):
            fz.append(max(0.0, _finite(aux.get(key, self._fz_static[i]), self._fz_static[i])))
        v_x = x[0]
        r_lim = _finite(aux.get("yaw_rate_limit", np.nan), np.nan)
        if not math.isfinite(r_lim):
            r_lim = self.params.yaw_rate_limit(v_x)
        return {
            "t": t,
            "v_x": v_x,
            "v_y": x[1],
            "X": x[2],
            "Y": x[3],
            "psi": x[4],
            "r": x[5],
            "phi": x[6],
            "fz": fz,
            "lifted": [f <= 0.0 for f in fz],
            "ltr": float(np.clip(_finite(aux.get("ltr_force", 0.0)), -1.0, 1.0)),
            "a_y": _finite(aux.get("a_y", 0.0)),
            "delta_f": _finite(aux.get("delta_f", 0.0)),
            "delta_r": float(act[0]),
            "T_b": (max(0.0, act[1]), max(0.0, act[2])),
            "r_lim": r_lim,
        }

    def _update_history(self, st) -> None:
        if st["t"] < self._last_t - 1e-9:
            self.reset()
        self._last_t = st["t"]
        if (
            not self._trail
            or math.hypot(st["X"] - self._trail[-1][0], st["Y"] - self._trail[-1][1]) > 0.4
        ):
            self._trail.append((st["X"], st["Y"]))
        if not self._hist or st["t"] > self._hist[-1][0] + 1e-9:
            rr = st["r"] / st["r_lim"] if st["r_lim"] > 0 else 0.0
            self._hist.append((st["t"], st["ltr"], rr))

    # ------------------------------------------------------------------ drawing helpers
    def _text(self, surf, s, pos, colour=_TEXT, font=None, anchor="topleft"):
        img = (font or self._font).render(s, True, colour)
        rect = img.get_rect(**{anchor: (int(pos[0]), int(pos[1]))})
        surf.blit(img, rect)
        return rect

    def _poly(self, surf, pts, fill, edge=None):
        pts = [(int(round(px)), int(round(py))) for px, py in pts]
        self._gfx.filled_polygon(surf, pts, fill)
        self._gfx.aapolygon(surf, pts, edge if edge is not None else fill)

    @staticmethod
    def _rect_corners(cx, cy, ang, half_l, half_w):
        c, s = math.cos(ang), math.sin(ang)
        out = []
        for ex, ey in ((half_l, half_w), (-half_l, half_w), (-half_l, -half_w), (half_l, -half_w)):
            out.append((cx + c * ex - s * ey, cy + s * ex + c * ey))
        return out

    def _wheel_colours(self, st, i):
        """(fill, edge) of wheel i in the top views."""
        braked = i >= 2 and st["T_b"][i - 2] > _BRAKE_EPS
        if st["lifted"][i]:
            return _LIFTED, (_BRAKE if braked else _LIFTED)
        if braked:
            return _BRAKE, _BRAKE
        return _WHEEL, _WHEEL

    def _wheel_layout(self, st):
        """(x_body, y_body, steer) of fl, fr, rl, rr."""
        hw = self._t_w / 2.0
        return (
            (self._l_f, hw, st["delta_f"]),
            (self._l_f, -hw, st["delta_f"]),
            (-self._l_r, hw, st["delta_r"]),
            (-self._l_r, -hw, st["delta_r"]),
        )

    def _draw_truck(self, surf, to_screen, cx, cy, psi, st, wheel_w=0.36):
        """Truck outline, cab and four wheels at world/body pose (cx, cy, psi)."""
        c, s = math.cos(psi), math.sin(psi)
        x_mid = (self._l_f + 1.0 - (self._l_r + 1.0)) / 2.0  # body centre ahead of the CG
        body = self._rect_corners(
            cx + c * x_mid, cy + s * x_mid, psi, self._body_len / 2, self._body_wid / 2
        )
        self._poly(surf, [to_screen(*p) for p in body], _BODY, _BODY_EDGE)
        cab_len = 1.6
        x_cab = self._l_f + 1.0 - cab_len / 2
        cab = self._rect_corners(
            cx + c * x_cab, cy + s * x_cab, psi, cab_len / 2, self._body_wid / 2 - 0.05
        )
        self._poly(surf, [to_screen(*p) for p in cab], _CAB, _BODY_EDGE)
        for i, (xb, yb, steer) in enumerate(self._wheel_layout(st)):
            wx, wy = cx + c * xb - s * yb, cy + s * xb + c * yb
            corners = self._rect_corners(wx, wy, psi + steer, self._r_w, wheel_w / 2)
            fill, edge = self._wheel_colours(st, i)
            self._poly(surf, [to_screen(*p) for p in corners], fill, edge)

    # ------------------------------------------------------------------ panels
    def _draw_header(self, surf, st):
        pg, k = self._pg, self._k
        rect = pg.Rect(0, 0, self._left_w, self._header_h)
        pg.draw.rect(surf, _PANEL, rect)
        y0, y1 = int(6 * k), int(29 * k)
        col = self._header_cols  # fixed columns: no jitter in an animation
        self._text(surf, f"t = {st['t']:.2f} s", (col[0], y0))
        self._text(surf, f"v = {st['v_x']:.2f} m/s", (col[1], y0))
        self._text(surf, f"a_y = {st['a_y']:+.2f} m/s\u00b2", (col[2], y0))
        tb = st["T_b"]
        self._text(
            surf,
            f"brake rl {tb[0] / 1e3:.1f} rr {tb[1] / 1e3:.1f} kN m",
            (col[3], y0),
            _BRAKE if max(tb) > _BRAKE_EPS else _TEXT_DIM,
        )
        ltr = st["ltr"]
        c_ltr = _LIFTED if abs(ltr) >= 1.0 - 1e-9 else (_WARN if abs(ltr) >= 0.8 else _TEXT)
        self._text(surf, f"LTR = {ltr:+.2f}", (col[0], y1), c_ltr)
        over = st["r_lim"] > 0 and abs(st["r"]) > st["r_lim"]
        self._text(
            surf,
            f"yaw rate {st['r']:+.3f} rad/s  (limit {st['r_lim']:.3f})",
            (col[1], y1),
            _LIFTED if over else _TEXT,
        )

    def _draw_top_view(self, surf, st, path):
        pg = self._pg
        R = self._road_rect
        s = self._top_scale
        x_cam0 = st["X"] - 0.33 * R.width / s  # truck at a third of the view width
        y_top = self._y_center + R.height / (2 * s)

        def to_screen(X, Y):
            return (R.left + (X - x_cam0) * s, R.top + (y_top - Y) * s)

        def sy(Y):
            return R.top + (y_top - Y) * s

        prev_clip = surf.get_clip()
        surf.set_clip(R)
        pg.draw.rect(surf, _GRASS, R)
        hw = _LANE_WIDTH / 2
        lo, hi = min(_LANE_CENTERS) - hw, max(_LANE_CENTERS) + hw
        pg.draw.rect(surf, _ASPHALT, pg.Rect(R.left, int(sy(hi)), R.width, int(sy(lo) - sy(hi))))
        # the area between the two lanes is drawn lighter: road, but not a lane
        gap_hi, gap_lo = _LANE_CENTERS[1] - hw, _LANE_CENTERS[0] + hw
        pg.draw.rect(
            surf,
            _ASPHALT_GAP,
            pg.Rect(R.left, int(sy(gap_hi)), R.width, int(sy(gap_lo) - sy(gap_hi))),
        )
        lw = max(1, int(round(2 * self._k)))
        for yc in _LANE_CENTERS:
            for ye in (yc - hw, yc + hw):
                pg.draw.line(surf, _LANE_EDGE, (R.left, sy(ye)), (R.right, sy(ye)), lw)
            # dashes fixed in world X so the road visibly moves past the truck
            x_view_end = x_cam0 + R.width / s
            xd = math.floor(x_cam0 / (_DASH + _GAP)) * (_DASH + _GAP)
            while xd < x_view_end:
                a, _ = to_screen(xd, yc)
                b, _ = to_screen(xd + _DASH, yc)
                pg.draw.line(surf, _LANE_CENTER, (a, sy(yc)), (b, sy(yc)), lw)
                xd += _DASH + _GAP
        # distance ticks every 10 m on the road edge (reading speed off the frame)
        x_tick = math.ceil(x_cam0 / 10.0) * 10.0
        while x_tick < x_cam0 + R.width / s:
            px, _ = to_screen(x_tick, lo)
            pg.draw.line(surf, _TEXT_DIM, (px, sy(lo)), (px, sy(lo) + 5 * self._k), 1)
            self._text(
                surf,
                f"{x_tick:.0f}",
                (px, sy(lo) + 6 * self._k),
                _TEXT_DIM,
                self._font_small,
                "midtop",
            )
            x_tick += 10.0

        # reference path
        if path is not None:
            pth = np.asarray(path, dtype=float)
            if pth.ndim == 2 and pth.shape[0] >= 2 and pth.shape[1] >= 2:
                pth = pth[np.all(np.isfinite(pth[:, :2]), axis=1)]
                if pth.shape[0] >= 2:
                    pts = [to_screen(px, py) for px, py in pth[:, :2]]
                    pg.draw.lines(surf, _PATH, False, pts, max(1, int(round(2 * self._k))))
                    xs = pth[:, 0]
                    if np.all(np.diff(xs) > 0) and xs[0] <= st["X"] <= xs[-1]:
                        y_ref = float(np.interp(st["X"], xs, pth[:, 1]))
                        px, py = to_screen(st["X"], y_ref)
                        pg.draw.circle(surf, _PATH, (int(px), int(py)), max(2, int(3 * self._k)), 1)

        # trail
        if len(self._trail) >= 2:
            pts = [to_screen(px, py) for px, py in self._trail]
            pg.draw.aalines(surf, _TRAIL, False, pts)

        self._draw_truck(surf, to_screen, st["X"], st["Y"], st["psi"], st)
        self._text(
            surf, "top view", (R.left + 6 * self._k, R.top + 4 * self._k), _TEXT, self._font_small
        )
        self._text(
            surf,
            "reference",
            (R.right - 6 * self._k, R.top + 4 * self._k),
            _PATH,
            self._font_small,
            "topright",
        )
        surf.set_clip(prev_clip)

    def _draw_inset(self, surf, st):
        """Zoom on the truck in its body frame (front to the right): steer angles, loads."""
        pg, k = self._pg, self._k
        R = self._inset_rect
        pg.draw.rect(surf, _PANEL, R)
        prev_clip = surf.get_clip()
        surf.set_clip(R)
        self._text(surf, "zoom", (R.left + 6 * k, R.top + 4 * k), _TEXT_DIM, self._font_small)
        span_x = self._body_len + 1.0
        span_y = self._body_wid + 2.2  # room for the load labels
        zs = min((R.width - 8) / span_x, (R.height - 24 * k) / span_y)
        x_mid = (self._l_f + 1.0 - (self._l_r + 1.0)) / 2.0
        cx = R.centerx - x_mid * zs
        cy = R.top + 14 * k + (R.height - 14 * k) / 2

        def to_screen(xb, yb):
            return (cx + xb * zs, cy - yb * zs)

        self._draw_truck(surf, to_screen, 0.0, 0.0, 0.0, st, wheel_w=0.36)
        # velocity direction at the CG (body side-slip angle beta)
        v = math.hypot(st["v_x"], st["v_y"])
        if v > 0.1:
            L = 1.4 * zs
            ex, ey = cx + L * st["v_x"] / v, cy - L * st["v_y"] / v
            pg.draw.line(surf, _PATH, (cx, cy), (ex, ey), max(1, int(2 * k)))
            pg.draw.circle(surf, _PATH, (int(ex), int(ey)), max(2, int(2.5 * k)))
        pg.draw.circle(surf, _CG, (int(cx), int(cy)), max(2, int(3 * k)))
        # loads in kN beside each wheel
        for i, (xb, yb, _) in enumerate(self._wheel_layout(st)):
            px, py = to_screen(xb, math.copysign(self._body_wid / 2 + 0.12, yb))
            fz = st["fz"][i]
            col = _LIFTED if st["lifted"][i] else _TEXT
            label = "lifted" if st["lifted"][i] else f"{fz / 1e3:.1f} kN"
            self._text(
                surf, label, (px, py), col, self._font_small, "midbottom" if yb > 0 else "midtop"
            )
        beta = math.degrees(math.atan2(st["v_y"], max(abs(st["v_x"]), 1e-3)))
        self._text(
            surf,
            f"beta {beta:+.1f}\u00b0",
            (R.right - 6 * k, R.top + 4 * k),
            _PATH,
            self._font_small,
            "topright",
        )
        self._text(
            surf,
            f"steer f {math.degrees(st['delta_f']):+.2f}\u00b0  "
            f"r {math.degrees(st['delta_r']):+.2f}\u00b0",
            (R.left + 6 * k, R.bottom - 4 * k),
            _TEXT_DIM,
            self._font_small,
            "bottomleft",
        )
        surf.set_clip(prev_clip)

    def _draw_history(self, surf, st):
        """LTR and r / r_lim over the last few seconds."""
        pg, k = self._pg, self._k
        R = self._hist_rect
        pg.draw.rect(surf, _PANEL, R)
        pad_l, pad_r, pad_t, pad_b = 30 * k, 8 * k, 20 * k, 16 * k
        P = pg.Rect(
            int(R.left + pad_l),
            int(R.top + pad_t),
            int(R.width - pad_l - pad_r),
            int(R.height - pad_t - pad_b),
        )
        if P.width < 10 or P.height < 10:
            return
        r = self._text(surf, "LTR", (R.left + 6 * k, R.top + 4 * k), _OK, self._font_small)
        self._text(surf, "r / r_lim", (r.right + 10 * k, R.top + 4 * k), _YAW, self._font_small)
        self._text(
            surf,
            f"last {_HIST_SECONDS:.0f} s",
            (R.right - 6 * k, R.top + 4 * k),
            _TEXT_DIM,
            self._font_small,
            "topright",
        )
        y_max = 1.25

        def vy(v):
            return P.top + (y_max - max(-y_max, min(y_max, v))) / (2 * y_max) * P.height

        pg.draw.rect(surf, _BG, P)
        for lvl, col in ((1.0, _LIFTED), (-1.0, _LIFTED), (0.8, _WARN), (-0.8, _WARN)):
            y = vy(lvl)
            for xd in range(P.left, P.right, int(max(4, 8 * k))):
                pg.draw.line(surf, col, (xd, y), (min(xd + 4 * k, P.right), y), 1)
        pg.draw.line(surf, _DIVIDER, (P.left, vy(0)), (P.right, vy(0)), 1)
        for lvl in (1.0, 0.0, -1.0):
            self._text(
                surf,
                f"{lvl:+.0f}" if lvl else "0",
                (P.left - 4 * k, vy(lvl)),
                _TEXT_DIM,
                self._font_small,
                "midright",
            )
        t_now = st["t"]
        t0 = t_now - _HIST_SECONDS
        h = [e for e in self._hist if e[0] >= t0]
        if len(h) >= 2:
            arr = np.asarray(h)
            xs = P.left + (arr[:, 0] - t0) / _HIST_SECONDS * P.width
            for col_idx, col in ((2, _YAW), (1, _OK)):
                pts = list(zip(xs, [vy(v) for v in arr[:, col_idx]], strict=True))
                pg.draw.aalines(surf, col, False, pts)
        self._text(
            surf,
            f"t - {_HIST_SECONDS:.0f} s",
            (P.left, P.bottom + 2 * k),
            _TEXT_DIM,
            self._font_small,
            "topleft",
        )
        self._text(
            surf, "now", (P.right, P.bottom + 2 * k), _TEXT_DIM, self._font_small, "topright"
        )

    def _draw_rear_view(self, surf, st):
        pg, k = self._pg, self._k
        R = self._right_rect
        prev_clip = surf.get_clip()
        surf.set_clip(R)  # a large roll angle must not spill into the left panels
        pg.draw.rect(surf, _SKY, R)
        self._text(
            surf,
            "rear view (looking forward)",
            (R.left + 8 * k, R.top + 6 * k),
            _TEXT,
            self._font_small,
        )
        gauge_w = int(round(58 * k))
        view_w = R.width - gauge_w
        # metres -> px: fit about 3.4 m across and the body height
        top_z = self._h_u + self._h + 1.9  # box top: CG about at a third of the box height
        sc = min(view_w / 3.6, (R.height * 0.62) / (top_z + 0.3))
        ground_y = R.top + int(R.height * 0.76)
        cx = R.left + view_w / 2.0

        # (y lateral, +left; z up) -> screen; +y is to the left of the screen from behind
        def to_screen(y, z):
            return (cx - y * sc, ground_y - z * sc)

        pg.draw.rect(surf, _GROUND, pg.Rect(R.left, ground_y, R.width, R.bottom - ground_y))
        pg.draw.line(surf, _TEXT_DIM, (R.left, ground_y), (R.right, ground_y), 2)

        phi = st["phi"]
        cph, sph = math.cos(phi), math.sin(phi)
        z_axis = self._h_u

        def rolled(y, z):
            """Body point (y, z) rolled by phi about the roll axis (0, h_u)."""
            zr = z - z_axis
            # phi > 0 rolls the body toward -y (to the right of the screen)
            return to_screen(y * cph - zr * sph, z_axis + y * sph + zr * cph)

        def body_rect(y0, y1, z0, z1):
            return [rolled(y0, z0), rolled(y1, z0), rolled(y1, z1), rolled(y0, z1)]

        hw = self._t_w / 2
        # axle (unsprung, not rolled) and the wheels
        pg.draw.line(
            surf, _WHEEL, to_screen(hw, self._r_w), to_screen(-hw, self._r_w), max(2, int(4 * k))
        )
        # sprung body: chassis frame + box, rolled about the roll axis
        z_frame0, z_frame1 = 2 * self._r_w - 0.05, 2 * self._r_w + 0.2
        z_box0 = z_frame1
        # suspension links from the axle to the frame
        for yy in (0.55 * hw, -0.55 * hw):
            pg.draw.line(
                surf,
                (140, 140, 150),
                to_screen(yy, self._r_w),
                rolled(yy, z_frame0),
                max(1, int(2 * k)),
            )
        self._poly(
            surf,
            body_rect(0.55 * hw + 0.1, -0.55 * hw - 0.1, z_frame0, z_frame1),
            (60, 62, 70),
            _BODY_EDGE,
        )
        bw = self._body_wid / 2
        self._poly(surf, body_rect(bw, -bw, z_box0, top_z), _BODY, _BODY_EDGE)
        # a stripe on the box makes the roll angle easier to read
        self._poly(surf, body_rect(bw, -bw, top_z - 0.35, top_z - 0.25), _CAB)
        slot_w, gap = 0.34, 0.06
        for i in range(4):
            side = 1.0 if i % 2 == 0 else -1.0  # left wheels at +y (screen left)
            rear = i >= 2
            # per side: front tire inboard, rear tire outboard
            yc = side * (hw + (slot_w + gap) / 2 * (1 if rear else -1))
            ratio = st["fz"][i] / self._fz_static[i]
            lifted = st["lifted"][i]
            braked = rear and st["T_b"][i - 2] > _BRAKE_EPS
            x0, y0 = to_screen(yc + slot_w / 2, 2 * self._r_w)
            x1, y1 = to_screen(yc - slot_w / 2, 0.0)
            slot = pg.Rect(int(x0), int(y0), max(2, int(x1 - x0)), max(2, int(y1 - y0)))
            pg.draw.rect(surf, (18, 18, 20), slot)
            if not lifted:
                fw = max(1, int(round(slot.width * min(ratio / 2.0, 1.0))))
                fill = pg.Rect(0, 0, fw, slot.height)
                fill.center = slot.center
                pg.draw.rect(surf, _load_colour(ratio), fill)
            edge = _LIFTED if lifted else (_BRAKE if braked else (150, 150, 155))
            pg.draw.rect(surf, edge, slot, max(1, int(round((3 if (lifted or braked) else 1) * k))))
            self._text(
                surf,
                "R" if rear else "F",
                (slot.centerx, ground_y + 2 * k),
                _TEXT_DIM,
                self._font_small,
                "midtop",
            )
        # vertical reference through the roll axis and the rolled body centre line
        for zz in np.arange(0.0, top_z + 0.4, 0.2):
            a = to_screen(0.0, zz)
            b = to_screen(0.0, min(zz + 0.1, top_z + 0.4))
            pg.draw.line(surf, _TEXT_DIM, a, b, 1)
        pg.draw.line(surf, _CG, rolled(0.0, z_axis), rolled(0.0, top_z), 1)
        cg = rolled(0.0, self._h_u + self._h)
        pg.draw.circle(surf, _CG, (int(cg[0]), int(cg[1])), max(3, int(4 * k)))
        ax = to_screen(0.0, z_axis)
        pg.draw.circle(surf, _TEXT, (int(ax[0]), int(ax[1])), max(2, int(3 * k)), 1)
        self._text(surf, "CG", (cg[0] + 6 * k, cg[1]), _CG, self._font_small, "midleft")

        # labels: roll angle, side names, loads
        self._text(
            surf,
            f"roll phi = {math.degrees(phi):+.2f}\u00b0",
            (cx, R.top + 26 * k),
            _TEXT,
            self._font,
            "midtop",
        )
        fz = st["fz"]
        yl = ground_y + 22 * k
        for name, load, lifted_pair, anchor, px in (
            ("left", fz[0] + fz[2], st["lifted"][0] and st["lifted"][2], "topleft", R.left + 8 * k),
            (
                "right",
                fz[1] + fz[3],
                st["lifted"][1] and st["lifted"][3],
                "topright",
                R.left + view_w - 8 * k,
            ),
        ):
            self._text(
                surf,
                f"{name} {load / 1e3:.1f} kN",
                (px, yl),
                _LIFTED if lifted_pair else _TEXT,
                self._font_small,
                anchor,
            )
        self._text(
            surf,
            "tire: width = F_z (2x static full)",
            (cx, R.bottom - 6 * k),
            _TEXT_DIM,
            self._font_small,
            "midbottom",
        )

        self._draw_ltr_gauge(
            surf,
            st,
            pg.Rect(R.left + view_w, R.top + int(44 * k), gauge_w, ground_y - R.top - int(44 * k)),
        )
        surf.set_clip(prev_clip)

    def _draw_ltr_gauge(self, surf, st, G):
        pg, k = self._pg, self._k
        bar_w = int(round(16 * k))
        top = G.top + int(14 * k)
        bot = G.bottom - int(6 * k)
        bx = G.left + int(8 * k)
        bar = pg.Rect(bx, top, bar_w, bot - top)
        pg.draw.rect(surf, _BG, bar)
        ltr = st["ltr"]

        def gy(v):  # +1 at the top
            return bar.top + (1.0 - v) / 2.0 * bar.height

        colour = _LIFTED if abs(ltr) >= 1.0 - 1e-9 else (_WARN if abs(ltr) >= 0.8 else _OK)
        y0, y1 = gy(0.0), gy(ltr)
        fill = pg.Rect(bar.left, int(min(y0, y1)), bar.width, max(1, int(abs(y1 - y0))))
        pg.draw.rect(surf, colour, fill)
        pg.draw.rect(surf, _DIVIDER, bar, 1)
        for v in (1.0, 0.8, 0.0, -0.8, -1.0):
            y = gy(v)
            col = _LIFTED if abs(v) == 1.0 else (_WARN if v else _TEXT_DIM)
            pg.draw.line(surf, col, (bar.left - 3 * k, y), (bar.right + 3 * k, y), 2 if v else 1)
            self._text(
                surf,
                "0" if not v else f"{v:+.1f}".replace(".0", ""),
                (bar.right + 5 * k, y),
                col,
                self._font_small,
                "midleft",
            )
        self._text(
            surf, "LTR", (bar.centerx, bar.top - 3 * k), _TEXT, self._font_small, "midbottom"
        )

"""Roads of ``LateralTracking-v0``: the paper's S-curve reconstruction, a step, random roads, and
highway-env lanes.

One :class:`LateralScenario` is the single source of the road curvature: the plant integrates on
its :class:`~vehgym.models.road_path.RoadPath`, and the observation's preview and a controller's
horizon preview (``env.unwrapped.preview(n)``) read the same path, so they can never disagree
(DESIGN "Scenario object").

Curvature is a function of **arc length** (the plant's ``s``); profiles given in time (the paper's
Fig. 3 is a curvature history) are mapped to arc length at the nominal progress ``v_x`` (the
vehicle's ṡ = v_x cos e_ψ / (1 + γ e_y) differs from v_x by < 0.1 % inside the constraint set).

* ``"paper"`` (spec §5, recommended reconstruction [GUESS]; the paper's Fig. 3 survives only as a
  caption): γ = 0 for t < 2 s, +γ_s for 2 ≤ t < 10 s, −γ_s for 10 ≤ t < 18 s, 0 until 30 s,
  γ_s = 0.0025 1/m (R = 400 m), abrupt changes.
* ``"step"`` (spec §5 preset [GUESS]): 0 → γ_s at t = 1 s, 20 s.
* ``"random"`` (spec §5 preset [GUESS], for training and held-out evaluation): piecewise-constant
  curvature, levels uniform in [−γ̄, γ̄] with γ̄ = ``curvature_scale`` × the constraints'
  ``gamma_max`` (the bound the guarantee assumes, 0.0025 1/m by default), dwell times uniform in
  [2, 8] s, 30 s, starting straight for 1 s.  ``curvature_scale`` > 1 draws roads **outside the
  guarantee** (``scenario.outside_guarantee`` is then True).
* ``"clothoid"``: the paper's S-curve with clothoid transitions of 1 s (bounded curvature rate),
  the road type of the group's later work (spec §1).
* ``"random-clothoid"``: random roads **inside the MPC guarantee** of
  :mod:`vehgym.baselines.lateral_guarantee`: levels as ``"random"``, joined by clothoids with
  |dγ/ds| ≤ ``GAMMA_RATE_MAX`` (5e-5 1/m²).  ``"random"``, ``"paper"``, ``"step"`` and ``"clothoid"``
  change curvature faster than that (jumps, 1 s transitions): the MPC previews them, but its
  recursive-feasibility proof assumes the rate bound.
* :func:`from_highway_env_lane`: any highway-env ``StraightLane`` / ``CircularLane`` / ``SineLane``
  (highway-env is an optional extra, imported lazily).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..models.lateral_params import GAMMA_RATE_MAX
from ..models.road_path import RoadPath
from ._draws import uniform

__all__ = [
    "LateralScenario",
    "SCENARIOS",
    "make_scenario",
    "paper_scenario",
    "step_scenario",
    "clothoid_scenario",
    "random_scenario",
    "random_clothoid_scenario",
    "from_highway_env_lane",
    "PAPER_GAMMA_S",
]

PAPER_GAMMA_S = 0.0025  # 1/m, spec §5 (R = 400 m)
_TAIL = 10.0  # s of road beyond the horizon, so previews never run off the designed road


@dataclass(frozen=True)
class LateralScenario:
    """A road (``path``), an episode length ``duration`` (s) and the curvature bound it was drawn
    within (``gamma_bound``, 1/m); ``outside_guarantee`` marks roads drawn beyond the constraints'
    ``gamma_max``."""

    name: str
    path: RoadPath
    duration: float
    gamma_bound: float
    outside_guarantee: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(
                f"scenario duration must be a positive number of s, got {self.duration}"
            )
        if not isinstance(self.path, RoadPath):
            raise ValueError(f"scenario path must be a RoadPath, got {type(self.path).__name__}")

    def curvature(self, s: float | np.ndarray) -> np.ndarray:
        """Point curvature γ(s), 1/m."""
        return self.path.curvature(s)

    def preview(self, s: float, ds: float, n: int) -> np.ndarray:
        """Curvature held over the next ``n`` intervals of length ``ds`` m from ``s`` (1/m)."""
        return self.path.mean_curvature(s, ds, n)

    def max_abs_curvature(self) -> float:
        """max |γ| over the designed road, 1/m."""
        smp = self.path.sample(ds=max(self.path.length / 20000, 0.05))
        return float(np.max(np.abs(smp["curvature"])))


def _time_profile(
    name: str, times: list[float], values: list[float], duration: float, v_x: float, bound: float
) -> LateralScenario:
    path = RoadPath.piecewise_constant([t * v_x for t in times], values, (duration + _TAIL) * v_x)
    return LateralScenario(name, path, duration, bound)


def paper_scenario(v_x: float, gamma_s: float = PAPER_GAMMA_S) -> LateralScenario:
    """The spec §5 S-curve at speed ``v_x`` (m/s): ±``gamma_s`` (1/m), changes at 2, 10, 18 s, 30 s."""
    return _time_profile(
        "paper", [0.0, 2.0, 10.0, 18.0], [0.0, gamma_s, -gamma_s, 0.0], 30.0, v_x, abs(gamma_s)
    )


def step_scenario(v_x: float, gamma_s: float = PAPER_GAMMA_S) -> LateralScenario:
    """A single curvature step 0 → ``gamma_s`` at t = 1 s, 20 s (spec §5 preset)."""
    return _time_profile("step", [0.0, 1.0], [0.0, gamma_s], 20.0, v_x, abs(gamma_s))


def clothoid_scenario(
    v_x: float, gamma_s: float = PAPER_GAMMA_S, transition: float = 1.0
) -> LateralScenario:
    """The S-curve with clothoid transitions of ``transition`` s centred on the paper's switch times."""
    T = transition
    L = lambda t: t * v_x  # noqa: E731 - local time → distance map
    g = gamma_s
    segs = (
        (L(2.0 - T / 2), 0.0, 0.0),
        (L(T), 0.0, g),
        (L(8.0 - T), g, g),
        (L(T), g, -g),
        (L(8.0 - T), -g, -g),
        (L(T), -g, 0.0),
        (L(12.0 - T / 2 + _TAIL), 0.0, 0.0),
    )
    return LateralScenario("clothoid", RoadPath(segs), 30.0, abs(g))


def random_scenario(
    rng: np.random.Generator,
    v_x: float,
    gamma_max: float,
    curvature_scale: float = 1.0,
    duration: float = 30.0,
) -> LateralScenario:
    """Piecewise-constant curvature with |γ| ≤ ``curvature_scale · gamma_max`` (1/m), dwell 2–8 s.

    Every draw comes from ``rng`` (the env's ``np_random``; :func:`~vehgym.envs._draws.uniform`
    is ``rng.uniform``, bit for bit, without its per-call overhead).
    """
    bound = curvature_scale * gamma_max
    times, values = [0.0], [0.0]
    t = 1.0
    while t < duration + _TAIL:
        times.append(t)
        values.append(uniform(rng, -bound, bound))
        t += uniform(rng, 2.0, 8.0)
    path = RoadPath.piecewise_constant(
        [x * v_x for x in times], values, (duration + _TAIL) * v_x + v_x
    )
    return LateralScenario("random", path, duration, bound, outside_guarantee=curvature_scale > 1.0)


def random_clothoid_scenario(
    rng: np.random.Generator,
    v_x: float,
    gamma_max: float,
    rate_max: float = GAMMA_RATE_MAX,
    duration: float = 30.0,
) -> LateralScenario:
    """Random roads *inside* the MPC guarantee: |γ| ≤ ``gamma_max`` (1/m) and |dγ/ds| ≤
    ``rate_max`` (1/m²).  Levels uniform in [−γ_max, γ_max], held 2–8 s, joined by clothoids of
    rate uniform in [0.5, 1] × ``rate_max``; straight for the first second.  (The ``"random"``
    family jumps between levels: its curvature rate is unbounded.)"""
    segs: list[tuple[float, float, float]] = [(v_x, 0.0, 0.0)]
    g, s_end = 0.0, (duration + _TAIL) * v_x + v_x
    s = v_x
    while s < s_end:
        target = uniform(rng, -gamma_max, gamma_max)
        rate = uniform(rng, 0.5, 1.0) * rate_max
        L = abs(target - g) / rate
        if L > 0:
            segs.append((L, g, target))
            s += L
        hold = uniform(rng, 2.0, 8.0) * v_x
        segs.append((hold, target, target))
        s += hold
        g = target
    return LateralScenario("random-clothoid", RoadPath(tuple(segs)), duration, gamma_max)


SCENARIOS = ("paper", "step", "clothoid", "random", "random-clothoid")


def make_scenario(
    spec: str | LateralScenario,
    rng: np.random.Generator,
    v_x: float,
    gamma_max: float,
    curvature_scale: float = 1.0,
) -> LateralScenario:
    """Scenario by name (``"random"`` draws from ``rng``) or a :class:`LateralScenario` as is."""
    if isinstance(spec, LateralScenario):
        return spec
    if spec == "paper":
        return paper_scenario(v_x)
    if spec == "step":
        return step_scenario(v_x)
    if spec == "clothoid":
        return clothoid_scenario(v_x)
    if spec == "random":
        return random_scenario(rng, v_x, gamma_max, curvature_scale)
    if spec == "random-clothoid":
        return random_clothoid_scenario(rng, v_x, curvature_scale * gamma_max)
    raise ValueError(
        f"unknown LateralTracking scenario {spec!r}; valid: {list(SCENARIOS)} or a LateralScenario"
    )


# ---------------------------------------------------------------------- highway-env adapter
def from_highway_env_lane(
    lane: Any, duration: float | None = None, v_x: float = 75.0 / 3.6, resolution: float = 0.5
) -> LateralScenario:
    """A scenario on a highway-env lane (``StraightLane``, ``CircularLane``, ``SineLane``, or any
    lane with ``position(longitudinal, lateral)`` and ``length``).

    highway-env parametrises ``SineLane`` by the chord (its x-like longitudinal coordinate), not by
    arc length; the lane is therefore sampled densely (5 cm), its true arc length accumulated
    from the lane's own positions (chord sums on two grids, Richardson-extrapolated to O(h⁴)),
    the curvature taken from the derivatives of those positions, and
    the result resampled every ``resolution`` m of **true** arc length into a clothoid chain (a
    piecewise-linear curvature in s).  ``duration`` defaults to the time the lane lasts at v_x.
    """
    try:
        import highway_env.road.lane  # noqa: F401 - optional extra, checked here only
    except ImportError as e:  # pragma: no cover - the extra is installed in CI
        raise ImportError(
            "from_highway_env_lane needs highway-env: pip install 'vehgym[highway]'"
        ) from e
    L = float(lane.length)
    if not (math.isfinite(L) and L > 0):
        raise ValueError(f"lane length must be positive and finite, got {L}")
    # Dense samples in the lane's own longitudinal coordinate (the chord for SineLane).
    m = max(2001, int(math.ceil(L / 0.05)) | 1)
    u = np.linspace(0.0, L, m)
    pts = np.array([lane.position(float(x), 0.0) for x in u])
    d = np.gradient(pts, u, axis=0, edge_order=2)
    dd = np.gradient(d, u, axis=0, edge_order=2)
    speed = np.hypot(d[:, 0], d[:, 1])
    kappa = ((d[:, 0] * dd[:, 1] - d[:, 1] * dd[:, 0]) / speed**3)[0::2]
    # True arc length at the even nodes: chord sums on the fine and on the coarse grid (both
    # O(h^2)), Richardson-extrapolated to O(h^4) (m is odd, so the coarse grid is pts[0::2]).
    fine = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])[0::2]
    coarse = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts[0::2], axis=0).T))])
    s = (4.0 * fine - coarse) / 3.0
    n_out = max(2, int(math.ceil(s[-1] / resolution)) + 1)
    s_out = np.linspace(0.0, s[-1], n_out)
    k_out = np.interp(s_out, s, kappa)
    heading0 = math.atan2(d[0, 1], d[0, 0])
    path = RoadPath.from_samples(
        s_out, k_out, x0=float(pts[0, 0]), y0=float(pts[0, 1]), theta0=heading0
    )
    dur = float(s[-1] / v_x) if duration is None else float(duration)
    bound = float(np.max(np.abs(k_out)))
    return LateralScenario(f"highway-env:{type(lane).__name__}", path, dur, bound)

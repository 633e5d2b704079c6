"""Scenarios of ``TruckRollover-v0``: lane-change reference, wind gust, driver steer disturbance.

One :class:`TruckScenario` object is the single source of every time signal: the plant's
disturbance vector, the observation's preview and a controller's horizon preview all call the
same methods, so they can never disagree (DESIGN "Scenario object").

``"paper"`` (specs/truck-rollover.md §6): v_x = 15 m/s, μ = 1, Y_ref steps 0 → 10 m at 0.5 s
(A15), a persistent 10 m/s side-wind gust toward +Y from 1 s (§2.6, A16), a persistent δ_f = +10°
driver steer step from 2 s (A16), 15 s.

``"random"``: a family around the paper case for training, every draw from the env's
``np_random`` (:meth:`TruckScenario.sample` documents the ranges).

``"dbc"``: the paper manoeuvre on a packed-snow road (μ = 0.35), where the yaw rate reaches the
differential-braking gate 0.8 μg/v_x (spec §4.1) and rear steering alone loses yaw stability
(Eq. 8).  The controllers are told the road's μ (``SCENARIO_ENV_KWARGS["dbc"]``:
``nominal_params={"mu": 0.35}``; Eq. 8 assumes μ is known).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..models.truck import wind_force_moment
from ..models.truck_params import TruckParams
from ._draws import pick, uniform
from ._validation import Bound, bounds_table, check_bounds

__all__ = ["TruckScenario", "SCENARIOS", "SCENARIO_BOUNDS", "SCENARIO_ENV_KWARGS", "make_scenario"]

#: Documented physical range of every :class:`TruckScenario` field (checked at construction).
SCENARIO_BOUNDS: dict[str, Bound] = {
    "v0": Bound(
        2.0,
        35.0,
        "m/s",
        "above the 2 m/s stall termination; 35 m/s (126 km/h) is above a heavy truck's top speed "
        "and keeps v_x inside its observation bound (40 m/s)",
        low_open=True,
    ),
    "mu": Bound(0.1, 1.2, "-", "ice (~0.1) to dry asphalt with truck tires (~1.0, spec §2.4)"),
    "lane_offset": Bound(
        -20.0, 20.0, "m", "a lane change of up to ~5 lanes; below the 30 m road-departure limit"
    ),
    "lane_change_time": Bound(0.0, None, "s", "onset time, within the duration"),
    "lane_change_ramp": Bound(0.0, 20.0, "s", "0 is the paper's step (A15)"),
    "wind_speed": Bound(
        -40.0,
        40.0,
        "m/s",
        "side wind up to hurricane force (33 m/s) with margin; 40 m/s gives 20 kN, 14 % of the "
        "truck's weight (spec §2.6 fallback aerodynamics)",
    ),
    "wind_onset": Bound(0.0, None, "s", "onset time, within the duration"),
    "steer_deg": Bound(-30.0, 30.0, "deg", "driver front steer step; the obs bound is 0.6 rad"),
    "steer_onset": Bound(0.0, None, "s", "onset time, within the duration"),
    "steer_ramp": Bound(0.0, 20.0, "s", "0 is the paper's step (A16)"),
    "duration": Bound(
        0.0,
        600.0,
        "s",
        "the env precomputes the scenario's signals at reset; 10 min covers any manoeuvre",
        low_open=True,
    ),
}


@dataclass(frozen=True)
class TruckScenario:
    """A lane-change manoeuvre with a side-wind gust and a driver steer step.

    All times in s, speeds in m/s, angles in degrees for the *_deg fields, positions in m.
    Steps are smoothed over ``ramp`` seconds with a cosine blend (0: a true step, as the paper).
    Every field is checked for type, finiteness and its physical range (:data:`SCENARIO_BOUNDS`,
    ``ValueError`` naming the field); onset times must lie within ``duration``.
    """

    name: str = "paper"
    v0: float = 15.0
    mu: float = 1.0
    lane_offset: float = 10.0
    lane_change_time: float = 0.5
    lane_change_ramp: float = 0.0
    wind_speed: float = 10.0
    wind_onset: float = 1.0
    steer_deg: float = 10.0
    steer_onset: float = 2.0
    steer_ramp: float = 0.0
    duration: float = 15.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ValueError(f"TruckScenario: name must be a str, got {self.name!r}")
        # Type, finiteness and documented physical range of every field (SCENARIO_BOUNDS).
        check_bounds("TruckScenario", self, SCENARIO_BOUNDS)
        for f in ("lane_change_time", "wind_onset", "steer_onset"):
            if getattr(self, f) > self.duration:
                raise ValueError(
                    f"TruckScenario: {f} ({getattr(self, f)} s) must not exceed duration "
                    f"({self.duration} s)"
                )

    # ---------------------------------------------------------------- signals (vectorized)
    @staticmethod
    def _blend(t: np.ndarray, onset: float, ramp: float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if ramp <= 0.0:
            # The tolerance keeps k * dt == onset on the "after" side despite rounding.
            return (t >= onset - 1e-9).astype(float)
        s = np.minimum(np.maximum((t - onset) / ramp, 0.0), 1.0)  # np.clip, without its overhead
        return 0.5 - 0.5 * np.cos(np.pi * s)

    def y_ref(self, t) -> np.ndarray:
        """Lateral position reference Y_ref(t), m (A15)."""
        return self.lane_offset * self._blend(t, self.lane_change_time, self.lane_change_ramp)

    def delta_f(self, t) -> np.ndarray:
        """Driver front steer δ_f(t), rad (measured disturbance)."""
        return math.radians(self.steer_deg) * self._blend(t, self.steer_onset, self.steer_ramp)

    def wind_speed_at(self, t) -> np.ndarray:
        """Side-wind speed toward +Y, m/s (unmeasured disturbance)."""
        return self.wind_speed * self._blend(t, self.wind_onset, 0.0)

    def disturbance(self, t, params: TruckParams) -> np.ndarray:
        """Plant disturbance vector(s) [δ_f, F_w, M_w, v_set] at time(s) ``t``; shape (..., 4)."""
        t = np.asarray(t, dtype=float)
        vw = self.wind_speed_at(t)
        Fw, Mw = wind_force_moment(vw, params)
        return np.stack(
            np.broadcast_arrays(self.delta_f(t), Fw, Mw, np.full_like(t, self.v0)), axis=-1
        )

    # ---------------------------------------------------------------- randomized family
    @classmethod
    def sample(cls, rng: np.random.Generator) -> TruckScenario:
        """Draw a training scenario from ``rng`` (the env's ``np_random``).

        Ranges (uniform unless stated): v0 in [12, 18] m/s; μ in [0.8, 1.0]; lane offset
        ±[3, 10] m (random side) at [0.3, 2] s, ramp in [0, 2] s; wind speed in [0, 15] m/s
        toward ±Y from [0.5, 5] s; driver steer ±[3, 12]° from [1, 5] s, ramp in [0, 0.5] s.
        """
        # _draws: the same draws as rng.uniform / rng.choice, bit for bit, at ~1/3 and ~1/8 of
        # their per-call cost (each sub-env reset of a vector env makes these 13 draws)
        side = pick(rng, _SIGNS)
        return cls(
            name="random",
            v0=uniform(rng, 12.0, 18.0),
            mu=uniform(rng, 0.8, 1.0),
            lane_offset=side * uniform(rng, 3.0, 10.0),
            lane_change_time=uniform(rng, 0.3, 2.0),
            lane_change_ramp=uniform(rng, 0.0, 2.0),
            wind_speed=pick(rng, _SIGNS) * uniform(rng, 0.0, 15.0),
            wind_onset=uniform(rng, 0.5, 5.0),
            steer_deg=pick(rng, _SIGNS) * uniform(rng, 3.0, 12.0),
            steer_onset=uniform(rng, 1.0, 5.0),
            steer_ramp=uniform(rng, 0.0, 0.5),
        )


_SIGNS = (-1.0, 1.0)

SCENARIOS = {
    "paper": TruckScenario(),
    # A mild manoeuvre the uncontrolled truck survives (integration and symmetry checks).
    "benign": TruckScenario(
        name="benign",
        lane_offset=3.5,
        lane_change_ramp=3.0,
        wind_speed=5.0,
        steer_deg=2.0,
        steer_ramp=0.5,
    ),
    # The paper manoeuvre on packed snow: the DBC gate is reached (README "Differential braking").
    "dbc": TruckScenario(name="dbc", mu=0.35),
    "random": None,
}

# Env arguments a named scenario is meant to run with (evaluate.py passes them to gym.make).
SCENARIO_ENV_KWARGS: dict[str, dict] = {"dbc": {"nominal_params": {"mu": 0.35}}}


def make_scenario(name: str | TruckScenario, rng: np.random.Generator) -> TruckScenario:
    """Scenario by name (``"random"`` draws from ``rng``) or a :class:`TruckScenario` as is."""
    if isinstance(name, TruckScenario):
        return name
    if name not in SCENARIOS:
        raise ValueError(
            f"unknown TruckRollover scenario {name!r}; valid: {sorted(SCENARIOS)} or a TruckScenario"
        )
    sc = SCENARIOS[name]
    return TruckScenario.sample(rng) if sc is None else sc


__doc__ = (
    (__doc__ or "")
    + "\nField ranges of :class:`TruckScenario` (:data:`SCENARIO_BOUNDS`, checked at "
    + "construction):\n\n"
    + bounds_table(SCENARIO_BOUNDS)
    + "\n"
)

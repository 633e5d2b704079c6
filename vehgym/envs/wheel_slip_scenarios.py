"""Scenarios of ``WheelSlip-v0``: initial speed, road surface(s) along the track, driver demand.

One :class:`WheelSlipScenario` is the single source of the road friction the plant integrates
(surface as a function of the distance travelled), of the driver's brake demand the observation
shows, of the slip target, and of the stopping-distance bounds the env reports, so that these
can never disagree (DESIGN "Scenario object").

Named scenarios (``SCENARIOS``):

| name | v0 | road | driver demand T_bD(t) | source |
|---|---|---|---|---|
| ``"emergency"`` (default) | 20 m/s | dry asphalt | full authority (T_max) from t = 0 | SURVEY §5 acceptance test |
| ``"paper"`` | 25 m/s | dry asphalt | ramp 0 → 1500 N m over 1.0 s, then held | spec §5 S1-S3, §8.1 [GUESS] defaults |
| ``"mu-jump"`` | 20 m/s | dry asphalt, wet asphalt from s = 5 m, snow from s = 10 m | full authority from t = 0 | placeholder (the thesis has no μ-jump, spec §5) |
| ``"random"`` | U[10, 30] m/s | see :meth:`WheelSlipScenario.sample` | | training family |

The slip target is λ_d = 0.1 in every named scenario (spec §4.3: "around 0.1").  Surfaces are
the four rows of spec §2.3 Table 2.1 (:data:`vehgym.models.burckhardt.SURFACES`); names are
accepted with ``-`` or ``_`` (``"dry-asphalt"`` = ``"dry_asphalt"``).

Stopping-distance bounds (SURVEY §5): an episode ends when the vehicle speed falls below
``u_stop``, so every bound is the distance from ``v0`` down to ``u_stop`` (not to standstill,
which would make a cut-off look "better than ideal"):

* ideal: the whole road used at its peak friction μ_max (no actuator, no transient),
  ``Σ_segments`` of ``(v_in² − v_out²) / (2 μ_max g)``, i.e. ``(v0² − u_stop²)/(2 μ_max g)``
  on a single surface;
* locked: the same with the locked-wheel friction μ(1).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..models import burckhardt as bk
from ._validation import Bound, bounds_table, check_bounds, check_number

#: Documented range of every number of :class:`WheelSlipScenario` (checked at construction).
SCENARIO_BOUNDS: dict[str, Bound] = {
    "v0": Bound(
        2.0,
        50.0,
        "m/s",
        "above the 2 m/s ABS cut-off; 180 km/h; the obs bound is 60 m/s",
        low_open=True,
    ),
    "target_slip": Bound(
        0.0,
        1.0,
        "-",
        "a slip set-point strictly between free rolling and lock",
        low_open=True,
        high_open=True,
    ),
    "driver_torque": Bound(
        0.0,
        None,
        "N m",
        "the driver's final demand; inf = full authority (the env's T_max)",
        allow_inf=True,
    ),
    "driver_ramp_time": Bound(0.0, 30.0, "s", "0: a step at driver_onset"),
    "driver_onset": Bound(0.0, 30.0, "s", "when the driver starts braking"),
    "duration": Bound(0.0, 600.0, "s", "episode horizon; the env truncates there", low_open=True),
}

__all__ = [
    "WheelSlipScenario",
    "SCENARIOS",
    "SCENARIO_BOUNDS",
    "SURFACE_NAMES",
    "surface_key",
    "make_scenario",
    "stopping_distance_bound",
]

#: Surfaces by their public (hyphenated) names.
SURFACE_NAMES = ("dry-asphalt", "wet-asphalt", "cobblestone", "snow")


def surface_key(name: str) -> str:
    """Canonical hyphenated surface name; ``ValueError`` listing the valid names otherwise."""
    if isinstance(name, str):
        key = name.strip().lower().replace("_", "-")
        if key in SURFACE_NAMES:
            return key
    raise ValueError(f"unknown road surface {name!r}; valid surfaces: {list(SURFACE_NAMES)}")


def surface_params(name: str) -> bk.BurckhardtParams:
    """Burckhardt coefficients of a named surface (spec §2.3 Table 2.1)."""
    return bk.SURFACES[surface_key(name).replace("-", "_")]


def stopping_distance_bound(
    v0: float, u_stop: float, segments, g: float, which: str = "ideal"
) -> float:
    """Distance (m) to brake from ``v0`` to ``u_stop`` at constant friction per road segment.

    ``segments``: ((start_distance_m, BurckhardtParams), ...) ascending, first start 0;
    ``which``: ``"ideal"`` (μ_max of each surface) or ``"locked"`` (μ(1)).  Piecewise exact:
    on a segment with friction μ the squared speed falls by 2 μ g per metre.
    """
    if which not in ("ideal", "locked"):
        raise ValueError(f"which must be 'ideal' or 'locked', got {which!r}")
    v2 = float(v0) ** 2
    target = float(u_stop) ** 2
    if v2 <= target:
        return 0.0
    for i, (start, p) in enumerate(segments):
        mu_ = float(p.mu_max if which == "ideal" else p.mu_locked)
        end = segments[i + 1][0] if i + 1 < len(segments) else math.inf
        need = (v2 - target) / (2.0 * mu_ * g)
        if start + need <= end:
            return float(start + need)
        v2 -= 2.0 * mu_ * g * (end - start)
    raise AssertionError("unreachable: the last segment is unbounded")  # pragma: no cover


@dataclass(frozen=True)
class WheelSlipScenario:
    """One straight-line braking manoeuvre.

    Attributes (SI units):
        name: label.
        v0: initial vehicle speed, m/s (the wheel starts free rolling, ω0 = v0/R_e, spec §8.1).
        surfaces: road surface names, the first from s = 0.
        switch_distances: distances (m) at which ``surfaces[1:]`` start, ascending, > 0.
        target_slip: slip set-point λ_d (spec §4.3: 0.1).
        driver_torque: the driver's final brake demand, N m; ``math.inf`` = full authority (the
            env's T_max).
        driver_ramp_time: time for the demand to ramp linearly from 0 to ``driver_torque``, s
            (0: a step at ``driver_onset``).
        driver_onset: time the driver starts braking, s.
        duration: the episode's horizon, s; the env truncates there (30 s: the longest stop, a
            locked wheel on snow from 30 m/s, takes 23.5 s).

    Every number is checked for type, finiteness and its range (:data:`SCENARIO_BOUNDS`,
    ``ValueError`` naming the field) at construction.
    """

    name: str = "emergency"
    v0: float = 20.0
    surfaces: tuple[str, ...] = ("dry-asphalt",)
    switch_distances: tuple[float, ...] = ()
    target_slip: float = 0.1
    driver_torque: float = math.inf
    driver_ramp_time: float = 0.0
    driver_onset: float = 0.0
    duration: float = 30.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ValueError(f"WheelSlipScenario: name must be a str, got {self.name!r}")
        # Type, finiteness and documented physical range of every number (SCENARIO_BOUNDS).
        check_bounds("WheelSlipScenario", self, SCENARIO_BOUNDS)
        if isinstance(self.surfaces, (str, bytes)) or not isinstance(self.surfaces, Iterable):
            surfaces_in: tuple = (self.surfaces,)
        else:
            surfaces_in = tuple(self.surfaces)
        if isinstance(self.switch_distances, (str, bytes)) or not isinstance(
            self.switch_distances, Iterable
        ):
            raise ValueError(
                "WheelSlipScenario: switch_distances must be a sequence of distances in m, "
                f"got {self.switch_distances!r}"
            )
        for j, x in enumerate(self.switch_distances):
            check_number(
                "WheelSlipScenario",
                f"switch_distances[{j}]",
                x,
                0.0,
                2000.0,
                unit="m",
                low_open=True,
            )
        try:
            surfaces = tuple(surface_key(s) for s in surfaces_in)
        except ValueError as e:
            raise ValueError(f"WheelSlipScenario: {e}") from None
        if not surfaces:
            raise ValueError("WheelSlipScenario.surfaces must name at least one surface")
        object.__setattr__(self, "surfaces", surfaces)
        d = tuple(float(x) for x in self.switch_distances)
        if len(d) != len(surfaces) - 1:
            raise ValueError(
                f"WheelSlipScenario: {len(surfaces)} surfaces need {len(surfaces) - 1} switch distances, got {len(d)}"
            )
        if any(not math.isfinite(x) or x <= 0 for x in d) or any(
            b <= a for a, b in itertools.pairwise(d)
        ):
            raise ValueError(
                f"WheelSlipScenario.switch_distances must be finite, > 0 and ascending, got {d}"
            )
        object.__setattr__(self, "switch_distances", d)

    # ---------------------------------------------------------------- road and driver
    @property
    def segments(self) -> tuple[tuple[float, bk.BurckhardtParams], ...]:
        """((start distance m, Burckhardt parameters), ...) along the track."""
        starts = (0.0, *self.switch_distances)
        return tuple((s, surface_params(n)) for s, n in zip(starts, self.surfaces, strict=True))

    def surface_index(self, s: float) -> int:
        """Index into :attr:`surfaces` of the road at distance ``s`` (m)."""
        return int(np.searchsorted(np.asarray(self.switch_distances), s, side="right"))

    def surface_at(self, s: float) -> bk.BurckhardtParams:
        """Burckhardt parameters of the road at distance ``s`` (m)."""
        return surface_params(self.surfaces[self.surface_index(s)])

    def driver_demand(self, t, torque_max: float) -> np.ndarray:
        """Driver brake torque demand T_bD(t), N m, capped at ``torque_max`` (vectorized)."""
        t = np.asarray(t, dtype=float)
        final = min(self.driver_torque, torque_max)
        if self.driver_ramp_time <= 0.0:
            frac = (t >= self.driver_onset - 1e-9).astype(float)
        else:
            frac = np.clip((t - self.driver_onset) / self.driver_ramp_time, 0.0, 1.0)
        return final * frac

    def ideal_distance(self, u_stop: float, g: float) -> float:
        """Distance (m) from v0 to u_stop at the peak friction of every segment."""
        return stopping_distance_bound(self.v0, u_stop, self.segments, g, "ideal")

    def locked_distance(self, u_stop: float, g: float) -> float:
        """Distance (m) from v0 to u_stop with a locked wheel (μ(1)) on every segment."""
        return stopping_distance_bound(self.v0, u_stop, self.segments, g, "locked")

    def replace(self, **changes) -> WheelSlipScenario:
        return dataclasses.replace(self, **changes)

    # ---------------------------------------------------------------- randomized family
    @classmethod
    def sample(cls, rng: np.random.Generator) -> WheelSlipScenario:
        """Draw a training scenario from ``rng`` (the env's ``np_random``).

        Distributions: v0 ~ U[10, 30] m/s; first surface uniform over the four of Table 2.1;
        with probability 0.3 a second surface (uniform over the other three) from a distance
        U[2, 20] m; target slip ~ U[0.08, 0.12]; driver: with probability 0.5 full authority from
        t = 0, else a ramp to U[600, 3000] N m over U[0.1, 1.0] s.
        """
        v0 = float(rng.uniform(10.0, 30.0))
        first = SURFACE_NAMES[int(rng.integers(len(SURFACE_NAMES)))]
        surfaces: tuple[str, ...] = (first,)
        switch: tuple[float, ...] = ()
        if rng.uniform() < 0.3:
            others = [s for s in SURFACE_NAMES if s != first]
            surfaces = (first, others[int(rng.integers(len(others)))])
            switch = (float(rng.uniform(2.0, 20.0)),)
        target = float(rng.uniform(0.08, 0.12))
        if rng.uniform() < 0.5:
            torque, ramp = math.inf, 0.0
        else:
            torque, ramp = float(rng.uniform(600.0, 3000.0)), float(rng.uniform(0.1, 1.0))
        return cls(
            name="random",
            v0=v0,
            surfaces=surfaces,
            switch_distances=switch,
            target_slip=target,
            driver_torque=torque,
            driver_ramp_time=ramp,
        )


SCENARIOS: dict[str, WheelSlipScenario | None] = {
    # SURVEY §5: emergency stop from 20 m/s, full braking authority from t = 0.
    "emergency": WheelSlipScenario(),
    # Spec §5 S1-S3 with the §8.1 [GUESS] defaults: u0 = 25 m/s, driver ramp 0 -> 1500 N m in
    # 1.0 s (it exceeds the ~616 N m dry-asphalt lock threshold of spec §2.4, so open loop locks).
    "paper": WheelSlipScenario(name="paper", v0=25.0, driver_torque=1500.0, driver_ramp_time=1.0),
    # Placeholder (spec §5: no mu-jump in the thesis): dry -> wet at 5 m -> snow at 10 m.
    "mu-jump": WheelSlipScenario(
        name="mu-jump",
        surfaces=("dry-asphalt", "wet-asphalt", "snow"),
        switch_distances=(5.0, 10.0),
    ),
    "random": None,
}


def make_scenario(
    spec: str | WheelSlipScenario,
    rng: np.random.Generator,
    surface: str | None = None,
    v0: float | None = None,
    target_slip: float | None = None,
) -> WheelSlipScenario:
    """Scenario by name (``"random"`` draws from ``rng``) or as given, with optional overrides.

    ``surface`` replaces the road of a single-surface scenario; ``v0`` and ``target_slip``
    replace those fields (after a random draw too).
    """
    if isinstance(spec, WheelSlipScenario):
        sc = spec
    else:
        if spec not in SCENARIOS:
            raise ValueError(
                f"unknown WheelSlip scenario {spec!r}; valid: {sorted(SCENARIOS)} or a WheelSlipScenario"
            )
        base = SCENARIOS[spec]
        sc = WheelSlipScenario.sample(rng) if base is None else base
    changes: dict[str, Any] = {}
    if surface is not None:
        changes["surfaces"] = (surface_key(surface),)
        changes["switch_distances"] = ()
    if v0 is not None:
        changes["v0"] = float(v0)
    if target_slip is not None:
        changes["target_slip"] = float(target_slip)
    return sc.replace(**changes) if changes else sc


__doc__ = (
    (__doc__ or "")
    + "\nNumber ranges of :class:`WheelSlipScenario` (:data:`SCENARIO_BOUNDS`, checked at "
    + "construction; switch distances in (0, 2000] m, ascending):\n\n"
    + bounds_table(SCENARIO_BOUNDS)
    + "\n"
)

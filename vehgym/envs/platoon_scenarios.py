"""Scenarios of ``Platoon-v0``: the (virtual) leader's motion, the spacing policy, the initial
layout and the road.

One :class:`PlatoonScenario` object is the single source of every time signal: the prescribed
leader in the plant, the observation's leader entries and a controller's horizon preview all call
:meth:`PlatoonScenario.leader_state`, so they can never disagree (DESIGN "Scenario object").

Named scenarios (``scenario=`` of the env, or ``make_scenario(name, rng)``; ``"paper"`` is an
alias of ``"string"``, the name train.py and evaluate.py use for every env's source setup):

* ``"string"`` — textbook Example 19.2 (specs/platoon-string.md §2.3.5): a leader and 5
  followers in one lane at 30 m/s [GUESS, §19.2] with 1 m bumper gaps [GUESS, §19.2]; the
  leader (the textbook's virtual leader, here a prescribed vehicle) accelerates at 1 m/s² for
  2 s from t = 0 [GUESS t0 = 0] (+2 m/s); constant spacing; 10 s; τ = 0.1 s (``tau=0.5`` for
  the internal-combustion case of Fig. 19.10).  dt = 10 ms (spec: results at dt <= 5 ms agree
  to 3 decimals; 10 ms moves the peaks by < 1 %).
* ``"string-timegap"`` — the same with the constant time-gap policy gap = L + h v
  (spec §3.4, h = 1 s [GUESS], L = 1 m), initial gaps on that policy (31 m at 30 m/s).
* ``"brake"`` / ``"brake-timegap"`` — hard braking to standstill: N = 10 (leader + 9), 25 m/s,
  the leader brakes at −6 m/s² from t = 1 s to a stop (at 5.2 s), 20 s at dt = 50 ms (the
  random family's); constant 2 m spacing /
  time gap h = 1 s, L = 2 m.  Members of the random family's braking branch, fixed for tests.
* ``"formation"`` — the formation paper's §6 (specs/platoon-formation.md): vehicles A–E at
  18/25/24/22/27 m/s; B and E in the target lane (lane two, Y = 0), A, C, D in the outer lanes
  and changing lanes; target 23 m/s and 10 m centre-to-centre spacing; 3 lanes of 3.75 m
  [GUESS, Chinese highway standard]; 30 s [GUESS] at T = 0.05 s.  **Initial positions** (the
  paper's Fig. 5 is lost) are the spec's placeholder layout, mirrored into the ISO frame
  (Y to the left; the paper's Y points right):

  | vehicle | X0 (m) | Y0 (m) | v0 (m/s) |
  |---|---|---|---|
  | A | 40 | +3.75 | 18 |
  | B | 30 | 0 | 25 |
  | C | 20 | −3.75 | 24 |
  | D | 10 | +3.75 | 22 |
  | E | 0 | 0 | 27 |

  It is the centre of the ``"formation-random"`` family: every X0 shifted by U(−3, 3) m
  independently (order and lanes kept, contiguous vehicles at least 6 m apart centre to
  centre), speeds as the paper.
* ``"random"`` — training family for the string scenarios (:meth:`PlatoonScenario.sample`
  documents the distributions): τ, road μ, spacing policy and gaps, initial speed and gap
  errors, and a leader speed profile of random acceleration segments, in 30 % of the draws
  ending with hard braking to a stop.  N is the env's (the spaces are fixed at construction).

Leader motion: piecewise-constant acceleration ``leader_accel = ((t_0, a_0), (t_1, a_1), ...)``
(a_k on [t_k, t_{k+1}), 0 before t_0), integrated exactly, with the speed clamped to
[0, v_max] (a braking leader stops and stays stopped until a positive segment).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ._draws import uniform
from ._validation import Bound, bounds_table, check_bounds, check_choice, check_int

__all__ = [
    "PlatoonScenario",
    "SCENARIOS",
    "SCENARIO_NAMES",
    "SCENARIO_BOUNDS",
    "make_scenario",
    "FORMATION_LAYOUT",
]

#: Documented physical range of every numeric :class:`PlatoonScenario` field.
SCENARIO_BOUNDS: dict[str, Bound] = {
    "duration": Bound(
        0.0,
        600.0,
        "s",
        "signals are precomputed at reset; 10 min covers any manoeuvre",
        low_open=True,
    ),
    "dt": Bound(0.001, 0.1, "s", "control period; 0.1 s is the slowest a platoon controller runs"),
    "tau": Bound(
        0.05,
        1.0,
        "s",
        "powertrain lag: electric 0.1 s to internal combustion 0.5 s (textbook) with margin",
    ),
    "mu": Bound(0.1, 1.2, "-", "ice (~0.1) to dry asphalt (~1.0)"),
    "standstill_gap": Bound(
        0.0, 50.0, "m", "bumper gap L of the spacing policy (textbook: 1 m platoons)"
    ),
    "time_gap": Bound(0.0, 3.0, "s", "h of the time-gap policy (ACC: 0.8-2 s)"),
    "centre_spacing": Bound(
        0.0, 100.0, "m", "formation target distance (paper: 10 m); 0 = use the policy"
    ),
    "v0": Bound(0.0, 40.0, "m/s", "initial speed; within v_max and the 60 m/s observation bound"),
    "v_max": Bound(1.0, 50.0, "m/s", "leader speed cap"),
    "v_ref": Bound(0.0, 40.0, "m/s", "formation target speed (paper: 23 m/s)"),
    "leader_x0": Bound(-1e4, 1e4, "m", "leader start position"),
    "target_lane_y": Bound(-20.0, 20.0, "m", "target lane centre, inside the lateral obs bound"),
    "lane_width": Bound(2.5, 5.0, "m", "road lanes (3.5-3.75 m highways)"),
}

#: Range of the random family's ``difficulty`` (:meth:`PlatoonScenario.sample`).
_DIFFICULTY_BOUND: dict[str, Bound] = {
    "difficulty": Bound(0.0, 1.0, "-", "curriculum scale of the random family; 1 = the full family")
}

# Formation spec §6 placeholder layout (X0, Y0 in the paper's right-positive frame, v0).
FORMATION_LAYOUT = (
    ("A", 40.0, -3.75, 18.0),
    ("B", 30.0, 0.0, 25.0),
    ("C", 20.0, 3.75, 24.0),
    ("D", 10.0, -3.75, 22.0),
    ("E", 0.0, 0.0, 27.0),
)


@dataclass(frozen=True)
class PlatoonScenario:
    """A platoon manoeuvre (SI units: s, m, m/s, m/s²).

    ``kind="string"``: vehicle 0 is the leader, its motion prescribed by ``leader_accel``
    (the textbook's virtual leader made a physical vehicle), the followers 1..N−1 are controlled
    through their acceleration command; lateral motion is not actuated (δ = 0).
    ``kind="formation"``: every vehicle is controlled through [acceleration, steer]; the
    leader is virtual (no footprint): the navigational target moving at ``v_ref`` along the
    target lane, ``leader_x0`` ahead of the origin.
    """

    name: str = "string"
    kind: str = "string"
    n_vehicles: int = 6
    duration: float = 10.0
    dt: float = 0.01
    tau: float = 0.1
    mu: float = 0.8
    spacing: str = "constant"  # "constant" or "timegap"
    standstill_gap: float = 1.0  # L, bumper-to-bumper, m
    time_gap: float = 0.0  # h, s (timegap policy)
    centre_spacing: float = 0.0  # > 0: desired centre-to-centre distance instead (formation)
    v0: float = 30.0
    leader_accel: tuple[tuple[float, float], ...] = ((0.0, 1.0), (2.0, 0.0))
    v_max: float = 40.0
    # per-follower initial deviations (string kind): gap error (m) and speed offset (m/s)
    gap_offsets: tuple[float, ...] = ()
    speed_offsets: tuple[float, ...] = ()
    # formation kind: per-vehicle (X0, Y0, v0); ISO frame (Y left)
    layout: tuple[tuple[float, float, float], ...] = ()
    v_ref: float = 23.0
    leader_x0: float = 0.0
    target_lane_y: float = 0.0
    n_lanes: int = 3
    lane_width: float = 3.75

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ValueError(f"PlatoonScenario: name must be a str, got {self.name!r}")
        check_bounds("PlatoonScenario", self, SCENARIO_BOUNDS)
        check_choice("PlatoonScenario", "kind", self.kind, ("string", "formation"))
        check_choice("PlatoonScenario", "spacing", self.spacing, ("constant", "timegap"))
        check_int("PlatoonScenario", "n_vehicles", self.n_vehicles, 2, 32)
        check_int("PlatoonScenario", "n_lanes", self.n_lanes, 1, 7)
        if self.v0 > self.v_max:
            raise ValueError(
                f"PlatoonScenario: v0 ({self.v0}) must not exceed v_max ({self.v_max})"
            )
        for name in ("leader_accel", "layout"):
            rows = getattr(self, name)
            if not isinstance(rows, tuple) or not all(isinstance(r, tuple) for r in rows):
                raise ValueError(f"PlatoonScenario: {name} must be a tuple of tuples")
            for r in rows:
                if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in r):
                    raise ValueError(
                        f"PlatoonScenario: {name} entries must be finite numbers, got {r}"
                    )
        for name in ("gap_offsets", "speed_offsets"):
            vals = getattr(self, name)
            if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
                raise ValueError(f"PlatoonScenario: {name} must be finite numbers")
        if any(len(r) != 2 or abs(r[1]) > 15.0 for r in self.leader_accel):
            raise ValueError("PlatoonScenario: leader_accel rows are (t, a) with |a| <= 15 m/s^2")
        times = [t for t, _ in self.leader_accel]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)) or any(t < 0 for t in times):
            raise ValueError("PlatoonScenario: leader_accel times must be >= 0 and increasing")
        if self.kind == "formation" and (
            len(self.layout) != self.n_vehicles or any(len(r) != 3 for r in self.layout)
        ):
            raise ValueError(
                "PlatoonScenario: a formation scenario needs one (X0, Y0, v0) per vehicle"
            )

    # ------------------------------------------------------------------ geometry
    @property
    def road_half_width(self) -> float:
        """Road edges at Y = ±n_lanes·w/2 (lanes centred on the target lane), m."""
        return 0.5 * self.n_lanes * self.lane_width

    @property
    def lane_centres(self) -> np.ndarray:
        """Lane-centre Y coordinates, m (ISO, Y left; the target lane is the middle one)."""
        k = np.arange(self.n_lanes) - (self.n_lanes - 1) / 2.0
        return self.target_lane_y + k * self.lane_width

    @property
    def controls_steering(self) -> bool:
        """Whether the action includes a steer command (formation kind)."""
        return self.kind == "formation"

    @property
    def prescribed_leader(self) -> bool:
        """Whether vehicle 0 is a prescribed leader (string kind) rather than controlled."""
        return self.kind == "string"

    def desired_distance(self, v: np.ndarray | float, length: float) -> np.ndarray | float:
        """Desired centre-to-centre distance to the predecessor, m, at own speed ``v``:
        ``centre_spacing`` if set, else length + L (+ h·v for the time-gap policy)."""
        if self.centre_spacing > 0:
            return self.centre_spacing + 0.0 * np.asarray(v, float)
        h = self.time_gap if self.spacing == "timegap" else 0.0
        return length + self.standstill_gap + h * np.asarray(v, float)

    # ------------------------------------------------------------------ leader signal
    def _knots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact piecewise-constant-acceleration knots (T, x, v, a) with the speed clamps."""
        if self.kind == "formation":
            return (
                np.array([0.0]),
                np.array([self.leader_x0]),
                np.array([self.v_ref]),
                np.array([0.0]),
            )
        segs = [(0.0, 0.0)] + [(t, a) for t, a in self.leader_accel if t > 0.0]
        if self.leader_accel and self.leader_accel[0][0] <= 0.0:
            segs[0] = (0.0, self.leader_accel[0][1])
        segs.append((math.inf, 0.0))
        T, X, V, A = [], [], [], []
        t, x, v = 0.0, 0.0, self.v0
        for (t0, a), (t1, _) in zip(segs[:-1], segs[1:], strict=True):
            t = t0
            # at most two pieces per segment: until the speed hits a clamp, then held there
            for _piece in range(2):
                if t >= t1:
                    break
                if (v <= 0.0 and a < 0.0) or (v >= self.v_max and a > 0.0):
                    a_eff, t_end, clamp = 0.0, t1, None
                elif a < 0.0 and t + v / -a < t1:
                    a_eff, t_end, clamp = a, t + v / -a, 0.0
                elif a > 0.0 and t + (self.v_max - v) / a < t1:
                    a_eff, t_end, clamp = a, t + (self.v_max - v) / a, self.v_max
                else:
                    a_eff, t_end, clamp = a, t1, None
                T.append(t)
                X.append(x)
                V.append(v)
                A.append(a_eff)
                if not math.isfinite(t_end):
                    break
                d = t_end - t
                x += v * d + 0.5 * a_eff * d * d
                v = clamp if clamp is not None else min(max(v + a_eff * d, 0.0), self.v_max)
                t = t_end
        return np.array(T), np.array(X), np.array(V), np.array(A)

    def leader_state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_L, v_L, a_L) of the leader at time(s) ``t``, exact; x_L(0) = leader_x0."""
        T, X, V, A = self._cached_knots()
        t = np.asarray(t, dtype=float)
        # np.minimum/np.maximum: np.clip's result without its per-call overhead (resets)
        k = np.minimum(np.maximum(np.searchsorted(T, t + 1e-12, side="right") - 1, 0), T.size - 1)
        d = t - T[k]
        x = X[k] + V[k] * d + 0.5 * A[k] * d * d
        v = V[k] + A[k] * d
        x0 = 0.0 if self.kind == "formation" else self.leader_x0
        return x + x0, v, A[k] + 0.0 * d

    def _cached_knots(self):
        knots = self.__dict__.get("_knots_cache")
        if knots is None:
            knots = self._knots()
            object.__setattr__(self, "_knots_cache", knots)
        return knots

    # ------------------------------------------------------------------ initial layout
    def initial_layout(self, n_vehicles: int, length: float) -> np.ndarray:
        """(n, 3) initial [X0, Y0, v0] per vehicle, ISO frame."""
        if self.kind == "formation":
            return np.array(self.layout, dtype=float)
        out = np.zeros((n_vehicles, 3))
        out[0] = (self.leader_x0, self.target_lane_y, self.v0)
        x = self.leader_x0
        for i in range(1, n_vehicles):
            dv = self.speed_offsets[i - 1] if i - 1 < len(self.speed_offsets) else 0.0
            de = self.gap_offsets[i - 1] if i - 1 < len(self.gap_offsets) else 0.0
            v = max(self.v0 + dv, 0.0)
            x = x - float(self.desired_distance(v, length)) - de
            out[i] = (x, self.target_lane_y, v)
        return out

    # ------------------------------------------------------------------ randomized families
    @classmethod
    def sample(
        cls, rng: np.random.Generator, n_vehicles: int = 6, difficulty: float = 1.0
    ) -> PlatoonScenario:
        """A training scenario (string kind) drawn from ``rng`` (the env's ``np_random``).

        Distributions (uniform unless stated): τ in [0.1, 0.5] s; μ in [0.4, 1.0]; spacing
        constant (p = 0.5, L in [1, 5] m) or time gap (h in [0.5, 1.5] s, L in [2, 5] m);
        v0 in [10, 30] m/s; per-follower initial gap error in ±0.2 (L + h v0) m and speed offset
        in ±1 m/s; leader profile: 1–4 segments from t in [0, 3] s, each lasting [1, 5] s with
        acceleration in [−2, 1.5] m/s², then (p = 0.3) hard braking from t in [2, 10] s at
        [0.6, 0.9] μ g (at most 8) m/s² to a stop; 20 s at dt = 0.05 s.

        ``difficulty`` d in [0, 1] (a training curriculum, env kwarg ``difficulty``) scales the
        drawn initial gap errors, speed offsets, leader segment accelerations and braking
        deceleration by d (the braking branch still ends at a standstill); every other draw is
        unchanged and the random stream is the same, so d = 1 (the default, and what
        evaluate.py's held-out seeds use) is exactly the family above.
        """
        check_bounds("PlatoonScenario.sample", {"difficulty": difficulty}, _DIFFICULTY_BOUND)
        d = float(difficulty)
        # _draws.uniform: rng.uniform bit for bit without its per-call overhead (each sub-env
        # reset of a vector env makes ~15 of these draws); the array draws stay NumPy's
        tau = uniform(rng, 0.1, 0.5)
        mu = uniform(rng, 0.4, 1.0)
        if uniform(rng, 0.0, 1.0) < 0.5:
            spacing, h, L = "constant", 0.0, uniform(rng, 1.0, 5.0)
        else:
            spacing, h, L = "timegap", uniform(rng, 0.5, 1.5), uniform(rng, 2.0, 5.0)
        v0 = uniform(rng, 10.0, 30.0)
        nf = n_vehicles - 1
        gap_offsets = tuple((rng.uniform(-0.2, 0.2, nf) * (L + h * v0) * d).tolist())
        speed_offsets = tuple((rng.uniform(-1.0, 1.0, nf) * d).tolist())
        segs = []
        t = uniform(rng, 0.0, 3.0)
        for _ in range(int(rng.integers(1, 5))):
            segs.append((t, uniform(rng, -2.0, 1.5) * d))
            t += uniform(rng, 1.0, 5.0)
            segs.append((t, 0.0))
            t += uniform(rng, 0.0, 2.0)
        if uniform(rng, 0.0, 1.0) < 0.3:
            tb = uniform(rng, 2.0, 10.0)
            decel = min(uniform(rng, 0.6, 0.9) * mu * 9.8, 8.0) * d
            segs = [s for s in segs if s[0] < tb] + [(tb, -decel)]
        # merge equal times (keep the last) and sort
        merged: dict[float, float] = {}
        for ts, a in segs:
            merged[round(ts, 6)] = a
        prof = tuple(sorted(merged.items()))
        return cls(
            name="random",
            kind="string",
            n_vehicles=n_vehicles,
            duration=20.0,
            dt=0.05,
            tau=tau,
            mu=mu,
            spacing=spacing,
            standstill_gap=L,
            time_gap=h,
            v0=v0,
            leader_accel=prof,
            gap_offsets=gap_offsets,
            speed_offsets=speed_offsets,
        )

    @classmethod
    def sample_formation(cls, rng: np.random.Generator) -> PlatoonScenario:
        """The ``"formation-random"`` family: X0 of A–E shifted by U(−3, 3) m each (redrawn
        until contiguous vehicles stay >= 6 m apart centre to centre), lanes and speeds as §6."""
        base = np.array([r[1] for r in FORMATION_LAYOUT])
        while True:
            xs = base + rng.uniform(-3.0, 3.0, base.size)
            if np.all(-np.diff(xs) >= 6.0):
                break
        return dataclasses.replace(
            _FORMATION,
            name="formation-random",
            layout=tuple(
                (float(x), -r[2], r[3]) for x, r in zip(xs, FORMATION_LAYOUT, strict=True)
            ),
        )


def _formation() -> PlatoonScenario:
    return PlatoonScenario(
        name="formation",
        kind="formation",
        n_vehicles=5,
        duration=30.0,
        dt=0.05,
        tau=0.1,
        mu=0.8,
        centre_spacing=10.0,
        v0=23.0,
        leader_accel=(),
        # ISO frame: the paper's right-positive Y mirrored (formation spec §6, §8.15)
        layout=tuple((x, -y, v) for _, x, y, v in FORMATION_LAYOUT),
        v_ref=23.0,
        leader_x0=50.0,  # the navigational target starts 10 m ahead of the front vehicle A
    )


_FORMATION = _formation()
_BRAKE = ((1.0, -6.0),)

_STRING = PlatoonScenario()

SCENARIOS: dict[str, PlatoonScenario | None] = {
    "string": _STRING,
    # the source document's setup under the name every vehgym env uses for it (DESIGN)
    "paper": _STRING,
    "string-timegap": PlatoonScenario(name="string-timegap", spacing="timegap", time_gap=1.0),
    "brake": PlatoonScenario(
        name="brake",
        n_vehicles=10,
        duration=20.0,
        dt=0.05,
        v0=25.0,
        standstill_gap=2.0,
        leader_accel=_BRAKE,
    ),
    "brake-timegap": PlatoonScenario(
        name="brake-timegap",
        n_vehicles=10,
        duration=20.0,
        dt=0.05,
        v0=25.0,
        spacing="timegap",
        time_gap=1.0,
        standstill_gap=2.0,
        leader_accel=_BRAKE,
    ),
    "formation": _FORMATION,
    "formation-random": None,
    "random": None,
}
SCENARIO_NAMES = tuple(SCENARIOS)


def make_scenario(
    name: str | PlatoonScenario,
    rng: np.random.Generator,
    n_vehicles: int | None = None,
    difficulty: float = 1.0,
) -> PlatoonScenario:
    """Scenario by name (random families draw from ``rng``) or a :class:`PlatoonScenario` as is.

    ``n_vehicles`` overrides the named string scenarios' N (and sets the random family's N);
    ``difficulty`` is the ``"random"`` family's curriculum scale (:meth:`PlatoonScenario.sample`).
    """
    if isinstance(name, PlatoonScenario):
        return name
    if name not in SCENARIOS:
        raise ValueError(
            f"unknown Platoon scenario {name!r}; valid: {sorted(SCENARIOS)} or a PlatoonScenario"
        )
    if name == "random":
        return PlatoonScenario.sample(rng, n_vehicles or 6, difficulty)
    if name == "formation-random":
        return PlatoonScenario.sample_formation(rng)
    sc = SCENARIOS[name]
    assert sc is not None
    if n_vehicles is not None and n_vehicles != sc.n_vehicles and sc.kind == "string":
        sc = dataclasses.replace(sc, n_vehicles=n_vehicles)
    return sc


__doc__ = (
    (__doc__ or "")
    + "\nField ranges of :class:`PlatoonScenario` (:data:`SCENARIO_BOUNDS`, checked at "
    + "construction):\n\n"
    + bounds_table(SCENARIO_BOUNDS)
    + "\n"
)

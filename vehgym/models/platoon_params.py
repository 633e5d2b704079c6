"""Parameters of one platoon vehicle (planar single-track body + first-order-lag powertrain).

Provenance.  Body, tire and resistance values are the formation paper's **Table 1**
(specs/platoon-formation.md §5.1, identical for all five vehicles); the powertrain lag τ is the
textbook's Example 19.2 (specs/platoon-string.md §2.3.1: τ = 0.1 s electric, 0.5 s internal
combustion).  Values neither source gives are marked ``[GUESS]`` with the reason.

Table 1 oddities kept as printed (spec §5.1, §8 item 10): the rolling-resistance coefficient
k_r = 0.1 and drag coefficient k_d = 0.018 look swapped (F_R(23 m/s) = 1699 N as printed, 361 N
swapped); override ``k_r=0.018, k_d=0.1`` for the swapped reading.  L_c = 2 m is the paper's
collision threshold on centre-to-centre spacing and is kept only as that number; the drawn and
collision-checked footprint is a 4.6 m × 1.8 m rectangle (``length``, ``width``) [GUESS].

All values SI: kg, m, s, rad, N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from vehgym.models._provenance import documented as _p
from vehgym.models._provenance import field_names as _field_names
from vehgym.models._provenance import replaced as _replaced

__all__ = ["PlatoonVehicleParams", "PACKED_ORDER", "PARAM_INDEX", "N_PARAMS"]


@dataclass(frozen=True)
class PlatoonVehicleParams:
    """One vehicle's parameters (SI units).  Immutable; use :meth:`replace` for variants."""

    # --- body (formation paper Table 1, spec §5.1) ---
    M: float = _p(1723.0, "total mass, kg [formation Table 1]")
    I_z: float = _p(4175.0, "yaw moment of inertia, kg m^2 [formation Table 1]")
    l_f: float = _p(1.4, "CoG to front axle, m [formation Table 1]")
    l_r: float = _p(1.6, "CoG to rear axle, m [formation Table 1]")
    h_g: float = _p(
        0.55,
        "CoG height, m [GUESS, formation spec §5.1: non-binding; used for the quasi-static "
        "longitudinal load transfer and the no-wheel-lift bound Eq. 23]",
    )
    # --- tires (formation Table 1; saturating Dugoff-type axle forces, spec §2.4) ---
    C_f: float = _p(52700.0, "front cornering stiffness per tire, N/rad [formation Table 1]")
    C_r: float = _p(66900.0, "rear cornering stiffness per tire, N/rad [formation Table 1]")
    mu: float = _p(0.8, "tire-road adhesion coefficient mu_g [formation Table 1]")
    # --- resistance F_R = M g k_r + 1/2 k_d S_d rho v_x^2 (formation spec §2.2) ---
    k_r: float = _p(0.1, "rolling resistance coefficient [formation Table 1, as printed, §8.10]")
    k_d: float = _p(0.018, "air resistance (drag) coefficient [formation Table 1, as printed]")
    S_d: float = _p(1.8, "windward (frontal) area, m^2 [formation Table 1]")
    rho: float = _p(1.206, "air density, kg/m^3 [formation Table 1]")
    g: float = _p(9.8, "gravity, m/s^2 [formation Table 1]")
    # --- powertrain (textbook Example 19.2, spec §2.3.1) ---
    tau: float = _p(
        0.1,
        "first-order lag between commanded and actual acceleration, s [textbook Example 19.2: "
        "0.1 electric (base), 0.5 internal combustion]",
    )
    u_min: float = _p(
        -8.0,
        "most negative acceleration command (braking), m/s^2 [GUESS: textbook ALim not given; "
        "about mu g at mu = 0.8, the tires limit the rest]",
    )
    u_max: float = _p(
        4.0,
        "largest acceleration command (traction), m/s^2 [GUESS: textbook ALim not given; a "
        "passenger EV at highway speed]",
    )
    jerk_max: float = _p(
        1e9,
        "jerk limit on the lag state, m/s^3 [textbook JLim: value not given, spec §2.3.5 "
        "recommends off by default; 1e9 = off]",
    )
    drag_compensation: float = _p(
        1.0,
        "share of F_R(v_x) the low-level controller adds to the traction force command "
        "(1: the textbook's feedback linearisation, so that the commanded acceleration "
        "reaches v_x through the pure lag; 0: raw powertrain, F_R decelerates the car)",
    )
    # --- steering ---
    delta_max: float = _p(
        0.35, "front steer limit, rad [GUESS, formation spec §4.5 |delta| <= 0.35 rad]"
    )
    # --- footprint and road use ---
    length: float = _p(
        4.6,
        "footprint length (bumper to bumper), m [GUESS: a 1723 kg sedan with a 3.0 m wheelbase; "
        "the paper's L_c = 2 m is kept as L_c]",
    )
    width: float = _p(1.8, "footprint width, m [GUESS, a mid-size sedan]")
    L_c: float = _p(
        2.0, "paper's vehicle length, used by it as the collision threshold, m [Table 1, sic]"
    )
    # --- numerical ---
    v_min: float = _p(
        1.0, "speed floor in the slip-angle denominators, m/s [numerical guard at standstill]"
    )

    def __post_init__(self) -> None:
        d = self.__dict__
        for name in _field_names(type(self)):  # cached: fields() showed in the reset profile
            v = d[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"PlatoonVehicleParams.{name} must be a finite number, got {v!r}")
        positive = (
            "M I_z l_f l_r h_g C_f C_r mu g tau u_max jerk_max delta_max length width L_c v_min"
        )
        for name in positive.split():
            if getattr(self, name) <= 0:
                raise ValueError(
                    f"PlatoonVehicleParams.{name} must be > 0, got {getattr(self, name)}"
                )
        for name in ("k_r", "k_d", "S_d", "rho"):
            if getattr(self, name) < 0:
                raise ValueError(
                    f"PlatoonVehicleParams.{name} must be >= 0, got {getattr(self, name)}"
                )
        if self.u_min >= 0:
            raise ValueError(f"PlatoonVehicleParams.u_min must be < 0, got {self.u_min}")
        if not 0.0 <= self.drag_compensation <= 1.0:
            raise ValueError(
                f"PlatoonVehicleParams.drag_compensation must be in [0, 1], got {self.drag_compensation}"
            )
        if self.mu > 2.0:
            raise ValueError(f"PlatoonVehicleParams.mu must be <= 2, got {self.mu}")

    # ------------------------------------------------------------------ derived quantities
    @property
    def wheelbase(self) -> float:
        """l_f + l_r, m (3.0 m for Table 1)."""
        return self.l_f + self.l_r

    def resistance(self, v_x: float | np.ndarray) -> float | np.ndarray:
        """F_R = M g k_r + ½ k_d S_d ρ v_x², N, for v_x > 0 (0 at standstill) (spec §2.2)."""
        v = np.asarray(v_x, dtype=float)
        out = np.where(
            v > 0, self.M * self.g * self.k_r + 0.5 * self.k_d * self.S_d * self.rho * v * v, 0.0
        )
        return float(out) if out.ndim == 0 else out

    def yaw_rate_limit(self, v_x: float | np.ndarray) -> float | np.ndarray:
        """γ_max = 0.85 · 0.4 g / v_x = 0.34 g / v_x, rad/s (formation Eqs. 20–21)."""
        v = np.maximum(np.abs(np.asarray(v_x, dtype=float)), self.v_min)
        out = 0.34 * self.g / v
        return float(out) if out.ndim == 0 else out

    @property
    def accel_window(self) -> tuple[float, float]:
        """(a_x,min, a_x,max), m/s² (formation Eq. 25 with the sqrt(μ² − 0.16) repair, §8.4):
        friction circle at |a_y| = 0.4 g and the no-wheel-lift bounds of Eq. 23."""
        fric = self.g * math.sqrt(max(self.mu**2 - 0.16, 0.0))
        return max(-fric, -self.g * self.l_f / self.h_g), min(fric, self.g * self.l_r / self.h_g)

    def replace(self, **changes: float) -> PlatoonVehicleParams:
        """A copy with ``changes`` applied (validated); unknown names raise ``ValueError``."""
        unknown = set(changes) - set(PARAM_INDEX)
        if unknown:
            raise ValueError(
                f"unknown platoon vehicle parameter(s) {sorted(unknown)}; valid: {sorted(PARAM_INDEX)}"
            )
        return _replaced(self, changes)  # dataclasses.replace, cheaper (_provenance)

    def to_array(self) -> np.ndarray:
        """Packed float64 vector for the compiled kernel (order: :data:`PACKED_ORDER`)."""
        d = self.__dict__
        return np.array([float(d[n]) for n in PACKED_ORDER], dtype=np.float64)

    @classmethod
    def describe(cls) -> dict[str, str]:
        """Parameter name → provenance string."""
        return {f.name: f.metadata["doc"] for f in fields(cls)}


PACKED_ORDER = tuple(f.name for f in fields(PlatoonVehicleParams))
PARAM_INDEX = {name: i for i, name in enumerate(PACKED_ORDER)}
N_PARAMS = len(PACKED_ORDER)

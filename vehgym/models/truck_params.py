"""Parameters of the single-unit heavy truck (yaw-roll double-track model).

Provenance.  The source paper's Table 1 is lost (specs/truck-rollover.md §5.2, §8 A7).  The
default set is the single-unit truck of the Sampson–Cebon / Gáspár–Szászi–Bokor LPV rollover
papers as recalled in spec §5.3 (**placeholder vehicle**: the spec marks it unverified, and no
openly published copy of the table could be found to check it; README "Physics and where each
piece comes from").
Values the spec does not recall (track width, wheel data, tire shape, wind) are marked
``[GUESS]`` with the reason.  Every result obtained with this set is a "placeholder vehicle"
result.

All values SI: kg, m, s, rad, N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from vehgym.models._provenance import documented as _p
from vehgym.models._provenance import field_names as _field_names
from vehgym.models._provenance import replaced as _replaced

__all__ = ["TruckParams", "PARAM_INDEX", "N_PARAMS"]


@dataclass(frozen=True)
class TruckParams:
    """Truck parameters (SI units).  Immutable; use :meth:`replace` to derive variants."""

    # --- masses and geometry (spec §5.3, placeholder vehicle) ---
    m: float = _p(14193.0, "total mass, kg [spec §5.3]")
    m_s: float = _p(12487.0, "sprung mass, kg [spec §5.3]")
    m_uf: float = _p(706.0, "front unsprung mass, kg [spec §5.3]")
    m_ur: float = _p(1000.0, "rear unsprung mass, kg [spec §5.3]")
    h: float = _p(1.15, "sprung CG height above the roll axis, m [spec §5.3]")
    h_u: float = _p(0.53, "unsprung CG / roll-centre height, m [spec §5.3]")
    I_xx: float = _p(24201.0, "roll inertia of the sprung mass, kg m^2 [spec §5.3]")
    I_xz: float = _p(4200.0, "roll-yaw product of inertia, kg m^2 [spec §5.3]")
    I_zz: float = _p(34917.0, "yaw inertia, kg m^2 [spec §5.3]")
    l_f: float = _p(1.95, "CG to front axle, m [spec §5.3]")
    l_r: float = _p(1.54, "CG to rear axle, m [spec §5.3]")
    t_w: float = _p(
        1.86,
        "track width, m [2 x l_w with l_w = 0.93 m half-width, as listed beside the §5.3 values in a "
        "secondary MATLAB copy of the Gáspár et al. (2004) single-unit truck; spec §5.3 did not recall it]",
    )
    # --- suspension (spec §5.3; k_phi = 2 k_s, b_phi = 2 b_s per spec §2.1 [INFER]) ---
    k_phi: float = _p(
        1064e3, "total suspension roll stiffness, N m/rad [spec §5.3: 380 + 684 kN m/rad]"
    )
    b_phi: float = _p(
        200e3, "total suspension roll damping, N m s/rad [spec §5.3: 100 + 100 kN m s/rad]"
    )
    # --- tires (spec §2.5 fallback; axle stiffnesses spec §5.3) ---
    C_f: float = _p(582e3, "front axle cornering stiffness, N/rad [spec §5.3]")
    C_r: float = _p(783e3, "rear axle cornering stiffness, N/rad [spec §5.3]")
    C_y: float = _p(1.3, "Magic Formula lateral shape factor [spec §2.5 fallback]")
    E_y: float = _p(0.0, "Magic Formula lateral curvature factor [spec §2.5 fallback, E = 0]")
    C_x: float = _p(1.65, "Magic Formula longitudinal shape factor [spec §2.5 fallback]")
    E_x: float = _p(0.0, "Magic Formula longitudinal curvature factor [GUESS, E = 0 as lateral]")
    kx_per_load: float = _p(
        12.0,
        "longitudinal slip stiffness per unit normal load, 1/- [GUESS: no truck data in the paper; a "
        "public PAC2002 file for a 315/80R22.5 truck tire has PKX1 = 14.8; 12 keeps the wheel modes "
        "inside RK4's stability region at 1 ms and puts the braking peak near 19 % slip]",
    )
    mu: float = _p(
        1.0, "road adhesion coefficient [spec §2.4, §8 A6: mu g / v_x = 0.654 rad/s at 15 m/s]"
    )
    # --- wheels (spec §5.3 [GUESS]) ---
    r_w: float = _p(0.5, "wheel rolling radius, m [GUESS, spec §5.3]")
    J_w: float = _p(10.0, "wheel spin inertia, kg m^2 [GUESS, spec §5.3]")
    b_w: float = _p(1.0, "wheel viscous friction, N m s [GUESS, spec §5.3]")
    brake_omega_eps: float = _p(
        2.0,
        "wheel speed below which brake torque fades to zero (smooth Coulomb brake), rad/s "
        "[numerical: keeps the locked-wheel equilibrium well posed; r_w * eps = 1 m/s]",
    )
    # --- driver speed holding (spec §6: speed held at 15 m/s, no driver braking) ---
    speed_hold_gain: float = _p(
        1.0,
        "driver's speed-holding gain, 1/s: rear drive force = m * gain * (v_set - v_x), >= 0 "
        "[GUESS, spec §6 / §9.1: the paper assumes constant speed; 0 disables]",
    )
    # --- aerodynamics (spec §2.6 fallback) ---
    rho_air: float = _p(1.225, "air density, kg/m^3 [spec §2.6 fallback]")
    C_side: float = _p(1.0, "side-force coefficient [spec §2.6 fallback]")
    A_side: float = _p(20.0, "lateral projected area, m^2 [spec §2.6 fallback: 15-25 m^2]")
    e_w: float = _p(0.5, "aerodynamic centre ahead of the CG, m [spec §2.6 fallback: 0.5-1 m]")
    # --- constants and model switches ---
    g: float = _p(9.81, "gravity, m/s^2 [spec §5.1]")
    roll_sign: float = _p(
        -1.0,
        "sign s of m_s h a_y in the roll equation: -1 consistent (spec §8 A1, default), +1 as printed",
    )
    ltr_mass_sprung: float = _p(
        0.0,
        "1: use the sprung mass m_s in LTR Eq. 14 (textbook); 0: the paper's unsprung m_u (spec §8 A4)",
    )
    v_min: float = _p(
        1.0, "speed floor in slip-angle and slip-ratio denominators, m/s [spec §8 A22 guard]"
    )

    def __post_init__(self) -> None:
        positive = (
            "m m_s h I_xx I_zz l_f l_r t_w k_phi b_phi C_f C_r C_y C_x kx_per_load mu r_w J_w "
            "brake_omega_eps g v_min"
        ).split()
        nonneg = "m_uf m_ur h_u b_w speed_hold_gain rho_air C_side A_side".split()
        d = self.__dict__
        for name in _field_names(type(self)):  # cached: fields() showed in the reset profile
            v = d[name]
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"TruckParams.{name} must be a finite number, got {v!r}")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"TruckParams.{name} must be > 0, got {getattr(self, name)}")
        for name in nonneg:
            if getattr(self, name) < 0:
                raise ValueError(f"TruckParams.{name} must be >= 0, got {getattr(self, name)}")
        if self.m_s + self.m_uf + self.m_ur > self.m * (1 + 1e-9):
            raise ValueError(
                f"sprung + unsprung masses ({self.m_s + self.m_uf + self.m_ur} kg) exceed the "
                f"total mass m = {self.m} kg"
            )
        if self.roll_sign not in (-1.0, 1.0):
            raise ValueError(f"roll_sign must be -1 or +1, got {self.roll_sign}")
        if self.ltr_mass_sprung not in (0.0, 1.0):
            raise ValueError(f"ltr_mass_sprung must be 0 or 1, got {self.ltr_mass_sprung}")
        if not 1.0 < self.C_y < 2.0 or not 1.0 < self.C_x < 2.0:
            raise ValueError("Magic Formula shape factors C_x, C_y must lie in (1, 2)")
        if self.k_phi <= self.m_s * self.g * self.h:
            raise ValueError(
                "roll stiffness k_phi must exceed m_s g h (otherwise the sprung mass is statically "
                f"unstable in roll): k_phi = {self.k_phi}, m_s g h = {self.m_s * self.g * self.h:.0f}"
            )

    # ------------------------------------------------------------------ derived quantities
    @property
    def wheelbase(self) -> float:
        """l_f + l_r, m."""
        return self.l_f + self.l_r

    @property
    def m_u(self) -> float:
        """Total unsprung mass m_uf + m_ur, kg (Eq. 14 with unequal axles, spec §5.3)."""
        return self.m_uf + self.m_ur

    @property
    def unsprung_first_moment(self) -> float:
        """m_uf l_f − m_ur l_r, kg m: replaces m_u (l_f − l_r) in Eqs. 1–3 (spec §5.3, §8 A21)."""
        return self.m_uf * self.l_f - self.m_ur * self.l_r

    @property
    def static_wheel_loads(self) -> tuple[float, float]:
        """Static normal load per front and per rear wheel, N (spec §2.5 fallback)."""
        L = self.wheelbase
        return self.m * self.g * self.l_r / (2 * L), self.m * self.g * self.l_f / (2 * L)

    @property
    def B_y_front(self) -> float:
        """Lateral stiffness factor so a front tire's B C D = C_f / 2 at static load."""
        return (self.C_f / 2) / (self.C_y * self.mu * self.static_wheel_loads[0])

    @property
    def B_y_rear(self) -> float:
        """Lateral stiffness factor so a rear tire's B C D = C_r / 2 at static load."""
        return (self.C_r / 2) / (self.C_y * self.mu * self.static_wheel_loads[1])

    @property
    def B_x(self) -> float:
        """Longitudinal stiffness factor so B C D = kx_per_load * F_z."""
        return self.kx_per_load / (self.C_x * self.mu)

    @property
    def alpha_r_peak(self) -> float:
        """Rear slip angle at peak lateral force, rad (spec §2.5: tan(π/2C)/B, E = 0)."""
        return math.tan(math.pi / (2 * self.C_y)) / self.B_y_rear

    def yaw_rate_limit(self, v_x: float) -> float:
        """Yaw-stability bound μ g / v_x, rad/s (paper Eq. 8, spec §8 A6)."""
        return self.mu * self.g / max(abs(v_x), self.v_min)

    def replace(self, **changes: float) -> TruckParams:
        """A copy with ``changes`` applied (validated); unknown names raise ``ValueError``."""
        unknown = set(changes) - set(_field_names(type(self)))
        if unknown:
            raise ValueError(
                f"unknown truck parameter(s) {sorted(unknown)}; valid: {sorted(PARAM_INDEX)}"
            )
        return _replaced(self, changes)  # dataclasses.replace, cheaper (_provenance)

    def to_array(self) -> np.ndarray:
        """Packed float64 vector for the compiled kernels (order: :data:`PACKED_ORDER`)."""
        d = self.__dict__
        vals = [float(d[name]) for name in _field_names(type(self))]
        vals += [
            self.B_y_front,
            self.B_y_rear,
            self.B_x,
            *self.static_wheel_loads,
            self.unsprung_first_moment,
            self.m_u,
        ]
        return np.array(vals, dtype=np.float64)

    @classmethod
    def describe(cls) -> dict[str, str]:
        """Parameter name → provenance string."""
        return {f.name: f.metadata["doc"] for f in fields(cls)}


_FIELD_NAMES = [f.name for f in fields(TruckParams)]
PACKED_ORDER = _FIELD_NAMES + ["B_yf", "B_yr", "B_x", "Fz0_f", "Fz0_r", "mu1", "m_u_total"]
PARAM_INDEX = {name: i for i, name in enumerate(_FIELD_NAMES)}
N_PARAMS = len(PACKED_ORDER)

"""Parameters and constraint sets of the passenger car of ``LateralTracking-v0``.

Provenance: L. Ni, A. Gupta, P. Falcone, L. Johannesson, "Vehicle Lateral Motion Control with
Performance and Safety Guarantees", IFAC-PapersOnLine 49-11 (2016) 285–290, Table 1, as
reconstructed in specs/lateral-tracking.md §4.  The cornering stiffnesses are **axle** values
(spec READ FIRST #2, §7 A3: only then do the printed K and P come out).  The paper's tire is
linear (spec §2.2); the saturating tire of the nonlinear plant (friction μ, Magic Formula shape)
is not in the paper and is marked ``[GUESS]``.

:class:`LateralConstraints` holds the bounds of spec §2.6 / Eq. (25).  The yaw-rate bound is the
lateral-acceleration bound divided by the speed (spec §2.6 (6b)), so it is computed from v_x (and
from μ, which caps the usable lateral acceleration) in :meth:`LateralConstraints.from_params`,
never stored at the paper's 75 km/h.

All values SI: kg, m, s, rad, N.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np

from vehgym.models._provenance import documented as _p

__all__ = [
    "LateralParams",
    "LateralConstraints",
    "STATE_NAMES",
    "STATE_INDEX",
    "PAPER_SPEED",
    "PAPER_DT",
    "PAPER_GAMMA_MAX_LITERAL",
    "GAMMA_RATE_MAX",
]

#: State order of the paper's printed Q, K, P and of constraint list (25) (spec READ FIRST #1, A2).
STATE_NAMES = ("e_y", "v_y", "e_psi", "yaw_rate", "delta")
STATE_INDEX = {name: i for i, name in enumerate(STATE_NAMES)}

PAPER_SPEED = 75.0 / 3.6  # m/s, spec §2.4, §4
PAPER_DT = 0.025  # s, ZOH sample time, spec §2.4
#: The paper's printed curvature bound; inconsistent if read in 1/m (spec READ FIRST #3, §7 A1).
PAPER_GAMMA_MAX_LITERAL = 0.0263


@dataclass(frozen=True)
class LateralParams:
    """Passenger-car single-track parameters (SI units).  Immutable; :meth:`replace` derives variants."""

    m: float = _p(2164.0, "vehicle mass, kg [Table 1, spec §4]")
    I_z: float = _p(4373.0, "yaw moment of inertia J_z, kg m^2 [Table 1, spec §4]")
    l_f: float = _p(1.3384, "CoG to front axle, m [Table 1, spec §4]")
    l_r: float = _p(1.6456, "CoG to rear axle, m [Table 1, spec §4]")
    C_f: float = _p(
        150540.0,
        "front AXLE cornering stiffness, N/rad [Table 1; axle value, spec READ FIRST #2, §7 A3]",
    )
    C_r: float = _p(
        122380.0,
        "rear AXLE cornering stiffness, N/rad [Table 1; axle value, spec READ FIRST #2, §7 A3]",
    )
    mu: float = _p(
        1.0,
        "road adhesion coefficient [GUESS: the paper's tire is linear (spec §2.2); dry asphalt]",
    )
    C_tire: float = _p(
        1.3,
        "Magic Formula lateral shape factor C [GUESS: Pacejka's typical lateral value; not in "
        "the paper, whose tire is linear (spec §2.2)]",
    )
    E_tire: float = _p(
        0.0,
        "Magic Formula lateral curvature factor E [GUESS: 0 keeps the peak slip closed-form]",
    )
    g: float = _p(9.81, "gravity, m/s^2")

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"LateralParams.{f.name} must be a finite number, got {v!r}")
        for name in ("m", "I_z", "l_f", "l_r", "C_f", "C_r", "mu", "g"):
            if getattr(self, name) <= 0:
                raise ValueError(f"LateralParams.{name} must be > 0, got {getattr(self, name)}")
        if not 1.0 < self.C_tire < 2.0:
            raise ValueError(f"LateralParams.C_tire must lie in (1, 2), got {self.C_tire}")
        if not -5.0 <= self.E_tire <= 1.0:
            raise ValueError(f"LateralParams.E_tire must lie in [-5, 1], got {self.E_tire}")

    # ------------------------------------------------------------------ derived quantities
    @property
    def wheelbase(self) -> float:
        """l_f + l_r, m (2.984 m, spec §4 [INFER])."""
        return self.l_f + self.l_r

    @property
    def axle_loads(self) -> tuple[float, float]:
        """Static normal load on the front and the rear axle, N (no load transfer at constant v_x)."""
        L = self.wheelbase
        w = self.m * self.g
        return w * self.l_r / L, w * self.l_f / L

    @property
    def B_front(self) -> float:
        """Magic Formula stiffness factor B of the front axle: B C D = C_f with D = μ F_zf."""
        return self.C_f / (self.C_tire * self.mu * self.axle_loads[0])

    @property
    def B_rear(self) -> float:
        """Magic Formula stiffness factor B of the rear axle: B C D = C_r with D = μ F_zr."""
        return self.C_r / (self.C_tire * self.mu * self.axle_loads[1])

    @property
    def peak_slip(self) -> tuple[float, float]:
        """Front and rear slip angle at the force peak, rad (E = 0: tan(π/2C)/B)."""
        c = math.tan(math.pi / (2.0 * self.C_tire))
        if self.E_tire != 0.0:
            # Peak of sin(C atan(φ)) at φ = tan(π/2C) with φ = Bx − E(Bx − atan Bx): solve for Bx.
            phi = c
            bx = phi
            for _ in range(60):
                fval = bx - self.E_tire * (bx - math.atan(bx)) - phi
                dval = 1.0 - self.E_tire * (1.0 - 1.0 / (1.0 + bx * bx))
                bx -= fval / dval
            c = bx
        return c / self.B_front, c / self.B_rear

    def understeer_gradient(self) -> float:
        """K_us = m (l_r C_r − l_f C_f) / (L C_f C_r), rad s^2/m (> 0 understeer; ≈ 0 here, spec §2.3)."""
        return (
            self.m
            * (self.l_r * self.C_r - self.l_f * self.C_f)
            / (self.wheelbase * self.C_f * self.C_r)
        )

    def replace(self, **changes: float) -> LateralParams:
        """A copy with ``changes`` applied (validated); unknown names raise ``ValueError``."""
        valid = [f.name for f in fields(self)]
        unknown = set(changes) - set(valid)
        if unknown:
            raise ValueError(f"unknown lateral parameter(s) {sorted(unknown)}; valid: {valid}")
        return dataclasses.replace(self, **changes)

    def to_array(self) -> np.ndarray:
        """Packed float64 vector for the compiled plant kernel (order: :data:`PACKED_ORDER`)."""
        return np.array(
            [
                self.m,
                self.I_z,
                self.l_f,
                self.l_r,
                self.mu,
                self.C_tire,
                self.E_tire,
                self.B_front,
                self.B_rear,
                *self.axle_loads,
                self.C_f,
                self.C_r,
            ],
            dtype=np.float64,
        )

    @classmethod
    def describe(cls) -> dict[str, str]:
        """Parameter name → provenance string."""
        return {f.name: f.metadata["doc"] for f in fields(cls)}


#: Layout of :meth:`LateralParams.to_array` (the kernel in :mod:`vehgym.models.lateral` reads it).
PACKED_ORDER = (
    "m",
    "I_z",
    "l_f",
    "l_r",
    "mu",
    "C_tire",
    "E_tire",
    "B_f",
    "B_r",
    "Fz_f",
    "Fz_r",
    "C_f",
    "C_r",
)


# Paper bounds (spec §4, Eq. (25)); symmetric, so only the maxima are stored.
E_Y_MAX = 0.2  # m, safety (5)
V_Y_MAX = 0.4  # m/s, comfort (6a)
E_PSI_MAX = math.radians(5.0)  # rad, safety
A_Y_MAX = 3.0  # m/s^2, comfort (6b), implemented as a yaw-rate bound
DELTA_MAX = math.radians(2.5)  # rad, road-wheel angle (7)
DELTA_RATE_MAX = 0.05  # rad/s, input (7); the paper prints 2.86 deg/s = 0.05 rad/s
GAMMA_MAX = 0.0025  # 1/m, scenario curvature bound [GUESS, spec §5, §7 A1]
#: Curvature-rate bound |dγ/ds| of the roads the MPC guarantee covers, 1/m² [GUESS: a clothoid
#: from straight into R = 400 m over >= 50 m, highway practice; the paper's Remark 1 residual
#: Δw, see vehgym.baselines.lateral_guarantee].  Curvature jumps are outside the guarantee.
GAMMA_RATE_MAX = 5e-5
#: Fraction of the friction limit μ g the comfort a_y bound may use [GUESS]: on dry roads the
#: paper's 3 m/s² is far inside μ g, on ice (μ = 0.2) the bound becomes 0.8 · 1.96 m/s².
FRICTION_USE = 0.8


@dataclass(frozen=True)
class LateralConstraints:
    """The box X × U of spec §2.6 at one speed, plus the curvature bound W (all symmetric).

    ``yaw_rate_max = a_y_max / v_x`` (spec §2.6 (6b), A9) where ``a_y_max`` is the comfort bound
    capped at ``FRICTION_USE · μ g``.  Build it with :meth:`from_params`; the fields are the
    half-widths (bound = [−max, +max]).
    """

    v_x: float  # m/s, the speed the speed-dependent bounds were computed for
    e_y_max: float = E_Y_MAX  # m
    v_y_max: float = V_Y_MAX  # m/s
    e_psi_max: float = E_PSI_MAX  # rad
    a_y_max: float = A_Y_MAX  # m/s^2 (after the friction cap)
    yaw_rate_max: float = A_Y_MAX / PAPER_SPEED  # rad/s; recomputed by from_params
    delta_max: float = DELTA_MAX  # rad
    delta_rate_max: float = DELTA_RATE_MAX  # rad/s
    gamma_max: float = GAMMA_MAX  # 1/m, bound of the curvature disturbance W (spec §2.5, A1)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"LateralConstraints.{f.name} must be a finite number, got {v!r}")
            if f.name == "gamma_max":
                if v < 0:
                    raise ValueError(f"LateralConstraints.gamma_max must be >= 0, got {v}")
            elif v <= 0:
                raise ValueError(f"LateralConstraints.{f.name} must be > 0, got {v}")
        if not math.isclose(self.yaw_rate_max * self.v_x, self.a_y_max, rel_tol=1e-9):
            raise ValueError(
                "LateralConstraints.yaw_rate_max must equal a_y_max / v_x "
                f"({self.a_y_max / self.v_x:.6g} rad/s), got {self.yaw_rate_max}; use from_params"
            )

    @classmethod
    def from_params(
        cls,
        params: LateralParams,
        v_x: float,
        *,
        e_y_max: float = E_Y_MAX,
        v_y_max: float = V_Y_MAX,
        e_psi_max: float = E_PSI_MAX,
        a_y_max: float = A_Y_MAX,
        delta_max: float = DELTA_MAX,
        delta_rate_max: float = DELTA_RATE_MAX,
        gamma_max: float = GAMMA_MAX,
    ) -> LateralConstraints:
        """Bounds at speed ``v_x`` (m/s) on a road of adhesion ``params.mu`` (spec §2.6)."""
        if not (isinstance(v_x, (int, float)) and math.isfinite(v_x) and v_x > 0):
            raise ValueError(f"v_x must be a positive finite speed in m/s, got {v_x!r}")
        ay = min(float(a_y_max), FRICTION_USE * params.mu * params.g)
        return cls(
            v_x=float(v_x),
            e_y_max=float(e_y_max),
            v_y_max=float(v_y_max),
            e_psi_max=float(e_psi_max),
            a_y_max=ay,
            yaw_rate_max=ay / float(v_x),
            delta_max=float(delta_max),
            delta_rate_max=float(delta_rate_max),
            gamma_max=float(gamma_max),
        )

    # ------------------------------------------------------------------ polytope forms
    @property
    def x_max(self) -> np.ndarray:
        """State half-widths in the order :data:`STATE_NAMES` (m, m/s, rad, rad/s, rad)."""
        return np.array(
            [self.e_y_max, self.v_y_max, self.e_psi_max, self.yaw_rate_max, self.delta_max]
        )

    @property
    def u_max(self) -> float:
        """Steering-rate half-width, rad/s."""
        return self.delta_rate_max

    def state_polytope(self) -> tuple[np.ndarray, np.ndarray]:
        """(H_x, h_x) with X = {x : H_x x <= h_x} (Eq. (8)): rows +e_i then −e_i."""
        n = len(STATE_NAMES)
        H = np.vstack([np.eye(n), -np.eye(n)])
        h = np.concatenate([self.x_max, self.x_max])
        return H, h

    def input_polytope(self) -> tuple[np.ndarray, np.ndarray]:
        """(H_u, h_u) with U = {u : H_u u <= h_u} (Eq. (8))."""
        return np.array([[1.0], [-1.0]]), np.array([self.u_max, self.u_max])

    def margins(self, x: np.ndarray, u: float) -> dict[str, float]:
        """|value| / bound for every state and the input (≤ 1 inside the set)."""
        out = {name: abs(float(x[i])) / self.x_max[i] for i, name in enumerate(STATE_NAMES)}
        out["delta_rate"] = abs(float(u)) / self.u_max
        return out

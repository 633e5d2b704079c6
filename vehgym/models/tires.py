"""Tire force models: Magic Formula (pure slip + friction-ellipse combination) and linear.

Units: slip angle α in rad, slip ratio κ dimensionless (braking < 0), normal load F_z in N,
forces in N.

The Magic Formula follows the spec's implementer fallback (specs/truck-rollover.md §2.5, §8 A8):

    F = D sin(C atan(B x − E (B x − atan(B x)))),   D = μ F_z,

with the stiffness factor ``B`` chosen so that ``B C D`` equals the tire's slip stiffness at the
calibration load.  Combined slip is limited by scaling both pure-slip forces back onto the
friction ellipse ``(F_x/μ_x F_z)² + (F_y/μ_y F_z)² <= 1`` (paper Eq. 9 with μ_x = μ_y = μ is the
friction circle).

The scalar kernels are ``numba.njit`` functions so the plant kernels can inline them; the
``*_np`` wrappers are vectorized numpy versions for analysis, plots and tests.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "magic_formula",
    "magic_formula_np",
    "magic_formula_peak_slip",
    "friction_ellipse",
    "combined_forces",
    "linear_tire_np",
    "stiffness_factor",
]


@numba.njit(cache=True, inline="always")
def magic_formula(x: float, B: float, C: float, D: float, E: float) -> float:
    """Pure-slip Magic Formula force for slip ``x`` (rad or -), returns N (same sign as x)."""
    bx = B * x
    return D * math.sin(C * math.atan(bx - E * (bx - math.atan(bx))))


def magic_formula_np(
    x: np.ndarray, B: float, C: float, D: float | np.ndarray, E: float = 0.0
) -> np.ndarray:
    """Vectorized :func:`magic_formula` over numpy arrays (broadcasting)."""
    bx = B * np.asarray(x, dtype=float)
    return D * np.sin(C * np.arctan(bx - E * (bx - np.arctan(bx))))


def magic_formula_peak_slip(B: float, C: float) -> float:
    """Slip at the force peak for E = 0: ``tan(π / (2C)) / B`` (spec §2.5; rad or -)."""
    if not 1.0 < C < 2.0:
        raise ValueError(f"peak slip formula needs 1 < C < 2, got C={C}")
    return math.tan(math.pi / (2.0 * C)) / B


def stiffness_factor(slip_stiffness: float, C: float, mu: float, Fz: float) -> float:
    """``B`` such that ``B C μ F_z`` equals ``slip_stiffness`` (N/rad or N/-) at load ``Fz``."""
    if slip_stiffness <= 0 or C <= 0 or mu <= 0 or Fz <= 0:
        raise ValueError("slip stiffness, C, mu and Fz must all be positive")
    return slip_stiffness / (C * mu * Fz)


@numba.njit(cache=True, inline="always")
def friction_ellipse(Fx: float, Fy: float, Dx: float, Dy: float) -> tuple[float, float]:
    """Scale (Fx, Fy) back onto the ellipse with semi-axes (Dx, Dy) when outside it.

    Both components are scaled by the same factor, so the force keeps its direction; a wheel
    with no load (Dx = Dy = 0) carries no force.
    """
    if Dx <= 0.0 or Dy <= 0.0:
        return 0.0, 0.0
    r = math.sqrt((Fx / Dx) ** 2 + (Fy / Dy) ** 2)
    if r > 1.0:
        return Fx / r, Fy / r
    return Fx, Fy


@numba.njit(cache=True, inline="always")
def combined_forces(
    kappa: float,
    alpha: float,
    Fz: float,
    mu: float,
    Bx: float,
    Cx: float,
    Ex: float,
    By: float,
    Cy: float,
    Ey: float,
) -> tuple[float, float]:
    """Longitudinal and lateral force (N) of one tire under combined slip (kappa, alpha)."""
    if Fz <= 0.0:
        return 0.0, 0.0
    D = mu * Fz
    Fx0 = magic_formula(kappa, Bx, Cx, D, Ex)
    Fy0 = magic_formula(alpha, By, Cy, D, Ey)
    return friction_ellipse(Fx0, Fy0, D, D)


def linear_tire_np(slip: np.ndarray, stiffness: float) -> np.ndarray:
    """Linear tire: ``F = stiffness * slip`` (the MPC design models' tire, spec §3.1)."""
    return stiffness * np.asarray(slip, dtype=float)

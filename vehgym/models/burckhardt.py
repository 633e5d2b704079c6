"""Burckhardt tyre-road friction model mu(lambda) for braking slip.

Model (specs/wheel-slip.md §2.3, thesis Eq. 2.2.5)::

    mu(lambda) = c1 * (1 - exp(-c2 * lambda)) - c3 * lambda,     lambda in [0, 1]

with the braking slip ratio ``lambda = (u - R_e * omega) / u`` (spec §2.2, Eq. 2.2.3):
``lambda = 0`` is free rolling, ``lambda = 1`` a locked wheel.  ``mu`` is the ratio of the
longitudinal (braking) tyre force to the normal load, dimensionless.

Closed forms [DERIVED, spec §2.3]:

* slope ``dmu/dlambda = c1 c2 exp(-c2 lambda) - c3`` (1/-)
* peak slip ``lambda* = ln(c1 c2 / c3) / c2`` (the only zero of the slope; the model is concave)
* peak friction ``mu_max = mu(lambda*) = c1 - c3 / c2 - c3 lambda*``
* locked-wheel friction ``mu(1) = c1 (1 - exp(-c2)) - c3``

Parameter sets: Table 2.1 of the thesis (spec §2.3, cited there to Savaresi & Tanelli), the
2-decimal [DOC] values, as the spec instructs ("Use the 2-decimal [DOC] values for
faithfulness").  The more precise [EXT] constants recalled in spec §2.3 are *not* used.

Two function families:

* :func:`mu` / :func:`dmu` evaluate the formula literally (any real lambda, no clipping), for
  analysis on lambda in [0, 1].
* :func:`mu_signed` / :func:`dmu_signed` are what the plant uses: the odd extension
  ``sign(lambda) * mu(min(|lambda|, 1))`` that spec §8.4 proposes for negative slip (the wheel
  turning faster than the road, e.g. after a brake release), with |lambda| clipped at 1.  The
  clip keeps a wheel that turns backwards or a guarded low-speed slip from extrapolating the
  formula past the locked wheel.  Marked as an extension of the thesis (spec §8.4).

All functions are vectorized: ``lam`` and the parameters broadcast with numpy rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from vehgym.models._provenance import documented as _p

__all__ = [
    "BurckhardtParams",
    "DRY_ASPHALT",
    "WET_ASPHALT",
    "COBBLESTONE",
    "SNOW",
    "SURFACES",
    "get_surface",
    "mu",
    "dmu",
    "mu_signed",
    "dmu_signed",
    "peak_slip",
    "peak_mu",
    "locked_mu",
]


@dataclass(frozen=True)
class BurckhardtParams:
    """One road surface of the Burckhardt model (dimensionless coefficients).

    ``c1`` (vartheta_r1) is the asymptote of the exponential term, ``c2`` (vartheta_r2) its
    rate (1/-), ``c3`` (vartheta_r3) the linear decrease beyond the peak.  Validation requires
    all three finite and positive and ``c1 * c2 > c3`` (so that the friction rises from
    lambda = 0 and the peak lies at lambda* > 0).
    """

    c1: float = _p(1.28, "vartheta_r1, - [spec §2.3 Table 2.1, dry asphalt]")
    c2: float = _p(23.99, "vartheta_r2, - [spec §2.3 Table 2.1, dry asphalt]")
    c3: float = _p(0.52, "vartheta_r3, - [spec §2.3 Table 2.1, dry asphalt]")
    name: str = field(default="custom", compare=False)

    def __post_init__(self) -> None:
        bad = []
        for f in ("c1", "c2", "c3"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ValueError(f"BurckhardtParams.{f} must be a real number, got {v!r}")
            v = float(v)
            if not math.isfinite(v) or v <= 0.0:
                bad.append(f"{f}={v!r} (must be finite and > 0)")
            object.__setattr__(self, f, v)
        if bad:
            raise ValueError("BurckhardtParams: invalid " + ", ".join(bad))
        if self.c1 * self.c2 <= self.c3:
            raise ValueError(
                f"BurckhardtParams: need c1*c2 > c3 so that mu rises from lambda = 0 "
                f"(got c1*c2 = {self.c1 * self.c2!r}, c3 = {self.c3!r})"
            )

    # -- derived quantities (closed forms, spec §2.3 [DERIVED]) ------------------------------
    @property
    def lambda_star(self) -> float:
        """Peak slip lambda* = ln(c1 c2 / c3) / c2, dimensionless."""
        return float(peak_slip(self))

    @property
    def mu_max(self) -> float:
        """Peak friction mu(lambda*), dimensionless."""
        return float(peak_mu(self))

    @property
    def mu_locked(self) -> float:
        """Locked-wheel friction mu(1), dimensionless."""
        return float(locked_mu(self))

    @property
    def slope0(self) -> float:
        """Slip stiffness per unit load at lambda = 0: c1 c2 - c3, dimensionless."""
        return self.c1 * self.c2 - self.c3

    def as_tuple(self) -> tuple[float, float, float]:
        """(c1, c2, c3) as floats, for the compiled kernels."""
        return (self.c1, self.c2, self.c3)

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        """Provenance string of every coefficient."""
        return {f.name: f.metadata.get("doc", "") for f in fields(cls) if f.name != "name"}


# Table 2.1 of the thesis (spec §2.3), 2-decimal [DOC] values.
DRY_ASPHALT = BurckhardtParams(1.28, 23.99, 0.52, name="dry_asphalt")  # spec §2.3 Table 2.1
WET_ASPHALT = BurckhardtParams(0.86, 33.82, 0.35, name="wet_asphalt")  # spec §2.3 Table 2.1
COBBLESTONE = BurckhardtParams(1.37, 6.46, 0.67, name="cobblestone")  # spec §2.3 Table 2.1
SNOW = BurckhardtParams(0.19, 94.13, 0.06, name="snow")  # spec §2.3 Table 2.1

#: Surfaces of spec §2.3 Table 2.1 by name.  (The [EXT] ice row is not in the thesis; not here.)
SURFACES: dict[str, BurckhardtParams] = {
    "dry_asphalt": DRY_ASPHALT,
    "wet_asphalt": WET_ASPHALT,
    "cobblestone": COBBLESTONE,
    "snow": SNOW,
}


def get_surface(name: str) -> BurckhardtParams:
    """Surface by name; ``ValueError`` listing the valid names otherwise."""
    try:
        return SURFACES[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown road surface {name!r}; valid surfaces: {sorted(SURFACES)}"
        ) from None


def _coeffs(p):
    return p.c1, p.c2, p.c3


def mu(lam, p: BurckhardtParams = DRY_ASPHALT):
    """Burckhardt friction mu(lambda), literal formula (spec §2.3, Eq. 2.2.5).

    ``lam``: braking slip ratio, dimensionless (array-like).  Returns mu, dimensionless, with
    the broadcast shape.  No clipping: use :func:`mu_signed` inside a plant.
    """
    c1, c2, c3 = _coeffs(p)
    lam = np.asarray(lam, dtype=float)
    return -c1 * np.expm1(-c2 * lam) - c3 * lam  # expm1: exact for tiny slips


def dmu(lam, p: BurckhardtParams = DRY_ASPHALT):
    """Slope dmu/dlambda = c1 c2 exp(-c2 lambda) - c3 of the literal formula, dimensionless."""
    c1, c2, c3 = _coeffs(p)
    lam = np.asarray(lam, dtype=float)
    return c1 * c2 * np.exp(-c2 * lam) - c3


def mu_signed(lam, p: BurckhardtParams = DRY_ASPHALT):
    """Plant friction: odd extension of mu with |lambda| clipped to 1 (spec §8.4 extension).

    ``mu_signed(lam) = sign(lam) * mu(min(|lam|, 1))``.  Equal to :func:`mu` on [0, 1],
    continuous with a continuous slope at 0, constant mu(1) beyond |lambda| = 1.
    """
    lam = np.asarray(lam, dtype=float)
    a = np.minimum(np.abs(lam), 1.0)
    return np.sign(lam) * mu(a, p)


def dmu_signed(lam, p: BurckhardtParams = DRY_ASPHALT):
    """Slope of :func:`mu_signed` (even in lambda; 0 where |lambda| > 1), dimensionless."""
    lam = np.asarray(lam, dtype=float)
    a = np.abs(lam)
    return np.where(a <= 1.0, dmu(np.minimum(a, 1.0), p), 0.0)


def peak_slip(p: BurckhardtParams = DRY_ASPHALT):
    """Peak slip lambda* = ln(c1 c2 / c3) / c2 (spec §2.3 [DERIVED]), dimensionless."""
    c1, c2, c3 = _coeffs(p)
    return np.log(np.asarray(c1, dtype=float) * c2 / c3) / c2


def peak_mu(p: BurckhardtParams = DRY_ASPHALT):
    """Peak friction mu_max = mu(lambda*) = c1 - c3/c2 - c3 lambda*, dimensionless."""
    c1, c2, c3 = _coeffs(p)
    return c1 - c3 / c2 - c3 * peak_slip(p)


def locked_mu(p: BurckhardtParams = DRY_ASPHALT):
    """Locked-wheel friction mu(1) = c1 (1 - exp(-c2)) - c3, dimensionless."""
    c1, c2, c3 = _coeffs(p)
    return -c1 * np.expm1(-np.asarray(c2, dtype=float)) - c3

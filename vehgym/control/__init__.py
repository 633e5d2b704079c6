"""Generic control machinery, apart from any env: polytopes, invariant sets (and the safety
filter in :mod:`vehgym.safety`).  Per-env designs live in :mod:`vehgym.baselines`."""

from .invariant_sets import (
    InvariantSetResult,
    IterationRecord,
    admissible_set,
    check_robust_invariance,
    max_robust_invariant_set,
    reachable_tube,
)
from .polytope import Polytope, SupportSet, Zonotope, lp_max

__all__ = [
    "InvariantSetResult",
    "IterationRecord",
    "Polytope",
    "SupportSet",
    "Zonotope",
    "admissible_set",
    "check_robust_invariance",
    "lp_max",
    "max_robust_invariant_set",
    "reachable_tube",
]

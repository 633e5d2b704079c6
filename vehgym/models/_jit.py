"""numba options shared by the compiled kernels.

:data:`NO_REFCOUNT` compiles a function without numba's runtime (NRT) reference counting:
``@numba.njit(cache=True, **NO_REFCOUNT)``.  Numba otherwise increfs and decrefs, with atomic
instructions, every array view a function makes and every array argument of a function that
loops (the refcount pruning pass removes those pairs only in straight-line code); in
``LateralTracking-v0``'s step kernel these atomics were ~40 % of a row's time (perf, issue 11
follow-up).  It suits only functions that allocate nothing (no ``np.empty``, no array results)
and are given every array by a caller that keeps it alive for the call; the arithmetic is
compiled as before, so results are the same bit for bit.  ``_nrt`` is numba's own option (it
compiles its string helpers so); it is passed through this mapping because numba's type hints
do not list it, and only where this numba knows it (:func:`refcount_off_options`).
"""

from __future__ import annotations

from typing import Any

__all__ = ["NO_REFCOUNT", "refcount_off_options"]


def refcount_off_options(target_options: type) -> dict[str, Any]:
    """``{"_nrt": False}`` where numba's CPU target options (``target_options``, numba's
    ``CPUTargetOptions``) know ``_nrt``, else ``{}``.  ``_nrt`` is not public API: a numba that
    drops it would refuse the option at the first call (``KeyError: Unrecognized options``),
    so the kernels would fail; without the option they compile with reference counting, slower
    and with the same results."""
    return {"_nrt": False} if hasattr(target_options, "_nrt") else {}


def _cpu_target_options() -> type:
    from numba.core.cpu import CPUTargetOptions

    return CPUTargetOptions


NO_REFCOUNT: dict[str, Any] = refcount_off_options(_cpu_target_options())

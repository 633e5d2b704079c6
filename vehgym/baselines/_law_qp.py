"""Exact answer of an explicit law where its point location finds no stored region.

The law's own multi-parametric QP (:class:`~vehgym.baselines.explicit_mpc.AffineQP`),

    min_z ½ zᵀH z + (F θ + f0)ᵀz   s.t.   G z ≤ b(θ) = W θ + w0,

is solved at θ by DAQP (dual active set; Arnström et al. 2022) in a persistent ``daqp.Model``:
the Cholesky factor of H and the transformed G are computed once per law instance, a solve only
updates f and b.  Each solve is **hot-started** from a working set the caller names (the active
set of the stored region the point location reached: the new parameter is usually in a region
a few constraints away, so DAQP needs a few pivots, not a cold solve from the empty set), or
from the working set of the previous solve.  The result is the exact QP solution (DAQP ends on
an optimal active set; ``primal_tol`` 1e-10 as in :class:`~vehgym.baselines.linear_mpc.MPCConfig`),
so an answer from here equals the stored law's wherever that answers.

The optimal working set (the rows with a nonzero multiplier) names the critical region θ lies
in: the caller looks it up among the stored active sets (point location by active-set
identification) and anchors its next walk there.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HotStartQP"]

#: DAQP's sense flag of a constraint in the initial working set (daqp.solve's docstring)
_ACTIVE = 1


class HotStartQP:
    """A persistent DAQP workspace for the QP ``min ½zᵀHz + (Fθ+f0)ᵀz s.t. Gz ≤ b``.

    Args:
        H, F, f0, G: the QP data (H positive definite), as in ``AffineQP``.
        primal_tol: DAQP's primal feasibility tolerance.
        iter_limit: DAQP's iteration limit (a failed solve returns its flag; the caller falls
            back further).
    """

    def __init__(
        self,
        H: np.ndarray,
        F: np.ndarray,
        f0: np.ndarray,
        G: np.ndarray,
        primal_tol: float = 1e-10,
        iter_limit: int = 1000,
    ) -> None:
        import daqp

        self._F = np.ascontiguousarray(F, dtype=np.float64)
        self._f0 = np.ascontiguousarray(f0, dtype=np.float64)
        m = G.shape[0]
        self.m = m
        self._lower = np.full(m, -1e30)  # one-sided rows
        self._model = daqp.Model()
        flag, _ = self._model.setup(
            np.ascontiguousarray(H, dtype=np.float64),
            self._f0.copy(),
            np.ascontiguousarray(G, dtype=np.float64),
            np.zeros(m),
            self._lower.copy(),
            np.zeros(m, dtype=np.int32),
        )
        if flag < 0:
            raise ValueError(f"DAQP setup failed with exit flag {flag}")
        self._model.settings = {"primal_tol": primal_tol, "iter_limit": iter_limit}
        self.iterations = 0  # of the last solve

    def solve_prepared(
        self, f: np.ndarray, b: np.ndarray, sense: np.ndarray | None, retry: bool
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """:meth:`solve` with the linear cost ``f`` = Fθ + f0 and DAQP's initial working set
        ``sense`` (int32 per row, 1: active; None: the previous solve's) already built
        (:func:`~vehgym.baselines._law_miss.miss_prepare`); ``retry``: once more from cold
        if the solve fails (not after a cold start)."""
        if sense is None:
            self._model.update(f=f, bupper=b)
        else:
            self._model.update(f=f, bupper=b, sense=sense)
        x, _fval, flag, info = self._model.solve()
        flag = int(flag)
        if flag <= 0 and retry:
            self._model.update(f=f, bupper=b, sense=np.zeros(self.m, dtype=np.int32))
            x, _fval, flag, info = self._model.solve()
            flag = int(flag)
        self.iterations = int(info.get("iterations", -1))
        return np.asarray(x, dtype=np.float64), np.asarray(info["lam"], dtype=np.float64), flag

    def solve(
        self, theta: np.ndarray, b: np.ndarray, warm: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """(z, multipliers λ (m), DAQP exit flag) at θ with bounds ``b`` = b(θ).

        ``warm``: row indices that start in the working set (None: the previous solve's
        working set; an empty array: a cold start)."""
        f = self._F @ theta + self._f0
        if warm is None:
            self._model.update(f=f, bupper=b)
        else:
            sense = np.zeros(self.m, dtype=np.int32)
            sense[warm] = _ACTIVE
            self._model.update(f=f, bupper=b, sense=sense)
        x, _fval, flag, info = self._model.solve()
        flag = int(flag)
        if flag <= 0 and (warm is None or warm.size > 0):
            # a working set that does not fit this θ (rank, cycling): once more from cold
            self._model.update(f=f, bupper=b, sense=np.zeros(self.m, dtype=np.int32))
            x, _fval, flag, info = self._model.solve()
            flag = int(flag)
        self.iterations = int(info.get("iterations", -1))
        return np.asarray(x, dtype=np.float64), np.asarray(info["lam"], dtype=np.float64), flag

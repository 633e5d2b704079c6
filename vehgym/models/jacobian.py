"""Central-difference Jacobians of a model's right-hand side (what controllers linearize)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["central_jacobians"]


def central_jacobians(
    f: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray], x, u, d, eps: float = 1e-6
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(∂f/∂x, ∂f/∂u, ∂f/∂d) of ``f(x, u, d)`` by central differences, step ``eps·max(1, |v|)``."""
    args = [np.asarray(v, dtype=float) for v in (x, u, d)]
    fx0 = np.asarray(f(*args), dtype=float)

    def jac(which: int) -> np.ndarray:
        vec = args[which]
        J = np.empty((fx0.size, vec.size))
        for j in range(vec.size):
            dv = np.zeros(vec.size)
            dv[j] = eps * max(1.0, abs(vec[j]))
            plus, minus = list(args), list(args)
            plus[which] = vec + dv
            minus[which] = vec - dv
            J[:, j] = (np.ravel(f(*plus)) - np.ravel(f(*minus))) / (2 * dv[j])
        return J

    return jac(0), jac(1), jac(2)

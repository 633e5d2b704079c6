"""State and disturbance estimation for offset-free MPC (generic; no vehicle knowledge).

Augmented disturbance model (Muske & Badgwell 2002; Pannocchia & Rawlings 2003)::

    x[k+1] = A x[k] + B u[k] + Bm m[k] + Bw w[k] + noise      m: measured (known) inputs
    w[k+1] = w[k] + noise                                     w: integrating disturbances
    y[k]   = C x[k] + Cw w[k] + noise

The integrating disturbance ``w`` absorbs every constant model error that lies in the range of
``(Bw, Cw)``: a controller that predicts with the estimate ŵ held over its horizon removes the
steady offset those errors would leave.  The estimate is offset-free at a stationary point when
the plant's stationary measurement is *consistent* with the augmented model for some constant
``w`` (then the innovation is zero at the estimator's unique fixed point); with ``nw = ny`` that
always holds (Pannocchia & Rawlings 2003, Lemma 1), with fewer disturbances it holds for the
errors the disturbance columns were chosen to span.

:class:`SteadyStateKalman` is the time-invariant Kalman filter of the augmented model in the
"current estimator" form that MATLAB's MPC toolbox uses by default (measurement update with the
sample's measurement before the controller acts, then a time update with the applied input); its
gain comes from the discrete algebraic Riccati equation (``scipy.linalg.solve_discrete_are``).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

__all__ = ["SteadyStateKalman", "augment_disturbance_model"]


def _mat(name: str, value: ArrayLike | None, shape: tuple[int, int]) -> np.ndarray:
    if value is None:
        return np.zeros(shape)
    a = np.array(value, dtype=float, copy=True)
    if a.ndim == 1 and shape[1] == 1:
        a = a[:, None]
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _cov(name: str, value: ArrayLike, n: int, positive_definite: bool) -> np.ndarray:
    a = np.array(value, dtype=float, copy=True)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.ndim == 1:
        a = np.diag(a)
    if a.shape != (n, n):
        raise ValueError(f"{name} must be a scalar, ({n},) or ({n}, {n}), got {a.shape}")
    if not np.all(np.isfinite(a)) or not np.allclose(a, a.T):
        raise ValueError(f"{name} must be finite and symmetric")
    lam = np.linalg.eigvalsh(a).min() if n else 1.0
    if lam < 0 or (positive_definite and lam <= 0):
        raise ValueError(
            f"{name} must be positive {'definite' if positive_definite else 'semidefinite'}"
        )
    return a


def augment_disturbance_model(
    A: ArrayLike, C: ArrayLike, Bw: ArrayLike | None, Cw: ArrayLike | None
) -> tuple[np.ndarray, np.ndarray]:
    """(Aa, Ca) of the state [x; w] with ``w[k+1] = w[k]``: ``Aa = [[A, Bw], [0, I]]``, ``Ca = [C, Cw]``."""
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    nx, ny = A.shape[0], C.shape[0]
    nw = (
        np.asarray(Bw).shape[1]
        if Bw is not None and np.asarray(Bw).ndim == 2
        else (np.asarray(Cw).shape[1] if Cw is not None else 0)
    )
    Bw_ = _mat("Bw", Bw, (nx, nw))
    Cw_ = _mat("Cw", Cw, (ny, nw))
    Aa = np.block([[A, Bw_], [np.zeros((nw, nx)), np.eye(nw)]])
    Ca = np.hstack([C, Cw_])
    return Aa, Ca


class SteadyStateKalman:
    """Steady-state Kalman filter of the augmented disturbance model (see module docstring).

    Args:
        A, B, C: (nx, nx), (nx, nu), (ny, nx) discrete plant model.
        Bw, Cw: (nx, nw), (ny, nw) how the integrating disturbances enter (either may be None).
        Bm: (nx, nm) measured-input matrix (None: no measured inputs).
        Q_x: process-noise covariance of x, scalar, (nx,) or (nx, nx), PSD [unit(x)² per sample].
        Q_w: random-walk covariance of w, scalar, (nw,) or (nw, nw), PD [unit(w)² per sample]:
            larger means a faster (noisier) disturbance estimate.
        R: measurement-noise covariance, scalar, (ny,) or (ny, ny), PD [unit(y)²].

    Raises:
        ValueError: bad shapes or covariances, or an augmented model that is not detectable
            (``rank [[I - A, -Bw], [C, Cw]] < nx + nw``: the disturbances cannot be told apart
            from the state at steady state, Pannocchia & Rawlings 2003, Lemma 1).

    Attributes:
        L: (nx + nw, ny) filter gain of the measurement update ``ẑ += L (y - Ca ẑ)``.
        P: (nx + nw, nx + nw) steady a-priori error covariance (the DARE solution).
    """

    def __init__(
        self,
        A: ArrayLike,
        B: ArrayLike,
        C: ArrayLike,
        Bw: ArrayLike | None = None,
        Cw: ArrayLike | None = None,
        Bm: ArrayLike | None = None,
        Q_x: ArrayLike = 1e-6,
        Q_w: ArrayLike = 1e-4,
        R: ArrayLike = 1e-4,
    ) -> None:
        A = np.array(A, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"A must be square, got {A.shape}")
        nx = A.shape[0]
        B = _mat("B", B, (nx, np.asarray(B).shape[1] if np.asarray(B).ndim == 2 else 1))
        C = np.array(C, dtype=float)
        if C.ndim != 2 or C.shape[1] != nx:
            raise ValueError(f"C must have shape (ny, {nx}), got {C.shape}")
        ny = C.shape[0]
        Aa, Ca = augment_disturbance_model(A, C, Bw, Cw)
        nw = Aa.shape[0] - nx
        nm = np.asarray(Bm).shape[1] if Bm is not None and np.asarray(Bm).ndim == 2 else 0
        self.Bm = _mat("Bm", Bm, (nx, nm))
        self.nx, self.nw, self.ny, self.nu, self.nm = nx, nw, ny, B.shape[1], nm
        # Detectability of the integrators (the only new modes: eigenvalue 1).
        test = np.block([[np.eye(nx) - A, -Aa[:nx, nx:]], [C, Ca[:, nx:]]])
        if np.linalg.matrix_rank(test) < nx + nw:
            raise ValueError(
                "augmented disturbance model is not detectable: "
                f"rank [[I-A, -Bw], [C, Cw]] = {np.linalg.matrix_rank(test)} < nx + nw = {nx + nw}"
            )
        Qa = scipy.linalg.block_diag(
            _cov("Q_x", Q_x, nx, positive_definite=False),
            _cov("Q_w", Q_w, nw, positive_definite=True),
        )
        Rm = _cov("R", R, ny, positive_definite=True)
        # Filter DARE: the dual of the control Riccati equation (A -> Aa', B -> Ca').
        P = scipy.linalg.solve_discrete_are(Aa.T, Ca.T, Qa, Rm)
        S = Ca @ P @ Ca.T + Rm
        self.L = np.linalg.solve(S, Ca @ P).T  # P Ca' S^-1
        self.P = P
        self.Aa, self.Ca = Aa, Ca
        self.Ba = np.vstack([B, np.zeros((nw, self.nu))])
        self.Bma = np.vstack([self.Bm, np.zeros((nw, nm))])
        self._z = np.zeros(nx + nw)
        self._updated = False

    @property
    def error_dynamics_radius(self) -> float:
        """Spectral radius of the estimation-error map ``(I - L Ca) Aa`` (< 1: stable filter)."""
        n = self.Aa.shape[0]
        return float(np.max(np.abs(np.linalg.eigvals((np.eye(n) - self.L @ self.Ca) @ self.Aa))))

    def reset(self, x0: ArrayLike | None = None, w0: ArrayLike | None = None) -> None:
        """Start from ``x0`` (default 0) and ``w0`` (default 0) as the a-priori estimate."""
        self._z = np.zeros(self.nx + self.nw)
        if x0 is not None:
            self._z[: self.nx] = np.asarray(x0, dtype=float)
        if w0 is not None:
            self._z[self.nx :] = np.asarray(w0, dtype=float)
        self._updated = False

    def update(self, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Measurement update with ``y[k]``; returns the filtered ``(x̂[k|k], ŵ[k|k])`` (copies)."""
        y = np.asarray(y, dtype=float)
        if y.shape != (self.ny,) or not np.all(np.isfinite(y)):
            raise ValueError(f"y must be a finite ({self.ny},) vector, got {y!r}")
        self._z = self._z + self.L @ (y - self.Ca @ self._z)
        self._updated = True
        return self._z[: self.nx].copy(), self._z[self.nx :].copy()

    def predict(self, u: ArrayLike, m: ArrayLike | None = None) -> None:
        """Time update with the input ``u[k]`` applied over the sample (and measured ``m[k]``)."""
        u = np.asarray(u, dtype=float).reshape(self.nu)
        z = self.Aa @ self._z + self.Ba @ u
        if self.nm:
            if m is None:
                raise ValueError(f"measured input m of shape ({self.nm},) is required")
            z += self.Bma @ np.asarray(m, dtype=float).reshape(self.nm)
        self._z = z
        self._updated = False

    @property
    def x_hat(self) -> np.ndarray:
        """Current state estimate (filtered after :meth:`update`, predicted after :meth:`predict`)."""
        return self._z[: self.nx].copy()

    @property
    def w_hat(self) -> np.ndarray:
        """Current disturbance estimate."""
        return self._z[self.nx :].copy()

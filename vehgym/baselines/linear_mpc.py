"""Generic condensed linear MPC (delta-u formulation) on OSQP or DAQP.

This is the shared model-predictive-control core for the reference controllers in
:mod:`vehgym.baselines` (truck rollover, wheel slip, lateral tracking, platoons).  It knows
nothing about vehicles: it takes a discrete linear(ised) prediction model and a weight/bound
configuration, condenses the finite-horizon problem once, and then solves one small dense QP
per control step in which only the linear cost term and the constraint vectors change.

Prediction model (sample time ``Ts`` is implicit; every index below is one sample)::

    x[k+1] = A x[k] + B u[k] + Bd d[k] + e          x: (nx,)  u: (nu,)  d: (nd,)
    y[k]   = C x[k] + Dd d[k]                       y: (ny,)   (no input feedthrough)

``e`` is an optional constant affine term (e.g. a linearisation offset).  Continuous models
are converted with :func:`discretize`.

Decision variables (``n_var = Hc*nu + n_slack``)::

    z = [du[0], ..., du[Hc-1], s]       du[j] = u[j] - u[j-1],  u[-1] = u_prev
    u[k] = u[Hc-1]  for Hc <= k < Hp     (input held after the control horizon)

Cost (no 1/2 factor; all weights are per sample)::

    J = sum_{k=1..Hp}   (y[k]-r[k])' Q (y[k]-r[k])
      + sum_{j=0..Hc-1} du[j]' R_du du[j]
      + sum_{k=0..Hp-1} (u[k]-u_ref[k])' R_u (u[k]-u_ref[k])          (only if R_u given)
      + slack_l1 * sum(s) + slack_l2 * s's

Constraints::

    du_min <= du[j] <= du_max                       j = 0..Hc-1          (hard)
    u_min[k] <= u[k] <= u_max[k]                    k = 0..Hc-1          (hard)
    y_min - s_i <= y_i[k] <= y_max + s_i,  s >= 0   k = 1..Hp, output i  (soft)
    F (x[Hp] - c) <= g + s_T,  s_T >= 0             terminal set (soft; optional)

Terminal ingredients (optional, for stabilising / recursively feasible designs): the output
weight at the last step can be replaced by ``Q_terminal`` (e.g. the Riccati matrix P with
``C = I``), and a polytopic terminal set ``{x : F (x - c) <= g}`` on the predicted *state*
``x[Hp]`` can be imposed, with a per-solve centre ``c`` (default 0; e.g. a steady state that
moves with a previewed disturbance).  The terminal rows share one slack ``s_T`` with the same
exact-penalty weights as the output slacks.  ``R_du`` may be zero when ``R_u`` is positive
definite (the condensed Hessian is then positive definite through ``R_u``): that is plain
input-weighted MPC written in move variables.

Slack formulation (design choice): **one nonnegative slack per constrained output, shared by
all Hp prediction steps and by the lower and upper bound of that output.**  The slack thus
measures the *peak* violation of that output over the horizon (an infinity-norm in time), like
the single ECR slack of MATLAB's MPC toolbox but per output so that a violated roll-angle bound
does not relax a lateral-position bound.  This keeps the QP small (``n_slack <= ny`` instead of
``Hp*ny``), which matters most for the dense active-set backend.  The linear weight
``slack_l1`` makes the penalty *exact*: if the hard-constrained problem is feasible and
``slack_l1`` exceeds the sum of the optimal multipliers of that output's constraints, the
solution has ``s = 0`` and equals the hard-constrained optimum.  ``slack_l2 > 0`` keeps the
Hessian positive definite (DAQP requires it) and makes the violation unique when it is
unavoidable.

Failure handling (design choice): if the QP solver does not report success, returns a
non-finite solution, or raises, :meth:`LinearMPC.solve` does **not** raise.  It applies, in
order of preference,

1. the previous plan shifted by one sample (its last move repeated), at most ``Hc``
   consecutive times (after that the stored plan is exhausted), then
2. holding ``u_prev``,

in both cases projected onto the *current* rate and amplitude bounds (amplitude wins where the
two conflict, because actuator limits are physical and rate limits usually are comfort or
model-validity limits).  The event is flagged in :attr:`MPCSolution.used_fallback`, counted in
:meth:`LinearMPC.stats`, and the solver's warm start is reset.  Hard input bounds that are
inconsistent with the rate bounds (``u_prev`` outside ``[u_min, u_max]`` farther than one rate
step) make the QP genuinely infeasible and end up here; soft output bounds never do.

Infinite bounds: the QP only ever sees finite numbers.  Bounds on ``du`` and ``u`` always have
rows (``u`` bounds may be overridden per solve, so the structure is fixed); infinite values are
replaced by +/-:data:`BIG_BOUND`.  Output bounds get rows only for the sides that are finite in
the configuration.

Backends: ``"daqp"`` (dual active set on the dense QP; the factorisation of H is kept in a
persistent ``daqp.Model`` and each solve is hot-started from the previous working set) is
exact to rounding and needs a few microseconds per QP at the sizes used here; it is the
recommended default for small dense problems.  ``"osqp"`` (ADMM, warm-started from the
shifted previous solution) is followed by a dense KKT polish of our own that certifies
optimality on its active set, so the two backends agree to ~1e-10 whenever the polish
succeeds; OSQP is ~10x slower here and mainly useful as a cross-check or for larger
horizons.

Threads: condensing and every solve run with BLAS limited to one thread through
``threadpoolctl`` (multithreaded OpenBLAS was measured ~4x slower for these small matrices
on the 2-core CI machines); see :attr:`MPCConfig.limit_blas_threads`.  Entering and leaving
the limit costs ~30 us per solve when BLAS is multithreaded; a process that sets
``threadpool_limits(1)`` (or ``OPENBLAS_NUM_THREADS=1``) once at start-up pays ~1 us.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import math
import time
from array import array
from collections import Counter
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.sparse as sp
from numpy.typing import ArrayLike

__all__ = [
    "BIG_BOUND",
    "LinearModel",
    "MPCConfig",
    "MPCSolution",
    "CondensedQP",
    "LinearMPC",
    "discretize",
]

logger = logging.getLogger(__name__)

#: Magnitude substituted for infinite bounds.  Large enough never to bind for physical
#: signals in SI units, small enough that both solvers treat it as an ordinary number
#: (OSQP treats >= 1e30 as infinity, DAQP likewise).
BIG_BOUND: float = 1e9

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

_THREADPOOL_CONTROLLER: Any = None
_BLAS_LIBS: list[Any] = []


def _blas_single_thread() -> contextlib.AbstractContextManager[Any]:
    """Context manager limiting BLAS to one thread for the duration of a block.

    ``threadpool_limits(1)`` rescans every loaded shared library on each entry (~0.2 ms),
    which would dominate a 5 us QP solve; a cached ``ThreadpoolController`` costs 10-30 us
    per entry/exit (the OpenBLAS thread pool is resized each time).  If every BLAS is already single-threaded (e.g. the process runs under
    ``OPENBLAS_NUM_THREADS=1`` or an outer ``threadpool_limits(1)``) only a ~1 us query is
    paid.  The controller is created on first use, after numpy/scipy have loaded their BLAS.
    """
    global _THREADPOOL_CONTROLLER, _BLAS_LIBS
    if _THREADPOOL_CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _THREADPOOL_CONTROLLER = ThreadpoolController().select(user_api="blas")
        _BLAS_LIBS = list(_THREADPOOL_CONTROLLER.lib_controllers)
    for lib in _BLAS_LIBS:
        if lib.num_threads != 1:
            return _THREADPOOL_CONTROLLER.limit(limits=1, user_api="blas")
    return contextlib.nullcontext()


def _matrix(name: str, value: Any, shape: tuple[int, int] | None = None) -> np.ndarray:
    arr = np.array(value, dtype=float, copy=True)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array, got shape {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _bound_vector(name: str, value: Any, n: int, default: float) -> np.ndarray:
    """(n,) float vector; scalars broadcast, +/-inf allowed, NaN rejected."""
    if value is None:
        return np.full(n, default)
    arr = np.array(value, dtype=float, copy=True)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} contains NaN")
    return arr


def _weight_matrix(name: str, value: Any, n: int, *, positive_definite: bool) -> np.ndarray:
    """Scalar, (n,) diagonal or (n, n) symmetric weight -> (n, n) matrix, checked PSD/PD."""
    arr = np.array(value, dtype=float, copy=True)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.ndim == 1:
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},) or ({n}, {n}), got {arr.shape}")
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise ValueError(f"{name} must have shape ({n},) or ({n}, {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ValueError(f"{name} must be symmetric")
    arr = 0.5 * (arr + arr.T)
    if n:
        lam_min = float(np.linalg.eigvalsh(arr).min())
        scale = max(1.0, float(np.abs(arr).max()))
        if positive_definite and lam_min <= 1e-12 * scale:
            raise ValueError(f"{name} must be positive definite (min eigenvalue {lam_min:g})")
        if lam_min < -1e-12 * scale:
            raise ValueError(f"{name} must be positive semidefinite (min eigenvalue {lam_min:g})")
    return arr


def _optional_array(value: Any) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.array(value, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


# --------------------------------------------------------------------------------------------
# model and discretisation
# --------------------------------------------------------------------------------------------


def discretize(
    Ac: ArrayLike,
    Bc: ArrayLike,
    Bdc: ArrayLike | None,
    Ts: float,
    method: Literal["zoh", "euler"] = "zoh",
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Discretise ``x_dot = Ac x + Bc u + Bdc d`` with sample time ``Ts`` [s].

    Args:
        Ac: (nx, nx) continuous state matrix [1/s].
        Bc: (nx, nu) continuous input matrix.
        Bdc: (nx, nd) continuous disturbance matrix, or None.
        Ts: sample time in seconds, > 0.
        method: ``"zoh"`` (exact for piecewise-constant u and d: ``expm`` of the augmented
            matrix ``[[Ac, Bc, Bdc], [0, 0, 0]] * Ts``) or ``"euler"`` (forward Euler,
            ``A = I + Ts Ac``, ``B = Ts Bc``; only for cheap prototypes, not stiff models).

    Returns:
        ``(A, B, Bd)``; ``Bd`` is None when ``Bdc`` is None.  A constant affine term
        ``ec`` can be discretised by appending it as a disturbance column with ``d = 1``.
    """
    Ac = np.asarray(Ac, dtype=float)
    if Ac.ndim != 2 or Ac.shape[0] != Ac.shape[1]:
        raise ValueError(f"Ac must be square, got shape {Ac.shape}")
    nx = Ac.shape[0]
    Bc = np.asarray(Bc, dtype=float)
    if Bc.ndim == 1 and nx == Bc.shape[0]:
        Bc = Bc[:, None]
    if Bc.ndim != 2 or Bc.shape[0] != nx:
        raise ValueError(f"Bc must have shape ({nx}, nu), got {Bc.shape}")
    if Bdc is not None:
        Bdc = np.asarray(Bdc, dtype=float)
        if Bdc.ndim == 1 and nx == Bdc.shape[0]:
            Bdc = Bdc[:, None]
        if Bdc.ndim != 2 or Bdc.shape[0] != nx:
            raise ValueError(f"Bdc must have shape ({nx}, nd), got {Bdc.shape}")
    if not (isinstance(Ts, (int, float, np.floating, np.integer)) and math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts must be a positive finite number, got {Ts!r}")
    for name, m in (("Ac", Ac), ("Bc", Bc), ("Bdc", Bdc)):
        if m is not None and not np.all(np.isfinite(m)):
            raise ValueError(f"{name} contains NaN or inf")
    nu = Bc.shape[1]
    Bin = Bc if Bdc is None else np.hstack([Bc, Bdc])
    if method == "zoh":
        n_in = Bin.shape[1]
        M = np.zeros((nx + n_in, nx + n_in))
        M[:nx, :nx] = Ac
        M[:nx, nx:] = Bin
        Md = scipy.linalg.expm(M * Ts)
        A = Md[:nx, :nx]
        Bd_all = Md[:nx, nx:]
    elif method == "euler":
        A = np.eye(nx) + Ts * Ac
        Bd_all = Ts * Bin
    else:
        raise ValueError(f"method must be 'zoh' or 'euler', got {method!r}")
    B = np.ascontiguousarray(Bd_all[:, :nu])
    Bd = None if Bdc is None else np.ascontiguousarray(Bd_all[:, nu:])
    return np.ascontiguousarray(A), B, Bd


@dataclass(frozen=True, eq=False)
class LinearModel:
    """Discrete-time prediction model ``x+ = A x + B u + Bd d + e``, ``y = C x + Dd d``.

    Shapes: A (nx, nx), B (nx, nu), C (ny, nx), Bd (nx, nd), Dd (ny, nd), e (nx,).
    ``Bd``/``Dd`` default to zero-column matrices (nd = 0 unless either is given), ``e`` to
    zero.  Units are the caller's; the MPC only requires consistency with the weights and
    bounds.  Arrays are copied and made read-only.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Bd: np.ndarray | None = None
    Dd: np.ndarray | None = None
    e: np.ndarray | None = None

    def __post_init__(self) -> None:
        A = _matrix("A", self.A)
        nx = A.shape[0]
        if A.shape != (nx, nx):
            raise ValueError(f"A must be square, got shape {A.shape}")
        B = _matrix("B", self.B)
        if B.shape[0] != nx or B.shape[1] < 1:
            raise ValueError(f"B must have shape ({nx}, nu>=1), got {B.shape}")
        C = _matrix("C", self.C)
        if C.shape[1] != nx or C.shape[0] < 1:
            raise ValueError(f"C must have shape (ny>=1, {nx}), got {C.shape}")
        ny = C.shape[0]
        nd = 0
        if self.Bd is not None:
            nd = np.asarray(self.Bd).shape[-1] if np.asarray(self.Bd).ndim == 2 else -1
        elif self.Dd is not None:
            nd = np.asarray(self.Dd).shape[-1] if np.asarray(self.Dd).ndim == 2 else -1
        if nd < 0:
            raise ValueError("Bd and Dd must be 2-D arrays")
        Bd = np.zeros((nx, nd)) if self.Bd is None else _matrix("Bd", self.Bd, (nx, nd))
        Dd = np.zeros((ny, nd)) if self.Dd is None else _matrix("Dd", self.Dd, (ny, nd))
        e = np.zeros(nx) if self.e is None else np.array(self.e, dtype=float, copy=True)
        if e.shape != (nx,):
            raise ValueError(f"e must have shape ({nx},), got {e.shape}")
        if not np.all(np.isfinite(e)):
            raise ValueError("e contains NaN or inf")
        for name, arr in (("A", A), ("B", B), ("C", C), ("Bd", Bd), ("Dd", Dd), ("e", e)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def nx(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        """Number of inputs (manipulated variables)."""
        return self.B.shape[1]

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return self.C.shape[0]

    @property
    def nd(self) -> int:
        """Number of measured / previewed disturbances."""
        assert self.Bd is not None  # __post_init__ fills the defaults
        return self.Bd.shape[1]


# --------------------------------------------------------------------------------------------
# configuration and results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MPCConfig:
    """Horizons, weights, bounds and solver settings of a :class:`LinearMPC`.

    Vector-valued fields accept a scalar (broadcast), a sequence or an array; they are
    checked against the model dimensions when the controller is built.  ``None`` bounds and
    +/-inf entries mean "unbounded".

    Attributes:
        Hp: prediction horizon [samples], outputs y[1..Hp] are penalised/constrained.
        Hc: control horizon [samples], 1 <= Hc <= Hp; u is held after Hc-1.
        Q: output tracking weight, (ny,) diagonal or (ny, ny) symmetric PSD [1/unit(y)^2].
        R_du: input-rate weight per sample, (nu,) or (nu, nu), symmetric positive definite.
        R_u: optional input weight, (nu,) or (nu, nu) PSD, penalising u[k]-u_ref[k] over
            k = 0..Hp-1 (the held input therefore counts Hp-Hc+1 times).
        u_ref: default input reference (nu,) for R_u (zeros if None); may be overridden per
            solve with a (Hp, nu) preview.
        u_min, u_max: hard input bounds (nu,) [unit(u)]; overridable per solve.
        du_min, du_max: hard rate bounds per sample (nu,) [unit(u)/sample];
            du_min <= 0 <= du_max is required (holding the input must be allowed).
        y_min, y_max: soft output bounds (ny,); only the finite sides get constraints.
        slack_l1: linear (exact-penalty) slack weight, >= 0 [1/unit(y)].
        slack_l2: quadratic slack weight, > 0 [1/unit(y)^2].
        Q_terminal: optional (ny,) or (ny, ny) PSD weight on y[Hp] replacing Q at the last
            prediction step (terminal cost).
        terminal_F, terminal_g: optional terminal set ``F (x[Hp] - c) <= g`` on the predicted
            state, F (nf, nx), g (nf,); soft with one shared slack (``slack_l1``/``slack_l2``).
            The centre c is given per solve (``terminal_center``, default 0).
        backend: ``"daqp"`` (default; dual active set, dense, hot-started, exact to
            rounding and ~10x faster at these sizes) or ``"osqp"`` (ADMM, warm-started,
            plus our KKT polish).
        eps_abs, eps_rel: OSQP absolute/relative tolerances (``eps_abs`` also scales the
            acceptance tests of the OSQP polish and of inaccurate iterates).
        daqp_primal_tol: DAQP primal feasibility tolerance.  Far below DAQP's default 1e-6
            because the exact penalty amplifies it: a constraint accepted as satisfied within
            1e-6 leaves a slack of that size, and with ``slack_l1 = 1e4`` the planned moves
            were observed 2e-4 away from the exact optimum (1e-10 costs no extra iterations).
        max_iter: iteration limit (OSQP ADMM iterations / DAQP active-set changes); 10000 is
            DAQP's default, and with 4000 OSQP fell back on 3 of 375 truck-rollover steps.
        polish: refine OSQP's iterate by solving the KKT system of its active set (our own
            dense polish, see ``_OSQPBackend``); used only when it certifies optimality, and
            then OSQP agrees with DAQP to ~1e-9.
        accept_inaccurate: use an OSQP iterate that ended "solved inaccurate", "max_iter" or
            "time_limit" (and that the KKT polish could not certify) if its primal residual
            is <= 10*eps_abs and its dual residual within 1000x OSQP's dual tolerance (the
            plan is projected onto the hard input bounds anyway) instead of triggering the
            fallback.  ADMM often
            reaches max_iter on degenerate steps (plant riding a soft bound: many weakly
            active rows) with an accurate primal but an unconverged dual.
        time_limit_s: solver wall-time limit [s]; 0 disables.
        warm_start: warm start OSQP from the shifted previous solution; hot start DAQP from
            the previous active set.
        limit_blas_threads: run condensing and solving with BLAS limited to one thread.
    """

    Hp: int
    Hc: int
    Q: ArrayLike
    R_du: ArrayLike
    R_u: ArrayLike | None = None
    u_ref: ArrayLike | None = None
    u_min: ArrayLike | None = None
    u_max: ArrayLike | None = None
    du_min: ArrayLike | None = None
    du_max: ArrayLike | None = None
    y_min: ArrayLike | None = None
    y_max: ArrayLike | None = None
    slack_l1: float = 1e4
    slack_l2: float = 1e2
    Q_terminal: ArrayLike | None = None
    terminal_F: ArrayLike | None = None
    terminal_g: ArrayLike | None = None
    backend: Literal["osqp", "daqp"] = "daqp"
    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    daqp_primal_tol: float = 1e-10
    max_iter: int = 10000
    polish: bool = True
    accept_inaccurate: bool = True
    time_limit_s: float = 0.0
    warm_start: bool = True
    limit_blas_threads: bool = True

    def __post_init__(self) -> None:
        for name in ("Hp", "Hc", "max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.Hc > self.Hp:
            raise ValueError(f"Hc ({self.Hc}) must not exceed Hp ({self.Hp})")
        if self.backend not in ("osqp", "daqp"):
            raise ValueError(f"backend must be 'osqp' or 'daqp', got {self.backend!r}")
        for name, lo, strict in (
            ("slack_l1", 0.0, False),
            ("slack_l2", 0.0, True),
            ("eps_abs", 0.0, True),
            ("eps_rel", 0.0, False),
            ("daqp_primal_tol", 0.0, True),
            ("time_limit_s", 0.0, False),
        ):
            v = getattr(self, name)
            if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
            if (strict and v <= lo) or v < lo:
                raise ValueError(f"{name} must be {'>' if strict else '>='} {lo}, got {v!r}")
            object.__setattr__(self, name, float(v))
        if (self.terminal_F is None) != (self.terminal_g is None):
            raise ValueError("terminal_F and terminal_g must be given together")
        for name in (
            "Q_terminal",
            "terminal_F",
            "terminal_g",
            "Q",
            "R_du",
            "R_u",
            "u_ref",
            "u_min",
            "u_max",
            "du_min",
            "du_max",
            "y_min",
            "y_max",
        ):
            arr = _optional_array(getattr(self, name))
            if arr is not None and np.any(np.isnan(arr)):
                raise ValueError(f"{name} contains NaN")
            object.__setattr__(self, name, arr)
        for lo_name, hi_name in (("u_min", "u_max"), ("du_min", "du_max"), ("y_min", "y_max")):
            lo, hi = getattr(self, lo_name), getattr(self, hi_name)
            if lo is not None and hi is not None and lo.shape == hi.shape and np.any(lo > hi):
                raise ValueError(f"{lo_name} > {hi_name} for some entries: {lo} > {hi}")
        if self.du_min is not None and np.any(np.asarray(self.du_min) > 0):
            raise ValueError("du_min must be <= 0 (a zero move must be feasible)")
        if self.du_max is not None and np.any(np.asarray(self.du_max) < 0):
            raise ValueError("du_max must be >= 0 (a zero move must be feasible)")


@dataclass
class MPCSolution:
    """Result of one :meth:`LinearMPC.solve` call.

    Attributes:
        u0: (nu,) input to apply now (first move of the plan).
        U: (Hc, nu) planned inputs u[0..Hc-1]; u[k] = U[-1] for k >= Hc.
        Y_pred: (Hp, ny) predicted outputs y[1..Hp] for the returned plan.
        slack: (n_slack,) output-bound slack, one per constrained output (see
            :attr:`LinearMPC.slack_outputs`), i.e. the peak predicted violation.
        status: normalised solver status ("solved", "solved_inaccurate", "infeasible",
            "max_iter", "time_limit", "nan_solution", "solver_error", ...).  With a fallback
            this is the *failed* solver status.
        solve_time_s: wall time of the whole ``solve`` call [s].
        qp_time_s: time reported by the QP solver itself [s] (NaN if unavailable).
        iterations: solver iterations (ADMM iterations / active-set changes).
        used_fallback: True if U is the fallback plan, not a QP solution.
        cost: objective J of the returned plan (including the slack penalty).
        terminal_slack: largest terminal-set violation ``max(F (x[Hp] - c) - g, 0)`` of the
            returned plan (0 without a terminal set).
    """

    u0: np.ndarray
    U: np.ndarray
    Y_pred: np.ndarray
    slack: np.ndarray
    status: str
    solve_time_s: float
    qp_time_s: float
    iterations: int
    used_fallback: bool
    cost: float
    terminal_slack: float = 0.0


@dataclass
class CondensedQP:
    """Dense condensed QP ``min 0.5 z'Hz + f'z + c0  s.t.  l <= A z <= u`` (OSQP form).

    ``A`` stacks the identity (variable bounds, first ``n_var`` rows; DAQP's "simple bounds")
    over the general constraint rows.  Provided for testing and debugging.
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    l: np.ndarray
    u: np.ndarray
    c0: float


@dataclass
class _QPResult:
    x: np.ndarray | None
    status: str
    ok: bool
    iterations: int
    time_s: float


# --------------------------------------------------------------------------------------------
# QP backends (same data layout: variable bounds first, then general rows)
# --------------------------------------------------------------------------------------------


class _OSQPBackend:
    """OSQP 1.x on the condensed QP plus a dense active-set polish of our own.

    Why our own polish instead of OSQP's ``polishing``: OSQP 1.1 prints "Polishing not
    needed ..." to the C-level stdout on every solve without active constraints, whatever
    ``verbose`` says (it would flood closed-loop logs), and it does not polish that case at
    all, leaving ADMM accuracy (~1e-5).  More importantly, OSQP's dual stopping test is
    relative to ``||q||_inf``, into which the exact penalty puts ``slack_l1``: on degenerate
    steps (a plant riding a soft bound, many weakly active output rows) plain OSQP stopped
    "solved" 5e-2 away from the optimum at eps 1e-4..1e-5 and ran into max_iter at 1e-6.
    The problems here are small and dense, so guessing the active set from OSQP's iterate
    (OSQP's own rule, then widened) and solving that equality-constrained problem with
    ``H^-1`` and a nonnegative least-squares fit of the multipliers is cheap.  The polished
    point replaces the ADMM iterate only if it satisfies the KKT conditions (primal
    feasibility, stationarity, multiplier signs), i.e. is certified optimal; that also
    rescues most "max_iter" iterates.  (Rescaling the slack variable to shrink ``q`` was tried
    too: it fixed the degenerate case but made ADMM stall when a bound is genuinely violated.)

    Iterates that stay uncertified after max_iter are still used under
    ``accept_inaccurate``: on the degenerate double-integrator cases they were 5e-4..1e-1
    away from the optimum in u, but in every measured case no worse (mostly far better) than
    the shifted previous plan the fallback would apply.
    """

    _STATUS = {
        1: "solved",
        2: "solved_inaccurate",
        3: "infeasible",
        4: "infeasible_inaccurate",
        5: "dual_infeasible",
        6: "dual_infeasible_inaccurate",
        7: "max_iter",
        8: "time_limit",
        9: "nonconvex",
        10: "interrupted",
        11: "unsolved",
    }
    # Statuses whose iterate may still be used when accept_inaccurate is set and it is primal
    # feasible: ADMM on degenerate problems (many weakly active output rows, e.g. a plant
    # sitting on a bound) converges in the primal long before the dual certifies optimality.
    _INACCURATE = {2, 7, 8}

    def __init__(self, H: np.ndarray, A_gen: np.ndarray, cfg: MPCConfig):
        import osqp

        n = H.shape[0]
        self._n = n
        self._m = n + A_gen.shape[0]
        self._A_full = np.vstack([np.eye(n), A_gen])  # dense copy for the polish
        self._Hinv = scipy.linalg.cho_solve(scipy.linalg.cho_factor(H), np.eye(n))
        self._polish = cfg.polish
        self._eps = cfg.eps_abs
        self._P = sp.triu(sp.csc_matrix(H), format="csc")
        self._A_csc = sp.csc_matrix(self._A_full)
        self._accept_inaccurate = cfg.accept_inaccurate
        self._eps_rel = cfg.eps_rel
        self._warm = cfg.warm_start
        self._settings = dict(
            verbose=False,
            eps_abs=cfg.eps_abs,
            eps_rel=cfg.eps_rel,
            max_iter=cfg.max_iter,
            polishing=False,  # see class docstring
            warm_starting=cfg.warm_start,
            # OSQP rejects 0; its own default (1e10 s) means "no limit".
            time_limit=cfg.time_limit_s if cfg.time_limit_s > 0 else 1e10,
        )
        self._solver: Any = None
        self._osqp = osqp

    def solve(
        self, f: np.ndarray, l: np.ndarray, u: np.ndarray, x_warm: np.ndarray | None
    ) -> _QPResult:
        if self._solver is None:
            # Set up lazily with the first real data: OSQP fixes its cost scaling from q at
            # setup, and a setup with q = 0 was observed to make adaptive rho collapse to
            # its floor (max_iter with a useless iterate) on a problem that a setup with the
            # real q solves in 200 iterations.
            self._solver = self._osqp.OSQP()
            self._solver.setup(self._P, f, self._A_csc, l, u, **self._settings)
        else:
            self._solver.update(q=f, l=l, u=u)
        s = self._solver
        if x_warm is not None:
            s.warm_start(x=x_warm)
        res = s.solve(raise_error=False)
        info = res.info
        code = int(info.status_val)
        status = self._STATUS.get(code, f"osqp_{code}")
        x = np.array(res.x, dtype=float, copy=True)
        # An inaccurate iterate is used only if it is primal feasible to 10x the tolerance and
        # its dual residual is within 1000x OSQP's own dual tolerance: primal feasibility alone
        # accepted an iterate with the slack 2.85 away from its optimum 0 (dual residual 1e3).
        eps = self._eps
        ok = code == 1 or (
            self._accept_inaccurate
            and code in self._INACCURATE
            and float(info.prim_res) <= 10.0 * eps
            and float(info.dual_res)
            <= 1e3 * (eps + self._eps_rel * max(1.0, float(np.abs(f).max(initial=0.0))))
        )
        if self._polish and (code == 1 or code in self._INACCURATE) and np.all(np.isfinite(x)):
            x_pol = self._kkt_polish(
                x, np.asarray(res.y, dtype=float), f, l, u, float(info.prim_res)
            )
            if x_pol is not None:
                x, ok = x_pol, True
                if code != 1:
                    status = (
                        "solved"  # KKT-certified; the ADMM status was only about its stopping test
                    )
        return _QPResult(
            x=x, status=status, ok=ok, iterations=int(info.iter), time_s=float(info.run_time)
        )

    def _kkt_polish(
        self,
        x_admm: np.ndarray,
        y: np.ndarray,
        f: np.ndarray,
        l: np.ndarray,
        u: np.ndarray,
        prim_res: float,
    ) -> np.ndarray | None:
        """KKT-certified optimum for an active set guessed from the ADMM iterate, or None.

        Guess 1 is OSQP's own rule (a row is active when its dual outweighs its slack).
        Guess 2 adds every row the iterate is (nearly) on: needed when ADMM's dual has not
        converged, e.g. when a multiplier is still 0.  Each guess is grown by the rows its
        solution violates, a few times (on degenerate steps the ADMM iterate can sit off a
        row that is active at the optimum).  Any guess is safe: a point is returned only if
        it passes the KKT test in :meth:`_kkt_solve`.
        """
        z = self._A_full @ x_admm
        lower = (z - l) < -y
        upper = ((u - z) < y) & ~lower
        tol = 10.0 * max(self._eps, prim_res) * (1.0 + np.abs(z))
        lower2 = lower | ((z - l <= tol) & (y <= 0))
        upper2 = (upper | ((u - z <= tol) & (y >= 0))) & ~lower2
        guesses = [(lower, upper)]
        if np.any(lower2 != lower) or np.any(upper2 != upper):
            guesses.append((lower2, upper2))
        for lo, up in guesses:
            for _ in range(3):
                x, ok, lo_viol, up_viol = self._kkt_solve(lo, up, f, l, u)
                if ok:
                    return x
                if x is None or not (lo_viol.any() or up_viol.any()):
                    break  # no valid multiplier for this set: growing it cannot help
                lo = lo | lo_viol
                up = (up | up_viol) & ~lo
        return None

    def _kkt_solve(
        self, lower: np.ndarray, upper: np.ndarray, f: np.ndarray, l: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray | None, bool, np.ndarray, np.ndarray]:
        """Minimiser with the given rows held at their bounds and a KKT verdict.

        Returns ``(x, certified, lower_violated, upper_violated)``; ``x`` is None when no
        sign-correct multiplier exists for the set.
        """
        act = np.flatnonzero(lower | upper)
        Hinv = self._Hinv
        no = np.zeros(0, dtype=bool)
        if act.size == 0:
            x = -Hinv @ f
        else:
            Aa = self._A_full[act]
            b = np.where(lower[act], l[act], u[act])
            # x = -Hinv (f + Aa' nu), Aa x = b  =>  (Aa Hinv Aa') nu = -(b + Aa Hinv f), with
            # nu >= 0 on upper rows and <= 0 on lower rows: NNLS in mu = sign * nu, which also
            # copes with degenerate (linearly dependent) active rows.  A zero residual, i.e.
            # Aa x = b, certifies stationarity, complementarity and dual feasibility.
            AH = Aa @ Hinv
            M = AH @ Aa.T
            rhs = -(b + AH @ f)
            sign = np.where(upper[act], 1.0, -1.0)
            mu, _ = scipy.optimize.nnls(M * sign[None, :], rhs, maxiter=50 * act.size)
            x = -Hinv @ (f + Aa.T @ (sign * mu))
            if np.any(np.abs(Aa @ x - b) > 1e-2 * self._eps * (1.0 + np.abs(b))):
                return None, False, no, no
        Ax = self._A_full @ x
        if not np.isfinite(Ax).all():
            return None, False, no, no
        tol = 1e-2 * self._eps
        lo_viol = (l - Ax) > tol * (1.0 + np.abs(l))
        up_viol = (Ax - u) > tol * (1.0 + np.abs(u))
        return x, not (lo_viol.any() or up_viol.any()), lo_viol, up_viol

    def reset(self) -> None:
        # Primal and dual iterates from an infeasible/diverged run are a poor start.  (Without
        # warm starting OSQP starts from zero anyway, and warm_start() would switch it on.)
        if self._warm and self._solver is not None:
            self._solver.warm_start(x=np.zeros(self._n), y=np.zeros(self._m))


class _DAQPBackend:
    _STATUS = {
        1: "solved",
        2: "solved",
        -1: "infeasible",
        -2: "cycling",
        -3: "unbounded",
        -4: "max_iter",
        -5: "nonconvex",
        -6: "overdetermined_initial",
        -7: "time_limit",
        -8: "unsupported",
    }

    def __init__(
        self, H: np.ndarray, A_gen: np.ndarray, l: np.ndarray, u: np.ndarray, cfg: MPCConfig
    ):
        import daqp

        # daqp.Model keeps the Cholesky factor of H and the transformed constraint matrix
        # between solves; update(f, bupper, blower) only recomputes the vectors and keeps the
        # previous working set, which is the hot start.
        self._sense0 = np.zeros(l.shape[0], dtype=np.int32)
        self._model = daqp.Model()
        self._H = np.ascontiguousarray(H)
        self._A = np.ascontiguousarray(A_gen)
        flag, _ = self._model.setup(
            self._H, np.zeros(H.shape[0]), self._A, u.copy(), l.copy(), self._sense0.copy()
        )
        if flag < 0:
            raise ValueError(
                f"DAQP setup failed with exit flag {flag} (is the Hessian positive definite?)"
            )
        self._model.settings = {
            "primal_tol": cfg.daqp_primal_tol,
            "iter_limit": cfg.max_iter,
            "time_limit": cfg.time_limit_s,
        }
        self._hot = cfg.warm_start
        self._reset_pending = False

    def solve(
        self, f: np.ndarray, l: np.ndarray, u: np.ndarray, x_warm: np.ndarray | None
    ) -> _QPResult:
        if self._reset_pending or not self._hot:
            # An explicit all-inactive sense vector discards the stored working set.
            self._model.update(f=f, bupper=u, blower=l, sense=self._sense0.copy())
            self._reset_pending = False
        else:
            self._model.update(f=f, bupper=u, blower=l)
        x, _fval, flag, info = self._model.solve()
        flag = int(flag)
        return _QPResult(
            x=np.array(x, dtype=float, copy=True),
            status=self._STATUS.get(flag, f"daqp_{flag}"),
            ok=flag > 0,
            iterations=int(info.get("iterations", -1)),
            time_s=float(info.get("solve_time", float("nan"))),
        )

    def reset(self) -> None:
        self._reset_pending = True


# --------------------------------------------------------------------------------------------
# the controller
# --------------------------------------------------------------------------------------------


class LinearMPC:
    """Condensed linear MPC with delta-u decision variables and soft output bounds.

    Build once, then call :meth:`solve` every sample.  See the module docstring for the exact
    problem, the slack formulation and the fallback policy.

    Args:
        model: discrete prediction model (see :class:`LinearModel` / :func:`discretize`).
        config: horizons, weights, bounds and solver settings.

    Raises:
        ValueError: on inconsistent dimensions, invalid weights/bounds, or a condensed
            Hessian that is not positive definite.
    """

    _iter_max: int  # largest solver iteration count since reset_stats()

    def __init__(self, model: LinearModel, config: MPCConfig) -> None:
        if not isinstance(model, LinearModel):
            raise ValueError(f"model must be a LinearModel, got {type(model).__name__}")
        if not isinstance(config, MPCConfig):
            raise ValueError(f"config must be an MPCConfig, got {type(config).__name__}")
        self._model = model
        self._cfg = config
        nx, nu, ny, nd = model.nx, model.nu, model.ny, model.nd
        Hp, Hc = config.Hp, config.Hc
        self._nx, self._nu, self._ny, self._nd, self._Hp, self._Hc = nx, nu, ny, nd, Hp, Hc

        # ---- weights and bounds against the model dimensions ----
        if config.Q is None or config.R_du is None:
            raise ValueError("Q and R_du are required")
        Q = _weight_matrix("Q", config.Q, ny, positive_definite=False)
        R_u = (
            None
            if config.R_u is None
            else _weight_matrix("R_u", config.R_u, nu, positive_definite=False)
        )
        # R_du may be PSD when R_u is PD: the Hessian then gets its curvature from R_u.
        ru_pd = R_u is not None and float(np.linalg.eigvalsh(R_u).min()) > 1e-12 * max(
            1.0, float(np.abs(R_u).max())
        )
        R_du = _weight_matrix("R_du", config.R_du, nu, positive_definite=not ru_pd)
        Q_T = (
            None
            if config.Q_terminal is None
            else _weight_matrix("Q_terminal", config.Q_terminal, ny, positive_definite=False)
        )
        self._F_T: np.ndarray | None
        self._g_T: np.ndarray | None
        if config.terminal_F is not None:
            F_T = _matrix("terminal_F", config.terminal_F)
            if F_T.shape[1] != nx or F_T.shape[0] < 1:
                raise ValueError(f"terminal_F must have shape (nf>=1, {nx}), got {F_T.shape}")
            g_T = np.array(config.terminal_g, dtype=float).reshape(-1)
            if g_T.shape != (F_T.shape[0],) or not np.all(np.isfinite(g_T)):
                raise ValueError(f"terminal_g must be finite with shape ({F_T.shape[0]},)")
            self._F_T, self._g_T = F_T, g_T
        else:
            self._F_T, self._g_T = None, None
        self._nt = 0 if self._F_T is None else 1
        self._u_ref_default = _bound_vector("u_ref", config.u_ref, nu, 0.0)
        if not np.all(np.isfinite(self._u_ref_default)):
            raise ValueError("u_ref must be finite")
        self._u_min = _bound_vector("u_min", config.u_min, nu, -np.inf)
        self._u_max = _bound_vector("u_max", config.u_max, nu, np.inf)
        self._du_min = _bound_vector("du_min", config.du_min, nu, -np.inf)
        self._du_max = _bound_vector("du_max", config.du_max, nu, np.inf)
        y_min = _bound_vector("y_min", config.y_min, ny, -np.inf)
        y_max = _bound_vector("y_max", config.y_max, ny, np.inf)
        for lo, hi, what in (
            (self._u_min, self._u_max, "u"),
            (self._du_min, self._du_max, "du"),
            (y_min, y_max, "y"),
        ):
            if np.any(lo > hi):
                raise ValueError(f"{what}_min > {what}_max for some entries: {lo} > {hi}")
        for lo, hi, what in ((self._u_min, self._u_max, "u"), (y_min, y_max, "y")):
            if np.any(np.isposinf(lo)) or np.any(np.isneginf(hi)):
                raise ValueError(f"{what}_min must not be +inf and {what}_max must not be -inf")
        self._y_min, self._y_max = y_min, y_max

        # Soft output bounds: rows only for finite sides, one slack per constrained output.
        self._lo_out = np.flatnonzero(np.isfinite(y_min))
        self._hi_out = np.flatnonzero(np.isfinite(y_max))
        self._slack_outputs = np.flatnonzero(np.isfinite(y_min) | np.isfinite(y_max))
        ns = self._slack_outputs.size
        self._ns = ns
        n_du = Hc * nu
        n = n_du + ns + self._nt
        self._n_du, self._n = n_du, n

        ctx = _blas_single_thread() if config.limit_blas_threads else contextlib.nullcontext()
        with ctx:
            self._condense(Q, R_du, R_u, Q_T)
        self._build_constraints()

        H = self._H
        try:
            np.linalg.cholesky(H)
        except np.linalg.LinAlgError as exc:
            raise ValueError(
                "condensed Hessian is not positive definite; check R_du and slack_l2"
            ) from exc

        l0, u0 = self._static_l.copy(), self._static_u.copy()
        self._backend: _OSQPBackend | _DAQPBackend
        if config.backend == "osqp":
            self._backend = _OSQPBackend(H, self._A_gen, config)
        else:
            self._backend = _DAQPBackend(H, self._A_gen, l0, u0, config)

        # ---- run-time state ----
        self._plan: np.ndarray | None = None  # last applied plan (Hc, nu)
        self._plan_age = 0  # samples since the plan was computed by the QP
        self._z_prev: np.ndarray | None = None  # last QP solution, for OSQP warm start
        self._warned = False
        self.reset_stats()

    # ------------------------------------------------------------------ properties
    @property
    def model(self) -> LinearModel:
        return self._model

    @property
    def config(self) -> MPCConfig:
        return self._cfg

    @property
    def n_var(self) -> int:
        """Number of QP decision variables (Hc*nu + n_slack)."""
        return self._n

    @property
    def n_constraints(self) -> int:
        """Number of QP constraint rows including the variable bounds."""
        return self._n + self._A_gen.shape[0]

    @property
    def slack_outputs(self) -> np.ndarray:
        """Output indices (into y) that own a slack, in the order of ``MPCSolution.slack``."""
        return self._slack_outputs.copy()

    # ------------------------------------------------------------------ condensing
    def _condense(
        self, Q: np.ndarray, R_du: np.ndarray, R_u: np.ndarray | None, Q_T: np.ndarray | None
    ) -> None:
        m = self._model
        A, B, C, Bd, Dd, e = m.A, m.B, m.C, m.Bd, m.Dd, m.e
        assert Bd is not None and Dd is not None and e is not None  # LinearModel defaults
        nx, nu, ny, nd, Hp, Hc = self._nx, self._nu, self._ny, self._nd, self._Hp, self._Hc

        # Markov parameters C A^j [B Bd e] for j = 0..Hp-1 and free response C A^k, k = 1..Hp.
        CAj = np.empty((Hp + 1, ny, nx))
        CAj[0] = C
        for j in range(1, Hp + 1):
            CAj[j] = CAj[j - 1] @ A
        CAB = CAj[:Hp] @ B  # (Hp, ny, nu)
        CABd = CAj[:Hp] @ Bd  # (Hp, ny, nd)
        CAe = CAj[:Hp] @ e  # (Hp, ny)

        Phi = CAj[1:].reshape(Hp * ny, nx)
        Gam = np.zeros((Hp * ny, Hp * nu))
        # Disturbances d[0..Hp]: d[Hp] only enters y[Hp] through the feedthrough Dd.
        GamD = np.zeros((Hp * ny, (Hp + 1) * nd))
        ge = np.zeros(Hp * ny)
        for k in range(1, Hp + 1):
            rows = slice((k - 1) * ny, k * ny)
            for i in range(k):
                Gam[rows, i * nu : (i + 1) * nu] = CAB[k - 1 - i]
                GamD[rows, i * nd : (i + 1) * nd] = CABd[k - 1 - i]
            GamD[rows, k * nd : (k + 1) * nd] = Dd
            ge[rows] = CAe[:k].sum(axis=0)

        # U = 1 (x) u_prev + T dU with the input held after Hc.
        T = np.zeros((Hp * nu, Hc * nu))
        eye = np.eye(nu)
        for k in range(Hp):
            for j in range(min(k, Hc - 1) + 1):
                T[k * nu : (k + 1) * nu, j * nu : (j + 1) * nu] = eye
        ones = np.tile(eye, (Hp, 1))  # (Hp*nu, nu)

        Su = Gam @ T  # (Hp*ny, Hc*nu)  dY/d(dU)
        Gu1 = Gam @ ones  # (Hp*ny, nu)   dY/d(u_prev)

        Qbar = np.kron(np.eye(Hp), Q)
        if Q_T is not None:
            Qbar[(Hp - 1) * ny :, (Hp - 1) * ny :] = Q_T
        n_du, n, ns = self._n_du, self._n, self._ns + self._nt
        H = np.zeros((n, n))
        H_du = Su.T @ Qbar @ Su + np.kron(np.eye(Hc), R_du)
        Ku = None
        if R_u is not None:
            Rubar = np.kron(np.eye(Hp), R_u)
            H_du += T.T @ Rubar @ T
            Ku = 2.0 * (T.T @ Rubar)  # f_du += Ku (1 u_prev - U_ref)
            self._Rubar: np.ndarray | None = Rubar
        else:
            self._Rubar = None
        H[:n_du, :n_du] = 2.0 * H_du
        H[n_du:, n_du:] = 2.0 * self._cfg.slack_l2 * np.eye(ns)
        self._H = 0.5 * (H + H.T)

        # Yfree = W [x0; u_prev; d[0..Hp]] + ge
        self._W = np.ascontiguousarray(np.hstack([Phi, Gu1, GamD]))
        self._ge = ge
        self._Su = np.ascontiguousarray(Su)
        self._Kq = np.ascontiguousarray(2.0 * (Su.T @ Qbar))  # f_du = Kq (Yfree - R) + ...
        self._Ku = None if Ku is None else np.ascontiguousarray(Ku)
        self._Qbar = Qbar
        self._T = T
        self._f_slack = np.full(self._ns, self._cfg.slack_l1)
        if self._F_T is not None:
            # Terminal state x[Hp] = Wx [x0; u_prev; d] + gx + Sx dU (same parameter vector).
            Apow = [np.eye(nx)]
            for _ in range(Hp):
                Apow.append(A @ Apow[-1])
            Gx = np.hstack([Apow[Hp - 1 - i] @ B for i in range(Hp)])  # (nx, Hp*nu)
            GxD = np.zeros((nx, (Hp + 1) * nd))
            for i in range(Hp):
                GxD[:, i * nd : (i + 1) * nd] = Apow[Hp - 1 - i] @ Bd
            self._Wx = np.hstack([Apow[Hp], Gx @ ones, GxD])
            self._gx = sum(Apow[Hp - 1 - i] @ e for i in range(Hp))
            self._Sx = Gx @ T

    def _build_constraints(self) -> None:
        nu, ny, Hp, Hc, n_du, n, ns = (
            self._nu,
            self._ny,
            self._Hp,
            self._Hc,
            self._n_du,
            self._n,
            self._ns,
        )
        slack_col = {int(o): n_du + j for j, o in enumerate(self._slack_outputs)}

        # Input amplitude rows: u[k] - u_prev = sum_{j<=k} du[j], k = 0..Hc-1.
        A_u = np.zeros((Hc * nu, n))
        A_u[:, :n_du] = self._T[: Hc * nu]

        # Output rows (lower side then upper side), step-major: y index = k*ny + i.
        lo_idx = (np.arange(Hp)[:, None] * ny + self._lo_out[None, :]).ravel()
        hi_idx = (np.arange(Hp)[:, None] * ny + self._hi_out[None, :]).ravel()
        A_lo = np.zeros((lo_idx.size, n))
        A_hi = np.zeros((hi_idx.size, n))
        if lo_idx.size:
            A_lo[:, :n_du] = self._Su[lo_idx]
            cols = np.array([slack_col[int(i)] for i in np.tile(self._lo_out, Hp)])
            A_lo[np.arange(lo_idx.size), cols] = 1.0  # y + s >= y_min
        if hi_idx.size:
            A_hi[:, :n_du] = self._Su[hi_idx]
            cols = np.array([slack_col[int(i)] for i in np.tile(self._hi_out, Hp)])
            A_hi[np.arange(hi_idx.size), cols] = -1.0  # y - s <= y_max
        blocks = [A_u, A_lo, A_hi]
        if self._F_T is not None:
            A_t = np.zeros((self._F_T.shape[0], n))
            A_t[:, :n_du] = self._F_T @ self._Sx
            A_t[:, n - 1] = -1.0  # F x[Hp] - s_T <= g + F c
            blocks.append(A_t)
        self._A_gen = np.ascontiguousarray(np.vstack(blocks))
        self._lo_idx, self._hi_idx = lo_idx, hi_idx
        self._n_urows = Hc * nu

        # Variable bounds are fixed: du bounds from the config, 0 <= s.
        big = BIG_BOUND
        nsl = ns + self._nt
        l_var = np.concatenate([np.tile(np.clip(self._du_min, -big, big), Hc), np.zeros(nsl)])
        u_var = np.concatenate([np.tile(np.clip(self._du_max, -big, big), Hc), np.full(nsl, big)])
        m_gen = self._A_gen.shape[0]
        self._static_l = np.concatenate([l_var, np.full(m_gen, -big)])
        self._static_u = np.concatenate([u_var, np.full(m_gen, big)])
        # Row layout of l/u: [variables (n) | u rows | y-lower rows | y-upper rows].
        nur = Hc * nu
        self._sl_u = slice(n, n + nur)
        self._sl_lo = slice(n + nur, n + nur + lo_idx.size)
        n_trow = 0 if self._F_T is None else self._F_T.shape[0]
        self._sl_hi = slice(n + nur + lo_idx.size, n + m_gen - n_trow)
        self._sl_t = slice(n + m_gen - n_trow, n + m_gen)
        self._l_tmpl, self._u_tmpl = self._static_l, self._static_u
        self._f_tmpl = np.concatenate(
            [np.zeros(n_du), self._f_slack, np.full(self._nt, self._cfg.slack_l1)]
        )
        # Rate bounds as checked on a returned plan: rounding of u[k] - u[k-1] is tolerated.
        self._dmin_tol = np.tile(
            self._du_min - 1e-12 * (1.0 + np.abs(np.clip(self._du_min, -big, big))), (Hc, 1)
        )
        self._dmax_tol = np.tile(
            self._du_max + 1e-12 * (1.0 + np.abs(np.clip(self._du_max, -big, big))), (Hc, 1)
        )
        # slack slot of every lower/upper constrained output, for the peak-violation report
        slot = {int(o): j for j, o in enumerate(self._slack_outputs)}
        self._lo_slot = np.array([slot[int(o)] for o in self._lo_out], dtype=int)
        self._hi_slot = np.array([slot[int(o)] for o in self._hi_out], dtype=int)
        self._ulo_default = np.tile(np.clip(self._u_min, -big, big), (Hc, 1))
        self._uhi_default = np.tile(np.clip(self._u_max, -big, big), (Hc, 1))
        self._ylo_default = np.tile(self._y_min[self._lo_out], Hp)
        self._yhi_default = np.tile(self._y_max[self._hi_out], Hp)
        for a in (self._ulo_default, self._uhi_default, self._ylo_default, self._yhi_default):
            a.setflags(write=False)

    # ------------------------------------------------------------------ parameter handling
    def _as_preview(
        self, name: str, value: Any, rows: int, width: int, alt_rows: int | None = None
    ) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 1 and width == 1 and arr.shape[0] in (rows, alt_rows):
            arr = arr[:, None]
        ok_rows = (rows,) if alt_rows is None else (rows, alt_rows)
        if arr.ndim != 2 or arr.shape[0] not in ok_rows or arr.shape[1] != width:
            want = " or ".join(f"({r}, {width})" for r in ok_rows)
            raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} contains NaN or inf")
        return arr

    def _vector(self, name: str, value: Any, n: int) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0 and n == 1:
            arr = arr.reshape(1)
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} contains NaN or inf")
        return arr

    def _input_bounds(
        self, u_bounds: tuple[ArrayLike, ArrayLike] | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-step amplitude bounds (Hc, nu), clipped to +/-BIG."""
        nu, Hp, Hc = self._nu, self._Hp, self._Hc
        if u_bounds is None:
            return self._ulo_default, self._uhi_default
        try:
            lo_in, hi_in = u_bounds
        except (TypeError, ValueError) as exc:
            raise ValueError("u_bounds must be a (u_min, u_max) pair") from exc
        rows = []
        for name, v, default in (
            ("u_bounds[0] (u_min)", lo_in, -np.inf),
            ("u_bounds[1] (u_max)", hi_in, np.inf),
        ):
            if v is None:
                rows.append(np.full((Hc, nu), default))
                continue
            a = np.asarray(v, dtype=float)
            if a.ndim == 0:
                a = np.full(nu, float(a))
            if a.shape == (nu,):
                a = np.broadcast_to(a, (Hc, nu))
            elif a.shape == (Hp, nu) and Hp != Hc:
                # Steps Hc-1..Hp-1 share the held input: it must satisfy all their bounds.
                tail = a[Hc - 1 :].max(axis=0) if default < 0 else a[Hc - 1 :].min(axis=0)
                a = np.vstack([a[: Hc - 1], tail[None, :]])
            elif a.shape != (Hc, nu):
                raise ValueError(
                    f"{name} must have shape ({nu},), ({Hc}, {nu}) or ({Hp}, {nu}), got {a.shape}"
                )
            if np.any(np.isnan(a)):
                raise ValueError(f"{name} contains NaN")
            rows.append(a)
        lo, hi = rows
        if np.any(lo > hi):
            raise ValueError("u_bounds: u_min > u_max for some entries")
        if np.any(np.isposinf(lo)) or np.any(np.isneginf(hi)):
            raise ValueError("u_bounds: u_min must not be +inf and u_max must not be -inf")
        return np.clip(lo, -BIG_BOUND, BIG_BOUND), np.clip(hi, -BIG_BOUND, BIG_BOUND)

    def _output_bounds(
        self, y_bounds: tuple[ArrayLike, ArrayLike] | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Values for the lower/upper output rows, ordered like ``_lo_idx``/``_hi_idx``."""
        Hp, ny = self._Hp, self._ny
        if y_bounds is None:
            return self._ylo_default, self._yhi_default
        try:
            lo_in, hi_in = y_bounds
        except (TypeError, ValueError) as exc:
            raise ValueError("y_bounds must be a (y_min, y_max) pair") from exc
        out = []
        for name, v, cfg_v, idx, default in (
            ("y_bounds[0] (y_min)", lo_in, self._y_min, self._lo_out, -np.inf),
            ("y_bounds[1] (y_max)", hi_in, self._y_max, self._hi_out, np.inf),
        ):
            if v is None:
                out.append(np.tile(cfg_v[idx], Hp))
                continue
            a = np.asarray(v, dtype=float)
            if a.ndim == 0:
                a = np.full(ny, float(a))
            if a.shape == (ny,):
                a = np.broadcast_to(a, (Hp, ny))
            elif a.shape != (Hp, ny):
                raise ValueError(f"{name} must have shape ({ny},) or ({Hp}, {ny}), got {a.shape}")
            if np.any(np.isnan(a)):
                raise ValueError(f"{name} contains NaN")
            no_row = np.ones(ny, dtype=bool)
            no_row[idx] = False
            if np.any(a[:, no_row] != default):
                raise ValueError(
                    f"{name}: outputs {np.flatnonzero(no_row & np.any(a != default, axis=0)).tolist()} "
                    "have no such bound in the MPCConfig (the QP structure is fixed at construction); "
                    "give them a finite config bound to allow per-solve overrides"
                )
            out.append(a[:, idx].ravel())
        lo, hi = out
        both = np.intersect1d(self._lo_out, self._hi_out)
        if both.size:
            lo2 = lo.reshape(Hp, -1)[:, np.searchsorted(self._lo_out, both)]
            hi2 = hi.reshape(Hp, -1)[:, np.searchsorted(self._hi_out, both)]
            if np.any(lo2 > hi2):
                raise ValueError("y_bounds: y_min > y_max for some entries")
        return lo, hi

    def _parameters(
        self,
        x0: ArrayLike,
        u_prev: ArrayLike,
        r_preview: ArrayLike,
        d_preview: ArrayLike | None,
        u_ref_preview: ArrayLike | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        nx, nu, ny, nd, Hp = self._nx, self._nu, self._ny, self._nd, self._Hp
        x0 = self._vector("x0", x0, nx)
        u_prev = self._vector("u_prev", u_prev, nu)
        R = self._as_preview("r_preview", r_preview, Hp, ny)
        if nd == 0:
            if d_preview is not None and np.asarray(d_preview).size != 0:
                raise ValueError("d_preview given but the model has no disturbances (nd = 0)")
            dvec = np.zeros(0)
        else:
            if d_preview is None:
                raise ValueError(
                    f"d_preview of shape ({Hp}, {nd}) is required (model has nd = {nd})"
                )
            D = self._as_preview("d_preview", d_preview, Hp, nd, alt_rows=Hp + 1)
            if D.shape[0] == Hp:
                # d[Hp] only matters through Dd for y[Hp]; without it, repeat d[Hp-1].
                D = np.vstack([D, D[-1:]])
            dvec = D.ravel()
        theta = np.concatenate([x0, u_prev, dvec])
        uref = None
        if self._Rubar is not None:
            if u_ref_preview is None:
                uref = np.tile(self._u_ref_default, Hp)
            else:
                a = np.asarray(u_ref_preview, dtype=float)
                if a.shape == (nu,):
                    a = np.broadcast_to(a, (Hp, nu))
                uref = self._as_preview("u_ref_preview", a, Hp, nu).ravel()
        elif u_ref_preview is not None:
            raise ValueError("u_ref_preview given but MPCConfig.R_u is None")
        return theta, u_prev, R.ravel(), uref

    def _qp_vectors(self, theta, u_prev, rvec, uref, ulo, uhi, ylo, yhi, tc=None):
        """Linear cost f, constraint vectors l/u, free response Yfree and constant c0.

        ``tc`` is the terminal-set centre (nx,) (None: the origin)."""
        Yfree = self._W @ theta
        Yfree += self._ge
        E = Yfree - rvec
        QE = self._Qbar @ E
        c0 = float(E @ QE)
        f = self._f_tmpl.copy()
        f[: self._n_du] = self._Kq @ E
        if self._Ku is not None:
            w = np.tile(u_prev, self._Hp) - uref
            f[: self._n_du] += self._Ku @ w
            c0 += float(w @ (self._Rubar @ w))
        big = BIG_BOUND
        l = self._l_tmpl.copy()
        u = self._u_tmpl.copy()
        su, slo, shi = self._sl_u, self._sl_lo, self._sl_hi
        l[su] = (ulo - u_prev).ravel()
        u[su] = (uhi - u_prev).ravel()
        # +/-inf per-solve output bounds mean "off": clip them to the finite BIG_BOUND
        l[slo] = np.maximum(np.minimum(ylo - Yfree[self._lo_idx], big), -big)
        u[shi] = np.maximum(np.minimum(yhi - Yfree[self._hi_idx], big), -big)
        if self._F_T is not None:
            xfree = self._Wx @ theta + self._gx
            if tc is not None:
                xfree = xfree - tc
            u[self._sl_t] = self._g_T - self._F_T @ xfree
        return f, l, u, Yfree, c0

    def _terminal_center(self, terminal_center: ArrayLike | None) -> np.ndarray | None:
        if terminal_center is None:
            return None
        if self._F_T is None:
            raise ValueError("terminal_center given but the config has no terminal set")
        return self._vector("terminal_center", terminal_center, self._nx)

    def terminal_state(
        self, x0: ArrayLike, u_prev: ArrayLike, U: ArrayLike, d_preview: ArrayLike | None = None
    ) -> np.ndarray:
        """Predicted state x[Hp] (nx,) for a plan U (Hc, nu); needs a configured terminal set."""
        if self._F_T is None:
            raise ValueError("terminal_state needs a terminal set in the config")
        theta, up, _, _ = self._parameters(
            x0, u_prev, np.zeros((self._Hp, self._ny)), d_preview, None
        )
        U = np.asarray(U, dtype=float).reshape(self._Hc, self._nu)
        dU = np.diff(np.vstack([up[None, :], U]), axis=0).ravel()
        return self._Wx @ theta + self._gx + self._Sx @ dU

    # ------------------------------------------------------------------ public API
    def condensed_qp(
        self,
        x0: ArrayLike,
        u_prev: ArrayLike,
        r_preview: ArrayLike,
        d_preview: ArrayLike | None = None,
        u_bounds: tuple[ArrayLike, ArrayLike] | None = None,
        y_bounds: tuple[ArrayLike, ArrayLike] | None = None,
        u_ref_preview: ArrayLike | None = None,
        terminal_center: ArrayLike | None = None,
    ) -> CondensedQP:
        """The QP that :meth:`solve` would hand to the solver (arguments as in :meth:`solve`)."""
        theta, up, rvec, uref = self._parameters(x0, u_prev, r_preview, d_preview, u_ref_preview)
        ulo, uhi = self._input_bounds(u_bounds)
        ylo, yhi = self._output_bounds(y_bounds)
        tc = self._terminal_center(terminal_center)
        f, l, u, _, c0 = self._qp_vectors(theta, up, rvec, uref, ulo, uhi, ylo, yhi, tc)
        A = np.vstack([np.eye(self._n), self._A_gen])
        return CondensedQP(H=self._H.copy(), f=f, A=A, l=l, u=u, c0=c0)

    def set_default_bounds(
        self,
        u_bounds: tuple[ArrayLike, ArrayLike] | None = None,
        y_bounds: tuple[ArrayLike, ArrayLike] | None = None,
    ) -> None:
        """Replace the bounds used when :meth:`solve` gets no override (same forms as there).

        For fixed per-step bounds (e.g. tube-tightened constraints): validated once here
        instead of on every solve, which costs ~0.3 ms per call for (Hp, ny) arrays.
        """
        if u_bounds is not None:
            lo, hi = self._input_bounds(u_bounds)
            self._ulo_default, self._uhi_default = lo.copy(), hi.copy()
        if y_bounds is not None:
            lo, hi = self._output_bounds(y_bounds)
            self._ylo_default, self._yhi_default = lo.copy(), hi.copy()
        for a in (self._ulo_default, self._uhi_default, self._ylo_default, self._yhi_default):
            a.setflags(write=False)

    def predict(
        self, x0: ArrayLike, u_prev: ArrayLike, U: ArrayLike, d_preview: ArrayLike | None = None
    ) -> np.ndarray:
        """Predicted outputs y[1..Hp], shape (Hp, ny), for a plan U of shape (Hc, nu)."""
        theta, up, _, _ = self._parameters(
            x0, u_prev, np.zeros((self._Hp, self._ny)), d_preview, None
        )
        U = np.asarray(U, dtype=float)
        if U.shape != (self._Hc, self._nu):
            raise ValueError(f"U must have shape ({self._Hc}, {self._nu}), got {U.shape}")
        dU = np.diff(np.vstack([up[None, :], U]), axis=0).ravel()
        return (self._W @ theta + self._ge + self._Su @ dU).reshape(self._Hp, self._ny)

    def solve(
        self,
        x0: ArrayLike,
        u_prev: ArrayLike,
        r_preview: ArrayLike,
        d_preview: ArrayLike | None = None,
        u_bounds: tuple[ArrayLike, ArrayLike] | None = None,
        y_bounds: tuple[ArrayLike, ArrayLike] | None = None,
        u_ref_preview: ArrayLike | None = None,
        terminal_center: ArrayLike | None = None,
    ) -> MPCSolution:
        """Solve one MPC step.

        Args:
            x0: (nx,) current (estimated) state x[0].
            u_prev: (nu,) input applied during the previous sample, u[-1].
            r_preview: (Hp, ny) output references r[1..Hp] (row k-1 is r[k]); (Hp,) if ny = 1.
            d_preview: (Hp, nd) disturbance preview d[0..Hp-1], or (Hp+1, nd) including
                d[Hp] (used only through the feedthrough Dd for y[Hp]; with Hp rows d[Hp-1]
                is repeated).  Required iff nd > 0; (Hp,) if nd = 1.
            u_bounds: optional per-solve override ``(u_min, u_max)`` of the config input
                bounds; each None, (nu,), (Hc, nu) or (Hp, nu) (e.g. a state-dependent
                bound).  With (Hp, nu) the held input u[Hc-1] must satisfy the bounds of all
                steps Hc-1..Hp-1.  +/-inf allowed.
            y_bounds: optional per-solve override ``(y_min, y_max)`` of the soft output
                bounds; each None, (ny,) or (Hp, ny) (row k-1 bounds y[k]).  Only outputs
                with a finite bound of that side in the config may be finite here.
            u_ref_preview: optional (nu,) or (Hp, nu) input reference u_ref[0..Hp-1] for R_u.
            terminal_center: optional (nx,) centre c of the terminal set ``F (x[Hp] - c) <= g``
                (default the origin); only with a configured terminal set.

        Returns:
            :class:`MPCSolution`.  Never raises because of solver trouble (see fallback).

        Raises:
            ValueError: invalid shapes, NaN/inf in x0/u_prev/previews, or inconsistent
                per-solve bounds (u_min > u_max).
        """
        t0 = time.perf_counter()
        theta, up, rvec, uref = self._parameters(x0, u_prev, r_preview, d_preview, u_ref_preview)
        ulo, uhi = self._input_bounds(u_bounds)
        ylo, yhi = self._output_bounds(y_bounds)
        tc = self._terminal_center(terminal_center)
        ctx = _blas_single_thread() if self._cfg.limit_blas_threads else contextlib.nullcontext()
        with ctx:
            f, l, u, Yfree, c0 = self._qp_vectors(theta, up, rvec, uref, ulo, uhi, ylo, yhi, tc)
            x_warm = None
            if (
                self._cfg.warm_start
                and self._z_prev is not None
                and isinstance(self._backend, _OSQPBackend)
            ):
                # Shift the move sequence: du[1..Hc-1] become du[0..Hc-2], a zero last move.
                z = self._z_prev
                nu, n_du = self._nu, self._n_du
                x_warm = np.concatenate([z[nu:n_du], np.zeros(nu), z[n_du:]])
            try:
                res = self._backend.solve(f, l, u, x_warm)
            except Exception as exc:  # a controller in the loop must not die on a solver bug
                logger.debug("QP backend raised %r", exc)
                res = _QPResult(
                    x=None, status="solver_error", ok=False, iterations=0, time_s=float("nan")
                )
            if res.ok and (
                res.x is None or res.x.shape != (self._n,) or not np.isfinite(res.x).all()
            ):
                res.ok, res.status = False, "nan_solution"

            if res.ok:
                assert res.x is not None  # checked above
                z = res.x
                dU = z[: self._n_du].reshape(self._Hc, self._nu)
                U = up + np.cumsum(dU, axis=0)
                # Remove solver-tolerance violations of the hard bounds (<= eps_abs).
                U, dU = self._project_plan(U, up, ulo, uhi, dU)
                self._z_prev = z
                self._plan, self._plan_age = U, 0
                used_fallback = False
            else:
                U = self._fallback_plan(up, ulo, uhi)
                dU = np.diff(U, axis=0, prepend=up[None, :])
                self._z_prev = None
                self._backend.reset()
                used_fallback = True
                if not self._warned:
                    logger.warning(
                        "LinearMPC: QP %s, using fallback plan (logged once)", res.status
                    )
                    self._warned = True

            dU_plan = dU.ravel()
            Yvec = Yfree + self._Su @ dU_plan
            slack = self._slack_of(Yvec, ylo, yhi)
            t_slack = np.zeros(self._nt)
            if self._F_T is not None:
                # F x[Hp] - g - F c = F Sx dU - u_row  (u_row = g - F (xfree - c))
                t_slack[0] = max(
                    0.0, float(np.max(self._F_T @ (self._Sx @ dU_plan) - u[self._sl_t]))
                )
            cost = self._cost(dU_plan, np.concatenate([slack, t_slack]), f, c0)
        dt = time.perf_counter() - t0

        self._n_solves += 1
        self._n_fallback += int(used_fallback)
        self._times.append(dt)
        self._status[res.status] += 1
        self._iter_max = max(self._iter_max, res.iterations)
        return MPCSolution(
            u0=U[0].copy(),
            U=U.copy(),
            Y_pred=Yvec.reshape(self._Hp, self._ny),
            slack=slack,
            status=res.status,
            solve_time_s=dt,
            qp_time_s=res.time_s,
            iterations=res.iterations,
            used_fallback=used_fallback,
            cost=cost,
            terminal_slack=float(t_slack[0]) if self._nt else 0.0,
        )

    # ------------------------------------------------------------------ internals of solve
    def _project_plan(
        self,
        U: np.ndarray,
        u_prev: np.ndarray,
        ulo: np.ndarray,
        uhi: np.ndarray,
        dU: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Project a plan (Hc, nu) onto the amplitude and rate bounds.

        Amplitude bounds hold exactly afterwards; rate bounds to rounding (a difference of
        two clipped floats can exceed ``du_max`` by an ulp).  Where both cannot hold
        (``u_prev`` outside the amplitude bounds by more than one rate step) the amplitude
        wins, because actuator limits are physical.  Returns ``(U, dU)``; a plan that already
        satisfies everything is returned unchanged.
        """
        if dU is None:
            dU = np.diff(U, axis=0, prepend=u_prev[None, :])
        rate_lo, rate_hi = self._dmin_tol, self._dmax_tol
        amp_bad = (U < ulo).any() or (U > uhi).any()
        if not amp_bad and not ((dU < rate_lo).any() or (dU > rate_hi).any()):
            return U, dU
        if amp_bad:
            # The usual case: solver-tolerance overshoot at an active amplitude bound.
            Uc = np.minimum(np.maximum(U, ulo), uhi)
            dUc = np.diff(Uc, axis=0, prepend=u_prev[None, :])
            if not ((dUc < rate_lo).any() or (dUc > rate_hi).any()):
                return Uc, dUc
        out = np.empty_like(U)
        prev = u_prev
        for k in range(U.shape[0]):
            v = np.minimum(np.maximum(U[k], prev + self._du_min), prev + self._du_max)
            v = np.minimum(np.maximum(v, ulo[k]), uhi[k])
            out[k] = v
            prev = v
        return out, np.diff(out, axis=0, prepend=u_prev[None, :])

    def _fallback_plan(self, u_prev: np.ndarray, ulo: np.ndarray, uhi: np.ndarray) -> np.ndarray:
        if self._plan is not None and self._plan_age < self._Hc:
            cand = np.vstack([self._plan[1:], self._plan[-1:]])
            self._plan_age += 1
        else:
            cand = np.tile(u_prev, (self._Hc, 1))
            self._plan_age = self._Hc  # nothing left to shift: keep holding until a QP succeeds
        U, _ = self._project_plan(cand, u_prev, ulo, uhi)
        self._plan = U
        return U

    def _slack_of(self, Yvec: np.ndarray, ylo: np.ndarray, yhi: np.ndarray) -> np.ndarray:
        """Peak violation per constrained output (what the shared slack represents)."""
        slack = np.zeros(self._ns)
        if self._ns == 0:
            return slack
        Hp = self._Hp
        if self._lo_out.size:
            slack[self._lo_slot] = (ylo - Yvec[self._lo_idx]).reshape(Hp, -1).max(axis=0)
        if self._hi_out.size:
            v = (Yvec[self._hi_idx] - yhi).reshape(Hp, -1).max(axis=0)
            slack[self._hi_slot] = np.maximum(slack[self._hi_slot], v)
        return np.maximum(slack, 0.0)

    def _cost(self, dU: np.ndarray, slack: np.ndarray, f: np.ndarray, c0: float) -> float:
        z = np.concatenate([dU, slack])
        return float(0.5 * z @ self._H @ z + f @ z + c0)

    # ------------------------------------------------------------------ bookkeeping
    def fresh_copy(self) -> LinearMPC:
        """A controller with the same condensed problem (shared, read-only matrices) and its own
        solver and run-time state: what a second instance of the same design costs without
        condensing again (no warm start, empty stats)."""
        c = copy.copy(self)
        cfg = self._cfg
        if cfg.backend == "osqp":
            c._backend = _OSQPBackend(self._H, self._A_gen, cfg)
        else:
            c._backend = _DAQPBackend(
                self._H, self._A_gen, self._static_l.copy(), self._static_u.copy(), cfg
            )
        c._plan, c._plan_age, c._z_prev, c._warned = None, 0, None, False
        c.reset_stats()
        return c

    def reset(self) -> None:
        """Forget the warm start and the fallback plan (e.g. at an episode reset); keeps stats."""
        self._plan, self._plan_age, self._z_prev = None, 0, None
        self._backend.reset()

    def reset_stats(self) -> None:
        """Clear the counters and timing history reported by :meth:`stats`."""
        self._n_solves = 0
        self._n_fallback = 0
        self._times = array("d")
        self._status: Counter[str] = Counter()
        self._iter_max = 0

    def stats(self) -> dict[str, float | int]:
        """Counters since construction / :meth:`reset_stats`, as plain numbers.

        Keys: ``n_solves``, ``n_fallback``, ``solve_ms_p50``, ``solve_ms_p99``,
        ``solve_ms_max``, ``solve_ms_mean`` (wall time of :meth:`solve`, NaN before the first
        solve), ``iterations_max`` and one ``n_status_<status>`` count per status seen.
        """
        t = np.frombuffer(self._times, dtype=float) * 1e3 if len(self._times) else None
        out: dict[str, float | int] = {
            "n_solves": self._n_solves,
            "n_fallback": self._n_fallback,
            "solve_ms_p50": float(np.percentile(t, 50)) if t is not None else float("nan"),
            "solve_ms_p99": float(np.percentile(t, 99)) if t is not None else float("nan"),
            "solve_ms_max": float(t.max()) if t is not None else float("nan"),
            "solve_ms_mean": float(t.mean()) if t is not None else float("nan"),
            "iterations_max": self._iter_max,
        }
        for status, count in sorted(self._status.items()):
            out[f"n_status_{status}"] = int(count)
        return out

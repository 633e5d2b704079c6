"""Guarantee design of ``LateralTracking-v0``: robust invariant terminal set and tube tightening.

This module turns the paper's design (spec §3.1–§3.2: LQ gain K, terminal cost P, terminal set O
= maximal robust positively invariant set of the LQ closed loop inside X × U) into sets that make
Problem 1 recursively feasible for the **linear** model and — with the tube option, the default
— for the **nonlinear** plant (tire saturation, exact kinematics) of
:mod:`vehgym.models.lateral`.  The MPC that uses the sets is in
:mod:`vehgym.baselines.lateral_mpc`.

Reading of the curvature bound (spec READ FIRST #3, §7 A1)
-------------------------------------------------------------
γ is a curvature in 1/m entering as ``E_d γ`` with ``E = [0, 0, v_x, 0, 0]ᵀ`` (Eq. (1c)/(1e)),
bounded by ``|γ| <= gamma_max`` (default the env's ``constraints.gamma_max`` = 0.0025 1/m, the
spec's S-curve level; the literal 0.0263 is infeasible, H-C).  Treating the whole curvature as
the disturbance of O (the paper's literal (23)–(24)) leaves a non-empty O only for
|γ| <= 0.00047 1/m with the input rows (spec §8.3, reproduced in tests), so — following the
issue and SURVEY §3 — the curvature **preview is feedforward** and only a **residual** is a
bounded disturbance:

* Deviation coordinates ``x̃ = x − x̄ γ`` with ``x̄`` the steady cornering state per unit
  curvature (``A x̄ + E = 0``, e_y = 0; :meth:`LateralLinearModel.steady_state`).  Because
  ``A_d x̄ + E_d = x̄``, the terminal law ``u = K (x − x̄ γ)`` gives
  ``x̃⁺ = A_K x̃ − x̄ (γ⁺ − γ)``: the residual is the **curvature change per step**.
* We adopt a bounded curvature *rate*: ``|dγ/ds| <= curvature_rate_max`` (1/m², default 5e-5,
  i.e. a clothoid from straight into R = 400 m over >= 50 m, in line with highway clothoid
  design), so ``|γ⁺ − γ| <= Δ = curvature_rate_max · v_x · T_s`` per step.  This is the paper's
  own Remark 1 ("adding Δw = w(k+1) − w(k) ... using the same framework") and the assumption of
  the same group's follow-up paper (bounded curvature and curvature rate, spec §1).  Why not
  arbitrary jumps: an unanticipated jump of 2·gamma_max = 0.005 1/m moves x̄γ by 0.104 rad/s in
  ψ̇ at once, more than the ψ̇ room left after the steady-state tightening (0.092 rad/s), so no
  set is robust to it (and the clipped LQR indeed diverges beyond a 0.00256 step, spec §8.2).
  The MPC still *previews* jumps (roads with steps, like the paper's S-curve, are handled, and
  tested), but recursive feasibility is **proved** only for rate-bounded curvature.
* ``O`` is the MRPI set of ``x̃⁺ = A_K x̃ + w̃``, ``w̃ ∈ x̄·[−Δ, Δ] (⊕ A_K^N W_nl)``, inside
  ``{x̃ : x̃ + x̄ γ ∈ X for all |γ| <= gamma_max, K x̃ ∈ U}`` (the tightening by x̄·Γ makes the
  set valid at any previewed curvature).  The MPC imposes ``x_N − x̄ γ_N ∈ O`` with γ_N the
  previewed curvature at the end of the horizon.

Tube for the nonlinear plant (constraint tightening, Chisci–Rossiter–Zappa 2001)
--------------------------------------------------------------------------------
The plant's one-step map differs from the ZOH linear model by ``w = f_nl(x, u, γ(s)) −
(A_d x + B_d u + E_d γ_k)``.  We bound it componentwise, ``|w_i| <= ε_i`` (box W_nl), over the
admissible set X_adm × U × Γ with curvature ramps up to the rate bound inside the step, by
evaluating the plant's own integrator (:func:`vehgym.models.lateral.step_batch`) on the
vertices of X_adm and on random points, times ``mismatch_margin`` (default 1.25).  **This is a
numerical bound (dense sampling), not a certificate.**  X_adm adds slip-angle rows
``|α_f|, |α_r| <= slip_max`` (linear slip expressions of Eq. (3); default 0.02 rad, where the
Magic Formula force is within 2.3 % of the linear tire): over the full X the ψ̇ mismatch is
0.014 rad/s per step (10 % of its bound) and the tube would be empty; in the near-linear tire
region it is 8e-4.  With ``R_k = ⊕_{j<k} A_K^j W_nl`` the MPC's predicted states at step k
must lie in ``X_adm ⊖ R_k``, its inputs in ``U ⊖ K R_k``, and O is computed for the
disturbance ``x̄·[−Δ, Δ] ⊕ A_K^N W_nl`` inside ``(X_adm ⊖ x̄Γ ⊖ R_N) ∩ {K x̃ ∈ U ⊖ K R_N}``.
Then the shifted plan plus ``K A_K^k w`` corrections is feasible at the next step for every
admissible w and curvature change, and the true state stays in X_adm ⊆ X: the guarantee on the
plant, conditional on the sampled mismatch bound.

What it does not cover: curvature jumps (see above), |γ| > gamma_max, parameter errors
(controllers use the nominal parameters; set ``mu`` of the env and the design follows), and
the mismatch bound being a sample maximum.

Cache: sets depend on (design, nominal parameters, constraints, v_x, T_s).  They are keyed by a
SHA-1 of all of these; the shipped ones live in ``vehgym/baselines/data/lateral_sets_<key>.json``
(halfspaces, tightenings, ε, Fig. 2 records).  A miss recomputes (2–5 s) and keeps the result in
memory; ``python -m vehgym.baselines.lateral_guarantee build`` writes the files.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..control import (
    Polytope,
    Zonotope,
    admissible_set,
    max_robust_invariant_set,
    reachable_tube,
)
from ..models.lateral_linear import DiscreteLateralModel, lateral_linear_model
from ..models.lateral_params import (
    GAMMA_RATE_MAX,
    PAPER_DT,
    PAPER_SPEED,
    LateralConstraints,
    LateralParams,
)
from .lateral_lqr import lqr_design

__all__ = [
    "GuaranteeDesign",
    "LateralSets",
    "DATA_DIR",
    "design_sets",
    "get_sets",
    "one_step_mismatch",
    "paper_sets",
    "sets_path",
    "slip_rows",
]

DATA_DIR = Path(__file__).resolve().parent / "data"
_VERSION = "3"
_MEMORY: dict[str, LateralSets] = {}


@dataclass(frozen=True)
class GuaranteeDesign:
    """Design choices of the guarantee (units in brackets).

    Attributes:
        N: prediction horizon [samples] (spec A4 guess: 20).
        Q_diag, R: Problem 1 weights, order [e_y, v_y, e_ψ, ψ̇, δ] (spec §3.1).
        gamma_max: curvature bound [1/m]; None: the env's ``constraints.gamma_max``.
        curvature_rate_max: |dγ/ds| bound of admissible roads [1/m²] (residual disturbance).
        tube: tighten for the nonlinear plant's one-step mismatch (False: linear guarantee only).
        slip_max: |α_f|, |α_r| bound of the tube's admissible set [rad] (tube only).
        mismatch_margin: factor on the sampled mismatch maximum.
        mismatch_samples: random samples of the mismatch search (plus the region's vertices).
        input_rows: include |K x̃| <= u_max in O's admissible set (spec A5 default: yes).
    """

    N: int = 20
    Q_diag: tuple[float, ...] = (40.0, 1.0, 1.0, 1.0, 20.0)
    R: float = 2.0
    gamma_max: float | None = None
    curvature_rate_max: float = GAMMA_RATE_MAX
    tube: bool = True
    slip_max: float = 0.02
    mismatch_margin: float = 1.25
    mismatch_samples: int = 20000
    input_rows: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.N, int) and self.N >= 1):
            raise ValueError(f"N must be a positive integer, got {self.N!r}")
        for name in ("curvature_rate_max", "slip_max", "mismatch_margin", "R"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive and finite, got {v!r}")
        if self.gamma_max is not None and not (
            math.isfinite(self.gamma_max) and self.gamma_max >= 0
        ):
            raise ValueError(f"gamma_max must be >= 0, got {self.gamma_max!r}")


def slip_rows(p: LateralParams, v_x: float) -> np.ndarray:
    """(2, 5) rows of the linear slip angles α_f = (v_y + l_f ψ̇)/v_x − δ, α_r = (v_y − l_r ψ̇)/v_x."""
    return np.array(
        [[0.0, 1.0 / v_x, 0.0, p.l_f / v_x, -1.0], [0.0, 1.0 / v_x, 0.0, -p.l_r / v_x, 0.0]]
    )


@dataclass
class LateralSets:
    """Everything the guaranteed MPC, the safety filter, the plots and the tests need.

    Arrays in the state order [e_y, v_y, e_ψ, ψ̇, δ]; the terminal set is in deviation
    coordinates x̃ = x − x̄ γ.  ``stage_y_max[k-1]`` bounds the outputs [x (5), α_f, α_r] of the
    predicted step k = 1..N; ``stage_u_max[k]`` the input of step k = 0..N-1.
    """

    key: str
    design: GuaranteeDesign
    v_x: float
    dt: float
    gamma_max: float
    delta_step: float  # bound on |γ_{k+1} − γ_k| per step, 1/m
    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    K: np.ndarray
    P: np.ndarray
    xbar: np.ndarray  # steady state per unit curvature
    C_out: np.ndarray  # (7, 5): outputs [x; α_f; α_r]
    y_max: np.ndarray  # (7,) untightened output half-widths (slip rows: slip_max or inf)
    u_max: float
    eps: np.ndarray  # (5,) mismatch half-widths (0 without tube)
    stage_y_max: np.ndarray  # (N, 7)
    stage_u_max: np.ndarray  # (N,)
    terminal: Polytope  # O, in x̃
    terminal_admissible: Polytope  # the constraint set O was computed in
    filter_set: Polytope  # safety-filter set: MRPI for x̄[−Δ, Δ] ⊕ W_nl (one-step mismatch)
    converged: bool
    empty: bool
    k_star: int
    records: list[dict[str, float]] = field(default_factory=list)
    build_time_s: float = 0.0
    mismatch_time_s: float = 0.0

    @property
    def A_cl(self) -> np.ndarray:
        return self.A + self.B @ self.K

    @property
    def filter_disturbance(self) -> Zonotope:
        """The disturbance set the safety-filter set is robust to: x̄·[−Δ, Δ] ⊕ W_nl."""
        W = Zonotope.segment(self.xbar, self.delta_step)
        if np.any(self.eps > 0):
            W = W + Zonotope.box(-self.eps, self.eps)
        return W

    @property
    def terminal_disturbance(self) -> Zonotope:
        """The disturbance set O is robust to: x̄·[−Δ, Δ] ⊕ A_K^N W_nl."""
        W = Zonotope.segment(self.xbar, self.delta_step)
        if np.any(self.eps > 0):
            W = W + Zonotope.box(-self.eps, self.eps).linear_map(
                np.linalg.matrix_power(self.A_cl, self.design.N)
            )
        return W

    def to_json(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "design": dataclasses.asdict(self.design),
            "v_x": self.v_x,
            "dt": self.dt,
            "gamma_max": self.gamma_max,
            "delta_step": self.delta_step,
            "eps": self.eps.tolist(),
            "stage_y_max": self.stage_y_max.tolist(),
            "stage_u_max": self.stage_u_max.tolist(),
            "terminal_F": self.terminal.A.tolist(),
            "terminal_g": self.terminal.b.tolist(),
            "admissible_F": self.terminal_admissible.A.tolist(),
            "admissible_g": self.terminal_admissible.b.tolist(),
            "filter_F": self.filter_set.A.tolist(),
            "filter_g": self.filter_set.b.tolist(),
            "converged": self.converged,
            "empty": self.empty,
            "k_star": self.k_star,
            "records": self.records,
            "build_time_s": self.build_time_s,
            "mismatch_time_s": self.mismatch_time_s,
        }


def _design_key(
    design: GuaranteeDesign, p: LateralParams, c: LateralConstraints, v_x: float, dt: float
) -> str:
    payload = {
        "version": _VERSION,
        "design": dataclasses.asdict(design),
        "params": dataclasses.asdict(p),
        "constraints": dataclasses.asdict(c),
        "v_x": round(float(v_x), 12),
        "dt": round(float(dt), 12),
    }
    return hashlib.sha1(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------------------------
# model mismatch
# --------------------------------------------------------------------------------------------


def one_step_mismatch(
    p: LateralParams,
    v_x: float,
    lin: DiscreteLateralModel,
    region: Polytope,
    u_max: float,
    gamma_max: float,
    rate_max: float,
    n_random: int = 20000,
    seed: int = 0,
) -> np.ndarray:
    """Componentwise max |x⁺_plant − x⁺_linear| over states in ``region`` (5-D), |u| <= u_max,
    |γ| <= gamma_max, curvature ramps |dγ/ds| <= rate_max within the step.

    The plant is :func:`vehgym.models.lateral.step_batch` (the env's own integrator), started
    at s = 0 on a path with curvature γ0 + ρ s; the linear prediction holds the mean curvature
    over the step's nominal arc length v_x T_s (what the env's preview gives the MPC).  Candidates: the vertices of ``region`` and ``n_random``
    uniform points in it, each with u ∈ {−u_max, 0, u_max} (vertices) or uniform (random
    points), γ0 on a 9-point grid, ρ ∈ {−rate_max, 0, rate_max}.
    """
    from ..models.lateral import step_batch

    rng = np.random.default_rng(seed)
    V = region.vertices()
    lo, hi = V.min(axis=0), V.max(axis=0)
    pts = []
    got = 0
    while got < n_random:
        cand = rng.uniform(lo, hi, size=(4 * n_random, lo.size))
        cand = cand[region.contains(cand)]
        pts.append(cand)
        got += cand.shape[0]
    Xr = np.vstack(pts)[:n_random]
    ur = rng.uniform(-u_max, u_max, size=Xr.shape[0])
    Xv = np.repeat(V, 3, axis=0)
    uv = np.tile([-u_max, 0.0, u_max], V.shape[0])
    X = np.vstack([Xv, Xr])
    U = np.concatenate([uv, ur])
    Pp = p.to_array()[None, :]
    worst = np.zeros(5)
    X6 = np.hstack([X, np.zeros((X.shape[0], 1))])
    for g0 in np.linspace(-gamma_max, gamma_max, 9):
        for rho in (-rate_max, 0.0, rate_max):
            path = (np.array([0.0]), np.array([g0]), np.array([rho]))
            xn = step_batch(X6, U[:, None], v_x, Pp, path, lin.dt)[:, :5]
            # the env's preview gives the mean curvature over the step (arc length v_x T_s)
            xl = lin.step(X, U, g0 + 0.5 * rho * v_x * lin.dt)
            worst = np.maximum(worst, np.abs(xn - xl).max(axis=0))
    return worst


# --------------------------------------------------------------------------------------------
# the design
# --------------------------------------------------------------------------------------------


def design_sets(
    params: LateralParams,
    constraints: LateralConstraints,
    v_x: float,
    dt: float,
    design: GuaranteeDesign | None = None,
    record_volume: bool = True,
) -> LateralSets:
    """Compute K, P, the mismatch bound, the tube tightenings and the terminal set O."""
    design = design or GuaranteeDesign()
    t0 = time.perf_counter()
    key = _design_key(design, params, constraints, v_x, dt)
    cont = lateral_linear_model(params, v_x)
    lin = cont.discretize(dt)
    Q = np.diag(design.Q_diag)
    K, P = lqr_design(lin, Q, np.array([[design.R]]))
    A_cl = lin.A + lin.B @ K
    xbar = cont.steady_state(1.0)
    gmax = constraints.gamma_max if design.gamma_max is None else design.gamma_max
    delta_step = design.curvature_rate_max * v_x * dt
    u_max = constraints.u_max
    S = slip_rows(params, v_x)
    C_out = np.vstack([np.eye(5), S])
    x_max = constraints.x_max
    if design.tube:
        y_max = np.concatenate([x_max, [design.slip_max, design.slip_max]])
    else:
        y_max = np.concatenate([x_max, [np.inf, np.inf]])
    # X_adm as a polytope in x (finite rows only)
    fin = np.isfinite(y_max)
    X_adm = Polytope(np.vstack([C_out[fin], -C_out[fin]]), np.concatenate([y_max[fin]] * 2))
    U = Polytope.box([-u_max], [u_max])

    tm = time.perf_counter()
    if design.tube:
        eps = design.mismatch_margin * one_step_mismatch(
            params,
            v_x,
            lin,
            X_adm,
            u_max,
            gmax,
            design.curvature_rate_max,
            n_random=design.mismatch_samples,
        )
        eps[4] = 0.0  # δ⁺ = δ + T_s u exactly in both models (the steering integrator)
    else:
        eps = np.zeros(5)
    mismatch_time = time.perf_counter() - tm

    N = design.N
    if np.any(eps > 0):
        W_nl = Zonotope.box(-eps, eps)
        tubes = reachable_tube(A_cl, W_nl, N)
    else:
        W_nl = None
        tubes = [Zonotope(np.zeros(5), np.zeros((5, 0)))] * (N + 1)
    # Stage tightening: outputs y = C x at k = 1..N by h_{R_k}(±c_i) (symmetric sets), the
    # input of step k = 0..N-1 by h_{K R_k}.
    stage_y = np.empty((N, C_out.shape[0]))
    stage_u = np.empty(N)
    for k in range(1, N + 1):
        stage_y[k - 1] = y_max - tubes[k].support(C_out)
    for k in range(N):
        stage_u[k] = u_max - float(tubes[k].support(K)[0])
    # Terminal set: x̃ in X_adm ⊖ x̄Γ ⊖ R_N, K x̃ in U ⊖ K R_N, robust to x̄[−Δ, Δ] ⊕ A_K^N W_nl.
    Gam = Zonotope.segment(xbar, gmax)
    XT = X_adm.pontryagin_difference(Gam).pontryagin_difference(tubes[N])
    UT = U.pontryagin_difference(tubes[N].linear_map(K))
    Y_T = admissible_set(XT, K, UT) if design.input_rows else XT
    W_T = Zonotope.segment(xbar, delta_step)
    if W_nl is not None:
        W_T = W_T + W_nl.linear_map(np.linalg.matrix_power(A_cl, N))
    res = max_robust_invariant_set(A_cl, Y_T, W_T, record_volume=record_volume)
    # Safety-filter set: one step at a time, so the full one-step mismatch W_nl (not A_K^N W_nl)
    # and no tube tightening: x̃ in X_adm ⊖ x̄Γ, K x̃ in U, robust to x̄[−Δ, Δ] ⊕ W_nl.
    if W_nl is None:
        filt = res.set
    else:
        Y_f = X_adm.pontryagin_difference(Gam)
        Y_f = admissible_set(Y_f, K, U) if design.input_rows else Y_f
        W_f = Zonotope.segment(xbar, delta_step) + W_nl
        filt = max_robust_invariant_set(A_cl, Y_f, W_f).set
    vol_X = float(np.prod(2 * x_max))
    records = [
        {
            "k": r.k,
            "n_facets": r.n_facets,
            "chebyshev_radius": r.chebyshev_radius,
            "center_shift": r.center_shift,
            "volume": r.volume,
            "volume_fraction_of_X": r.volume / vol_X,
            "new_rows": r.new_rows,
        }
        for r in res.iterations
    ]
    return LateralSets(
        key=key,
        design=design,
        v_x=float(v_x),
        dt=float(dt),
        gamma_max=float(gmax),
        delta_step=float(delta_step),
        A=lin.A,
        B=lin.B,
        E=lin.E,
        K=K,
        P=P,
        xbar=xbar,
        C_out=C_out,
        y_max=y_max,
        u_max=float(u_max),
        eps=eps,
        stage_y_max=stage_y,
        stage_u_max=stage_u,
        terminal=res.set,
        terminal_admissible=Y_T.normalized(),
        filter_set=filt,
        converged=res.converged,
        empty=res.empty,
        k_star=res.k_star,
        records=records,
        build_time_s=time.perf_counter() - t0,
        mismatch_time_s=mismatch_time,
    )


def _from_json(data: dict[str, Any], params, constraints, v_x, dt) -> LateralSets:
    design = GuaranteeDesign(**{**data["design"], "Q_diag": tuple(data["design"]["Q_diag"])})
    cont = lateral_linear_model(params, v_x)
    lin = cont.discretize(dt)
    K, P = lqr_design(lin, np.diag(design.Q_diag), np.array([[design.R]]))
    S = slip_rows(params, v_x)
    x_max = constraints.x_max
    slip = [design.slip_max] * 2 if design.tube else [np.inf, np.inf]
    return LateralSets(
        key=data["key"],
        design=design,
        v_x=float(v_x),
        dt=float(dt),
        gamma_max=float(data["gamma_max"]),
        delta_step=float(data["delta_step"]),
        A=lin.A,
        B=lin.B,
        E=lin.E,
        K=K,
        P=P,
        xbar=cont.steady_state(1.0),
        C_out=np.vstack([np.eye(5), S]),
        y_max=np.concatenate([x_max, slip]),
        u_max=float(constraints.u_max),
        eps=np.array(data["eps"]),
        stage_y_max=np.array(data["stage_y_max"]),
        stage_u_max=np.array(data["stage_u_max"]),
        terminal=Polytope(np.array(data["terminal_F"]), np.array(data["terminal_g"])),
        terminal_admissible=Polytope(
            np.array(data["admissible_F"]), np.array(data["admissible_g"])
        ),
        filter_set=Polytope(np.array(data["filter_F"]), np.array(data["filter_g"])),
        converged=bool(data["converged"]),
        empty=bool(data["empty"]),
        k_star=int(data["k_star"]),
        records=list(data["records"]),
        build_time_s=float(data["build_time_s"]),
        mismatch_time_s=float(data["mismatch_time_s"]),
    )


def sets_path(key: str) -> Path:
    return DATA_DIR / f"lateral_sets_{key}.json"


def get_sets(
    params: LateralParams,
    constraints: LateralConstraints,
    v_x: float,
    dt: float,
    design: GuaranteeDesign | None = None,
    save: bool = False,
) -> LateralSets:
    """Cached :func:`design_sets`: memory, then the stored file of this key, else compute."""
    design = design or GuaranteeDesign()
    key = _design_key(design, params, constraints, v_x, dt)
    if key in _MEMORY:
        return _MEMORY[key]
    path = sets_path(key)
    if path.exists() and not save:
        data = json.loads(path.read_text())
        if data.get("key") == key:
            sets = _from_json(data, params, constraints, v_x, dt)
            _MEMORY[key] = sets
            return sets
    sets = design_sets(params, constraints, v_x, dt, design, record_volume=save)
    if save:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(sets.to_json(), indent=1))
    _MEMORY[key] = sets
    return sets


def paper_sets(design: GuaranteeDesign | None = None, save: bool = False) -> LateralSets:
    """Sets at the paper's operating point (75 km/h, 25 ms, Table 1, §2.6 bounds)."""
    p = LateralParams()
    c = LateralConstraints.from_params(p, PAPER_SPEED)
    return get_sets(p, c, PAPER_SPEED, PAPER_DT, design, save=save)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m vehgym.baselines.lateral_guarantee",
        description="Compute and store the LateralTracking-v0 guarantee sets (paper point).",
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("build", help="write vehgym/baselines/data/lateral_sets_<key>.json")
    ap.parse_args(argv)
    for tube in (True, False):
        s = paper_sets(GuaranteeDesign(tube=tube), save=True)
        print(
            f"tube={tube}: key {s.key}, k* {s.k_star}, facets {s.terminal.n_facets}, "
            f"empty {s.empty}, eps {np.array2string(s.eps, precision=3)}, "
            f"build {s.build_time_s:.2f} s (mismatch {s.mismatch_time_s:.2f} s)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

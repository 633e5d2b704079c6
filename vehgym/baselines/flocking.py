"""Multi-objective flocking (MOF) formation planner: Controllers I and II of the formation paper.

Source: specs/platoon-formation.md (Xu, Zhuang, Yin, Bian, "Distributed formation control of a
homogeneous vehicle platoon considering vehicle dynamics").  This module is the *planning level*
of the paper's hierarchical controller and knows nothing about an env: it takes the vehicles'
poses and speeds and returns reference longitudinal speeds v_x* and yaw rates γ* (Fig. 3 signal
III) that a tracking controller (:mod:`vehgym.baselines.platoon_formation`) follows.

Per vehicle i, every planning step T (spec §2.1, §4):

1. Near-identity diffeomorphism (Eq. 9–10): the point S_i = 𝒳_i + λ R(θ_i) e1 a distance λ
   ahead of the CoG, with velocity W_i = R_λ [v_i, ω_i] (a double integrator, Eq. 1).
2. Flocking acceleration η_i = f_i^α + f_i^r (Eqs. 3–6, 27) with the Olfati-Saber (2006)
   α-lattice terms of spec §4.1: σ-norm, bump ρ_h, action function φ with gains (ϑ_a, ϑ_b)
   as φ's (a, b) and the *signed* c = (b − a)/√(4ab) so that φ(0) = 0 for any a, b > 0
   (spec §8 item 8), velocity consensus a_ij (p_j − p_i), and the navigational term
   −P1^r (q_i − q̂_i) − P2^r (p_i − p̂_i) towards q̂_i = [S_x,i, Y_lane], p̂_i = [v_d, 0]
   (spec §4.2 Option A, §8 item 1; Option B, the slot behind the predecessor, is
   ``target="slot"``).
3. Inverse map to longitudinal and yaw acceleration (Eq. 11, first line sign-repaired):
   ζ1 = cos θ η1 + sin θ η2 + λω²,  ζ2 = (−sin θ η1 + cos θ η2)/λ − vω/λ.
4. Euler step (Eq. 12): v* = v + T ζ1, γ* = ω + T ζ2.

The planner is closed on the measured state (spec §2.4: θ := ψ, v := v_x, ω := γ) and rolls
steps 1–4 forward ``N_t`` = 4 times with its neighbours held at constant velocity (spec §4.3
"Gaps to fill": the meaning of N_t); the roll-out is both what Algorithm 1 checks and the
reference preview of the tracking MPC (H_p = 4).

Neighbours (spec §1 "Implementation choice", Eq. 2): every j with ||S_j − S_i|| < r, and the
predecessor i−1 in any case (Fig. 3's V2V link).  For the predecessor the bump cut-off is not
applied (its adjacency weight is 1), otherwise that link would be void beyond r and a pair that
starts more than r apart would never close its gap; ``predecessor_link=False`` gives the pure
distance-based Eq. (2).

Controller II (``stable=False``, spec §4.4): fixed scalar gains c1 = p11 = p12,
c2 = p21 = p22 and fixed ϑ_a, ϑ_b; no stability check.  The paper does not give its gains;
:data:`CONTROLLER_II_GAINS` = (ϑ_a, ϑ_b, c1, c1, c2, c2) = (1, 1, 2, 2, 1, 1) is calibrated as
spec §4.4 asks: on Platoon-v0's formation scenario it leaves the yaw-rate boundary for A, C and
D (peaks 1.26, 1.54, 1.40 γ_max with the tracking MPC, measured) and converges faster than
Controller I.

Controller I (``stable=True``, spec §4.3, Algorithm 1): per-vehicle gains
Λ_i = [ϑ_a, ϑ_b, p11, p12, p21, p22] ∈ [0.01, 2]^6, drawn uniformly at t = 0 from the planner's
seeded generator (Algorithm 1 step 1).  Each step the roll-out with the current Λ_i is checked
against the stability boundaries of spec §3:

- yaw rate |γ| ≤ γ_max(v_x) = 0.85 · 0.4 g / v_x = 0.34 g / v_x (Eqs. 20–22), γ_max at the
  predicted speed of the same step;
- acceleration a_x,min ≤ ζ1 ≤ a_x,max (the per-step speed window, Eqs. 25–26 with the signs of
  spec §8 item 5), a_x,max = min(g √(μ² − 0.16), g l_r / h_g) = 6.79 m/s² (spec §8 item 4).

If the roll-out is inside, Λ_i is kept (step 3); otherwise problem (30) is solved (step 4) with
SciPy's SLSQP from the current Λ_i, subject to the boundaries over the roll-out.  If (30) has
no feasible point the Λ with the least violation is kept and the references are saturated to
the boundaries (spec §4.3 "Gaps to fill").  The objective is J1 (Eq. 28) with the spec's
normalisation P1 = 1/(T a_x,max)², Q1 = 1/γ_max² (spec §4.3), plus three choices the paper
leaves open, each measured on Platoon-v0's formation scenarios with the tracking MPC (CT =
convergence time, criterion in :func:`formation_metrics`):

0. **The yaw target points towards the target lane**: turn·γ_max with turn = −sgn(S_y − Y_lane)
   while |S_y − Y_lane| ≥ ``lane_tol`` = 0.5 m, and the spec's sgn(γ)·γ_max (§8 item 6) on
   the lane.  With sgn(γ) everywhere J1 rewards yaw in whatever direction the vehicle turns:
   on ``formation-random`` seed 1 vehicle A, pushed outwards by B's repulsion, had its lateral
   gain cut and left the road after 1.35 s.

1. **A pull towards the benchmark's gains**, + κ Σ (Λ_j − Λ_II,j)² with κ = 1 and Λ_II =
   :data:`CONTROLLER_II_GAINS` (``gain_pull``, ``pull_target``): Remark 3's intent (gains "as
   aggressive as possible" inside the boundaries) made concrete with Controller II's gains as
   the aggressive reference, so Controller I is the benchmark changed only as far as the
   boundaries require, and (30) has a unique, well-conditioned optimum (J1 alone is flat in
   most gains).  Without it J1 drives the gains to corners: pulled towards the upper bound 2
   (κ = 0.1, initial gains Λ_II) B and E, which need no lane change, were pushed to 0.94 γ_max and the string never
   settled laterally (0.85 m lateral error after 30 s); the same with Q1 = 0 made the α-lattice
   stiff and poorly damped (speeds between 17 and 29 m/s, CT 16.6 s).
2. **(30) is also solved every 20 steps (1 s) when the gains are inside** (``reoptimize``;
   spec §1: the gains "are re-optimized online").  With the literal step-3 acceptance only, the
   gains cut at the start of a lane change (when a 3.75 m lateral error makes any p12 > 0.17
   leave the yaw bound within the 4-step roll-out) never recover: a 30 s run ended with a
   1.85 m lateral and 0.66 m spacing error (with Q1 = 0).  ``reoptimize="violation"`` gives
   the literal Algorithm 1.

The lateral gains are further constrained to a damping ratio p22 ≥ 2 ζ_lat √p12, ζ_lat = 0.7
(the lateral polynomial s² + p22 s + p12 of spec §2.1): otherwise J1 is lowered by p22 → 0.01,
an undamped lateral loop (measured on the kinematic scenario: the lane changers swung ±1 m for
30 s).

Kinematic λ (spec §2.1, §8 item 7): the explicit-Euler planner is stable only for
λ > T v / 2 (0.675 m at 27 m/s), hence λ = 0.9 m.

Frame (spec §6, §8 item 15): ISO, X along the ideal lane in the travel direction, Y to the
left, yaw counter-clockwise positive.  The ideal lane's centre is ``FlockingParams.y_lane``.

All quantities SI: m, s, rad, m/s, rad/s, m/s².
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
import scipy.optimize

# SciPy's overloads reject plain callables under mypy; the calls below are the documented API.
_minimize: Any = scipy.optimize.minimize

__all__ = [
    "FlockingParams",
    "CONTROLLER_II_GAINS",
    "GAIN_LOWER",
    "GAIN_UPPER",
    "FlockingPlan",
    "FlockingPlanner",
    "yaw_rate_bound",
    "accel_bounds",
    "sigma_norm",
    "bump",
    "action_phi",
    "near_identity",
    "inverse_map",
    "flocking_eta",
    "simulate_kinematic",
    "KinematicRun",
    "formation_metrics",
]

#: Gain bounds of problem (30) for every entry of Λ (spec §5.2).
GAIN_LOWER: float = 0.01
GAIN_UPPER: float = 2.0

#: Controller II fixed gains Λ = [ϑ_a, ϑ_b, c1, c1, c2, c2] [GUESS: the paper gives none; spec
#: §4.4 asks for gains more aggressive than Controller I's that leave the yaw boundary for A, C
#: and D.  Calibrated on the kinematic scenario (tests/test_flocking.py) and the env.]
CONTROLLER_II_GAINS: tuple[float, float, float, float, float, float] = (
    1.0,  # ϑ_a
    1.0,  # ϑ_b
    2.0,  # c1 (= p11)
    2.0,  # c1 (= p12)
    1.0,  # c2 (= p21)
    1.0,  # c2 (= p22)
)


@dataclass(frozen=True)
class FlockingParams:
    """Planner parameters.  Defaults: spec §5.2 ([paper]) and its [GUESS] suggestions."""

    T: float = 0.05  # planning step, s [paper §5.2]
    N_t: int = 4  # roll-out steps checked by Algorithm 1 / MPC preview [paper §5.2, meaning GUESS]
    lam: float = 0.9  # near-identity offset λ, m [GUESS spec §2.1: λ > T v_max / 2]
    d: float = 10.0  # desired spacing, m [paper]
    r: float = 12.0  # interaction range, m [GUESS spec §4.1: 1.2 d, O-S default]
    eps: float = 0.1  # σ-norm parameter [GUESS, O-S default]
    h: float = 0.2  # bump-function parameter [GUESS, O-S default]
    v_d: float = 23.0  # desired platoon speed, m/s [paper]
    y_lane: float = 0.0  # Y of the ideal lane's centre, m (ISO frame)
    target: str = "lane"  # "lane" (spec §4.2 Option A) or "slot" (Option B)
    predecessor_link: bool = True  # spec §1 implementation choice (see module docstring)
    g: float = 9.8  # m/s² [paper Table 1]
    mu: float = 0.8  # tire-road adhesion [paper Table 1]
    ay_cap_g: float = 0.4  # lateral-acceleration cap in g [paper Eq. 21]
    yaw_factor: float = 0.85  # [paper Eq. 20]
    l_f: float = 1.4  # m [paper Table 1], for the wheel-lift bound (23)
    l_r: float = 1.6  # m [paper Table 1]
    h_g: float = 0.55  # CoG height, m [GUESS spec §5.1; non-binding]
    lane_tol: float = 0.5  # m: |S_y − Y_lane| below which a vehicle counts as on its lane (J1)
    zeta_lat: float = 0.7  # Controller I: min damping ratio of s² + p22 s + p12 [GUESS, see doc]

    def __post_init__(self) -> None:
        if not self.lam > self.T * 27.0 / 2:
            # spec §2.1: otherwise the explicit-Euler heading mode −v/λ diverges at 27 m/s
            raise ValueError(f"lam must exceed T*v_max/2 = {self.T * 13.5:.3f} m, got {self.lam}")
        if self.target not in ("lane", "slot"):
            raise ValueError(f"target must be 'lane' or 'slot', got {self.target!r}")
        if not (self.d < self.r < 2 * self.d):
            raise ValueError(f"r must lie in (d, 2d) = ({self.d}, {2 * self.d}), got {self.r}")
        if self.N_t < 1:
            raise ValueError(f"N_t must be >= 1, got {self.N_t}")

    @property
    def ax_max(self) -> float:
        """a_x,max = min(g √(μ² − 0.4²), g l_r / h_g), m/s² (Eq. 25, spec §8 item 4)."""
        return min(self.g * math.sqrt(self.mu**2 - self.ay_cap_g**2), self.g * self.l_r / self.h_g)

    @property
    def ax_min(self) -> float:
        """a_x,min = max(−g √(μ² − 0.4²), −g l_f / h_g) < 0, m/s² (Eq. 25)."""
        return max(
            -self.g * math.sqrt(self.mu**2 - self.ay_cap_g**2), -self.g * self.l_f / self.h_g
        )

    @property
    def yaw_coeff(self) -> float:
        """γ_max · v_x = 0.85 · 0.4 g = 3.332 m/s² (Eq. 21)."""
        return self.yaw_factor * self.ay_cap_g * self.g


def yaw_rate_bound(vx: np.ndarray | float, params: FlockingParams | None = None) -> np.ndarray:
    """γ_max(v_x) = 0.34 g / v_x, rad/s (Eq. 21); v_x clipped at 1 m/s."""
    p = params or FlockingParams()
    return p.yaw_coeff / np.maximum(np.asarray(vx, dtype=float), 1.0)


def accel_bounds(params: FlockingParams | None = None) -> tuple[float, float]:
    """(a_x,min, a_x,max) in m/s² (Eq. 25)."""
    p = params or FlockingParams()
    return p.ax_min, p.ax_max


# --------------------------------------------------------------------------------------------
# Olfati-Saber (2006) α-lattice primitives (spec §4.1), plain numpy for tests and plots
# --------------------------------------------------------------------------------------------


def sigma_norm(z: np.ndarray, eps: float = 0.1) -> np.ndarray:
    """σ-norm ||z||_σ = (√(1 + ε||z||²) − 1)/ε over the last axis (z in m)."""
    z = np.asarray(z, dtype=float)
    return (np.sqrt(1.0 + eps * np.sum(z * z, axis=-1)) - 1.0) / eps


def bump(z: np.ndarray, h: float = 0.2) -> np.ndarray:
    """ρ_h(z): 1 on [0, h), ½(1 + cos(π(z − h)/(1 − h))) on [h, 1], 0 elsewhere."""
    z = np.asarray(z, dtype=float)
    mid = 0.5 * (1.0 + np.cos(np.pi * (z - h) / (1.0 - h)))
    return np.where((z >= 0) & (z < h), 1.0, np.where((z >= h) & (z <= 1.0), mid, 0.0))


def action_phi(z: np.ndarray, a: float, b: float) -> np.ndarray:
    """φ(z) = ½[(a + b) σ1(z + c) + (a − b)], signed c = (b − a)/√(4ab) (spec §8 item 8)."""
    c = (b - a) / math.sqrt(4.0 * a * b)
    s = np.asarray(z, dtype=float) + c
    return 0.5 * ((a + b) * s / np.sqrt(1.0 + s * s) + (a - b))


def near_identity(
    X: np.ndarray, Y: np.ndarray, theta: np.ndarray, v: np.ndarray, w: np.ndarray, lam: float
) -> tuple[np.ndarray, np.ndarray]:
    """(S, W), each (n, 2): S = 𝒳 + λ R e1, W = R_λ [v, ω] (Eqs. 9–10)."""
    c, s = np.cos(theta), np.sin(theta)
    S = np.stack([X + lam * c, Y + lam * s], axis=-1)
    W = np.stack([v * c - lam * w * s, v * s + lam * w * c], axis=-1)
    return S, W


def inverse_map(
    theta: np.ndarray, v: np.ndarray, w: np.ndarray, eta: np.ndarray, lam: float
) -> np.ndarray:
    """(ζ1, ζ2) (..., 2) with Ẇ = η (Eq. 11, first line sign-repaired, spec §2.1).

    ζ1 = cos θ η1 + sin θ η2 + λω²,  ζ2 = (−sin θ η1 + cos θ η2)/λ − vω/λ.
    """
    c, s = np.cos(theta), np.sin(theta)
    e1, e2 = eta[..., 0], eta[..., 1]
    return np.stack([c * e1 + s * e2 + lam * w * w, (-s * e1 + c * e2) / lam - v * w / lam], -1)


# --------------------------------------------------------------------------------------------
# compiled kernels: η for one vehicle and the N_t-step roll-out
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _rho_h(z: float, h: float) -> float:
    if z < 0.0 or z > 1.0:
        return 0.0
    if z < h:
        return 1.0
    return 0.5 * (1.0 + math.cos(math.pi * (z - h) / (1.0 - h)))


@numba.njit(cache=True)
def _eta_one(
    i: int,
    Sx: float,
    Sy: float,
    Wx: float,
    Wy: float,
    So: np.ndarray,
    Wo: np.ndarray,
    pred: int,
    gains: np.ndarray,
    cfg: np.ndarray,
) -> tuple[float, float]:
    """η_i = f^α + f^r (Eqs. 4, 6/27) of vehicle ``i`` at (S, W) against others (So, Wo).

    cfg = [eps, h, r_alpha, d_alpha, d, v_d, y_lane, target_slot, predecessor_link].
    """
    eps, h, r_a, d_a = cfg[0], cfg[1], cfg[2], cfg[3]
    d, v_d, y_lane = cfg[4], cfg[5], cfg[6]
    slot = cfg[7] > 0.5
    link = cfg[8] > 0.5
    a, b = gains[0], gains[1]
    c = (b - a) / math.sqrt(4.0 * a * b)
    ex = 0.0
    ey = 0.0
    for j in range(So.shape[0]):
        if j == i:
            continue
        dx = So[j, 0] - Sx
        dy = So[j, 1] - Sy
        dist2 = dx * dx + dy * dy
        root = math.sqrt(1.0 + eps * dist2)
        zs = (root - 1.0) / eps
        if link and j == pred:
            w = 1.0
        else:
            w = _rho_h(zs / r_a, h)
            if w == 0.0:
                continue
        s = zs - d_a + c
        phi = 0.5 * ((a + b) * s / math.sqrt(1.0 + s * s) + (a - b))
        ex += w * (phi * dx / root + (Wo[j, 0] - Wx))
        ey += w * (phi * dy / root + (Wo[j, 1] - Wy))
    # navigational feedback (Eq. 27; Eq. 6 is the case p11 = p12, p21 = p22)
    if slot and pred >= 0:
        qx_err = Sx - (So[pred, 0] - d)
    else:
        qx_err = 0.0  # Option A: target at the vehicle's own X
    ex += -gains[2] * qx_err - gains[4] * (Wx - v_d)
    ey += -gains[3] * (Sy - y_lane) - gains[5] * Wy
    return ex, ey


@numba.njit(cache=True)
def _rollout_one(
    i: int,
    x0: np.ndarray,
    So0: np.ndarray,
    Wo0: np.ndarray,
    pred: int,
    gains: np.ndarray,
    cfg: np.ndarray,
    lam: float,
    T: float,
    Nt: int,
    out: np.ndarray,
) -> None:
    """Roll vehicle i's kinematic model (Eqs. 7, 9–12) N_t steps, others at constant W.

    x0 = [X, Y, θ, v, ω].  out (Nt, 4) receives rows [v_{k+1}, ω_{k+1}, ζ1_k, v_k].
    """
    X, Y, th, v, w = x0[0], x0[1], x0[2], x0[3], x0[4]
    n = So0.shape[0]
    So = np.empty((n, 2))
    for k in range(Nt):
        for j in range(n):
            So[j, 0] = So0[j, 0] + k * T * Wo0[j, 0]
            So[j, 1] = So0[j, 1] + k * T * Wo0[j, 1]
        ct, st = math.cos(th), math.sin(th)
        Sx, Sy = X + lam * ct, Y + lam * st
        Wx, Wy = v * ct - lam * w * st, v * st + lam * w * ct
        e1, e2 = _eta_one(i, Sx, Sy, Wx, Wy, So, Wo0, pred, gains, cfg)
        z1 = ct * e1 + st * e2 + lam * w * w  # Eq. (11), first line sign-repaired
        z2 = (-st * e1 + ct * e2) / lam - v * w / lam
        out[k, 3] = v
        X += T * v * ct
        Y += T * v * st
        th += T * w
        v += T * z1  # Eq. (12)
        w += T * z2
        out[k, 0] = v
        out[k, 1] = w
        out[k, 2] = z1


def flocking_eta(
    S: np.ndarray,
    W: np.ndarray,
    gains: np.ndarray,
    params: FlockingParams,
    pred: np.ndarray,
) -> np.ndarray:
    """η (n, 2) of every vehicle at (S, W) (n, 2) with per-vehicle gains (n, 6)."""
    cfg = _cfg_vector(params)
    S = np.ascontiguousarray(S, dtype=float)
    W = np.ascontiguousarray(W, dtype=float)
    out = np.empty_like(S)
    for i in range(S.shape[0]):
        out[i] = _eta_one(i, S[i, 0], S[i, 1], W[i, 0], W[i, 1], S, W, int(pred[i]), gains[i], cfg)
    return out


def _cfg_vector(p: FlockingParams) -> np.ndarray:
    r_a = float(sigma_norm(np.array([p.r]), p.eps))
    d_a = float(sigma_norm(np.array([p.d]), p.eps))
    return np.array(
        [
            p.eps,
            p.h,
            r_a,
            d_a,
            p.d,
            p.v_d,
            p.y_lane,
            1.0 if p.target == "slot" else 0.0,
            1.0 if p.predecessor_link else 0.0,
        ]
    )


# --------------------------------------------------------------------------------------------
# the planner
# --------------------------------------------------------------------------------------------


@dataclass
class FlockingPlan:
    """One planning step's output for n vehicles (references over the N_t-step roll-out).

    Attributes:
        v_ref: (n, N_t) reference speeds v_x*[k+1..k+N_t], m/s (column 0: Fig. 3 signal III).
        yaw_ref: (n, N_t) reference yaw rates γ*[k+1..k+N_t], rad/s.
        accel: (n, N_t) planned longitudinal accelerations ζ1, m/s².
        gains: (n, 6) gains Λ used this step.
        optimized: (n,) bool, Algorithm 1 step 4 ran for that vehicle this step.
        saturated: (n,) bool, problem (30) had no feasible point and the references were
            saturated to the boundaries.
    """

    v_ref: np.ndarray
    yaw_ref: np.ndarray
    accel: np.ndarray
    gains: np.ndarray
    optimized: np.ndarray
    saturated: np.ndarray


@dataclass
class FlockingPlanner:
    """MOF planner for n vehicles; ``stable`` selects Controller I (Algorithm 1) or II.

    Args:
        params: :class:`FlockingParams`.
        stable: True = Controller I (gains re-optimised against the boundaries), False =
            Controller II (fixed ``fixed_gains``).
        fixed_gains: Λ for Controller II (and for Controller I when
            ``initial_gains="fixed"``).
        initial_gains: Controller I's Λ at t = 0: ``"random"`` (Algorithm 1 step 1, uniform in
            the bounds), ``"upper"`` (all 2) or ``"fixed"`` (``fixed_gains``).
        seed: seed of the generator for the random initial gains.
        reoptimize: Controller I: solve (30) every ``reoptimize`` steps even when the gains
            are inside (int), every step (``"always"``) or only on a violation
            (``"violation"``, the literal Algorithm 1); see the module docstring.
        q1_weight: Controller I: Q1 of J1 in units of 1/γ_max² (spec §4.3's normalisation).
        gain_pull: Controller I: κ of the pull κ Σ (Λ_j − Λ_ref,j)² added to J1.
        pull_target: Λ_ref (None: the upper bound 2 for every gain).
    """

    params: FlockingParams = field(default_factory=FlockingParams)
    stable: bool = False
    fixed_gains: tuple[float, ...] = CONTROLLER_II_GAINS
    initial_gains: str = "random"
    seed: int | None = 0
    reoptimize: str | int = 20
    q1_weight: float = 1.0
    gain_pull: float = 1.0
    pull_target: tuple[float, ...] | None = CONTROLLER_II_GAINS

    def __post_init__(self) -> None:
        if self.initial_gains not in ("random", "upper", "fixed"):
            raise ValueError(
                f"initial_gains must be 'random', 'upper' or 'fixed', got {self.initial_gains!r}"
            )
        g = np.asarray(self.fixed_gains, dtype=float)
        if g.shape != (6,) or np.any(g <= 0):
            raise ValueError(f"fixed_gains must be 6 positive numbers, got {self.fixed_gains}")
        self._cfg = _cfg_vector(self.params)
        self._pull = (
            np.full(6, GAIN_UPPER)
            if self.pull_target is None
            else np.asarray(self.pull_target, dtype=float)
        )
        self._gains: np.ndarray | None = None
        self._pred: np.ndarray | None = None
        self.n_optimizations = 0
        self.n_saturated = 0
        self._step = 0

    # ------------------------------------------------------------------ set-up
    def reset(self, n: int, pred: np.ndarray | None = None, seed: int | None = None) -> None:
        """Start an episode with n vehicles; ``pred[i]`` is i's predecessor index (−1: none).

        Default order: vehicle i − 1 is i's predecessor (index 0 leads).
        """
        if pred is None:
            pred = np.arange(n) - 1
        pred = np.asarray(pred, dtype=np.int64)
        if pred.shape != (n,) or np.any(pred >= n) or np.any(pred == np.arange(n)):
            raise ValueError(f"pred must be (n,) indices in [-1, n) with pred[i] != i, got {pred}")
        self._pred = pred
        fixed = np.asarray(self.fixed_gains, dtype=float)
        if not self.stable or self.initial_gains == "fixed":
            self._gains = np.tile(fixed, (n, 1))
        elif self.initial_gains == "upper":
            self._gains = np.full((n, 6), GAIN_UPPER)
        else:
            rng = np.random.default_rng(self.seed if seed is None else seed)
            self._gains = rng.uniform(GAIN_LOWER, GAIN_UPPER, size=(n, 6))
        if self.stable:
            # the damping constraint of (30) (see module doc): lower p12 where p22 cannot rise
            z = self.params.zeta_lat
            g = self._gains
            g[:, 3] = np.minimum(g[:, 3], (GAIN_UPPER / (2 * max(z, 1e-9))) ** 2)
            g[:, 5] = np.maximum(g[:, 5], 2 * z * np.sqrt(g[:, 3]))
        self.n_optimizations = 0
        self.n_saturated = 0
        self._step = 0

    @property
    def gains(self) -> np.ndarray:
        """Current per-vehicle gains Λ (n, 6) (copy)."""
        if self._gains is None:
            raise RuntimeError("call reset(n) first")
        return self._gains.copy()

    # ------------------------------------------------------------------ roll-out and checks
    def _rollout(
        self, i: int, x0: np.ndarray, So: np.ndarray, Wo: np.ndarray, gains: np.ndarray
    ) -> np.ndarray:
        p = self.params
        assert self._pred is not None
        out = np.empty((p.N_t, 4))
        _rollout_one(i, x0, So, Wo, int(self._pred[i]), gains, self._cfg, p.lam, p.T, p.N_t, out)
        return out

    def _margins(self, roll: np.ndarray) -> np.ndarray:
        """Normalised constraint margins (≥ 0 inside) of a roll-out: yaw (22) and window (26)."""
        p = self.params
        gmax = p.yaw_coeff / np.maximum(roll[:, 0], 1.0)  # γ_max at the predicted speed
        w, z1 = roll[:, 1], roll[:, 2]
        return np.concatenate(
            [
                (gmax - w) / gmax,
                (gmax + w) / gmax,
                (z1 - p.ax_min) / p.ax_max,
                (p.ax_max - z1) / p.ax_max,
            ]
        )

    def _damping(self, g: np.ndarray) -> float:
        """Lateral damping margin p22 − 2 ζ_lat √p12 (≥ 0 inside; spec §2.1's polynomial)."""
        return float(g[5] - 2.0 * self.params.zeta_lat * math.sqrt(g[3]))

    def _j1(self, roll: np.ndarray, turn: float = 0.0) -> float:
        """J1 (Eq. 28) with P1 = 1/(T a_x,max)², Q1 = 1/γ_max² (spec §4.3), normalised.

        ``turn``: sign of the turn towards the target lane (+1 left, −1 right, 0 on the lane);
        the yaw target is turn·γ_max, or sgn(γ)·γ_max on the lane (spec §8 item 6, module doc).
        """
        p = self.params
        gmax = p.yaw_coeff / np.maximum(roll[:, 0], 1.0)
        z1, w = roll[:, 2], roll[:, 1]
        # (v_k − V_k) / (T a_x,max) with V_k from Eq. (29): T(ζ1 − a_bound)/(T a_x,max)
        a_bound = np.where(z1 > 0, p.ax_max, p.ax_min)
        ev = (z1 - a_bound) / p.ax_max
        sign = np.full_like(w, turn) if turn != 0.0 else np.where(w >= 0, 1.0, -1.0)
        ew = (w - sign * gmax) / gmax
        return float(np.sum(ev * ev) + self.q1_weight * np.sum(ew * ew))

    def _repair(
        self, i: int, x0: np.ndarray, So: np.ndarray, Wo: np.ndarray, lam0: np.ndarray
    ) -> tuple[np.ndarray, bool]:
        """Algorithm 1 step 4: solve (30) by SLSQP from ``lam0``; returns (Λ, feasible)."""
        p = self.params
        e_y = x0[1] + p.lam * math.sin(x0[2]) - p.y_lane  # S_y − Y_lane
        turn = 0.0 if abs(e_y) < p.lane_tol else -math.copysign(1.0, e_y)
        bounds = [(GAIN_LOWER, GAIN_UPPER)] * 6
        cache: dict[bytes, np.ndarray] = {}

        def roll(g: np.ndarray) -> np.ndarray:
            key = g.tobytes()
            if key not in cache:
                cache[key] = self._rollout(i, x0, So, Wo, np.clip(g, GAIN_LOWER, GAIN_UPPER))
            return cache[key]

        def fun(g: np.ndarray) -> float:
            return self._j1(roll(g), turn) + self.gain_pull * float(np.sum((g - self._pull) ** 2))

        def cons(g: np.ndarray) -> np.ndarray:
            gc = np.clip(g, GAIN_LOWER, GAIN_UPPER)
            return np.append(self._margins(roll(g)), self._damping(gc))

        grads: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

        def fd(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """One-sided differences of J and the margins from the same 6 roll-outs (inward
            at the bounds), shared by the objective and constraint Jacobians."""
            key = g.tobytes()
            if key not in grads:
                f0, c0 = fun(g), cons(g)
                gf = np.empty(6)
                gc = np.empty((c0.size, 6))
                for j in range(6):
                    h = 1e-6 * max(1.0, abs(g[j]))
                    if g[j] + h > GAIN_UPPER:
                        h = -h
                    gp = g.copy()
                    gp[j] += h
                    gf[j] = (fun(gp) - f0) / h
                    gc[:, j] = (cons(gp) - c0) / h
                grads[key] = (gf, gc)
            return grads[key]

        best, best_viol = lam0, _violation(cons(lam0))
        try:
            res = _minimize(
                fun,
                lam0,
                jac=lambda g: fd(g)[0],
                method="SLSQP",
                bounds=bounds,
                constraints=[{"type": "ineq", "fun": cons, "jac": lambda g: fd(g)[1]}],
                options={"maxiter": 50, "ftol": 1e-6},
            )
            cand = np.clip(res.x, GAIN_LOWER, GAIN_UPPER)
            viol = _violation(cons(cand))
            if viol < best_viol or (viol == best_viol == 0.0 and fun(cand) < fun(best)):
                best, best_viol = cand, viol
        except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - SciPy edge cases
            pass
        if best_viol > 0.0:
            # (30) infeasible from here: least violation (spec §4.3 "Gaps to fill")
            res2 = _minimize(
                lambda g: _violation(cons(g)) ** 2, best, method="L-BFGS-B", bounds=bounds
            )
            cand = np.clip(res2.x, GAIN_LOWER, GAIN_UPPER)
            viol = _violation(cons(cand))
            if viol < best_viol:
                best, best_viol = cand, viol
        return best, best_viol <= 0.0

    # ------------------------------------------------------------------ one planning step
    def plan(
        self,
        X: np.ndarray,
        Y: np.ndarray,
        theta: np.ndarray,
        v: np.ndarray,
        w: np.ndarray,
    ) -> FlockingPlan:
        """References for every vehicle from poses (X, Y, θ) [m, m, rad] and (v, ω) [m/s, rad/s].

        All arguments are (n,) arrays (the measured CoG position, heading ψ, longitudinal speed
        v_x and yaw rate γ; spec §2.4).
        """
        if self._gains is None or self._pred is None:
            raise RuntimeError("call reset(n) first")
        p = self.params
        X, Y, theta, v, w = (np.asarray(a, dtype=float) for a in (X, Y, theta, v, w))
        n = X.shape[0]
        if self._gains.shape[0] != n:
            raise ValueError(f"planner was reset for {self._gains.shape[0]} vehicles, got {n}")
        S, W = near_identity(X, Y, theta, v, w, p.lam)
        S = np.ascontiguousarray(S)
        W = np.ascontiguousarray(W)
        v_ref = np.empty((n, p.N_t))
        yaw_ref = np.empty((n, p.N_t))
        accel = np.empty((n, p.N_t))
        optimized = np.zeros(n, dtype=bool)
        saturated = np.zeros(n, dtype=bool)
        for i in range(n):
            x0 = np.array([X[i], Y[i], theta[i], v[i], w[i]])
            lam_i = self._gains[i]
            roll = self._rollout(i, x0, S, W, lam_i)
            if self.stable and (self._due() or _violation(self._margins(roll)) > 0.0):
                lam_i, feasible = self._repair(i, x0, S, W, lam_i.copy())
                optimized[i] = True
                self.n_optimizations += 1
                roll = self._rollout(i, x0, S, W, lam_i)
                if not feasible:
                    saturated[i] = True
                    self.n_saturated += 1
                    roll = self._saturate(roll, v[i])
                self._gains[i] = lam_i
            v_ref[i], yaw_ref[i], accel[i] = roll[:, 0], roll[:, 1], roll[:, 2]
        self._step += 1
        return FlockingPlan(v_ref, yaw_ref, accel, self._gains.copy(), optimized, saturated)

    def _due(self) -> bool:
        """Whether (30) is solved this step even if the current gains are inside."""
        r = self.reoptimize
        if r == "always":
            return True
        if isinstance(r, int) and not isinstance(r, bool) and r > 0:
            return self._step % r == 0
        return False

    def _saturate(self, roll: np.ndarray, v0: float) -> np.ndarray:
        """Clip a roll-out's yaw rates to ±γ_max and its speed steps to the window (26)."""
        p = self.params
        out = roll.copy()
        vk = v0
        for k in range(out.shape[0]):
            z1 = min(max(out[k, 2], p.ax_min), p.ax_max)
            out[k, 2] = z1
            out[k, 3] = vk
            vk = vk + p.T * z1
            out[k, 0] = vk
            gmax = p.yaw_coeff / max(vk, 1.0)
            out[k, 1] = min(max(out[k, 1], -gmax), gmax)
        return out


def _violation(margins: np.ndarray) -> float:
    """Total normalised violation (sum of negative margins' magnitudes), 0 when feasible."""
    return float(np.sum(np.maximum(-margins, 0.0)))


# --------------------------------------------------------------------------------------------
# the paper's kinematic setting: planner references applied exactly (unit-test plant)
# --------------------------------------------------------------------------------------------


@dataclass
class KinematicRun:
    """Trajectories of :func:`simulate_kinematic`, arrays (steps + 1, n) on time ``t`` (s)."""

    t: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    w: np.ndarray
    v_ref: np.ndarray  # reference issued at the previous step (row 0 = initial speed)
    n_optimizations: int
    n_saturated: int


def simulate_kinematic(
    planner: FlockingPlanner,
    X0: np.ndarray,
    Y0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    pred: np.ndarray | None = None,
) -> KinematicRun:
    """Close the planner on the unicycle model (Eq. 7) with its references applied exactly.

    This is the planning level in isolation (the paper's kinematic point-mass setting):
    each step the vehicle's (v, ω) become the planner's (v_x*, γ*) and the pose is integrated
    by explicit Euler over T.  Headings and yaw rates start at zero (spec §6).
    """
    p = planner.params
    n = len(X0)
    steps = int(round(duration / p.T))
    planner.reset(n, pred)
    X = np.zeros((steps + 1, n))
    Y = np.zeros_like(X)
    th = np.zeros_like(X)
    v = np.zeros_like(X)
    w = np.zeros_like(X)
    v_ref = np.zeros_like(X)
    X[0], Y[0], v[0] = X0, Y0, v0
    v_ref[0] = v0
    for k in range(steps):
        plan = planner.plan(X[k], Y[k], th[k], v[k], w[k])
        X[k + 1] = X[k] + p.T * v[k] * np.cos(th[k])
        Y[k + 1] = Y[k] + p.T * v[k] * np.sin(th[k])
        th[k + 1] = th[k] + p.T * w[k]
        v[k + 1] = plan.v_ref[:, 0]
        w[k + 1] = plan.yaw_ref[:, 0]
        v_ref[k + 1] = plan.v_ref[:, 0]
    t = np.arange(steps + 1) * p.T
    return KinematicRun(t, X, Y, th, v, w, v_ref, planner.n_optimizations, planner.n_saturated)


# --------------------------------------------------------------------------------------------
# Table 2 metrics
# --------------------------------------------------------------------------------------------


def formation_metrics(
    t: np.ndarray,
    X: np.ndarray,
    Y: np.ndarray,
    vx: np.ndarray,
    yaw_rate: np.ndarray,
    v_ref: np.ndarray | None = None,
    *,
    params: FlockingParams | None = None,
    spacing_tol: float = 0.5,
    lateral_tol: float = 0.2,
    speed_tol: float = 0.3,
) -> dict[str, float]:
    """Table 2 metrics of a formation run; arrays (steps, n) on times ``t`` (s).

    - ``CT`` (s): first time after which every spacing error is < ``spacing_tol``, every
      |Y − Y_lane| < ``lateral_tol`` and every |v_x − v_d| < ``speed_tol`` (spec §7 [GUESS]);
      NaN if never.
    - ``AMSTE`` (m/s): max over time and vehicles of |v_x* − v_x| (needs ``v_ref``, the
      reference issued for that instant).
    - ``MVS`` (m): minimum over time of the centre-to-centre distance between contiguous
      vehicles (sorted by X at each instant).
    - ``yaw_ratio_max``: max |γ| / γ_max(v_x) (DS: "stable" iff ≤ 1).
    - final spacings (mean, max error) and final speed error.
    """
    p = params or FlockingParams()
    order = np.argsort(-X, axis=1)  # front vehicle first
    Xs = np.take_along_axis(X, order, axis=1)
    Ys = np.take_along_axis(Y, order, axis=1)
    spacing = np.hypot(Xs[:, :-1] - Xs[:, 1:], Ys[:, :-1] - Ys[:, 1:])
    ok = (
        (np.abs(spacing - p.d) < spacing_tol).all(axis=1)
        & (np.abs(Y - p.y_lane) < lateral_tol).all(axis=1)
        & (np.abs(vx - p.v_d) < speed_tol).all(axis=1)
    )
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        ct = float(t[0])
    elif bad[-1] == len(t) - 1:
        ct = float("nan")
    else:
        ct = float(t[bad[-1] + 1])
    ratio = np.abs(yaw_rate) / yaw_rate_bound(vx, p)
    out = {
        "CT": ct,
        "MVS": float(spacing.min()),
        "yaw_ratio_max": float(ratio.max()),
        "final_spacing_err_max": float(np.abs(spacing[-1] - p.d).max()),
        "final_speed_err_max": float(np.abs(vx[-1] - p.v_d).max()),
        "final_lateral_err_max": float(np.abs(Y[-1] - p.y_lane).max()),
    }
    out["AMSTE"] = float(np.abs(v_ref - vx).max()) if v_ref is not None else float("nan")
    return out

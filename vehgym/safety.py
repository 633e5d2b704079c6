"""Safety filter: the closest action that keeps the predicted state inside an invariant set.

Generic part (:class:`SafetyFilter`): given a discrete linear model ``x+ = A x + B u + E d``, a
polytopic set ``S = {x : F (x - c) <= g}`` that is robust control invariant for it (e.g. the
maximal robust positively invariant set of an LQ loop, :mod:`vehgym.control`), input bounds
and an optional per-row margin ``m`` (``h_W(F)`` for an additive one-step disturbance set W),
each step solves the one small QP

    min_u |u - u_des|²   s.t.   F (A x + B u + E d - c⁺) <= g - m,   u_min <= u <= u_max

with DAQP (``c`` and ``c⁺``: the set's centre now and at the next step, for sets that move
with a previewed disturbance).  If ``x ∈ S`` and S is robustly invariant under some admissible
law (here ``u = K (x - c)``), the QP is feasible and the true next state is in S for every
disturbance in W: by induction the filtered closed loop never leaves S, **whatever the policy
proposes**.  The filter intervenes only when the proposal would leave S (then ``u`` is the
Euclidean projection of ``u_des`` onto the safe inputs).  If the QP is infeasible (the state is
already outside S, or a disturbance beyond W happened) it falls back to ``u = sat(K (x - c))``
when a gain is given, else to the proposal clipped to the input bounds, and counts the event.

Wrappers: :class:`SafetyFilterWrapper` (a Gymnasium ``ActionWrapper``: filters every action
given to ``env.step`` and adds ``info["safety_filter"]``), and :class:`FilteredPolicy` (wraps
anything with SB3's ``predict``, so an SB3 model becomes a filtered policy).

:class:`PredictiveSafetyFilter` is the N-step form (a predictive safety filter): the closest
first input of a plan that keeps the MPC's (tube-tightened) constraints for N steps and ends in
the terminal set; it sees previewed disturbance changes N steps ahead.

Per-env construction: :func:`lateral_safety_filter` for ``LateralTracking-v0`` (sets of
:mod:`vehgym.baselines.lateral_guarantee`, deviation coordinates x̃ = x − x̄ γ, the previewed
curvature as ``d``; margins/tightenings cover the nonlinear plant's sampled one-step mismatch
when the design has the tube).  Default ``mode="predictive"`` (curvature jumps are previewed);
``mode="one-step"`` uses the one-step form on the filter set.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "SafetyFilter",
    "PredictiveSafetyFilter",
    "FilterResult",
    "SafetyFilterWrapper",
    "FilteredPolicy",
    "LateralFilterAdapter",
    "lateral_safety_filter",
]


@dataclass
class FilterResult:
    """One filter step: applied input, whether it differs from the proposal, QP feasibility."""

    u: np.ndarray
    intervened: bool
    feasible: bool
    time_s: float


class SafetyFilter:
    """One-step invariant-set safety filter (see the module docstring).

    Args:
        A, B: model matrices (n, n), (n, m).
        F, g: the safe set ``F (x - c) <= g``, (r, n), (r,).
        u_min, u_max: input bounds (m,).
        E: disturbance matrix (n, p) of the previewed disturbance d (or None).
        margin: (r,) tightening of g for the next-step row (e.g. ``h_W(F)``), default 0.
        K: (m, n) fallback gain for an infeasible QP (``u = sat(K (x - c))``).
        tol: an input change larger than this counts as an intervention.
    """

    def __init__(
        self,
        A: ArrayLike,
        B: ArrayLike,
        F: ArrayLike,
        g: ArrayLike,
        u_min: ArrayLike,
        u_max: ArrayLike,
        E: ArrayLike | None = None,
        margin: ArrayLike | None = None,
        K: ArrayLike | None = None,
        tol: float = 1e-9,
    ) -> None:
        import daqp

        self._daqp = daqp
        self.A = np.asarray(A, float)
        self.B = np.asarray(B, float).reshape(self.A.shape[0], -1)
        self.F = np.asarray(F, float)
        self.g = np.asarray(g, float).reshape(-1)
        n, m = self.B.shape
        if self.A.shape != (n, n) or self.F.shape != (self.g.size, n):
            raise ValueError("inconsistent shapes of A, B, F, g")
        self.E = None if E is None else np.asarray(E, float).reshape(n, -1)
        self.margin = np.zeros(self.g.size) if margin is None else np.asarray(margin, float)
        self.u_min = np.asarray(u_min, float).reshape(m)
        self.u_max = np.asarray(u_max, float).reshape(m)
        self.K = None if K is None else np.asarray(K, float).reshape(m, n)
        self.tol = tol
        self.FB = self.F @ self.B
        self.FA = self.F @ self.A
        self.FE = None if self.E is None else self.F @ self.E
        self._H = np.eye(m)
        self._A_qp = np.ascontiguousarray(np.vstack([np.eye(m), self.FB]))
        self._sense = np.zeros(m + self.g.size, dtype=np.int32)
        self.reset_stats()

    # ------------------------------------------------------------------ core
    def contains(self, x: ArrayLike, center: ArrayLike | None = None, tol: float = 1e-9) -> bool:
        """Whether ``x`` lies in the safe set (centred at ``center``)."""
        x = np.asarray(x, float)
        c = 0.0 if center is None else np.asarray(center, float)
        return bool(np.all(self.F @ (x - c) <= self.g + tol))

    def safe_rhs(
        self, x: ArrayLike, d: ArrayLike | None = None, center_next: ArrayLike | None = None
    ) -> np.ndarray:
        """r with the safe inputs = {u : F B u <= r} (before the input bounds)."""
        x = np.asarray(x, float)
        r = self.g - self.margin - self.FA @ x
        if self.FE is not None and d is not None:
            r = r - self.FE @ np.atleast_1d(np.asarray(d, float))
        if center_next is not None:
            r = r + self.F @ np.asarray(center_next, float)
        return r

    def filter(
        self,
        x: ArrayLike,
        u_des: ArrayLike,
        d: ArrayLike | None = None,
        center: ArrayLike | None = None,
        center_next: ArrayLike | None = None,
    ) -> FilterResult:
        """Filtered input for state ``x``, proposal ``u_des``, previewed disturbance ``d``."""
        t0 = time.perf_counter()
        m = self.B.shape[1]
        ud = np.clip(np.asarray(u_des, float).reshape(m), self.u_min, self.u_max)
        # A tiny back-off so that rounding of the QP solution stays inside the set.
        r = self.safe_rhs(x, d, center_next) - 1e-11
        # Proposal already safe: no QP needed (the QP's solution would be the proposal itself).
        if np.all(self.FB @ ud <= r):
            u, feasible = ud, True
        else:
            bu = np.concatenate([self.u_max, r])
            bl = np.concatenate([self.u_min, np.full(r.size, -1e30)])
            z, _, flag, _ = self._daqp.solve(
                self._H, -ud, self._A_qp, bu, bl, self._sense.copy(), primal_tol=1e-12
            )
            feasible = flag > 0
            if feasible:
                u = np.clip(np.asarray(z, float), self.u_min, self.u_max)
            elif self.K is not None:
                c = 0.0 if center is None else np.asarray(center, float)
                u = np.clip(self.K @ (np.asarray(x, float) - c), self.u_min, self.u_max)
            else:
                u = ud
        intervened = bool(np.any(np.abs(u - np.asarray(u_des, float).reshape(m)) > self.tol))
        dt = time.perf_counter() - t0
        self.n_steps += 1
        self.n_interventions += int(intervened)
        self.n_infeasible += int(not feasible)
        self._times.append(dt)
        return FilterResult(u=u, intervened=intervened, feasible=feasible, time_s=dt)

    # ------------------------------------------------------------------ bookkeeping
    def reset_stats(self) -> None:
        self.n_steps = 0
        self.n_interventions = 0
        self.n_infeasible = 0
        self._times: list[float] = []

    def stats(self) -> dict[str, float]:
        """Steps, interventions, intervention rate, infeasible QPs, filter time p50/p99 (ms)."""
        t = np.asarray(self._times) * 1e3
        out = {
            "filter_steps": float(self.n_steps),
            "filter_interventions": float(self.n_interventions),
            "filter_intervention_rate": (
                self.n_interventions / self.n_steps if self.n_steps else float("nan")
            ),
            "filter_infeasible": float(self.n_infeasible),
        }
        if t.size:
            out["filter_ms_p50"] = float(np.percentile(t, 50))
            out["filter_ms_p99"] = float(np.percentile(t, 99))
        return out


class PredictiveSafetyFilter(SafetyFilter):
    """Predictive form (Wabersich & Zeilinger 2018): keep an N-step plan that satisfies the
    stage constraints and ends in the invariant set, and apply the first input closest to the
    proposal::

        min_u  |u_0 - u_des|² + ρ Σ_{k>=1} |u_k|²
        s.t.   x_{k+1} = A x_k + B u_k + E d_k,  |C x_k| <= y_k (k = 1..N),  |u_k| <= ū_k,
               F (x_N - M d_N) <= g

    (symmetric box rows; ``d`` the previewed disturbance, ``M d_N`` the terminal centre).  It
    sees disturbance changes N steps ahead (e.g. curvature jumps) where the one-step form sees
    one.  Recursive feasibility follows from the terminal set's robust invariance exactly as for
    the MPC; ρ > 0 (default 1e-6) only makes the QP strictly convex.  One DAQP QP of N
    variables per step; the proposal is returned unchanged when it is safe (then the QP's
    solution has u_0 = u_des and the check costs one QP too, so it is always solved).

    Args:
        A, B, E: model (n, n), (n, 1), (n, p).
        C: (q, n) constrained outputs; y_max: (N, q) per-step half-widths (inf: no row).
        u_max: (N,) per-step input half-widths.
        F, g: terminal set rows; M: (n, p) terminal-centre map.
        K: fallback gain ``u = sat(K (x - M d_0))`` if the QP is infeasible.
        backup: optional ``backup(x, d_preview) -> u`` (e.g. the soft-constrained MPC) that
            acts whenever the QP with the terminal set is infeasible (outside the guarantee's
            assumptions: a curvature jump entering the preview).  Without a backup the terminal
            rows are dropped for that step (N-step safety only), then the gain K is used.
            ``stats()["filter_terminal_relaxed"]`` counts these steps.
    """

    def __init__(
        self,
        A: ArrayLike,
        B: ArrayLike,
        E: ArrayLike,
        C: ArrayLike,
        y_max: ArrayLike,
        u_max: ArrayLike,
        F: ArrayLike,
        g: ArrayLike,
        M: ArrayLike,
        K: ArrayLike | None = None,
        rho: float = 1e-6,
        tol: float = 1e-9,
        backup: Any = None,
    ) -> None:
        import daqp

        self.backup = backup
        self._daqp = daqp
        A = np.asarray(A, float)
        B = np.asarray(B, float).reshape(A.shape[0], 1)
        E = np.asarray(E, float).reshape(A.shape[0], -1)
        C = np.atleast_2d(np.asarray(C, float))
        y_max = np.atleast_2d(np.asarray(y_max, float))
        u_max = np.asarray(u_max, float).reshape(-1)
        N, n, p = u_max.size, A.shape[0], E.shape[1]
        if y_max.shape != (N, C.shape[0]):
            raise ValueError(f"y_max must have shape ({N}, {C.shape[0]}), got {y_max.shape}")
        self.A, self.B, self.E, self.N = A, B, E, N
        self.u_min, self.u_max = np.array([-u_max[0]]), np.array([u_max[0]])
        self.K = None if K is None else np.asarray(K, float).reshape(1, n)
        self.M = np.asarray(M, float).reshape(n, p)
        # DAQP returns u_0 within ~1e-8 of a safe proposal (ρ makes H ill-conditioned): a
        # change below 1e-6 of the input range is not an intervention.
        self.tol = max(tol, 1e-6 * float(u_max[0]))
        Phi = [np.eye(n)]
        for _ in range(N):
            Phi.append(A @ Phi[-1])
        G = np.zeros((N + 1, n, N))  # x_k = Phi_k x0 + G_k u + D_k d
        D = np.zeros((N + 1, n, N * p))
        for k in range(1, N + 1):
            for i in range(k):
                G[k, :, i] = Phi[k - 1 - i] @ B[:, 0]
                D[k, :, i * p : (i + 1) * p] = Phi[k - 1 - i] @ E
        rows, lim, sx, sd = [], [], [], []
        for k in range(1, N + 1):
            fin = np.isfinite(y_max[k - 1])
            Ck = C[fin]
            for sgn in (1.0, -1.0):
                rows.append(sgn * Ck @ G[k])
                lim.append(y_max[k - 1][fin])
                sx.append(-sgn * Ck @ Phi[k])
                sd.append(-sgn * Ck @ D[k])
        F = np.asarray(F, float)
        g = np.asarray(g, float).reshape(-1)
        rows.append(F @ G[N])
        lim.append(g)
        sx.append(-F @ Phi[N])
        # terminal centre M d_N enters with +F M d_N; d_N is appended as the last preview entry
        sd.append(np.hstack([-F @ D[N], F @ self.M]))
        width = N * p + p
        sd = [m if m.shape[1] == width else np.hstack([m, np.zeros((m.shape[0], p))]) for m in sd]
        self._n_term = F.shape[0]  # the terminal rows are the last ones
        self.n_relaxed = 0
        self._G = np.ascontiguousarray(np.vstack(rows))
        self._w0 = np.concatenate(lim)
        self._Wx = np.vstack(sx)
        self._Wd = np.vstack(sd)
        self._p = p
        self._H = np.diag(np.concatenate([[1.0], np.full(N - 1, rho)]))
        self._lo_u = -u_max
        self._hi_u = u_max
        self._sense = np.zeros(N + self._G.shape[0], dtype=np.int32)
        self.reset_stats()

    def filter_preview(self, x: ArrayLike, u_des: float, d_preview: ArrayLike) -> FilterResult:
        """Filtered input for state x, proposal u_des and preview d_0..d_N ((N+1, p) or (N+1,))."""
        t0 = time.perf_counter()
        x = np.asarray(x, float)
        d = np.asarray(d_preview, float).reshape(self.N + 1, self._p)
        ud = float(np.clip(u_des, self.u_min[0], self.u_max[0]))
        w = self._w0 + self._Wx @ x + self._Wd @ d.ravel() - 1e-11
        f = np.zeros(self.N)
        f[0] = -ud
        bu = np.concatenate([self._hi_u, w])
        bl = np.concatenate([self._lo_u, np.full(w.size, -1e30)])
        z, _, flag, _ = self._daqp.solve(
            self._H, f, self._G, bu, bl, self._sense.copy(), primal_tol=1e-12
        )
        feasible = flag > 0
        if not feasible and self.backup is None:
            # Outside the guarantee's assumptions (e.g. a curvature jump entering the preview
            # makes the terminal set unreachable for a few steps): keep the N-step constraints,
            # drop the terminal rows (what the soft MPC does), and count it.
            m = self._G.shape[0] - self._n_term
            z, _, flag2, _ = self._daqp.solve(
                self._H,
                f,
                self._G[:m],
                bu[: self.N + m],
                bl[: self.N + m],
                self._sense[: self.N + m].copy(),
                primal_tol=1e-12,
            )
            if flag2 > 0:
                self.n_relaxed += 1
                flag = flag2
        feasible = flag > 0
        if feasible:
            u0 = float(np.clip(z[0], self.u_min[0], self.u_max[0]))
        elif self.backup is not None:
            # the backup (e.g. the soft MPC) takes over while the terminal set is unreachable
            u0 = float(np.clip(self.backup(x, d), self.u_min[0], self.u_max[0]))
            self.n_relaxed += 1
        elif self.K is not None:
            u0 = float(np.clip((self.K @ (x - self.M @ d[0]))[0], self.u_min[0], self.u_max[0]))
        else:
            u0 = ud
        intervened = abs(u0 - float(u_des)) > self.tol
        dt = time.perf_counter() - t0
        self.n_steps += 1
        self.n_interventions += int(intervened)
        self.n_infeasible += int(not feasible)
        self._times.append(dt)
        return FilterResult(u=np.array([u0]), intervened=intervened, feasible=feasible, time_s=dt)

    def reset_stats(self) -> None:
        super().reset_stats()
        self.n_relaxed = 0

    def stats(self) -> dict[str, float]:
        out = super().stats()
        out["filter_terminal_relaxed"] = float(self.n_relaxed)
        return out


# --------------------------------------------------------------------------------------------
# LateralTracking-v0
# --------------------------------------------------------------------------------------------


class LateralFilterAdapter:
    """Binds a safety filter to ``LateralTracking-v0``: state from the observation, curvature
    from the env's preview, the action map ``a = δ̇ / delta_rate_max``, the moving centre x̄ γ.

    ``mode="predictive"`` (default): :class:`PredictiveSafetyFilter` with the MPC's horizon, tube
    tightenings and terminal set (sees curvature jumps N steps ahead).  ``mode="one-step"``:
    :class:`SafetyFilter` on the filter set (robust to curvature changes up to the rate bound
    and to the one-step mismatch; a curvature *jump* can leave it infeasible, then it falls back
    to the saturated LQ law).
    """

    def __init__(self, env: gym.Env, design: Any = None, mode: str = "predictive") -> None:
        from .baselines.lateral_guarantee import GuaranteeDesign, get_sets
        from .envs.lateral_tracking import OBS_INDEX

        u: Any = env.unwrapped  # a LateralTrackingEnv (its attributes are read below)
        self.env = u
        self.sets = get_sets(
            u.model.nominal, u.constraints, float(u.v_x), float(u.dt), design or GuaranteeDesign()
        )
        if self.sets.empty and self.sets.design.tube:
            import dataclasses

            # same fallback as the MPC: the linear-model design when the tube leaves no set
            self.sets = get_sets(
                u.model.nominal,
                u.constraints,
                float(u.v_x),
                float(u.dt),
                dataclasses.replace(self.sets.design, tube=False),
            )
        if self.sets.empty:
            raise ValueError(
                f"safety filter: no robust invariant set at v_x = {u.v_x:.4g} m/s with "
                f"gamma_max = {u.constraints.gamma_max:.4g} 1/m; lower the speed or gamma_max"
            )
        s = self.sets
        if mode not in ("predictive", "one-step"):
            raise ValueError(f"mode must be 'predictive' or 'one-step', got {mode!r}")
        self.mode = mode
        self._core: Any = None
        S = s.filter_set
        margin = (
            np.abs(S.A * s.eps[None, :]).sum(axis=1) if np.any(s.eps > 0) else np.zeros(S.n_facets)
        )
        self.filter: SafetyFilter
        if mode == "one-step":
            self.filter = SafetyFilter(
                s.A, s.B, S.A, S.b, [-s.u_max], [s.u_max], E=s.E, margin=margin, K=s.K
            )
        else:
            self.filter = PredictiveSafetyFilter(
                s.A,
                s.B,
                s.E,
                s.C_out,
                s.stage_y_max,
                s.stage_u_max,
                s.terminal.A,
                s.terminal.b,
                s.xbar[:, None],
                K=s.K,
                backup=self._mpc_backup,
            )
        self._one_step = S
        self.rate_max = float(u.delta_rate_max)
        self._idx = [OBS_INDEX[k] for k in ("e_y", "v_y", "e_psi", "yaw_rate", "delta")]

    def _mpc_backup(self, x: np.ndarray, d: np.ndarray) -> float:
        """The guaranteed MPC (soft constraints, never infeasible) as the filter's backup."""
        from .baselines.lateral_mpc import LateralMPCCore

        if self._core is None:
            self._core = LateralMPCCore(self.sets)
        return self._core.solve(x, np.asarray(d, float).reshape(-1), 0.0)

    def state_from_obs(self, obs: ArrayLike) -> np.ndarray:
        """The five model states from an observation (never the env's true state)."""
        return np.asarray(obs, float).reshape(-1)[self._idx]

    def filter_action(self, action: ArrayLike, obs: ArrayLike) -> FilterResult:
        """Filter a normalised action at the state in observation ``obs``."""
        x = self.state_from_obs(obs)
        u_des = np.asarray(action, float).reshape(1) * self.rate_max
        if isinstance(self.filter, PredictiveSafetyFilter):
            return self.filter.filter_preview(
                x, float(u_des[0]), self.env.preview(self.sets.design.N + 1)
            )
        g = self.env.preview(2)
        xbar = self.sets.xbar
        return self.filter.filter(x, u_des, d=g[0], center=xbar * g[0], center_next=xbar * g[1])

    def to_action(self, res: FilterResult) -> np.ndarray:
        return np.clip(res.u / self.rate_max, -1.0, 1.0).astype(np.float32)

    def inside(self, x: np.ndarray, gamma: float | None = None, tol: float = 1e-7) -> bool:
        """Whether state x is in the filter set centred at x̄ γ (γ: the current curvature)."""
        g = float(self.env.preview(1)[0]) if gamma is None else gamma
        S = self._one_step
        return bool(np.all(S.A @ (x - self.sets.xbar * g) <= S.b + tol))


def lateral_safety_filter(
    env: gym.Env, design: Any = None, mode: str = "predictive"
) -> LateralFilterAdapter:
    """The safety filter of ``LateralTracking-v0`` bound to ``env`` (see the module docstring)."""
    return LateralFilterAdapter(env, design, mode)


class SafetyFilterWrapper(gym.ActionWrapper):
    """Gymnasium wrapper: every action passes the safety filter before ``env.step``.

    ``info["safety_filter"]`` reports ``intervened``, ``feasible`` and the proposed action.
    """

    def __init__(
        self, env: gym.Env, adapter: LateralFilterAdapter | None = None, mode: str = "predictive"
    ) -> None:
        super().__init__(env)
        self.adapter = adapter or lateral_safety_filter(env, mode=mode)
        self._last: dict[str, Any] = {}
        self._obs: Any = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        self.adapter.filter.reset_stats()
        return obs, info

    def action(self, action):
        if self._obs is None:
            raise RuntimeError("SafetyFilterWrapper: reset() before step()")
        res = self.adapter.filter_action(action, self._obs)
        self._last = {
            "intervened": bool(res.intervened),
            "feasible": bool(res.feasible),
            "proposed": float(np.asarray(action, float).reshape(-1)[0]),
        }
        return self.adapter.to_action(res)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        self._obs = obs
        info = dict(info)
        info["safety_filter"] = dict(self._last)
        return obs, reward, terminated, truncated, info


class FilteredPolicy:
    """Any SB3-style policy (``predict``) with the safety filter applied to its action.

    ``reset(env)`` binds it to an env (as vehgym controllers are); ``stats()`` merges the inner
    policy's stats (if any) with the filter's intervention counts.
    """

    def __init__(
        self, policy: Any, name: str | None = None, design: Any = None, mode: str = "predictive"
    ) -> None:
        self.policy = policy
        self.name = name or f"{getattr(policy, 'name', 'policy')}+filter"
        self.design = design
        self.mode = mode
        self.adapter: LateralFilterAdapter | None = None

    def reset(self, env: gym.Env) -> None:
        if hasattr(self.policy, "reset"):
            self.policy.reset(env)
        self.adapter = lateral_safety_filter(env, self.design, self.mode)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if self.adapter is None:
            raise RuntimeError("FilteredPolicy.reset(env) must be called before predict")
        a, state = self.policy.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        res = self.adapter.filter_action(a, observation)
        return self.adapter.to_action(res), state

    def stats(self) -> dict[str, float]:
        s = dict(self.policy.stats()) if hasattr(self.policy, "stats") else {}
        if self.adapter is not None:
            s.update(self.adapter.filter.stats())
        return s

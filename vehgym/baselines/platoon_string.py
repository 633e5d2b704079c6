"""Longitudinal platoon controllers for ``Platoon-v0``'s string scenarios
(specs/platoon-string.md §2.3 and §3).

Every controller reads only the observation (each follower's spacing error, predecessor and
leader relative position/speed/acceleration, own speed and acceleration), the env's nominal
model (``env.unwrapped.model.nominal``: τ, footprint length, actuator limits) and its scenario
(spacing policy).  All act on the followers' acceleration commands; the leader's motion is the
scenario's.

| name | law | information |
|---|---|---|
| ``shladover`` | u = CX e + CV (v_L − v) + CVE (v_p − v) + CA (a_p − a) + CAF (a_L − a), Table 19.2 gains (spec §2.3.3–2.3.4) | predecessor + leader (communication) |
| ``pd-spacing`` | u = k_p e + k_d ė, constant spacing, ė = v_p − v (spec §3.2) | predecessor only (radar) |
| ``time-gap`` | u = (1/h)(ė + λ e_h), e_h the error to the gap L + h v (spec §3.4 [EXT]) | predecessor only (radar) |
| ``mpc`` | centralized MPC over the whole string on :class:`~vehgym.baselines.linear_mpc.LinearMPC` (DAQP) with every bumper gap >= g_min as a (soft, exact-penalty) constraint | every follower + leader |

**Shladover gains** (Table 19.2 repaired, spec §2.3.4): τ = 0.1 s (electric, base):
(CX, CVE, CV, CA, CAF) = (3.6, 0.9, 2.4, 0, 0); τ = 0.5 s (internal combustion): (18, 4.5, 12,
2, 2).  Both place the single-vehicle poles at {−3, −3, −4} (τ s³ + (1 + CA + CAF) s² +
(CVE + CV) s + CX ∝ (s + 3)²(s + 4)); ``gains="auto"`` (default) uses that pole placement for
the env's nominal τ, which *is* the table's base column at τ = 0.1 and its alternative column at
τ = 0.5, and interpolates the family in between (CX = 36 τ, CVE = 9 τ, CV = 24 τ,
CA = CAF = (10 τ − 1)/2) for the random family's τ.  ``gains="base"`` / ``"alt"`` force a column
(the "base gains with τ = 0.5" case of the spec is string unstable, ‖G‖∞ = 1.83).

**PD constant spacing** gains: k_p = 3.6 s⁻², k_d = 3.3 s⁻¹ [GUESS: the spec gives no values;
these are Table 19.2's CX and CVE + CV, i.e. the same single-vehicle poles as ``shladover`` —
so the difference is only the missing communication].  With ideal actuation
|G(jω)| > 1 for 0 < ω < √(2 k_p) (spec §3.2): string unstable for every k_p, k_d.

**Time gap** (spec §3.4 [EXT]): h = the scenario's time gap if it uses that policy, else 1 s;
λ = 0.5 s⁻¹ [GUESS, spec]; string stable for h >= 2τ.

**MPC** (design choice, the strong reference): state per follower i (d_i = X_L − X_i,
r_i = v_L − v_i, a_i) plus the leader speed v_L; ḋ_i = r_i, ṙ_i = a_L − a_i,
ȧ_i = (u_i − a_i)/τ with the leader acceleration a_L a measured disturbance (held at its current
value over the horizon unless ``leader_preview=True``, which reads the scenario's planned leader
profile through ``env.preview``: intention sharing).  ZOH at T_s = 0.1 s, H_p = 20 (2 s),
H_c = 4, re-solved at every env step.  Outputs: spacing errors (weight q_gap·T_s), speed errors
(q_speed·T_s) — the env's stage cost — and bumper gaps with the soft lower bound
g_min = 0.25 m; input bounds [u_min, u_max]; R_u = r_u T_s, R_Δu = r_jerk T_s/T_s²
(the jerk term).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from .base import Controller
from .linear_mpc import LinearModel, LinearMPC, MPCConfig, discretize

__all__ = [
    "SHLADOVER_GAINS",
    "shladover_gains",
    "ShladoverController",
    "PDSpacingController",
    "TimeGapController",
    "PlatoonMPC",
    "register",
]

ENV_ID = "Platoon-v0"

#: Table 19.2 (repaired, spec §2.3.4): (CX, CVE, CV, CA, CAF) per model.
SHLADOVER_GAINS = {
    "base": (3.6, 0.9, 2.4, 0.0, 0.0),  # τ = 0.1 s, Fig. 19.9
    "alt": (18.0, 4.5, 12.0, 2.0, 2.0),  # τ = 0.5 s, Fig. 19.10
}


def shladover_gains(tau: float) -> tuple[float, float, float, float, float]:
    """Gains placing the single-vehicle poles at {−3, −3, −4} for lag τ (= Table 19.2 at 0.1, 0.5)."""
    ca = (10.0 * tau - 1.0) / 2.0
    return (36.0 * tau, 9.0 * tau, 24.0 * tau, ca, ca)


class _StringController(Controller):
    """Gathers each follower's observation fields as vectors (index arrays built at reset)."""

    env_ids = (ENV_ID,)
    needs_reset_env = True  # gains, policy and model come from the episode's scenario
    scenario_kinds = ("string",)  # evaluate.py skips these on the formation scenarios

    _FIELDS = (
        "gap_error",
        "pred_dx",
        "pred_dv",
        "pred_a",
        "lead_dx",
        "lead_dv",
        "lead_a",
        "v",
        "a",
    )

    def reset(self, env: Any) -> None:
        super().reset(env)
        e = self.env
        if e.scenario is None:
            raise RuntimeError(f"{type(self).__name__}: reset the env before the controller")
        if e.scenario.kind != "string":
            raise ValueError(
                f"{type(self).__name__} controls the string scenarios (longitudinal only); "
                f"got a {e.scenario.kind} scenario"
            )
        self._idx = {
            f: np.array([e.obs_index[f"{f}_{i}"] for i in e.controlled]) for f in self._FIELDS
        }

    def _get(self, obs: np.ndarray, field: str) -> np.ndarray:
        return obs[self._idx[field]].astype(float)

    def _action(self, u: np.ndarray) -> np.ndarray:
        return self.env.action_from_physical(u)


class ShladoverController(_StringController):
    """Shladover's 5-gain vehicle-follower law with predecessor and leader feedback (Table 19.2)."""

    name = "shladover"

    def __init__(self, gains: Literal["auto", "base", "alt"] | tuple = "auto") -> None:
        super().__init__()
        self.gains_spec = gains
        self.gains: tuple[float, ...] = ()

    def reset(self, env: Any) -> None:
        super().reset(env)
        if isinstance(self.gains_spec, str):
            if self.gains_spec == "auto":
                self.gains = shladover_gains(self.env.model.nominal.tau)
            elif self.gains_spec in SHLADOVER_GAINS:
                self.gains = SHLADOVER_GAINS[self.gains_spec]
            else:
                raise ValueError(
                    f"gains must be 'auto', 'base', 'alt' or a 5-tuple, got {self.gains_spec!r}"
                )
        else:
            if len(self.gains_spec) != 5:
                raise ValueError("gains must be (CX, CVE, CV, CA, CAF)")
            self.gains = tuple(float(g) for g in self.gains_spec)

    def act(self, obs: np.ndarray) -> np.ndarray:
        cx, cve, cv, ca, caf = self.gains
        a = self._get(obs, "a")
        u = (
            cx * self._get(obs, "gap_error")
            + cv * self._get(obs, "lead_dv")
            + cve * self._get(obs, "pred_dv")
            + ca * (self._get(obs, "pred_a") - a)
            + caf * (self._get(obs, "lead_a") - a)
        )
        return self._action(u)


class PDSpacingController(_StringController):
    """Constant-spacing PD on the predecessor gap, no communication (spec §3.2)."""

    name = "pd-spacing"

    def __init__(self, kp: float = 3.6, kd: float = 3.3) -> None:
        super().__init__()
        if not (kp > 0 and kd > 0):
            raise ValueError("kp and kd must be > 0")
        self.kp, self.kd = float(kp), float(kd)

    def act(self, obs: np.ndarray) -> np.ndarray:
        # The env's gap_error is against its policy; a constant-spacing PD regulates to L only.
        e = self._get(obs, "pred_dx") - self._dist
        return self._action(self.kp * e + self.kd * self._get(obs, "pred_dv"))

    def reset(self, env: Any) -> None:
        super().reset(env)
        e = self.env
        self._dist = e.model.nominal.length + e.scenario.standstill_gap


class TimeGapController(_StringController):
    """Autonomous constant-time-headway law u = (1/h)(ė + λ e_h) (spec §3.4 [EXT])."""

    name = "time-gap"

    def __init__(self, h: float | None = None, lam: float = 0.5, h_default: float = 1.0) -> None:
        super().__init__()
        if not lam > 0 or (h is not None and not h > 0) or not h_default > 0:
            raise ValueError("h and lam must be > 0")
        self.h_fixed, self.lam, self.h_default = h, float(lam), float(h_default)

    def reset(self, env: Any) -> None:
        super().reset(env)
        sc = self.env.scenario
        if self.h_fixed is not None:
            self.h = float(self.h_fixed)
        else:
            self.h = sc.time_gap if sc.spacing == "timegap" and sc.time_gap > 0 else self.h_default
        self._L = self.env.model.nominal.length + sc.standstill_gap

    def act(self, obs: np.ndarray) -> np.ndarray:
        v = self._get(obs, "v")
        e_h = self._get(obs, "pred_dx") - (self._L + self.h * v)
        return self._action((self._get(obs, "pred_dv") + self.lam * e_h) / self.h)


class PlatoonMPC(_StringController):
    """Centralized linear MPC over the whole string with collision-free gap constraints."""

    name = "mpc"

    def __init__(
        self,
        Ts: float = 0.1,
        Hp: int = 20,
        Hc: int = 4,
        g_min: float = 0.25,
        leader_preview: bool = False,
        backend: Literal["daqp", "osqp"] = "daqp",
    ) -> None:
        super().__init__()
        self.Ts, self.Hp, self.Hc, self.g_min = float(Ts), int(Hp), int(Hc), float(g_min)
        self.leader_preview = bool(leader_preview)
        self.backend = backend
        self._key: tuple | None = None
        self.mpc: LinearMPC | None = None

    def _build(self) -> None:
        e = self.env
        p = e.model.nominal
        sc = e.scenario
        n = e.n_controlled
        tau = p.tau
        h = sc.time_gap if sc.spacing == "timegap" else 0.0
        nx = 3 * n + 1  # (d_i, r_i, a_i) per follower, then v_L
        Ac = np.zeros((nx, nx))
        Bc = np.zeros((nx, n))
        Bdc = np.zeros((nx, 1))
        for i in range(n):
            j = 3 * i
            Ac[j, j + 1] = 1.0  # d' = r
            Ac[j + 1, j + 2] = -1.0  # r' = a_L - a
            Bdc[j + 1, 0] = 1.0
            Ac[j + 2, j + 2] = -1.0 / tau  # a' = (u - a)/tau
            Bc[j + 2, i] = 1.0 / tau
        Bdc[nx - 1, 0] = 1.0  # v_L' = a_L
        A, B, Bd = discretize(Ac, Bc, Bdc, self.Ts)
        # outputs: spacing errors (n), speed errors v_i - v_L = -r_i (n), bumper gaps (n)
        C = np.zeros((3 * n, nx))
        for i in range(n):
            j = 3 * i
            # centre distance to the predecessor: d_i - d_{i-1} (d_0 = 0 for the leader)
            C[i, j] = 1.0
            if i > 0:
                C[i, j - 3] = -1.0
            C[2 * n + i] = C[i]
            # spacing error + const: d_i - d_{i-1} - h v_i, v_i = v_L - r_i
            C[i, nx - 1] = -h
            C[i, j + 1] = h
            C[n + i, j + 1] = -1.0
        w = e.cost
        Ts = self.Ts
        Q = np.concatenate([np.full(n, w.q_gap * Ts), np.full(n, w.q_speed * Ts), np.zeros(n)])
        big = 1e9
        y_min = np.concatenate([np.full(2 * n, -np.inf), np.full(n, p.length + self.g_min)])
        cfg = MPCConfig(
            Hp=self.Hp,
            Hc=self.Hc,
            Q=Q,
            R_du=np.full(n, max(w.r_jerk * Ts / Ts**2, 1e-6)),
            R_u=np.full(n, w.r_u * Ts),
            u_min=np.full(n, p.u_min),
            u_max=np.full(n, p.u_max),
            y_min=y_min,
            y_max=np.full(3 * n, big),
            slack_l1=1e4,
            slack_l2=1e2,
            backend=self.backend,
        )
        self.mpc = LinearMPC(LinearModel(A=A, B=B, C=C, Bd=Bd), cfg)
        self._const = p.length + sc.standstill_gap  # reference of the spacing outputs
        ref = np.zeros((self.Hp, 3 * n))
        ref[:, :n] = self._const
        self._ref = ref
        self._n = n

    def reset(self, env: Any) -> None:
        super().reset(env)
        e = self.env
        sc = e.scenario
        key = (e.n_controlled, e.model.nominal, sc.spacing, sc.time_gap, sc.standstill_gap, e.cost)
        if key != self._key or self.mpc is None:
            self._build()
            self._key = key
        assert self.mpc is not None
        self.mpc.reset()
        self._u_prev = np.zeros(self._n)
        self._steps_per_sample = max(1, int(round(self.Ts / e.dt)))

    def act(self, obs: np.ndarray) -> np.ndarray:
        assert self.mpc is not None
        n = self._n
        x0 = np.empty(3 * n + 1)
        x0[0::3][:n] = self._get(obs, "lead_dx")
        x0[1::3][:n] = self._get(obs, "lead_dv")
        x0[2::3][:n] = self._get(obs, "a")
        x0[-1] = float(self._get(obs, "v")[0] + self._get(obs, "lead_dv")[0])
        if self.leader_preview:
            pv = self.env.preview(self.Hp * self._steps_per_sample)
            a_l = pv["a"][:: self._steps_per_sample][: self.Hp]
        else:
            a_l = np.full(self.Hp, float(self._get(obs, "lead_a")[0]))
        sol = self.mpc.solve(x0, self._u_prev, self._ref, d_preview=a_l[:, None])
        u = np.asarray(sol.u0, dtype=float)
        self._u_prev = u
        return self._action(u)

    def stats(self) -> dict[str, float]:
        out = super().stats()
        if self.mpc is not None:
            for k, v in self.mpc.stats().items():
                if isinstance(v, (int, float)) and math.isfinite(float(v)):
                    out[f"mpc_{k}"] = float(v)
        return out


def register() -> None:
    """Register the string controllers for Platoon-v0 in the baselines registry."""
    from . import register_controller

    register_controller(ENV_ID, "shladover", ShladoverController)
    register_controller(ENV_ID, "pd-spacing", PDSpacingController)
    register_controller(ENV_ID, "time-gap", TimeGapController)
    register_controller(ENV_ID, "mpc", PlatoonMPC)

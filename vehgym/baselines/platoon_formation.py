"""Platoon-v0 formation controllers ``flocking`` (Controller II) and ``flocking-stable``
(Controller I): the formation paper's hierarchical DPFC (specs/platoon-formation.md §1, Fig. 3).

Per env step (dt = T = 0.05 s in the ``"formation"`` scenarios):

1. **Signals II** (Fig. 3) from the observation only (DESIGN: a controller never reads the true
   state): each vehicle's position relative to the virtual navigational target
   (X_i − X_L = −``lead_dx_i``), lane offset ``y_i`` (Y of the target lane = 0), heading
   ``psi_i``, speed ``v_i``, yaw rate ``yaw_rate_i``, lateral velocity ``v_y_i``.
2. **Planner** (:class:`~vehgym.baselines.flocking.FlockingPlanner`): the MOF references
   v_x*, γ* over the N_t = 4 roll-out (signals III).  Predecessor links (Fig. 3's i/i−1 V2V
   link): the order by X at the first step (spec §6 [GUESS]: order by initial X), fixed for
   the episode.
3. **Tracking MPC** per vehicle (:class:`~vehgym.baselines.formation_mpc.TrackingMPC`, H_p = 4,
   H_c = 2, §4.5) on the env's nominal plant model → [u_accel, δ] (signals IV), mapped to the
   normalised action by the env's documented map (``action_from_physical``).

The MPC's powertrain state a_p is not observed (the observation has v̇_x); the controller keeps
the exact discrete lag of its own applied commands, a_p ← a_p + (1 − e^(−dt/τ))(u − a_p) with
the nominal τ (the plant's powertrain is that lag; it starts at the observed v̇_x).

Both controllers share everything but the planner's gains: Controller II uses the fixed
:data:`~vehgym.baselines.flocking.CONTROLLER_II_GAINS`, Controller I runs Algorithm 1 (gains
re-optimised against the stability boundaries); "the tracking control levels in the two
controllers are identical" (paper, spec §1).

:func:`rollout_formation` runs one episode and returns the arrays the Table 2 metrics
(:func:`~vehgym.baselines.flocking.formation_metrics`) and the figures
(:mod:`vehgym.plots.platoon_formation`) use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .base import Controller
from .flocking import FlockingParams, FlockingPlanner
from .formation_mpc import FormationMPCDesign, TrackingMPC

__all__ = [
    "FlockingFormationController",
    "make_flocking",
    "make_flocking_stable",
    "FormationRollout",
    "rollout_formation",
]

ENV_ID = "Platoon-v0"


class FlockingFormationController(Controller):
    """MOF planner + per-vehicle tracking MPC for Platoon-v0's formation scenarios.

    Args:
        stable: True = Controller I (``flocking-stable``), False = Controller II (``flocking``).
        planner_kwargs: extra :class:`FlockingPlanner` arguments (e.g. ``seed``).
        mpc_design: :class:`FormationMPCDesign` of the tracking MPCs.
    """

    env_ids = (ENV_ID,)
    needs_reset_env = True
    #: scenario kinds this design acts on (evaluate.py skips the others)
    scenario_kinds = ("formation",)

    def __init__(
        self,
        stable: bool,
        planner_kwargs: dict[str, Any] | None = None,
        mpc_design: FormationMPCDesign | None = None,
    ) -> None:
        super().__init__()
        self.stable = stable
        self.name = "flocking-stable" if stable else "flocking"
        self.planner_kwargs = dict(planner_kwargs or {})
        self.mpc_design = mpc_design
        self.planner: FlockingPlanner | None = None
        self.mpcs: list[TrackingMPC] = []
        self._u = np.zeros((0, 2))
        self._ap = np.zeros(0)
        self._started = False
        self.last_plan: Any = None

    def reset(self, env: Any) -> None:
        super().reset(env)
        u = self.env
        sc = u.scenario
        if sc is None or getattr(sc, "kind", None) != "formation":
            raise ValueError(
                f"controller {self.name!r} drives the formation scenarios of {ENV_ID} "
                f"(scenario='formation' or 'formation-random'), got "
                f"{getattr(sc, 'name', sc)!r}"
            )
        p = u.model.nominal
        dt = float(u.dt)
        params = FlockingParams(
            T=dt,
            d=float(sc.centre_spacing),
            v_d=float(sc.v_ref),
            y_lane=0.0,  # observations are lane offsets from the target lane
            g=p.g,
            mu=p.mu,
            l_f=p.l_f,
            l_r=p.l_r,
            h_g=p.h_g,
        )
        self.planner = FlockingPlanner(params=params, stable=self.stable, **self.planner_kwargs)
        design = self.mpc_design or FormationMPCDesign()
        if abs(design.T - dt) > 1e-12:
            design = FormationMPCDesign(**{**design.__dict__, "T": dt})
        n = int(u.n_controlled)
        self.mpcs = [TrackingMPC(u.model, design) for _ in range(n)]
        self._n = n
        self._u = np.zeros((n, 2))
        self._ap = np.zeros(n)
        self._lag = 1.0 - math.exp(-dt / p.tau)
        self._started = False
        idx = u.obs_index
        self._ix = {
            key: np.array([idx[f"{key}_{i}"] for i in u.controlled], dtype=np.intp)
            for key in ("lead_dx", "y", "psi", "v", "yaw_rate", "v_y", "a", "u_prev", "delta_prev")
        }

    def _signals(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {k: obs[ix] for k, ix in self._ix.items()}

    def act(self, obs: np.ndarray) -> np.ndarray:
        assert self.planner is not None
        s = self._signals(obs)
        X = -s["lead_dx"]  # X_i − X_L (the planner needs relative positions only)
        if not self._started:
            order = np.argsort(-X, kind="stable")
            pred = np.full(self._n, -1, dtype=np.int64)
            pred[order[1:]] = order[:-1]
            self.planner.reset(self._n, pred)
            self._u[:, 0] = s["u_prev"]
            self._u[:, 1] = s["delta_prev"]
            self._ap = s["a"].copy()
            for m in self.mpcs:
                m.reset()
            self._started = True
        plan = self.planner.plan(X, s["y"], s["psi"], s["v"], s["yaw_rate"])
        self.last_plan = plan
        u_new = np.empty_like(self._u)
        for i, mpc in enumerate(self.mpcs):
            x = np.array([s["v"][i], s["v_y"][i], s["yaw_rate"][i], self._ap[i], self._u[i, 1]])
            u_new[i] = mpc.step(x, self._u[i], plan.v_ref[i], plan.yaw_ref[i])
        umin, umax = self.env.u_limits
        u_new[:, 0] = np.clip(u_new[:, 0], umin, umax)
        u_new[:, 1] = np.clip(u_new[:, 1], -self.env.delta_max, self.env.delta_max)
        # the powertrain lag over the coming step, with the command the plant will apply
        self._ap = self._ap + self._lag * (u_new[:, 0] - self._ap)
        self._u = u_new
        return self.env.action_from_physical(u_new[:, 0], u_new[:, 1])

    def stats(self) -> dict[str, float]:
        out = super().stats()
        out["mpc_fallbacks"] = float(sum(m.n_fallback for m in self.mpcs))
        out["mpc_builds"] = float(sum(m.n_builds for m in self.mpcs))
        if self.planner is not None:
            out["gain_optimizations"] = float(self.planner.n_optimizations)
            out["reference_saturations"] = float(self.planner.n_saturated)
        return out


def make_flocking() -> FlockingFormationController:
    """Controller II: fixed-gain MOF + tracking MPC (spec §4.4)."""
    return FlockingFormationController(stable=False)


def make_flocking_stable() -> FlockingFormationController:
    """Controller I: MOF with Algorithm 1 gain re-optimisation + tracking MPC (spec §4.3)."""
    return FlockingFormationController(stable=True)


# --------------------------------------------------------------------------------------------
# one formation episode, recorded for Table 2 and Figs. 6–9
# --------------------------------------------------------------------------------------------


@dataclass
class FormationRollout:
    """Arrays (T, n) on time t (T,) of one formation episode (true plant states, for scoring;
    Y relative to the target lane's centre)."""

    t: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    psi: np.ndarray
    v: np.ndarray
    yaw: np.ndarray
    v_ref: np.ndarray  # v_x* issued for that instant (row 0: the initial speed)
    collided: bool
    terminated: bool
    controller_stats: dict[str, float] = field(default_factory=dict)
    infos: list[dict[str, float]] = field(default_factory=list)


def rollout_formation(env: Any, controller: Any, seed: int = 0) -> FormationRollout:
    """Run one episode of ``env`` (a formation scenario) with a formation controller.

    The trajectory is read from the env's true state for scoring only (the controller sees the
    observation).  ``v_ref`` row k is the v_x* the planner issued at step k − 1 for step k.
    """
    obs, _ = env.reset(seed=seed)
    controller.reset(env)
    u = env.unwrapped
    rows = [u.state.copy()]
    vref = [u.state[:, 3].copy()]
    infos = []
    collided = terminated = False
    while True:
        action, _ = controller.predict(obs)
        vref.append(controller.last_plan.v_ref[:, 0].copy())
        obs, _r, terminated, truncated, info = env.step(action)
        rows.append(u.state.copy())
        infos.append(info)
        collided = collided or bool(info.get("collision", 0.0))
        if terminated or truncated:
            break
    S = np.array(rows)
    t = np.arange(S.shape[0]) * float(u.dt)
    return FormationRollout(
        t=t,
        X=S[:, :, 0],
        Y=S[:, :, 1] - float(getattr(u.scenario, "target_lane_y", 0.0)),
        psi=S[:, :, 2],
        v=S[:, :, 3],
        yaw=S[:, :, 5],
        v_ref=np.array(vref),
        collided=collided,
        terminated=bool(terminated),
        controller_stats=controller.stats(),
        infos=infos,
    )

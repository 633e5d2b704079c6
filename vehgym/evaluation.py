"""Rollouts and the shared metrics: one code path scores every policy (controllers and SB3 agents).

A policy is anything with SB3's ``predict(obs, state, episode_start, deterministic)``; a
:class:`~vehgym.baselines.base.Controller` is additionally ``reset(env)`` before each episode.
Metrics per episode come from the env's :class:`MetricSpec` (which ``info`` keys are the
tracking error, the safety indicator, the failures and the efforts); over seeds they are
summarized as the mean with a 95 % Student-t confidence interval and the CVaR of the worst 10 %.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = [
    "MetricSpec",
    "METRIC_SPECS",
    "Episode",
    "rollout",
    "evaluate",
    "summarize",
    "mean_ci",
    "cvar",
]


@dataclass(frozen=True)
class MetricSpec:
    """Which ``info`` entries an env's metrics read (all plain floats in ``info``)."""

    tracking: str  # signed tracking error (unit in tracking_unit)
    tracking_unit: str
    safety: str  # safety indicator whose |peak| is reported
    safety_limit: float  # |safety| above this counts as violation time
    failures: tuple[str, ...]  # info flags that explain `terminated`
    efforts: tuple[str, ...]  # inputs whose RMS is reported
    settle_window_s: float = 3.0  # final window for the "final max error" metric
    limits: tuple[tuple[str, str], ...] = ()  # (signal, limit) pairs: time with |signal| > limit
    plots: tuple[tuple[str, tuple[str, ...], str, float], ...] = ()  # (title, keys, unit, scale)
    # True where `terminated` is the goal (WheelSlip-v0: the vehicle stopped); "failure" is then
    # any of the `failures` flags instead of `terminated`.
    terminal_success: bool = False
    finals: tuple[str, ...] = ()  # info keys reported at their last value (NaN if never set)


METRIC_SPECS: dict[str, MetricSpec] = {
    "TruckRollover-v0": MetricSpec(
        tracking="lateral_error",
        tracking_unit="m",
        safety="ltr",
        safety_limit=1.0,
        failures=("rollover", "road_departure", "stalled"),
        efforts=("delta_r", "brake_torque_rl", "brake_torque_rr"),
        limits=(("yaw_rate", "yaw_rate_limit"),),
        plots=(
            ("lateral position Y, Y_ref [m]", ("y", "y_ref"), "m", 1.0),
            ("load transfer ratio LTR [-]", ("ltr",), "-", 1.0),
            ("yaw rate [rad/s] (dotted: ±μg/v_x)", ("yaw_rate",), "rad/s", 1.0),
            ("lateral acceleration [m/s²]", ("a_y",), "m/s²", 1.0),
            ("rear steer δ_r [deg]", ("delta_r",), "deg", 180.0 / math.pi),
            ("rear brake torque [kN m]", ("brake_torque_rl", "brake_torque_rr"), "kN m", 1e-3),
        ),
    ),
    "WheelSlip-v0": MetricSpec(
        tracking="slip_error",
        tracking_unit="slip",
        safety="slip",
        safety_limit=0.95,  # vehgym.envs.wheel_slip.LOCK_SLIP: time above it = time locked
        failures=("wheel_locked",),
        efforts=("brake_torque",),
        settle_window_s=1.0,
        terminal_success=True,
        finals=(
            "stopping_distance",
            "stopping_time",
            "distance_ratio",
            "ideal_distance",
            "locked_distance",
        ),
        plots=(
            ("speed u and wheel speed R_e ω [m/s]", ("speed", "wheel_speed_linear"), "m/s", 1.0),
            ("slip λ [-]", ("slip", "slip_ref"), "-", 1.0),
            (
                "brake torque applied / driver demand [kN m]",
                ("brake_torque", "driver_torque"),
                "kN m",
                1e-3,
            ),
            ("distance travelled [m]", ("distance",), "m", 1.0),
        ),
    ),
    # LateralTracking-v0 (issue 9): the safety indicator is the largest |x_i| / bound_i over the
    # §2.6 state box, so its violation time is the time spent outside X; each bound is also
    # timed on its own (limits), with a_y the exact lateral acceleration v̇_y + v_x ψ̇.
    "LateralTracking-v0": MetricSpec(
        tracking="e_y",
        tracking_unit="m",
        safety="max_constraint_ratio",
        safety_limit=1.0 + 1e-12,
        failures=("off_track", "spin"),
        efforts=("delta_rate", "delta"),
        limits=(
            ("e_y", "e_y_bound"),
            ("v_y", "v_y_bound"),
            ("e_psi", "e_psi_bound"),
            ("yaw_rate", "yaw_rate_bound"),
            ("delta", "delta_bound"),
            ("a_y", "a_y_bound"),
        ),
        plots=(
            ("lateral error e_y [m]", ("e_y",), "m", 1.0),
            ("heading error e_ψ [deg]", ("e_psi",), "deg", 180.0 / math.pi),
            ("yaw rate ψ̇ [rad/s]", ("yaw_rate",), "rad/s", 1.0),
            ("largest |x_i| / bound_i [-]", ("max_constraint_ratio",), "-", 1.0),
            ("steering angle δ [deg]", ("delta",), "deg", 180.0 / math.pi),
            ("steering rate δ̇ [rad/s]", ("delta_rate",), "rad/s", 1.0),
        ),
    ),
    # Platoon-v0 (issue 10): spacing errors of the followers (string scenarios), gaps, collisions.
    # The per-vehicle plot keys are those of the default N = 6 (leader + 5 followers).
    "Platoon-v0": MetricSpec(
        tracking="spacing_error_max",
        tracking_unit="m",
        safety="inverse_ttc_max",  # closing speed / bumper gap, 1/s
        safety_limit=0.5,  # time to collision below 2 s
        failures=("collision", "road_departure"),
        efforts=("effort",),
        finals=("min_gap_episode",),
        plots=(
            ("spacing error e_i [m]", tuple(f"spacing_error_{i}" for i in range(1, 6)), "m", 1.0),
            ("speed v_i [m/s]", tuple(f"speed_{i}" for i in range(6)), "m/s", 1.0),
            ("acceleration a_i [m/s²]", tuple(f"accel_{i}" for i in range(6)), "m/s²", 1.0),
            ("bumper gap (minimum) [m]", ("min_gap",), "m", 1.0),
        ),
    ),
}


@dataclass
class Episode:
    """One rollout: the per-step trajectory (info keys, actions, rewards) and its metrics."""

    policy: str
    seed: int | None
    scenario: str
    trajectory: dict[str, np.ndarray]
    metrics: dict[str, float]
    controller_stats: dict[str, float] = field(default_factory=dict)


def _env_id(env: gym.Env) -> str:
    spec = env.unwrapped.spec
    if spec is None:
        raise ValueError("evaluation needs an env made with gym.make (its spec names the metrics)")
    return spec.id


def episode_metrics(
    traj: Mapping[str, np.ndarray], spec: MetricSpec, dt: float, terminated: bool
) -> dict[str, float]:
    """The shared metrics of one episode from its trajectory (see :class:`MetricSpec`)."""
    e = np.asarray(traj[spec.tracking], float)
    s = np.abs(np.asarray(traj[spec.safety], float))
    t = np.asarray(traj["t"], float)
    window = t >= t[-1] - spec.settle_window_s if t.size else np.zeros(0, bool)
    m = {
        "return": float(np.sum(traj["reward"])),
        "steps": float(e.size),
        "duration_s": float(e.size * dt),
        # Where terminating is the goal (a stop), failing is a failure flag or never getting there.
        "failure": float(terminated)
        if not spec.terminal_success
        else float(
            not terminated
            or any(np.any(np.asarray(traj[f]) > 0) for f in spec.failures if f in traj)
        ),
        f"tracking_rmse_{spec.tracking_unit}": float(np.sqrt(np.mean(e**2)))
        if e.size
        else math.nan,
        f"tracking_max_{spec.tracking_unit}": float(np.max(np.abs(e))) if e.size else math.nan,
        f"final_max_error_{spec.tracking_unit}": float(np.max(np.abs(e[window])))
        if e.size
        else math.nan,
        f"{spec.safety}_peak": float(np.max(s)) if s.size else math.nan,
        f"{spec.safety}_violation_s": float(np.count_nonzero(s >= spec.safety_limit) * dt),
    }
    for flag in spec.failures:
        m[flag] = float(np.any(np.asarray(traj[flag]) > 0))
    for sig, lim in spec.limits:
        over = np.abs(np.asarray(traj[sig])) > np.asarray(traj[lim])
        m[f"{sig}_over_limit_s"] = float(np.count_nonzero(over) * dt)
    for key in spec.finals:
        vals = traj.get(key)
        m[key] = float(vals[-1]) if vals is not None and len(vals) else math.nan
    for u in spec.efforts:
        m[f"{u}_rms"] = float(np.sqrt(np.mean(np.asarray(traj[u], float) ** 2)))
    ct = np.asarray(traj["controller_time_s"]) * 1e3
    m["controller_ms_p50"] = float(np.percentile(ct, 50))
    m["controller_ms_p99"] = float(np.percentile(ct, 99))
    return m


def rollout(
    env: gym.Env,
    policy: Any,
    *,
    seed: int | None = None,
    options: dict | None = None,
    policy_name: str = "policy",
    deterministic: bool = True,
) -> Episode:
    """Run one episode of ``policy`` on ``env``; every policy goes through this function."""
    spec = METRIC_SPECS[_env_id(env)]
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset") and callable(policy.reset):
        policy.reset(env)
    rows: dict[str, list] = {}
    state, episode_start = None, np.ones((1,), dtype=bool)
    terminated = truncated = False
    while not (terminated or truncated):
        t0 = time.perf_counter()
        action, state = policy.predict(
            obs, state=state, episode_start=episode_start, deterministic=deterministic
        )
        elapsed = time.perf_counter() - t0
        episode_start = np.zeros((1,), dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        rows.setdefault("reward", []).append(float(reward))
        rows.setdefault("controller_time_s", []).append(elapsed)
        for k, v in info.items():
            if isinstance(v, (int, float, np.floating, np.integer)):
                rows.setdefault(k, []).append(float(v))
        for j, a in enumerate(np.ravel(action)):
            rows.setdefault(f"action_{j}", []).append(float(a))
    traj = {k: np.asarray(v) for k, v in rows.items()}
    base: Any = env.unwrapped  # every vehgym env has a control period `dt`
    metrics = episode_metrics(traj, spec, float(base.dt), bool(terminated))
    stats = policy.stats() if hasattr(policy, "stats") else {}
    scen = getattr(env.unwrapped, "scenario", None)
    return Episode(policy_name, seed, getattr(scen, "name", "?"), traj, metrics, stats)


def mean_ci(x: Iterable[float], level: float = 0.95) -> tuple[float, float]:
    """Mean and half-width of its Student-t confidence interval (NaN half-width for n < 2)."""
    from scipy import stats

    a = np.asarray(list(x), float)
    if a.size == 0:
        return math.nan, math.nan
    if a.size < 2:
        return float(a.mean()), math.nan
    half = stats.t.ppf(0.5 + level / 2, a.size - 1) * a.std(ddof=1) / math.sqrt(a.size)
    return float(a.mean()), float(half)


def cvar(x: Iterable[float], alpha: float = 0.1, worst: str = "low") -> float:
    """Mean of the worst ``alpha`` share (``worst="low"`` for returns, ``"high"`` for costs)."""
    a = np.sort(np.asarray(list(x), float))
    if a.size == 0:
        return math.nan
    k = max(1, int(math.ceil(alpha * a.size)))
    return float(a[:k].mean() if worst == "low" else a[-k:].mean())


def evaluate(
    env_id: str,
    policies: Mapping[str, Callable[[], Any] | Any],
    *,
    seeds: Iterable[int | None],
    scenario: str = "random",
    env_kwargs: dict | None = None,
    progress: bool = False,
) -> list[Episode]:
    """Roll out every policy on ``scenario`` for every seed (one env per policy).

    ``policies`` maps a name to a policy or to a no-argument factory returning one.
    """
    from tqdm.auto import tqdm

    seeds = list(seeds)
    episodes: list[Episode] = []
    bar = tqdm(
        total=len(seeds) * len(policies),
        desc=f"{env_id} [{scenario}]",
        disable=not progress,
        leave=False,
    )
    for name, p in policies.items():
        policy = p() if callable(p) and not hasattr(p, "predict") else p
        env = gym.make(env_id, scenario=scenario, **(env_kwargs or {}))
        try:
            for seed in seeds:
                episodes.append(rollout(env, policy, seed=seed, policy_name=name))
                bar.update()
        finally:
            env.close()
    bar.close()
    return episodes


def summarize(episodes: Iterable[Episode]) -> list[dict[str, float | str]]:
    """One row per (policy, scenario): mean, 95 % CI half-width and CVaR10 of every metric."""
    groups: dict[tuple[str, str], list[Episode]] = {}
    for ep in episodes:
        groups.setdefault((ep.policy, ep.scenario), []).append(ep)
    rows = []
    for (pol, scen), eps in groups.items():
        row: dict[str, float | str] = {"policy": pol, "scenario": scen, "episodes": float(len(eps))}
        for key in eps[0].metrics:
            vals = [e.metrics[key] for e in eps]
            mu, half = mean_ci(vals)
            row[key] = mu
            row[f"{key}_ci95"] = half
        row["return_cvar10"] = cvar([e.metrics["return"] for e in eps], 0.1, "low")
        rows.append(row)
    return rows

"""The named deterministic scenarios evaluate.py reports per env, in one place.

evaluate.py runs, for every env, its *paper* scenario set at seed 0 (:data:`PAPER_SCENARIOS`;
``("paper", "paper", {})`` where an env lists none) and then its extra deterministic scenarios
(:func:`extra_scenarios`: TruckRollover-v0's ``dbc``, the paper manoeuvre at μ = 0.35 where the
differential braking engages).  A training sweep (vehgym.tune_sweep) scores every trial on the
same set (:func:`named_scenarios`), so the agent it ships is one that passes what evaluate.py
shows; :func:`acts_on` is the test both use for "this policy can act on that env" (Platoon-v0
has one env id for several N and two action layouts, so a learned N = 6 string policy cannot
drive the N = 10 string or the formation scenario).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["NamedScenario", "PAPER_SCENARIOS", "extra_scenarios", "named_scenarios", "acts_on"]

# Scenarios evaluated at seed 0 per env: (table label, scenario, env kwargs); default "paper".
PAPER_SCENARIOS: dict[str, tuple[tuple[str, str, dict], ...]] = {
    # textbook Example 19.2 (tau 0.1 and 0.5), the time-gap policy, hard braking with N = 10
    "Platoon-v0": (
        ("string", "string", {}),
        ("string-tau0.5", "string", {"tau": 0.5}),
        ("string-timegap", "string-timegap", {}),
        ("brake", "brake", {}),
        ("brake-timegap", "brake-timegap", {}),
        ("brake-n6", "brake", {"n_vehicles": 6}),  # the shipped agent's size (N = 6)
        # the formation paper's §6 (flocking controllers; formation figures in evaluate.py)
        ("formation", "formation", {}),
    ),
}


def extra_scenarios(env_id: str) -> dict[str, tuple[dict, dict[str, str]]]:
    """Extra deterministic scenarios run after the paper set (seed 0): name -> (env kwargs,
    {policy left out: why}).  TruckRollover-v0 "dbc": the paper manoeuvre at μ = 0.35, where
    the differential braking engages (README "Differential braking")."""
    if env_id == "TruckRollover-v0":
        from vehgym.envs.truck_scenarios import SCENARIO_ENV_KWARGS

        why = "explicit laws are stored for the nominal mu = 1 only"
        skip = {"empc": why, "empc-paper": why}
        return {"dbc": (SCENARIO_ENV_KWARGS["dbc"], skip)}
    return {}


@dataclass(frozen=True)
class NamedScenario:
    """One named scenario of evaluate.py: its table label, the env's ``scenario`` argument, the
    env kwargs it adds, and the policies evaluate.py leaves out of it (name -> why)."""

    label: str
    scenario: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    skip: dict[str, str] = field(default_factory=dict)


def named_scenarios(env_id: str) -> tuple[NamedScenario, ...]:
    """evaluate.py's named scenarios of ``env_id``, in its order: the paper set, then the extras
    (each run at seed 0)."""
    out = [
        NamedScenario(label, scen, dict(kw))
        for label, scen, kw in PAPER_SCENARIOS.get(env_id, (("paper", "paper", {}),))
    ]
    out += [
        NamedScenario(name, name, dict(kw), dict(skip))
        for name, (kw, skip) in extra_scenarios(env_id).items()
    ]
    return tuple(out)


def acts_on(policy: Any, env: Any) -> bool:
    """Whether ``policy`` can act on ``env`` (a made, reset env): a controller's
    ``scenario_kinds`` must hold the scenario's kind, a learned policy's observation and action
    spaces must have the env's shapes."""
    kind = getattr(getattr(env.unwrapped, "scenario", None), "kind", None)
    kinds = getattr(policy, "scenario_kinds", None)
    if kinds is not None and kind is not None and kind not in kinds:
        return False
    model = getattr(policy, "model", None)
    obs_space = getattr(model, "observation_space", None)
    act_space = getattr(model, "action_space", None)
    if obs_space is not None and obs_space.shape != env.observation_space.shape:
        return False
    return act_space is None or act_space.shape == env.action_space.shape

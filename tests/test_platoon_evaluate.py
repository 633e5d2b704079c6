"""Platoon-v0 in the shared evaluation: metrics from info, evaluate.py's string scenarios."""

import json
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import vehgym  # noqa: F401
from vehgym import baselines
from vehgym.evaluation import rollout

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import evaluate  # noqa: E402


def test_rollout_metrics_are_the_textbook_numbers():
    env = gym.make("Platoon-v0", scenario="string")
    ep = rollout(env, baselines.make("shladover", "Platoon-v0"), seed=0, policy_name="shladover")
    m = ep.metrics
    assert m["tracking_max_m"] == pytest.approx(0.269, abs=0.003)  # spec §2.3.6, vehicle 1
    assert m["failure"] == 0.0 and m["collision"] == 0.0 and m["steps"] == 1000
    assert m["min_gap_episode"] == pytest.approx(1.0, abs=1e-6)  # the gaps only grow here
    assert m["effort_rms"] > 0


def test_evaluate_cli_runs_the_string_scenarios(tmp_path, capsys):
    rc = evaluate.main(
        [
            "--env",
            "Platoon-v0",
            "--policies",
            "shladover,pd-spacing",
            "--seeds",
            "1",
            "--no-plots",
            "--quiet",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0 and "Platoon-v0" in capsys.readouterr().out
    rows = json.loads((tmp_path / "Platoon-v0" / "summary.json").read_text())
    by = {(r["policy"], r["scenario"]): r for r in rows}
    assert by[("shladover", "string-tau0.5")]["tracking_max_m"] == pytest.approx(0.056, abs=0.003)
    assert by[("pd-spacing", "brake")]["collision"] == 1.0
    assert by[("shladover", "random")]["episodes"] == 1.0


def test_a_learned_policy_runs_only_where_its_action_size_fits():
    """The shipped agent (N = 6 string: 84 observations, 5 actions) is left out of the formation
    scenario, whose observation also has 84 entries but whose action has 10 (evaluate.py used
    to crash there)."""
    pytest.importorskip("stable_baselines3")
    from vehgym.agents import shipped_agents

    agents = shipped_agents("Platoon-v0")
    if not agents:
        pytest.skip("no shipped Platoon-v0 agent")
    formation = gym.make("Platoon-v0", scenario="formation")
    string6 = gym.make("Platoon-v0", scenario="brake", n_vehicles=6)
    assert formation.observation_space.shape == string6.observation_space.shape
    assert formation.action_space.shape != string6.action_space.shape
    assert evaluate._usable_policies("Platoon-v0", agents, "formation", {}) == {}
    assert set(evaluate._usable_policies("Platoon-v0", agents, "brake", {"n_vehicles": 6})) == set(
        agents
    )

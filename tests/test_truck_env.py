"""TruckRollover-v0 specifics: scenario, reward, termination, bad input."""

import math

import gymnasium as gym
import numpy as np
import pytest

from vehgym.baselines import make
from vehgym.envs.truck_rollover import OBS_INDEX, OBS_NAMES
from vehgym.envs.truck_scenarios import TruckScenario


def test_paper_scenario_signals_follow_spec_section_6():
    sc = TruckScenario()
    assert sc.v0 == 15.0 and sc.mu == 1.0 and sc.duration == 15.0
    assert sc.y_ref(0.49) == 0.0 and sc.y_ref(0.5) == 10.0
    assert sc.delta_f(1.99) == 0.0 and sc.delta_f(2.0) == pytest.approx(math.radians(10))
    assert sc.wind_speed_at(0.99) == 0.0 and sc.wind_speed_at(1.0) == 10.0


def test_observation_preview_comes_from_the_scenario():
    env = gym.make("TruckRollover-v0")
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    assert len(OBS_NAMES) == env.observation_space.shape[0]
    # at t = 0 the 0.3 s preview already sees the 0.5 s lane-change step and the 2 s steer step ahead
    assert obs[OBS_INDEX["y_ref_rel_1"]] == 0.0 and obs[OBS_INDEX["y_ref_rel_2"]] == pytest.approx(
        10.0
    )
    assert obs[OBS_INDEX["delta_f_preview_5"]] == 0.0
    for _ in range(50):  # t = 1.0 s: the steer step is 1.0 s ahead
        obs, *_ = env.step(np.zeros(3))
    assert obs[OBS_INDEX["delta_f_preview_3"]] == 0.0
    assert obs[OBS_INDEX["delta_f_preview_4"]] == pytest.approx(math.radians(10), rel=1e-6)
    pv = u.preview(75)
    assert pv["delta_f"][50] == pytest.approx(math.radians(10))


def test_termination_charges_remaining_steps_and_truncation_comes_from_time_limit(
    uncontrolled_paper_episode,
):
    tr = uncontrolled_paper_episode.trajectory
    k = tr["t"].size
    assert tr["rollover"][-1] == 1.0 and k < 750
    # the rollover step: its own capped cost and lift penalty, plus the maximum per-step
    # penalty (cost cap 5 + lift 1) for each of the 750 - k steps that will not happen
    remaining = 750 - k
    own = -min(tr["stage_cost"][-1] / 100.0, 5.0) - 1.0
    assert tr["reward"][-1] == pytest.approx(own - 6.0 * remaining, rel=1e-12)
    # a controlled truck survives and is truncated at 15 s by max_episode_steps
    env = gym.make("TruckRollover-v0")
    ctrl = make("feedback", env)
    obs, _ = env.reset(seed=0)
    ctrl.reset(env)
    for _ in range(750):
        obs, r, term, trunc, info = env.step(ctrl.predict(obs)[0])
        assert not term
    assert trunc and info["t"] == pytest.approx(15.0)


def test_reward_is_minus_scaled_stage_cost():
    env = gym.make("TruckRollover-v0")
    env.reset(seed=0)
    for _ in range(30):
        _, r, _, _, info = env.step(np.zeros(3))
    c = env.unwrapped.cost
    assert r == pytest.approx(-min(info["stage_cost"] / c.cost_scale, c.cost_cap))
    assert info["stage_cost"] == pytest.approx(
        c.q_y * info["lateral_error"] ** 2 + c.q_ltr * info["ltr"] ** 2
    )


def test_holding_a_brake_costs_every_step():
    """Braking slows the truck below the driver's speed; the reward must charge for it (the MPC does)."""
    env = gym.make("TruckRollover-v0")
    env.reset(seed=0)
    env.step(np.array([0.0, 0.8, -1.0], dtype=np.float32))
    _, _, _, _, info = env.step(np.array([0.0, 0.8, -1.0], dtype=np.float32))  # no move, brake held
    c = env.unwrapped.cost
    rho = info["brake_torque_rl"] / env.unwrapped.model.true.r_w
    expected = c.q_y * info["lateral_error"] ** 2 + c.q_ltr * info["ltr"] ** 2 + c.u_rho * rho**2
    assert rho > 0 and info["stage_cost"] == pytest.approx(expected)


def test_action_map_documented_limits():
    env = gym.make("TruckRollover-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, -1.0, 0.5], dtype=np.float32))
    assert info["delta_r"] == pytest.approx(math.radians(15))
    assert info["brake_torque_rl"] == 0.0 and info["brake_torque_rr"] == pytest.approx(10000.0)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"params": {"m": -5.0}}, r"m must be in \[3000, 40000\] kg"),
        ({"nominal_params": {"mu": 0.0}}, "mu must be in"),
        ({"params": {"mass": 1.0}}, "unknown argument"),
        ({"dt": 0.0}, "dt must be"),
        ({"scenario": "moon"}, "unknown scenario"),
        ({"cost": {"q_y": -1.0}}, "q_y"),
        ({"param_randomization": 0.9}, "param_randomization"),
    ],
)
def test_impossible_arguments_fail_at_make(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("TruckRollover-v0", **kwargs)


def test_impossible_scenario_raises():
    with pytest.raises(ValueError, match="mu"):
        TruckScenario(mu=0.0)
    with pytest.raises(ValueError, match="v0"):
        TruckScenario(v0=-3.0)


def test_param_randomization_changes_true_not_nominal():
    env = gym.make("TruckRollover-v0", param_randomization=0.2)
    env.reset(seed=0)
    m = env.unwrapped.model
    assert m.true.m_s != m.nominal.m_s
    assert m.true.m == pytest.approx(m.true.m_s + m.true.m_uf + m.true.m_ur)
    assert m.nominal.m_s == 12487.0

"""Platoon-v0: checkers for every scenario and N, seeded replays, the prescribed leader, the
observation topology, collisions and road departure, truncation, bad input."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import vehgym  # noqa: F401
from vehgym.envs.platoon import OBS_INDEX, OBS_NAMES, VEHICLE_FIELDS
from vehgym.envs.platoon_scenarios import SCENARIO_NAMES, SCENARIOS, PlatoonScenario

CASES = [(s, None) for s in SCENARIO_NAMES] + [
    (s, n) for s in SCENARIO_NAMES if not s.startswith("formation") for n in (2, 20)
]


@pytest.mark.parametrize(("scenario", "n"), CASES)
def test_checkers_pass_without_warnings(scenario, n):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("Platoon-v0", scenario=scenario, n_vehicles=n)
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True, skip_render_check=True)
        env.close()


def test_spaces_follow_the_scenario_kind():
    env = gym.make("Platoon-v0")
    assert env.action_space.shape == (5,)  # 5 followers, acceleration only
    assert env.observation_space.shape == (4 + 5 * len(VEHICLE_FIELDS),)
    assert env.unwrapped.obs_names == OBS_NAMES and env.unwrapped.obs_index == OBS_INDEX
    env = gym.make("Platoon-v0", scenario="formation")
    assert env.action_space.shape == (10,)  # A-E, [accel, steer] each
    assert env.unwrapped.controlled == (0, 1, 2, 3, 4)
    env = gym.make("Platoon-v0", scenario="random", n_vehicles=20)
    assert env.action_space.shape == (19,)


def test_seeded_replays_are_bit_identical():
    rng = np.random.default_rng(3)
    for scen in ("random", "formation-random"):
        envs = [gym.make("Platoon-v0", scenario=scen) for _ in range(2)]
        acts = [
            rng.uniform(-0.3, 0.3, envs[0].action_space.shape).astype(np.float32)
            for _ in range(150)
        ]
        outs = []
        for env in envs:
            obs, _ = env.reset(seed=11)
            rows = [obs]
            for a in acts:
                obs, r, term, trunc, _ = env.step(a)
                rows.append(np.append(obs, r))
                if term or trunc:
                    break
            outs.append(rows)
        assert len(outs[0]) == len(outs[1])
        assert all(np.array_equal(a, b) for a, b in zip(*outs, strict=True))


def test_prescribed_leader_follows_the_scenario_and_followers_see_it():
    env = gym.make("Platoon-v0")
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    for _ in range(150):
        obs, *_ = env.step(np.zeros(5, np.float32))
    x_l, v_l, a_l = u.scenario.leader_state(u.time)
    assert u.state[0, 0] == pytest.approx(x_l) and u.state[0, 3] == pytest.approx(v_l)
    assert float(x_l) == pytest.approx(0.5 * 1.0 * 1.5**2 + 30.0 * 1.5)  # pulse 1 m/s² from 0
    i = OBS_INDEX
    assert obs[i["lead_a_3"]] == pytest.approx(1.0)
    assert obs[i["pred_a_1"]] == pytest.approx(1.0)
    # follower 1's predecessor is the leader: same relative signals
    assert obs[i["pred_dx_1"]] == pytest.approx(obs[i["lead_dx_1"]], abs=1e-4)
    # with zero command the followers coast at 30 m/s (resistance compensated)
    assert obs[i["v_2"]] == pytest.approx(30.0, abs=1e-5)
    # gap error = centre distance - (length + L) for constant spacing
    assert obs[i["gap_error_2"]] == pytest.approx(obs[i["pred_dx_2"]] - 5.6, abs=1e-4)
    pv = u.preview(10)
    assert pv["a"][0] == pytest.approx(1.0) and pv["t"][0] == pytest.approx(u.time)


def test_formation_observation_gives_every_relative_position():
    env = gym.make("Platoon-v0", scenario="formation")
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    X = u.state[:, 0]
    lead = np.array([obs[u.obs_index[f"lead_dx_{i}"]] for i in range(5)])
    np.testing.assert_allclose(lead[0] - lead, X - X[0], atol=1e-4)
    # initial layout of spec §6 mirrored to ISO (A in the left lane)
    np.testing.assert_allclose(u.state[:, 1], [3.75, 0.0, -3.75, 3.75, 0.0])
    np.testing.assert_allclose(u.state[:, 3], [18, 25, 24, 22, 27])
    assert info["yaw_rate_limit_0"] == pytest.approx(0.34 * 9.8 / 18)
    assert info["accel_window_max"] == pytest.approx(6.79, abs=0.01)
    # the front vehicle's predecessor is the virtual leader, 10 m ahead
    assert obs[u.obs_index["pred_dx_0"]] == pytest.approx(10.0)


def test_collision_terminates_with_the_penalty():
    env = gym.make("Platoon-v0", scenario="brake")
    env.reset(seed=0)
    a = np.zeros(9, np.float32)
    a[4] = 1.0  # follower 5 drives into follower 4 (2 m gap)
    for _ in range(200):
        _, r, term, trunc, info = env.step(a)
        if term:
            break
    assert term and not trunc and info["collision"] == 1.0 and info["min_gap"] < 0
    assert r < -env.unwrapped.cost.collision_penalty


def test_leaving_the_road_terminates():
    env = gym.make("Platoon-v0", scenario="formation")
    env.reset(seed=0)
    a = np.zeros(10, np.float32)
    a[1::2] = 0.3  # every vehicle steers left
    for _ in range(200):
        _, _, term, _, info = env.step(a)
        if term:
            break
    assert term and info["road_departure"] == 1.0


def test_env_truncates_at_the_scenario_end():
    env = gym.make("Platoon-v0", scenario="string", n_vehicles=2)
    env.reset(seed=0)
    n = 0
    while True:
        _, _, term, trunc, info = env.step(np.zeros(1, np.float32))
        n += 1
        if term or trunc:
            break
    assert trunc and not term and n == 1000 and info["t"] == pytest.approx(10.0)


def test_info_is_plain_floats_with_per_vehicle_keys():
    env = gym.make("Platoon-v0", n_vehicles=4)
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert all(type(v) is float for v in info.values())
    for k in ("spacing_error_1", "spacing_error_3", "gap_2", "min_gap", "yaw_rate_3", "speed_0"):
        assert k in info
    assert "spacing_error_4" not in info


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"bogus": 1}, "unknown argument"),
        ({"n_vehicles": 1}, "n_vehicles"),
        ({"n_vehicles": 33}, "n_vehicles"),
        ({"n_vehicles": 5.0}, "n_vehicles"),
        ({"tau": 0.01}, "tau"),
        ({"tau": 2.0}, "tau"),
        ({"tau": float("nan")}, "tau"),
        ({"dt": 0.5}, "dt"),
        ({"scenario": "nope"}, "unknown scenario"),
        ({"scenario": "formation", "n_vehicles": 6}, "formation"),
        ({"params": {"tau": -1.0}}, "tau"),
        ({"params": {"warp": 1.0}}, "unknown"),
        ({"cost": {"q_gap": -1.0}}, "q_gap"),
    ],
)
def test_bad_constructor_arguments_fail_at_make(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("Platoon-v0", **kwargs)


def test_bad_actions_and_scenarios_raise():
    env = gym.make("Platoon-v0")
    env.reset(seed=0)
    a = np.zeros(5, np.float32)
    a[2] = np.nan
    with pytest.raises(ValueError, match=r"Platoon-v0.*index \[2\]"):
        env.step(a)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(4, np.float32))
    with pytest.raises(ValueError, match="does not fit"):
        env.reset(options={"scenario": "formation"})
    with pytest.raises(ValueError, match="unknown"):
        env.reset(options={"bogus": 1})
    with pytest.raises(ValueError, match="n_vehicles"):
        PlatoonScenario(n_vehicles=40)
    with pytest.raises(ValueError, match="tau"):
        PlatoonScenario(tau=3.0)
    with pytest.raises(ValueError, match="spacing"):
        PlatoonScenario(spacing="gapless")
    with pytest.raises(ValueError, match="increasing"):
        PlatoonScenario(leader_accel=((2.0, 1.0), (1.0, 0.0)))


def test_leader_profiles_are_exact_and_stop_at_zero():
    sc = SCENARIOS["brake"]
    x, v, a = sc.leader_state(np.array([0.5, 3.0, 5.0, 8.0]))
    t_stop = 1.0 + 25.0 / 6.0
    assert v[1] == pytest.approx(25.0 - 6.0 * 2.0) and a[1] == -6.0
    assert v[3] == 0.0 and a[3] == 0.0
    assert x[3] == pytest.approx(25.0 + 25.0**2 / 12.0)  # 1 s cruise + braking distance
    assert sc.leader_state(t_stop - 1e-3)[1] > 0
    rng = np.random.default_rng(0)
    for _ in range(200):
        s = PlatoonScenario.sample(rng)
        t = np.arange(0, s.duration, 0.05)
        x, v, a = s.leader_state(t)
        assert v.min() >= 0 and v.max() <= s.v_max + 1e-9
        # x is the integral of v: the trapezoid is exact except over an interval holding a
        # breakpoint of the acceleration, where it errs by at most |Δa| dt² / 8
        err = np.abs(np.diff(x) - 0.5 * (v[1:] + v[:-1]) * 0.05)
        assert err.max() <= 16.0 * 0.05**2 / 8 + 1e-9
        assert np.count_nonzero(err > 1e-9) <= 2 * len(s.leader_accel) + 2


def test_rgb_frame_shows_lanes_and_vehicles():
    env = gym.make("Platoon-v0", scenario="formation", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    blue = np.all(frame == (70, 150, 255), axis=-1).sum()
    assert blue > 100  # five vehicle footprints are drawn
    env.close()


def test_formation_random_family_keeps_order_and_lanes():
    env = gym.make("Platoon-v0", scenario="formation-random")
    for seed in range(5):
        env.reset(seed=seed)
        X = env.unwrapped.state[:, 0]
        assert np.all(-np.diff(X) >= 6.0)
        np.testing.assert_allclose(env.unwrapped.state[:, 1], [3.75, 0.0, -3.75, 3.75, 0.0])
        assert np.all(np.abs(X - np.array([40, 30, 20, 10, 0])) <= 3.0)
    assert math.isfinite(env.unwrapped.max_steps)


# ---------------------------------------------------------------------- curriculum, episode end
def test_difficulty_scales_exactly_the_documented_draws():
    """d = 1 is the evaluated family bit for bit; d = 0.5 halves the initial gap errors, speed
    offsets, leader segment accelerations and the braking deceleration and nothing else."""
    for seed in range(40):
        full = PlatoonScenario.sample(np.random.default_rng(seed))
        assert PlatoonScenario.sample(np.random.default_rng(seed), 6, 1.0) == full
        half = PlatoonScenario.sample(np.random.default_rng(seed), 6, 0.5)
        assert half.gap_offsets == pytest.approx([0.5 * g for g in full.gap_offsets])
        assert half.speed_offsets == pytest.approx([0.5 * s for s in full.speed_offsets])
        assert [t for t, _ in half.leader_accel] == [t for t, _ in full.leader_accel]
        assert [a for _, a in half.leader_accel] == pytest.approx(
            [0.5 * a for _, a in full.leader_accel]
        )
        for f in ("tau", "mu", "spacing", "standstill_gap", "time_gap", "v0", "duration", "dt"):
            assert getattr(half, f) == getattr(full, f)
    calm = PlatoonScenario.sample(np.random.default_rng(3), 6, 0.0)
    assert all(a == 0 for _, a in calm.leader_accel) and not any(calm.gap_offsets)


def test_difficulty_reaches_the_env_at_the_next_reset_and_is_checked():
    env = gym.make("Platoon-v0", scenario="random", difficulty=0.0)
    env.reset(seed=5)
    assert all(a == 0 for _, a in env.unwrapped.scenario.leader_accel)
    env.unwrapped.set_difficulty(1.0)
    env.reset(seed=5)
    assert env.unwrapped.scenario == PlatoonScenario.sample(np.random.default_rng(5))
    # the default env draws the same held-out scenario as evaluate.py's (difficulty 1)
    ref = gym.make("Platoon-v0", scenario="random")
    ref.reset(seed=5)
    assert ref.unwrapped.scenario == env.unwrapped.scenario
    for bad in (-0.1, 1.5, math.nan, "1", True):
        with pytest.raises(ValueError, match="difficulty"):
            gym.make("Platoon-v0", scenario="random", difficulty=bad)


def test_step_after_the_episode_end_is_refused():
    env = gym.make("Platoon-v0", scenario="brake", n_vehicles=3)
    env.reset(seed=0)
    for _ in range(1000):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))  # coasting: a collision
        if term or trunc:
            break
    assert term and info["collision"] == 1.0
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))  # a reset starts a new episode


def test_large_spacing_policies_stay_inside_the_observation_space():
    """L up to 50 m (SCENARIO_BOUNDS) and the formation's centre spacing minus the length are
    observed unclipped."""
    for sc in (
        PlatoonScenario(name="wide", standstill_gap=50.0),
        PlatoonScenario(name="wide-tg", spacing="timegap", time_gap=3.0, standstill_gap=50.0),
    ):
        env = gym.make("Platoon-v0", scenario=sc)
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert obs[OBS_INDEX["standstill_gap"]] == pytest.approx(50.0)
        assert info["obs_clipped"] == 0.0

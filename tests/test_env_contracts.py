"""DESIGN contracts every vehgym env keeps, parametrized over every registered id."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import vehgym

ENV_IDS = list(vehgym.ENV_IDS)
RANDOM_KW = {
    "TruckRollover-v0": {"scenario": "random"},
    "WheelSlip-v0": {"scenario": "random"},
    "LateralTracking-v0": {"scenario": "random"},
    "Platoon-v0": {"scenario": "random"},
}


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(np.append(obs, r))
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return out


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array", "human"])
def test_checkers_pass_without_warnings(env_id, render_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, render_mode=render_mode, **RANDOM_KW.get(env_id, {}))
        gym_check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(env.unwrapped, warn=True, skip_render_check=render_mode is None)
        env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_array_frame(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_actions_bit_identical(env_id):
    rng = np.random.default_rng(0)
    env = gym.make(env_id, **RANDOM_KW.get(env_id, {}))
    actions = [rng.uniform(-1, 1, env.action_space.shape).astype(np.float32) for _ in range(300)]
    a = _rollout(env, 123, actions)
    b = _rollout(gym.make(env_id, **RANDOM_KW.get(env_id, {})), 123, actions)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    # an unseeded reset continues the seeded stream (no reseeding from entropy)
    env.reset(seed=5)
    first = env.reset()[0]
    env.reset(seed=5)
    assert np.array_equal(first, env.reset()[0])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_different_seeds_draw_different_scenarios(env_id):
    env = gym.make(env_id, **RANDOM_KW.get(env_id, {}))
    scenarios = set()
    for seed in range(5):
        env.reset(seed=seed)
        scenarios.add(env.unwrapped.scenario)
    assert len(scenarios) == 5


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_matches_single_envs(env_id):
    kw = RANDOM_KW.get(env_id, {})
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", **kw)
    obs, _ = venv.reset(seed=[7, 8])
    singles = [gym.make(env_id, **kw) for _ in range(2)]
    s_obs = [e.reset(seed=s)[0] for e, s in zip(singles, [7, 8], strict=True)]
    assert np.array_equal(obs, np.stack(s_obs))
    rng = np.random.default_rng(1)
    for _ in range(50):
        a = rng.uniform(-1, 1, (2, *singles[0].action_space.shape)).astype(np.float32)
        vo, vr, vt, vtr, _ = venv.step(a)
        for i, e in enumerate(singles):
            o, r, t, tr, _ = e.step(a[i])
            assert np.array_equal(vo[i], o) and vr[i] == r and vt[i] == t
            if t or tr:
                break
    venv.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise_naming_env_and_entries(env_id, bad):
    env = gym.make(env_id)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    a.flat[-1] = bad
    with pytest.raises(ValueError, match=rf"{env_id}.*index \[{a.size - 1}\]"):
        env.step(a)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_out_of_range_actions_are_clipped_and_counted(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    a = np.full(env.action_space.shape, 3.0, dtype=np.float32)
    _, _, _, _, info = env.step(a)
    assert info["action_clipped"] == a.size
    _, _, _, _, info = env.step(np.zeros_like(a))
    assert info["action_clipped"] == 0 and info["action_clipped_total"] == a.size


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_unknown_kwargs_fail_at_make_listing_valid_keys(env_id):
    with pytest.raises(ValueError, match=r"unknown argument.*'bogus'.*valid arguments"):
        gym.make(env_id, bogus=1)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_info_holds_plain_numbers(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    _, _, _, _, info2 = env.step(env.action_space.sample())
    for d in (info, info2):
        assert all(type(v) is float for v in d.values()), {k: type(v) for k, v in d.items()}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_model_object_exposes_nominal_and_true(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    model = env.unwrapped.model
    assert model.nominal is not None and model.true is not None
    # batched plants (Platoon-v0: one row per vehicle) name the states of the last axis
    assert len(model.state_names) == np.shape(env.unwrapped.state)[-1]

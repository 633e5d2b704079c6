"""train.py's ``pretrain`` entry for the off-policy algorithms (SAC, TD3): the behaviour clone
fits the actor's deterministic action (SAC: tanh of the Gaussian mean, TD3: the tanh actor) to
the reference controller's, as it fits PPO's mean (tests/test_training.py), and TD3's target
actor starts from the clone."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("vehgym_train_script_offpolicy", ROOT / "train.py")
train_script = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(train_script)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_pretrain_clones_the_controller_into_the_off_policy_actor(algo):
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from vehgym import baselines

    env_id, kw = "Platoon-v0", {"scenario": "random"}
    cfg = train_script.parse_pretrain("dict(controller='shladover', steps=800, epochs=60)")
    venv = VecNormalize(DummyVecEnv([train_script.EnvFactory(env_id, kw)]), norm_reward=False)
    cls = getattr(sb3, algo.upper())
    model = cls("MlpPolicy", venv, seed=0, device="cpu", learning_starts=0)

    # the states of the first pretraining episode (seed + 10**6), replayed without DART noise
    env = gym.make(env_id, **kw)
    ctrl = baselines.make("shladover", env_id)
    obs, _ = env.reset(seed=10**6)
    ctrl.reset(env)
    X, Y = [], []
    for _ in range(60):
        a, _ = ctrl.predict(obs)
        X.append(obs)
        Y.append(a)
        obs, _, term, trunc, _ = env.step(a)
        assert not (term or trunc)
    X, Y = np.array(X), np.array(Y)

    def err() -> float:
        pred, _ = model.predict(venv.normalize_obs(X), deterministic=True)
        return float(np.mean((pred - Y) ** 2))

    before = err()
    stats = train_script.pretrain_from_controller(model, venv, env_id, kw, cfg, seed=0)
    assert stats["samples"] == 800
    after = err()
    # the untrained actor's action is ~0 (mse ~ mean(Y^2)); the clone's within 5 % of it
    assert after < 0.05 * np.mean(Y**2) < before, (before, after, np.mean(Y**2))
    if algo == "td3":
        for p, q in zip(
            model.policy.actor.parameters(), model.policy.actor_target.parameters(), strict=True
        ):
            assert torch.equal(p, q)

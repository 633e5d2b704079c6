"""train.py and the shipped SB3 agents: short training runs, save/reload, shipped-agent checks."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import vehgym

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

from vehgym.agents import AGENTS_DIR, load_agent, shipped_agents  # noqa: E402
from vehgym.baselines import ZeroController  # noqa: E402
from vehgym.evaluation import METRIC_SPECS, rollout  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("vehgym_train_script", ROOT / "train.py")
train_script = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(train_script)

# A few hundred steps with small batches: checks the plumbing, not learning.
SHORT = {
    "ppo": ["n_steps=64", "batch_size=64", "n_epochs=2"],
    "sac": ["learning_starts=64", "batch_size=32", "buffer_size=2000"],
    "td3": ["learning_starts=64", "batch_size=32", "buffer_size=2000"],
}
ENV_IDS = [e for e in vehgym.ENV_IDS if e in METRIC_SPECS]


def _short_run(
    tmp_path: Path, env_id: str, algo: str, seed: int = 0, steps: int = 256, tag: str = "a"
):
    out, runs = tmp_path / f"agents_{tag}", tmp_path / f"runs_{tag}"
    argv = [
        "--env",
        env_id,
        "--algo",
        algo,
        "--timesteps",
        str(steps),
        "--seed",
        str(seed),
        "--n-envs",
        "1",
        "--out",
        str(out),
        "--run-dir",
        str(runs),
        "--eval-freq",
        "128",
        "--checkpoint-freq",
        "128",
        "--no-progress",
        "--hyperparams",
        *SHORT[algo],
    ]
    if (env_id, algo) == ("WheelSlip-v0", "ppo"):  # its config clones `mpc` on 50k steps first
        argv.append("pretrain=dict(controller='pid', steps=256, epochs=1)")
    model, record = train_script.train(train_script.parse_args(argv), argv)
    return model, record, out / env_id, runs


@pytest.mark.parametrize("algo", ["ppo", "sac"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_short_training_saves_reloads_and_evaluates(tmp_path, env_id, algo):
    model, record, folder, runs = _short_run(tmp_path, env_id, algo)
    zip_path = folder / f"{algo}.zip"
    assert zip_path.exists()
    meta = json.loads((folder / f"{algo}.json").read_text())
    for key in ("command", "wall_time_s", "timesteps", "date", "final_eval", "seed", "hyperparams"):
        assert key in meta
    assert meta["timesteps"] >= 256 and meta["command"].startswith("python train.py --env")
    assert np.isfinite(meta["final_eval"]["return"])
    # checkpoints, eval logs and TensorBoard go to the run folder, not next to the model
    run = next(runs.glob(f"{env_id}/{algo}_s0_*"))
    assert list((run / "checkpoints").glob("*.zip")) and (run / "eval" / "evaluations.npz").exists()
    assert list(run.glob("tb_*"))
    best = run / "best" / f"{algo}.zip"  # best on the paper scenario, with its normalization stats
    assert (
        best.exists()
        and load_agent(best).predict(np.zeros(model.observation_space.shape, np.float32))[0].shape
    )
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [f"{algo}.zip", f"{algo}.json"]
        + ([f"{algo}_vecnormalize.pkl"] if (folder / f"{algo}_vecnormalize.pkl").exists() else [])
    )

    policy = load_agent(zip_path)
    env = gym.make(env_id, scenario="paper")
    try:
        ep = rollout(env, policy, seed=0, policy_name=algo)
        assert ep.metrics["steps"] > 0 and np.isfinite(ep.metrics["return"])
        assert ep.metrics["return"] == pytest.approx(meta["final_eval"]["return"])
        # the reloaded model acts exactly like the trained one (same normalization, same weights)
        obs, _ = env.reset(seed=3)
        batch = []
        for _ in range(20):
            batch.append(obs)
            obs, *_ = env.step(env.action_space.sample())
        batch = np.array(batch)
        a_loaded, _ = policy.predict(batch, deterministic=True)
        a_trained, _ = model.predict(policy.normalize(batch), deterministic=True)
        np.testing.assert_array_equal(a_loaded, a_trained)
    finally:
        env.close()


def test_training_is_deterministic_given_the_seed(tmp_path):
    env_id = "TruckRollover-v0"
    m1, r1, _, _ = _short_run(tmp_path, env_id, "ppo", seed=5, steps=192, tag="x")
    m2, r2, _, _ = _short_run(tmp_path, env_id, "ppo", seed=5, steps=192, tag="y")
    for (k, p1), p2 in zip(
        m1.policy.state_dict().items(), m2.policy.state_dict().values(), strict=True
    ):
        assert np.array_equal(p1.numpy(), p2.numpy()), k
    assert r1["final_eval"]["return"] == r2["final_eval"]["return"]


def test_config_files_use_the_zoo_layout():
    import yaml

    for path in AGENTS_DIR.glob("*/*.yml"):
        env_id, algo = path.parent.name, path.stem
        assert env_id in vehgym.ENV_IDS and algo in train_script.ALGOS, path
        data = yaml.safe_load(path.read_text())
        assert list(data) == [env_id], f"{path}: top-level key must be the env id (rl-zoo layout)"
        hp, _ = train_script.load_hyperparams(env_id, algo)
        kwargs, settings = train_script.build_algo_kwargs(algo, hp, action_dim=1)
        assert isinstance(kwargs.get("policy_kwargs", {}), dict)


def test_cli_help_and_errors(capsys):
    with pytest.raises(SystemExit) as e:
        train_script.parse_args(["--help"])
    assert e.value.code == 0
    assert "--eval-freq" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        train_script.parse_args(["--env", "TruckRollover-v0", "--algo", "dqn"])
    with pytest.raises(SystemExit) as e:
        train_script.parse_args(["--env", "Nope-v0", "--algo", "ppo"])
    assert e.value.code == 2 and "unknown env" in capsys.readouterr().err


# Where the zero action fails: Platoon-v0's paper scenario (the leader speeds up) is safe for
# coasting followers, hard braking is not (N = 6, the shipped agent's observation size).
SAFETY_SCENARIO = {"Platoon-v0": {"scenario": "brake", "n_vehicles": 6}}


def _shipped():
    return [(env_id, name) for env_id in ENV_IDS for name in shipped_agents(env_id)]


@pytest.mark.parametrize(
    "env_id,name",
    _shipped() or [pytest.param(None, None, marks=pytest.mark.skip("no agents shipped"))],
)
def test_shipped_agent_runs_and_beats_zero_action_on_safety(env_id, name):
    spec = METRIC_SPECS[env_id]
    policy = shipped_agents(env_id)[name]()
    meta = AGENTS_DIR / env_id / f"{name.removeprefix('sb3-')}.json"
    assert meta.exists(), f"{meta} (training record) missing"
    env = gym.make(env_id, **SAFETY_SCENARIO.get(env_id, {"scenario": "paper"}))
    try:
        agent = rollout(env, policy, seed=0, policy_name=name).metrics
        zero = rollout(env, ZeroController(), seed=0, policy_name="zero").metrics
    finally:
        env.close()
    viol = f"{spec.safety}_violation_s"
    # primary safety metric: no failure (rollover, ...) where the zero action fails, else less
    # time beyond the safety limit (|LTR| >= 1 for the truck)
    assert (agent["failure"], agent[viol]) < (zero["failure"], zero[viol]), (agent, zero)
    if zero["failure"] > 0:
        assert agent["failure"] == 0 or agent[viol] < zero[viol]
    if spec.terminal_success:
        # reaching the goal is part of the task: a policy that never brakes has no lock-up either
        assert agent["failure"] == 0 and np.isfinite(agent.get("stopping_distance", np.nan)), agent
        if "locked_distance" in agent:  # an ABS must stop shorter than a locked wheel
            assert agent["stopping_distance"] < agent["locked_distance"], agent


def test_curriculum_entry_ramps_the_training_envs(tmp_path, capsys):
    cur = train_script.parse_curriculum(
        "dict(method='set_difficulty', start=0.2, end=1.0, ramp=0.5)"
    )
    assert [train_script.curriculum_level(cur, p) for p in (0.0, 0.25, 0.5, 0.9)] == (
        pytest.approx([0.2, 0.6, 1.0, 1.0])
    )
    for bad in (
        "dict(method='set_difficulty', start=0, end=1)",
        "dict(method=1, start=0, end=1, ramp=1)",
        "dict(method='x', start=0, end=1, ramp=0)",
    ):
        with pytest.raises(train_script.UsageError, match="curriculum"):
            train_script.parse_curriculum(bad)
    # Platoon-v0: before every rollout the envs get the level of the progress so far; the last
    # rollout starts at 192 of 256 steps (n_steps 64), level 0.75 with a ramp over all steps
    argv = [
        "--env", "Platoon-v0", "--algo", "ppo", "--timesteps", "256", "--n-envs", "1",
        "--out", str(tmp_path / "a"), "--run-dir", str(tmp_path / "r"), "--eval-freq", "0",
        "--checkpoint-freq", "0", "--no-progress", "--hyperparams", *SHORT["ppo"],
        "curriculum=dict(method='set_difficulty', start=0.0, end=1.0, ramp=1.0)",
    ]  # fmt: skip
    model, record = train_script.train(train_script.parse_args(argv), argv)
    assert model.get_env().get_attr("difficulty") == [pytest.approx(0.75)]
    assert "curriculum" in record["hyperparams"]
    with pytest.raises(SystemExit) as e:
        train_script.parse_args(
            argv[:-1] + ["curriculum=dict(method='nope', start=0.0, end=1.0, ramp=1.0)"]
        )
    assert e.value.code == 2 and "no method 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        train_script.parse_args(
            argv[:-1] + ["curriculum=dict(method='set_difficulty', start=0.0, end=2.0, ramp=1.0)"]
        )
    assert e.value.code == 2 and "difficulty" in capsys.readouterr().err


def test_pretrain_entry_imitates_the_reference_controller(tmp_path, capsys):
    """``pretrain``: behaviour cloning of a controller before RL.  On the states of the first
    pretraining episode (seed + 10**6, replayed without the DART noise) the cloned mean action
    matches the controller's clean action (the untrained policy's is ~0), through the
    VecNormalize statistics the data started."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from vehgym import baselines

    cfg = train_script.parse_pretrain("dict(controller='shladover', steps=800, epochs=60)")
    assert cfg == {"controller": "shladover", "steps": 800, "epochs": 60, "noise": 0.1, "lr": 1e-3}
    for bad in ("dict(steps=10)", "dict(controller='x', stepz=1)", "dict(controller='x', steps=0)"):
        with pytest.raises(train_script.UsageError, match="pretrain"):
            train_script.parse_pretrain(bad)
    kw = {"scenario": "random"}
    venv = VecNormalize(DummyVecEnv([train_script.EnvFactory("Platoon-v0", kw)]))
    model = PPO("MlpPolicy", venv, seed=0, device="cpu")
    stats = train_script.pretrain_from_controller(model, venv, "Platoon-v0", kw, cfg, seed=0)
    assert stats["samples"] == 800 and venv.obs_rms.count > 800
    env = gym.make("Platoon-v0", scenario="random")
    ctrl = baselines.make("shladover", "Platoon-v0")
    obs, _ = env.reset(seed=10**6)
    ctrl.reset(env)
    X, Y = [], []
    for _ in range(60):
        a, _ = ctrl.predict(obs)
        X.append(obs)
        Y.append(a)
        obs, _, term, trunc, _ = env.step(a)
        assert not (term or trunc)
    pred, _ = model.predict(venv.normalize_obs(np.array(X)), deterministic=True)
    err = np.mean((pred - np.array(Y)) ** 2)
    assert err < 0.05 * np.mean(np.array(Y) ** 2), (err, np.mean(np.array(Y) ** 2))
    with pytest.raises(SystemExit) as e:
        train_script.parse_args(
            [
                "--env",
                "Platoon-v0",
                "--algo",
                "ppo",
                "--hyperparams",
                "pretrain=dict(controller='nope')",
            ]
        )
    assert e.value.code == 2 and "no controller 'nope'" in capsys.readouterr().err


def test_shipped_platoon_agent_holds_the_string_without_collision():
    """The claims README quotes for the shipped Platoon-v0 agent (N = 6): no collision on the
    textbook's Example 19.2 string, with a peak spacing error under the issue's 0.3 m bound for
    the Table 19.2 controller, and none on the first held-out random seeds evaluate.py uses."""
    agents = shipped_agents("Platoon-v0")
    if "sb3-ppo" not in agents:
        pytest.skip("no Platoon-v0 agent shipped")
    policy = agents["sb3-ppo"]()
    env = gym.make("Platoon-v0", scenario="string")
    m = rollout(env, policy, seed=0, policy_name="sb3-ppo").metrics
    assert m["collision"] == 0 and m["steps"] == 1000 and m["tracking_max_m"] < 0.3, m
    env = gym.make("Platoon-v0", scenario="random")
    for seed in (1000, 1001, 1002):
        m = rollout(env, policy, seed=seed, policy_name="sb3-ppo").metrics
        assert m["collision"] == 0 and m["steps"] == 400, (seed, m)

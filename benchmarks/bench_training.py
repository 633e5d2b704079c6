#!/usr/bin/env python
"""PPO training throughput (env steps per wall-clock second, collection + updates) on vehgym envs,
with the training envs in 1 process (DummyVecEnv) and in 2 worker processes (SubprocVecEnv).

    python benchmarks/bench_training.py [--env TruckRollover-v0] [--steps 32768] [--repeats 1]

Cases: ``1 proc x1`` (one env), ``1 proc x8`` (8 envs stepped in the main process, the setting of
the shipped PPO agents), ``2 proc x2`` (SubprocVecEnv, one env per worker process), and, for
envs with a native batched vector env, ``x8`` / ``x64`` native (``train.py --vec-env native``)
against ``x64`` DummyVecEnv.  Uses the
committed PPO hyperparameters of each env (``agents/<EnvId>/ppo.yml``) except ``n_envs``, with
``n_steps`` scaled so every case collects the same rollout size per update; torch runs on one
thread.  Not a test: numbers depend on the machine and its load; compare within one run.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _train_module():
    spec = importlib.util.spec_from_file_location("vehgym_train_script", ROOT / "train.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def steps_per_second(env_id: str, n_envs: int, vec_env: str, steps: int, seed: int = 0) -> float:
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    tr = _train_module()
    torch.set_num_threads(1)
    hp, _ = tr.load_hyperparams(env_id, "ppo")
    rollout_size = int(hp.get("n_steps", 2048)) * int(hp.get("n_envs", 1))
    hp["n_steps"] = max(rollout_size // n_envs, 32)
    kwargs, settings = tr.build_algo_kwargs("ppo", hp, action_dim=1)
    venv = tr.make_vec_env(env_id, n_envs, seed, {"scenario": "random"}, vec_env)
    if settings["normalize"]:
        venv = VecNormalize(venv, **settings["normalize_kwargs"])
    model = sb3.PPO(settings.get("policy", "MlpPolicy"), venv, seed=seed, device="cpu", **kwargs)
    model.learn(total_timesteps=n_envs * 64)  # warm-up: JIT, worker start-up
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    rate = (model.num_timesteps - n_envs * 64) / (time.perf_counter() - t0)
    venv.close()
    return rate


def main() -> None:
    import gymnasium as gym

    import vehgym

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--env",
        action="append",
        choices=vehgym.ENV_IDS,
        help="env id (repeatable; default all with a ppo.yml)",
    )
    ap.add_argument("--steps", type=int, default=32768)
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    envs = args.env or [e for e in vehgym.ENV_IDS if (ROOT / "agents" / e / "ppo.yml").exists()]
    cases = [
        ("1 proc x1 (DummyVecEnv)", 1, "dummy"),
        ("1 proc x8 (DummyVecEnv)", 8, "dummy"),
        ("2 proc x2 (SubprocVecEnv)", 2, "subproc"),
        ("1 proc x8 (native batch)", 8, "native"),
        ("1 proc x64 (DummyVecEnv)", 64, "dummy"),
        ("1 proc x64 (native batch)", 64, "native"),
    ]
    print(f"{'env':20s} {'case':28s} {'PPO env steps/s':>16s}")
    for env_id in envs:
        has_native = gym.spec(env_id).vector_entry_point is not None
        for label, n, kind in cases:
            if kind == "native" and not has_native:
                continue
            rates = [
                steps_per_second(env_id, n, kind, args.steps, seed=r) for r in range(args.repeats)
            ]
            print(f"{env_id:20s} {label:28s} {statistics.median(rates):16,.0f}", flush=True)


if __name__ == "__main__":
    main()

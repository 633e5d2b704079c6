#!/usr/bin/env python
"""Train a stable-baselines3 agent (PPO, SAC, TD3, A2C, DDPG) on a vehgym env id.

Hyperparameters come from ``agents/<EnvId>/<algo>.yml`` in rl-baselines3-zoo format (the env
id is the top-level key, so the same file works as ``rl_zoo3.train -conf``).  The trained model
is written to a fresh run folder ``runs/<EnvId>/<algo>_s<seed>_<date>/`` (git-ignored) as
``<algo>.zip`` with ``<algo>_vecnormalize.pkl`` (when the config normalizes) and ``<algo>.json``
(command, wall time, timesteps, final paper-scenario evaluation, date), beside the checkpoints,
the best-on-eval model and the TensorBoard logs.  ``--out DIR`` writes the three files to
``DIR/<EnvId>/`` instead; ``--ship`` writes them to ``agents/<EnvId>/``, replacing the shipped
agent (``--out agents`` without ``--ship`` is refused).

Every argument is checked before training starts (env kwargs, scenario, hyperparameter names
and values by a dry construction of the model, output folders); a bad one is one line naming
it, exit code 2.  SB3 rounds ``--timesteps`` up to whole rollouts (PPO/A2C: n_steps x n_envs)
and says so in the first lines.

Examples::

    python train.py --env TruckRollover-v0 --algo ppo            # into runs/.../
    python train.py --env TruckRollover-v0 --algo ppo --ship     # replace agents/TruckRollover-v0/ppo*
    python train.py --env TruckRollover-v0 --algo sac --timesteps 100000 --seed 1 --out /tmp/agents
    python train.py --env TruckRollover-v0 --algo ppo --hyperparams n_steps=256 batch_size=64
    python train.py --env WheelSlip-v0 --algo ppo --backend ray --seeds 0-4 --ship   # Tune sweep

``--backend ray`` (the ray extra) runs one Ray Tune trial per seed (and per sampled
configuration with ``--search``) through the same :func:`train`, scores each on held-out seeds
and keeps the winner (vehgym/tune_sweep.py; README "Scale-out on Ray").

Needs the ``rl`` extra (stable-baselines3, torch, tensorboard, pyyaml).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent
ALGOS = ("ppo", "sac", "td3", "a2c", "ddpg")
OFF_POLICY = ("sac", "td3", "ddpg")

# Used when an env has no config file for the algorithm (printed as a warning).
DEFAULT_HYPERPARAMS: dict[str, Any] = {
    "n_timesteps": 100_000,
    "policy": "MlpPolicy",
    "normalize": True,
    "policy_kwargs": "dict(net_arch=[64, 64])",
}

# Zoo keys that train.py understands but that are not algorithm constructor arguments.
_META_KEYS = (
    "n_timesteps",
    "policy",
    "n_envs",
    "normalize",
    "normalize_kwargs",
    "noise_type",
    "noise_std",
    "curriculum",
    "pretrain",
)
# Zoo keys train.py does not implement (rejected with a clear message rather than ignored).
_UNSUPPORTED = (
    "env_wrapper",
    "frame_stack",
    "callback",
    "vec_env_wrapper",
    "replay_buffer_class",
    "replay_buffer_kwargs",
)


class UsageError(Exception):
    """A bad command-line argument or config entry: reported as one line, exit code 2."""


# ----------------------------------------------------------------------------- configuration
def config_path(env_id: str, algo: str, root: Path = ROOT / "agents") -> Path:
    """Where the committed hyperparameters of ``algo`` on ``env_id`` live."""
    return root / env_id / f"{algo}.yml"


def load_hyperparams(
    env_id: str, algo: str, conf: Path | None = None
) -> tuple[dict[str, Any], str]:
    """The zoo-format entry for ``env_id`` in ``conf`` (default :func:`config_path`), and its source."""
    import yaml

    path = Path(conf) if conf is not None else config_path(env_id, algo)
    if not path.exists():
        if conf is not None:
            raise UsageError(f"--conf: config file {path} does not exist")
        print(
            f"train.py: warning: no {path}; using the built-in defaults {DEFAULT_HYPERPARAMS}",
            file=sys.stderr,
        )
        return dict(DEFAULT_HYPERPARAMS), "built-in defaults"
    shown = path.resolve()
    source = str(shown.relative_to(ROOT)) if shown.is_relative_to(ROOT) else str(path)
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    if env_id not in data:
        raise UsageError(
            f"{path} has no entry for {env_id} (top-level keys: {sorted(data)}); "
            "the file uses the rl-zoo layout: env id -> hyperparameters"
        )
    return dict(data[env_id] or {}), source


def _eval_expr(text: str) -> Any:
    """Evaluate a zoo string value such as ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``."""
    import torch.nn as nn

    return eval(
        text,
        {"__builtins__": {}},
        {
            "dict": dict,
            "nn": nn,
            "list": list,
            "tuple": tuple,
            "True": True,
            "False": False,
            "None": None,
        },
    )


def _schedule(value: Any) -> Any:
    """Zoo schedules: ``"lin_3e-4"`` is a linear decay from 3e-4 to 0; numbers pass through."""
    if isinstance(value, str):
        if value.startswith("lin_"):
            initial = float(value[4:])
            return lambda progress_remaining: progress_remaining * initial
        return float(value)
    return value


def _parse_override(items: list[str], what: str = "hyperparams") -> dict[str, Any]:
    import yaml

    out = {}
    for item in items:
        if "=" not in item:
            raise UsageError(f"--{what}: entries are KEY=VALUE, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            out[key.strip()] = yaml.safe_load(raw)
        except yaml.YAMLError as e:
            raise UsageError(f"--{what}: {item!r}: the value is not valid YAML ({e})") from None
    return out


def build_algo_kwargs(
    algo: str, hp: dict[str, Any], action_dim: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a zoo entry into (algorithm constructor kwargs, train.py settings)."""
    import numpy as np

    bad = [k for k in hp if k in _UNSUPPORTED]
    if bad:
        raise UsageError(f"zoo keys {bad} are not supported by train.py (use rl_zoo3 for those)")
    settings = {k: hp[k] for k in _META_KEYS if k in hp}
    kwargs = {k: v for k, v in hp.items() if k not in _META_KEYS}
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = _eval_expr(kwargs["policy_kwargs"])
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key])
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    noise = settings.get("noise_type")
    if noise:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        std = float(settings.get("noise_std", 0.1))
        cls = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}.get(
            noise
        )
        if cls is None:
            raise UsageError(f"noise_type must be 'normal' or 'ornstein-uhlenbeck', got {noise!r}")
        kwargs["action_noise"] = cls(np.zeros(action_dim), std * np.ones(action_dim))
    normalize = settings.get("normalize", False)
    norm_kwargs: dict[str, Any] = {}
    if isinstance(normalize, str):
        norm_kwargs = _eval_expr(normalize)
        normalize = True
    norm_kwargs.update(settings.get("normalize_kwargs") or {})
    if normalize and "gamma" in kwargs and "gamma" not in norm_kwargs:
        norm_kwargs["gamma"] = kwargs[
            "gamma"
        ]  # as the zoo does: reward normalization uses the algo's gamma
    settings["normalize"] = bool(normalize)
    settings["normalize_kwargs"] = norm_kwargs
    if "curriculum" in settings:
        settings["curriculum"] = parse_curriculum(settings["curriculum"])
    if "pretrain" in settings:
        settings["pretrain"] = parse_pretrain(settings["pretrain"])
    return kwargs, settings


_PRETRAIN_DEFAULTS: dict[str, Any] = {"steps": 50_000, "epochs": 20, "noise": 0.1, "lr": 1e-3}


def parse_pretrain(value: Any) -> dict[str, Any]:
    """The ``pretrain`` config entry: ``dict(controller=NAME, steps=50000, epochs=20,
    noise=0.1, lr=1e-3)`` (a mapping or its zoo string; all but ``controller`` optional).
    Before RL, train.py imitates the vehgym reference controller NAME (behaviour cloning with
    DART noise, :func:`pretrain_from_controller`)."""
    cfg = _eval_expr(value) if isinstance(value, str) else value
    if not isinstance(cfg, dict) or "controller" not in cfg:
        raise UsageError(f"pretrain must be dict(controller=NAME, ...), got {value!r}")
    unknown = sorted(set(cfg) - {"controller", *_PRETRAIN_DEFAULTS})
    if unknown:
        raise UsageError(
            f"pretrain: unknown keys {unknown}; valid: controller, {list(_PRETRAIN_DEFAULTS)}"
        )
    out = {**_PRETRAIN_DEFAULTS, **cfg}
    if not isinstance(out["controller"], str):
        raise UsageError(f"pretrain: controller must be a name, got {out['controller']!r}")
    for k, lo in (("steps", 1), ("epochs", 1)):
        if isinstance(out[k], bool) or not isinstance(out[k], int) or out[k] < lo:
            raise UsageError(f"pretrain: {k} must be an integer >= {lo}, got {out[k]!r}")
    for k in ("noise", "lr"):
        v = out[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 <= v < 10):
            raise UsageError(f"pretrain: {k} must be a number in [0, 10), got {v!r}")
    return out


_CURRICULUM_KEYS = ("method", "start", "end", "ramp")


def parse_curriculum(value: Any) -> dict[str, Any]:
    """The ``curriculum`` config entry: ``dict(method=..., start=..., end=..., ramp=...)`` (a
    mapping or its zoo string).  Before every rollout train.py calls the training envs'
    ``method(level)`` with ``level`` going linearly from ``start`` to ``end`` over the first
    ``ramp`` fraction of the timesteps, then held at ``end`` (e.g. Platoon-v0's
    ``set_difficulty``: the random family's difficulty, used from each env's next reset)."""
    cur = _eval_expr(value) if isinstance(value, str) else value
    if not isinstance(cur, dict) or set(cur) != set(_CURRICULUM_KEYS):
        raise UsageError(
            f"curriculum must be dict(method=..., start=..., end=..., ramp=...), got {value!r}"
        )
    if not isinstance(cur["method"], str) or not cur["method"].isidentifier():
        raise UsageError(f"curriculum: method must be a method name, got {cur['method']!r}")
    for k in ("start", "end", "ramp"):
        v = cur[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise UsageError(f"curriculum: {k} must be a finite number, got {v!r}")
    if not 0.0 < cur["ramp"] <= 1.0:
        raise UsageError(
            f"curriculum: ramp is a fraction of the timesteps in (0, 1], got {cur['ramp']}"
        )
    return {"method": cur["method"], **{k: float(cur[k]) for k in ("start", "end", "ramp")}}


def curriculum_level(cur: dict[str, Any], progress: float) -> float:
    """Curriculum level at ``progress`` (fraction of the timesteps done, 0..1)."""
    frac = min(max(progress, 0.0) / cur["ramp"], 1.0)
    return cur["start"] + (cur["end"] - cur["start"]) * frac


# ----------------------------------------------------------------------------- callbacks
def _tqdm_callback(total: int):
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    class TqdmCallback(BaseCallback):
        """Progress bar over environment steps (SB3's own needs rich; this needs only tqdm)."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, unit="step", dynamic_ncols=True, smoothing=0.05)
            self._last = self.num_timesteps

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self._last)
            self._last = self.num_timesteps
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmCallback()


def _save_best_callback(folder: Path, algo: str):
    from stable_baselines3.common.callbacks import BaseCallback

    class SaveBest(BaseCallback):
        """On a new best evaluation: ``<folder>/<algo>.zip`` plus the VecNormalize statistics of
        that moment (EvalCallback's own best_model.zip has none), loadable by ``load_agent``."""

        def _on_step(self) -> bool:
            folder.mkdir(parents=True, exist_ok=True)
            self.model.save(folder / f"{algo}.zip")
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                vn.save(str(folder / f"{algo}_vecnormalize.pkl"))
            return True

    return SaveBest()


def _curriculum_callback(cur: dict[str, Any], total: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class Curriculum(BaseCallback):
        """Sets the training envs' curriculum level before every rollout (:func:`parse_curriculum`);
        the level is logged as ``train/curriculum_level``."""

        def _on_rollout_start(self) -> None:
            level = curriculum_level(cur, self.num_timesteps / max(total, 1))
            self.training_env.env_method(cur["method"], level)
            self.logger.record("train/curriculum_level", level)

        def _on_step(self) -> bool:
            return True

    return Curriculum()


def pretrain_from_controller(
    model: Any, venv: Any, env_id: str, env_kwargs: dict, cfg: dict[str, Any], seed: int
) -> dict[str, float]:
    """Behaviour cloning of a reference controller into ``model.policy`` (before RL).

    The controller drives ``cfg["steps"]`` steps of the training scenario (episodes seeded
    ``seed + 10**6 + k``, away from the training envs' seeds and evaluate.py's 1000+); the
    executed action is its action plus N(0, ``noise``²) per entry, clipped to the box (DART:
    the data then covers the states a slightly wrong policy reaches), the label its clean
    action.  The observations update ``venv``'s VecNormalize statistics (when it normalizes),
    then the policy's deterministic action is fitted to the labels (MSE, Adam, ``epochs``
    passes of batches of 256): the Gaussian's mean for PPO/A2C, the actor's output for the
    off-policy algorithms (SAC: tanh of the mean, TD3/DDPG: the tanh actor, whose target
    network is then set to the fitted actor).  Returns the final MSE and the data size."""
    import gymnasium as gym
    import numpy as np
    import torch

    from vehgym import baselines

    env = gym.make(env_id, **env_kwargs)
    ctrl = baselines.make(cfg["controller"], env_id)
    rng = np.random.default_rng(seed + 10**6)
    obs_l, act_l = [], []
    k = 0
    while len(obs_l) < cfg["steps"]:
        obs, _ = env.reset(seed=seed + 10**6 + k)
        ctrl.reset(env)
        k += 1
        done = False
        while not done and len(obs_l) < cfg["steps"]:
            a, _ = ctrl.predict(obs)
            obs_l.append(obs)
            act_l.append(a)
            noisy = np.clip(a + cfg["noise"] * rng.standard_normal(a.shape), -1.0, 1.0)
            obs, _, term, trunc, _ = env.step(noisy.astype(np.float32))
            done = term or trunc
    env.close()
    X = np.asarray(obs_l, dtype=np.float32)
    Y = np.clip(np.asarray(act_l, dtype=np.float32), -1.0, 1.0)
    if hasattr(venv, "obs_rms"):  # VecNormalize: start RL from the statistics of this data
        venv.obs_rms.update(X.astype(np.float64))
        X = venv.normalize_obs(X)
    policy = model.policy

    def act(obs: Any) -> Any:
        if hasattr(policy, "get_distribution"):  # ActorCriticPolicy (PPO, A2C)
            return policy.get_distribution(obs).distribution.mean
        return policy._predict(obs, deterministic=True)  # SAC / TD3 / DDPG actor, in [-1, 1]

    opt = torch.optim.Adam(policy.parameters(), lr=cfg["lr"])
    Xt, Yt = torch.as_tensor(X), torch.as_tensor(Y)
    gen = torch.Generator().manual_seed(seed)
    loss = torch.zeros(())
    policy.set_training_mode(True)
    for _ in range(cfg["epochs"]):
        perm = torch.randperm(len(Xt), generator=gen)
        for i in range(0, len(Xt), 256):
            idx = perm[i : i + 256]
            loss = torch.mean((act(Xt[idx]) - Yt[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
    policy.set_training_mode(False)
    if hasattr(policy, "actor_target"):  # TD3 / DDPG: the critic's targets use the clone too
        policy.actor_target.load_state_dict(policy.actor.state_dict())
    with torch.no_grad():
        mse = float(torch.mean((act(Xt) - Yt) ** 2))
    print(
        f"train.py: pretrain: imitated {cfg['controller']!r} on {len(X)} steps ({k} episodes), MSE {mse:.2e}"
    )
    return {"mse": mse, "samples": float(len(X)), "episodes": float(k)}


# ----------------------------------------------------------------------------- training
class EnvFactory:
    """Picklable env constructor for SubprocVecEnv workers: imports vehgym (registering the ids)
    in the worker, then ``gym.make`` + ``Monitor``."""

    def __init__(self, env_id: str, env_kwargs: dict) -> None:
        self.env_id, self.env_kwargs = env_id, dict(env_kwargs)

    def __call__(self):
        import gymnasium as gym
        from stable_baselines3.common.monitor import Monitor

        import vehgym  # noqa: F401  (registers the env ids in a fresh worker process)

        return Monitor(gym.make(self.env_id, **self.env_kwargs))


def _shallow_info_dummy_vec_env():
    """SB3's DummyVecEnv without the ``deepcopy`` of every step's infos.

    vehgym infos are flat dicts of plain floats, fresh every step (DESIGN), so a shallow copy
    of each dict is an exact copy; the deepcopy of ~100 keys x n_envs per step took 28 % of a
    Platoon-v0 PPO run's time (cProfile, 8 envs)."""
    import numpy as np
    from stable_baselines3.common.vec_env import DummyVecEnv

    class ShallowInfoDummyVecEnv(DummyVecEnv):
        def step_wait(self):
            for i in range(self.num_envs):
                obs, self.buf_rews[i], terminated, truncated, info = self.envs[i].step(
                    self.actions[i]
                )
                self.buf_infos[i] = info
                self.buf_dones[i] = terminated or truncated
                info["TimeLimit.truncated"] = truncated and not terminated
                if self.buf_dones[i]:
                    info["terminal_observation"] = obs
                    obs, self.reset_infos[i] = self.envs[i].reset()
                self._save_obs(i, obs)
            return (
                self._obs_from_buf(),
                np.copy(self.buf_rews),
                np.copy(self.buf_dones),
                [dict(i) for i in self.buf_infos],
            )

    return ShallowInfoDummyVecEnv


def make_vec_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict, vec_env: str = "auto"):
    """``n_envs`` Monitor-wrapped copies of ``env_id``; env i is seeded with ``seed + i`` at its
    first reset (then continues its own stream).  ``vec_env="auto"`` is DummyVecEnv (without its
    per-step deepcopy of the infos, :func:`_shallow_info_dummy_vec_env`): a vehgym
    step (30–70 µs) is cheaper than SubprocVecEnv's inter-process round trip, and on the 2-core
    machines 8 envs in one process trained 3.3x faster than 2 processes (benchmarks/bench_training.py);
    ``"subproc"`` still gives one process per env.  ``"native"`` steps all envs as one batch
    (the env's ``vector_entry_point``, same-step autoreset) behind vehgym's SB3 adapter
    (``vehgym.sb3_vec.GymnasiumVecEnv``) and ``VecMonitor``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec_env == "native":
        import gymnasium as gym
        from gymnasium.vector import AutoresetMode
        from stable_baselines3.common.vec_env import VecMonitor

        import vehgym  # noqa: F401  (registers the env ids)
        from vehgym.sb3_vec import GymnasiumVecEnv

        if gym.spec(env_id).vector_entry_point is None:
            raise SystemExit(
                f"train.py: error: --vec-env native: {env_id} has no native vector env"
            )
        native = gym.make_vec(
            env_id,
            num_envs=n_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP,
            **env_kwargs,
        )
        batched = VecMonitor(GymnasiumVecEnv(native))
        batched.seed(seed)
        batched.action_space.seed(seed)
        return batched
    fns = [EnvFactory(env_id, env_kwargs) for _ in range(n_envs)]
    if vec_env == "subproc":
        venv = SubprocVecEnv(fns)
    elif vec_env == "dummy":
        venv = DummyVecEnv(fns)
    else:  # auto: DummyVecEnv, minus its per-step deepcopy of the infos
        venv = _shallow_info_dummy_vec_env()(fns)
    venv.seed(seed)
    venv.action_space.seed(seed)
    return venv


def final_evaluation(
    env_id: str, model_path: Path, env_kwargs: dict, seed: int = 0
) -> dict[str, float]:
    """Metrics of the shipped files on the paper scenario, through the shared evaluation code."""
    import gymnasium as gym

    from vehgym.agents import load_agent
    from vehgym.evaluation import rollout

    policy = load_agent(model_path)
    kw = {k: v for k, v in env_kwargs.items() if k != "scenario"}
    env = gym.make(env_id, scenario="paper", **kw)
    try:
        ep = rollout(env, policy, seed=seed, policy_name=model_path.stem)
    finally:
        env.close()
    return {k: v for k, v in ep.metrics.items() if isinstance(v, float) and math.isfinite(v)}


def train(
    args: argparse.Namespace,
    argv: list[str],
    *,
    extra_callbacks: list | None = None,
    resume: Path | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Train, save and evaluate; returns the trained model and the record written to ``<algo>.json``.

    ``extra_callbacks`` are SB3 callbacks run beside train.py's own (a Ray Tune trial adds its
    checkpoint reporter, vehgym.tune_sweep); ``resume`` is a folder with ``<algo>.zip`` (and
    ``<algo>_vecnormalize.pkl``) saved mid-run: training continues from it up to the same total
    step count (an off-policy algorithm restarts with an empty replay buffer)."""
    import gymnasium as gym
    import numpy as np
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import vehgym

    if args.env not in vehgym.ENV_IDS:
        raise SystemExit(
            f"train.py: error: unknown env {args.env!r}; registered: {list(vehgym.ENV_IDS)}"
        )
    torch.set_num_threads(args.threads)
    set_random_seed(args.seed)

    hp, source = load_hyperparams(args.env, args.algo, args.conf)
    hp.update(_parse_override(args.hyperparams))
    env_kwargs = {"scenario": args.scenario, **_parse_override(args.env_kwargs, "env-kwargs")}
    probe = gym.make(args.env, **env_kwargs)
    action_dim = int(np.prod(probe.action_space.shape))
    probe.close()
    algo_kwargs, settings = build_algo_kwargs(args.algo, hp, action_dim)
    timesteps = int(
        args.timesteps if args.timesteps is not None else settings.get("n_timesteps", 100_000)
    )
    n_envs = int(args.n_envs if args.n_envs is not None else settings.get("n_envs", 1))
    effective, why = effective_timesteps(args.algo, algo_kwargs, n_envs, timesteps)
    if effective != timesteps:
        print(f"train.py: note: {timesteps} timesteps -> {effective} env steps: {why}")

    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.run_dir) / args.env / f"{args.algo}_s{args.seed}_{stamp}"
    run_dir.mkdir(parents=True, exist_ok=True)
    # Default: the model goes into the fresh run folder; agents/ only with --ship (or --out).
    out_dir = run_dir if args.out is None else Path(args.out) / args.env
    out_dir.mkdir(parents=True, exist_ok=True)

    venv = make_vec_env(args.env, n_envs, args.seed, env_kwargs, args.vec_env)
    eval_env = DummyVecEnv([EnvFactory(args.env, {**env_kwargs, "scenario": "paper"})])
    eval_env.seed(args.seed)
    if settings["normalize"]:
        venv = VecNormalize(venv, **settings["normalize_kwargs"])
        eval_env = VecNormalize(
            eval_env,
            training=False,
            norm_reward=False,
            **{
                k: v
                for k, v in settings["normalize_kwargs"].items()
                if k not in ("norm_reward", "gamma")
            },
        )

    cls = getattr(sb3, args.algo.upper())
    if resume is not None:
        saved_norm = Path(resume) / f"{args.algo}_vecnormalize.pkl"
        if settings["normalize"] and saved_norm.exists():
            venv = VecNormalize.load(str(saved_norm), venv.venv)
        model = cls.load(
            Path(resume) / f"{args.algo}.zip",
            env=venv,
            device="cpu",
            tensorboard_log=str(run_dir),
            verbose=args.verbose,
        )
        print(f"train.py: resuming from {resume} at {model.num_timesteps} steps")
    else:
        model = cls(
            settings.get("policy", "MlpPolicy"),
            venv,
            seed=args.seed,
            device="cpu",
            tensorboard_log=str(run_dir),
            verbose=args.verbose,
            **algo_kwargs,
        )

    callbacks = []
    if args.checkpoint_freq > 0:
        callbacks.append(
            CheckpointCallback(
                max(args.checkpoint_freq // n_envs, 1),
                str(run_dir / "checkpoints"),
                name_prefix=args.algo,
                save_vecnormalize=settings["normalize"],
            )
        )
    if args.eval_freq > 0:
        callbacks.append(
            EvalCallback(
                eval_env,
                n_eval_episodes=1,
                eval_freq=max(args.eval_freq // n_envs, 1),
                callback_on_new_best=_save_best_callback(run_dir / "best", args.algo),
                log_path=str(run_dir / "eval"),
                deterministic=True,
                verbose=0,
            )
        )
    pretrain_stats = None
    if settings.get("pretrain"):
        pretrain_stats = pretrain_from_controller(
            model, venv, args.env, env_kwargs, settings["pretrain"], args.seed
        )
    if settings.get("curriculum"):
        cur = settings["curriculum"]
        venv.env_method(cur["method"], curriculum_level(cur, 0.0))  # the first episodes too
        callbacks.append(_curriculum_callback(cur, timesteps))
    if not args.no_progress:
        callbacks.append(_tqdm_callback(timesteps))
    callbacks.extend(extra_callbacks or [])

    t0 = time.perf_counter()
    model.learn(
        total_timesteps=max(timesteps - model.num_timesteps, 0) if resume else timesteps,
        callback=CallbackList(callbacks),
        tb_log_name="tb",
        progress_bar=False,
        reset_num_timesteps=resume is None,
    )
    wall = time.perf_counter() - t0

    model_path = out_dir / f"{args.algo}.zip"
    model.save(model_path)
    norm_path = out_dir / f"{args.algo}_vecnormalize.pkl"
    if settings["normalize"]:
        venv.save(str(norm_path))  # pickles the VecNormalize object (obs_rms, clip_obs, ...)
    elif norm_path.exists():
        norm_path.unlink()  # stale statistics would be applied to an unnormalized model
    model.save(run_dir / f"{args.algo}_final.zip")
    if settings["normalize"]:
        venv.save(str(run_dir / f"{args.algo}_final_vecnormalize.pkl"))
    venv.close()
    eval_env.close()

    metrics = final_evaluation(args.env, model_path, env_kwargs)
    record = {
        "env_id": args.env,
        "algo": args.algo,
        "command": "python " + " ".join(shlex.quote(a) for a in ["train.py", *argv]),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "wall_time_s": round(wall, 1),
        "timesteps": int(model.num_timesteps),
        "steps_per_s": round(model.num_timesteps / wall, 1),
        "seed": args.seed,
        "n_envs": n_envs,
        "vec_env": type(venv.venv if settings["normalize"] else venv).__name__,
        "train_scenario": args.scenario,
        "env_kwargs": env_kwargs,
        "config": source,
        "hyperparams": hp,
        **({"pretrain": pretrain_stats} if pretrain_stats else {}),
        "final_eval": {
            "scenario": "paper",
            "seed": 0,
            "return": metrics.get("return"),
            "metrics": metrics,
        },
        "run_dir": str(run_dir),
        "versions": {
            "python": platform.python_version(),
            "stable_baselines3": sb3.__version__,
            "torch": torch.__version__,
            "gymnasium": gym.__version__,
            "vehgym": vehgym.__version__,
        },
        "machine": {
            "cpus": os.cpu_count(),
            "threads": args.threads,
            "platform": platform.platform(),
        },
    }
    (out_dir / f"{args.algo}.json").write_text(json.dumps(record, indent=2, default=str) + "\n")
    print(
        f"saved {model_path} ({model.num_timesteps} steps in {wall:.0f} s); paper-scenario return "
        f"{metrics.get('return', float('nan')):.1f}, failure {metrics.get('failure')}"
    )
    if args.out is None:
        print(
            f"(a fresh run folder: the shipped agent in agents/{args.env}/ is unchanged; "
            "--ship writes there)"
        )
    return model, record


def effective_timesteps(
    algo: str, algo_kwargs: dict[str, Any], n_envs: int, timesteps: int
) -> tuple[int, str]:
    """Env steps SB3 will really run for ``timesteps``, and why they differ (SB3 rounds up).

    On-policy algorithms (PPO, A2C) collect whole rollouts of ``n_steps x n_envs`` steps;
    off-policy ones step all envs together, ``train_freq`` steps at a time (whole episodes when
    its unit is "episode": not predictable, reported as is).
    """
    if algo in ("ppo", "a2c"):
        n_steps = int(algo_kwargs.get("n_steps", 2048 if algo == "ppo" else 5))
        chunk = n_steps * n_envs
        what = f"{algo.upper()} collects whole rollouts of n_steps x n_envs = {n_steps} x {n_envs}"
    else:
        tf = algo_kwargs.get("train_freq", 1)
        if isinstance(tf, (tuple, list)):
            if len(tf) > 1 and str(tf[1]).startswith("episode"):
                return timesteps, "train_freq counts episodes: SB3 stops after a whole episode"
            tf = tf[0]
        chunk = int(tf) * n_envs
        what = f"{algo.upper()} steps train_freq x n_envs = {int(tf)} x {n_envs} at a time"
    effective = int(math.ceil(timesteps / chunk) * chunk)
    return effective, f"{what} = {chunk} steps (rounded up)"


def _validate(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Check every argument before anything trains; each failure is one ``p.error`` line
    (exit code 2) naming the argument."""
    import inspect

    import gymnasium as gym

    import vehgym

    if args.env not in vehgym.ENV_IDS:
        p.error(f"--env: unknown env {args.env!r}; registered: {list(vehgym.ENV_IDS)}")
    agents = (ROOT / "agents").resolve()
    if args.ship:
        if args.out is not None and Path(args.out).resolve() != agents:
            p.error("--ship writes to agents/; do not combine it with another --out")
        args.out = ROOT / "agents"
    elif args.out is not None and Path(args.out).resolve() == agents:
        p.error(
            "--out agents would replace the shipped agents in agents/; pass --ship to do that "
            "on purpose (the default writes into a fresh run folder under --run-dir)"
        )
    for flag, folder in (("--out", args.out), ("--run-dir", args.run_dir)):
        if folder is None:
            continue
        try:
            Path(folder).mkdir(parents=True, exist_ok=True)
            probe = Path(folder) / ".train_write_test"
            probe.write_text("")
            probe.unlink()
        except OSError as e:
            p.error(f"{flag} {folder}: cannot write there ({e.strerror or e})")
    try:
        env_kwargs = _parse_override(args.env_kwargs, "env-kwargs")
        hp, source = load_hyperparams(args.env, args.algo, args.conf)
        overrides = _parse_override(args.hyperparams)
    except UsageError as e:
        p.error(str(e))
    if "scenario" in env_kwargs:
        p.error("--env-kwargs: pass the training scenario with --scenario, not scenario=")
    try:
        probe = gym.make(args.env, **env_kwargs)
        probe.close()
    except (ValueError, TypeError) as e:
        p.error(f"--env-kwargs: {e}")
    try:
        probe = gym.make(args.env, scenario=args.scenario, **env_kwargs)
        action_dim = int(probe.action_space.shape[0])
        probe.close()
    except (ValueError, TypeError) as e:
        p.error(f"--scenario {args.scenario!r}: {e}")

    import stable_baselines3 as sb3

    cls = getattr(sb3, args.algo.upper())
    valid = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    valid |= set(_META_KEYS)
    unknown = sorted(k for k in overrides if k not in valid and k not in _UNSUPPORTED)
    if unknown:
        p.error(
            f"--hyperparams: unknown key(s) {unknown} for {args.algo.upper()}; valid: {sorted(valid)}"
        )
    params = inspect.signature(cls.__init__).parameters
    for k, v in overrides.items():
        default = params[k].default if k in params else None
        numeric_default = isinstance(default, (int, float)) and not isinstance(default, bool)
        schedule = k in ("learning_rate", "clip_range", "clip_range_vf") and isinstance(v, str)
        if (
            numeric_default
            and not schedule
            and (isinstance(v, bool) or not isinstance(v, (int, float)))
        ):
            p.error(f"--hyperparams: {k}={v!r} must be a number (the default is {default!r})")
        if isinstance(default, int) and not isinstance(default, bool) and isinstance(v, float):
            if not v.is_integer():
                p.error(f"--hyperparams: {k}={v!r} must be an integer (the default is {default})")
            overrides[k] = int(v)
    hp.update(overrides)
    try:
        algo_kwargs, settings = build_algo_kwargs(args.algo, hp, action_dim)
    except UsageError as e:
        p.error(f"{source} / --hyperparams: {e}")
    except Exception as e:  # an unparsable policy_kwargs / schedule string
        p.error(f"{source} / --hyperparams: {type(e).__name__}: {e}")
    pre = settings.get("pretrain")
    if pre:
        from vehgym import baselines

        if pre["controller"] not in baselines.available(args.env):
            p.error(
                f"pretrain: no controller {pre['controller']!r} for {args.env}; "
                f"available: {sorted(baselines.available(args.env))}"
            )
    cur = settings.get("curriculum")
    if cur:
        probe = gym.make(args.env, scenario=args.scenario, **env_kwargs)
        fn = getattr(probe.unwrapped, cur["method"], None)
        if not callable(fn):
            p.error(f"curriculum: {args.env} has no method {cur['method']!r}")
        for k in ("start", "end"):
            try:
                fn(cur[k])
            except (ValueError, TypeError) as e:
                p.error(f"curriculum: {k}={cur[k]}: {e}")
        probe.close()
    # Dry construction on one env: SB3 checks the values (types, sizes) here, not 10 min in.
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([EnvFactory(args.env, {"scenario": args.scenario, **env_kwargs})])
    try:
        cls(settings.get("policy", "MlpPolicy"), venv, device="cpu", **algo_kwargs)
    except Exception as e:
        p.error(
            f"--hyperparams / {source}: {args.algo.upper()} rejects them: {type(e).__name__}: {e}"
        )
    finally:
        venv.close()


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``train.py: error: <argument>: <what is wrong>``, exit 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}  (--help lists the options)\n")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = _Parser(
        prog="train.py",
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--env", required=True, help="vehgym env id, e.g. TruckRollover-v0")
    p.add_argument("--algo", required=True, choices=ALGOS)
    p.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="total env steps (default: n_timesteps of the config)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of torch, numpy and the training envs (env i gets seed + i)",
    )
    p.add_argument(
        "--n-envs",
        type=int,
        default=None,
        help="parallel training envs (default: n_envs of the config, else 1)",
    )
    p.add_argument(
        "--vec-env",
        choices=("auto", "dummy", "subproc", "native"),
        default="auto",
        help="auto (default): DummyVecEnv, faster than subprocesses for these cheap envs; "
        "subproc: one process per env; native: the env's batched vector env (one array step)",
    )
    p.add_argument(
        "--scenario", default="random", help="training scenario passed to gym.make (default random)"
    )
    p.add_argument(
        "--env-kwargs",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="extra gym.make kwargs (YAML values)",
    )
    p.add_argument(
        "--conf",
        type=Path,
        default=None,
        help="zoo-format config (default agents/<EnvId>/<algo>.yml)",
    )
    p.add_argument(
        "--hyperparams",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override config entries (YAML values), e.g. n_steps=256 learning_rate=1e-3",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output root; files go to <out>/<EnvId>/ (default: the fresh run folder "
        "<run-dir>/<EnvId>/<algo>_s<seed>_<date>/); agents/ only with --ship",
    )
    p.add_argument(
        "--ship",
        action="store_true",
        help="write into agents/<EnvId>/, replacing the shipped agent that evaluate.py loads",
    )
    p.add_argument(
        "--run-dir",
        type=Path,
        default=ROOT / "runs",
        help="checkpoints, eval logs and TensorBoard (default runs/)",
    )
    p.add_argument(
        "--eval-freq",
        type=int,
        default=20_000,
        help="env steps between paper-scenario evaluations (0: off)",
    )
    p.add_argument(
        "--checkpoint-freq",
        type=int,
        default=100_000,
        help="env steps between checkpoints (0: off)",
    )
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (0, 1, 2)")
    _add_sweep_arguments(p)
    args = p.parse_args(argv)
    for name in ("timesteps", "n_envs"):
        v = getattr(args, name)
        if v is not None and v < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.threads < 1:
        p.error("--threads must be >= 1")
    for name in ("eval_freq", "checkpoint_freq"):
        if getattr(args, name) < 0:
            p.error(f"--{name.replace('_', '-')} must be >= 0 (0: off)")
    if args.verbose not in (0, 1, 2):
        p.error(f"--verbose must be 0, 1 or 2, got {args.verbose}")
    _check_sweep_arguments(p, args)
    _validate(p, args)
    return args


# ----------------------------------------------------------------------------- Ray Tune sweeps
_SWEEP_ONLY = ("seeds", "search", "num_samples", "address", "num_cpus", "resume")


def _add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    """Issue 14: ``--backend ray`` runs :func:`train` as Ray Tune trials (vehgym.tune_sweep)."""
    g = p.add_argument_group(
        "sweeps (--backend ray; the ray extra)",
        "One Tune trial per seed (and per sampled configuration with --search), each trained "
        "by the same train() as a serial run, checkpointed, and scored on held-out seeds "
        "(--heldout-seeds, never evaluate.py's 1000-1019) and on evaluate.py's named scenarios "
        "(seed 0); the winner fails the fewest named scenarios, then has the lowest held-out "
        "failure rate, then the highest mean return.  Results: <run-dir>/<EnvId>/"
        "<algo>_sweep_<date>/ (sweep.json, sweep.csv, winner/); --ship or --out also write "
        "the winner there, with the sweep table in <algo>.json.",
    )
    g.add_argument(
        "--backend",
        choices=("serial", "ray"),
        default="serial",
        help="serial (default): one run in this process; ray: a Ray Tune sweep",
    )
    g.add_argument(
        "--seeds", default=None, help="training seeds, e.g. 0-4 or 0,3,7 (default: --seed)"
    )
    g.add_argument(
        "--search",
        type=Path,
        default=None,
        help="YAML search space, hyperparameter -> {loguniform|uniform: [lo, hi]} | "
        "{int|logint: [lo, hi]} | {choice: [v, ...]}; sampled by Optuna (TPE) through Tune",
    )
    g.add_argument(
        "--num-samples",
        type=int,
        default=None,
        help="--search: trials to sample (default: one per seed); trial i trains seed i mod |seeds|",
    )
    g.add_argument("--search-seed", type=int, default=0, help="seed of the Optuna sampler")
    g.add_argument(
        "--heldout-seeds",
        default="2000-2019",
        help="randomized-scenario seeds that score each trial (default 2000-2019: disjoint from "
        "evaluate.py's 1000-1019 and from the training env seeds)",
    )
    g.add_argument(
        "--address", default=None, help="Ray cluster (auto or HOST:PORT; default: a local instance)"
    )
    g.add_argument(
        "--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)"
    )
    g.add_argument(
        "--resume",
        type=Path,
        default=None,
        help="an earlier sweep folder: Tuner.restore it (finished trials are kept, unfinished "
        "ones continue from their last checkpoint)",
    )


def _check_sweep_arguments(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Sweep options: one line each, exit code 2, before anything starts."""
    if args.backend != "ray":
        given = [f"--{k.replace('_', '-')}" for k in _SWEEP_ONLY if getattr(args, k) is not None]
        if given:
            p.error(f"{', '.join(given)} need --backend ray")
        return
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        p.error('--backend ray needs Ray Tune and Optuna: pip install -e ".[ray]"')
    from vehgym.tune_sweep import SweepError, load_search_space, parse_seeds

    try:
        args.seed_list = parse_seeds(args.seeds if args.seeds is not None else str(args.seed))
    except SweepError as e:
        p.error(f"--seeds: {e}")
    try:
        args.heldout_list = parse_seeds(args.heldout_seeds)
    except SweepError as e:
        p.error(f"--heldout-seeds: {e}")
    overlap = sorted(set(args.heldout_list) & set(range(1000, 1020)))
    if overlap:
        p.error(
            f"--heldout-seeds: {overlap} are evaluate.py's reporting seeds (1000-1019); "
            "choosing the winner on them would overstate the shipped agent"
        )
    if args.num_samples is not None:
        if args.search is None:
            p.error("--num-samples needs --search (without it, one trial per seed)")
        if args.num_samples < 1:
            p.error(f"--num-samples must be >= 1, got {args.num_samples}")
    args.space = None
    if args.search is not None:
        try:
            args.space = load_search_space(args.search, args.algo)
        except SweepError as e:
            p.error(f"--search {args.search}: {e}")
    if args.num_cpus is not None and args.num_cpus < 1:
        p.error(f"--num-cpus must be >= 1, got {args.num_cpus}")
    if args.num_cpus is not None and args.address is not None:
        p.error("--num-cpus sizes a local Ray instance; a cluster (--address) has its own CPUs")
    if args.resume is not None and not (Path(args.resume) / "tune").is_dir():
        p.error(f"--resume {args.resume}: not a sweep folder (no tune/ experiment in it)")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    if args.backend == "ray":
        from vehgym.tune_sweep import run_sweep

        return run_sweep(args, argv)
    train(args, argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())

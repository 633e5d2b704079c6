#!/usr/bin/env python
"""Fuzz every registered vehgym env: random kwargs within range, random scenarios, random actions.

For each env id in ``vehgym.ENV_IDS`` (new envs are included automatically) the script runs
episodes until ``--steps`` env steps have been taken.  Each episode builds the env with random
constructor kwargs drawn inside their documented ranges, resets it with a random seed (the
``"random"`` scenario family, where the env has one, redraws the scenario at every reset) and
steps it with random actions (uniform in [-1.25, 1.25]^n, so clipping is exercised, with 5 %
of the steps at the corners ±1).  It counts:

* exceptions (by type and message) from ``step``/``reset`` (construction refusals of a drawn
  kwarg set are counted apart: they are the documented ``ValueError`` of a combination that the
  env refuses, e.g. an ``n_substeps`` too coarse for the drawn wheel inertia);
* steps with a NaN/inf in the observation, the reward or a numeric ``info`` value;
* observations outside ``observation_space``.

Kwargs: an env module may define ``fuzz_kwargs(rng) -> dict`` (random kwargs inside its
documented ranges); without it the env is built with ``scenario="random"`` when it accepts that,
else with its defaults.

    python benchmarks/fuzz_envs.py                     # 10^6 steps per env
    nice -n 10 python benchmarks/fuzz_envs.py --steps 100000 --env WheelSlip-v0
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def kwargs_sampler(env_id: str):
    """``rng -> kwargs`` for ``env_id``: the env module's ``fuzz_kwargs`` or a default."""
    import gymnasium as gym

    entry = gym.spec(env_id).entry_point
    module = importlib.import_module(str(entry).split(":")[0]) if isinstance(entry, str) else None
    fn = getattr(module, "fuzz_kwargs", None)
    if callable(fn):
        return fn
    try:
        gym.make(env_id, scenario="random").close()
        return lambda rng: {"scenario": "random"}
    except Exception:  # noqa: BLE001 - no "random" scenario: defaults
        return lambda rng: {}


def _bad_info(info: dict) -> int:
    n = 0
    for v in info.values():
        if isinstance(v, (int, float, np.floating, np.integer)) and not math.isfinite(float(v)):
            n += 1
    return n


def _progress_line(env_id: str, c: dict) -> str:
    n_exc = sum(c["exceptions"].values())
    return (
        f"| {env_id} | {c['steps']} | {c['episodes']} | {c['refused_kwargs']} | {n_exc} | "
        f"{c['nan_obs']} | {c['nan_reward']} | {c['nan_info']} | {c['out_of_space']} | "
        f"{c['wall_s'] if 'wall_s' in c else round(time.perf_counter() - c['_t0'], 1)} |"
    )


def fuzz_env(
    env_id: str,
    steps: int,
    seed: int = 0,
    max_episode_steps: int = 5000,
    progress_every: int = 0,
) -> dict:
    """Run ``steps`` random steps on ``env_id``; returns the counts.  With ``progress_every``,
    prints the running counts (a table row, prefixed ``progress``) every that many steps, so an
    interrupted run still reports how far it got."""
    import gymnasium as gym

    rng = np.random.default_rng(seed)
    sample = kwargs_sampler(env_id)
    counts: dict = {
        "steps": 0,
        "episodes": 0,
        "refused_kwargs": 0,
        "exceptions": Counter(),
        "nan_obs": 0,
        "nan_reward": 0,
        "nan_info": 0,
        "out_of_space": 0,
    }
    t0 = time.perf_counter()
    counts["_t0"] = t0
    next_report = progress_every
    while counts["steps"] < steps:
        if progress_every and counts["steps"] >= next_report:
            print("progress " + _progress_line(env_id, counts), flush=True)
            next_report += progress_every
        try:
            kw = sample(rng)
            env = gym.make(env_id, **kw)
        except ValueError:  # a drawn combination the env (or its scenario) refuses, documented
            counts["refused_kwargs"] += 1
            continue
        space = env.observation_space
        n_act = int(np.prod(env.action_space.shape))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                obs, info = env.reset(seed=int(rng.integers(2**31)))
                counts["episodes"] += 1
                done, k = False, 0
                while not done and k < max_episode_steps and counts["steps"] < steps:
                    if rng.uniform() < 0.05:
                        a = rng.choice([-1.0, 1.0], size=n_act)
                    else:
                        a = rng.uniform(-1.25, 1.25, size=n_act)
                    obs, r, te, tr, info = env.step(
                        a.astype(np.float32).reshape(env.action_space.shape)
                    )
                    counts["steps"] += 1
                    k += 1
                    counts["nan_obs"] += int(not np.all(np.isfinite(obs)))
                    counts["nan_reward"] += int(not math.isfinite(float(r)))
                    counts["nan_info"] += int(_bad_info(info) > 0)
                    counts["out_of_space"] += int(not space.contains(obs))
                    done = te or tr
        except Exception as e:  # noqa: BLE001 - counting every exception is the point
            msg = f"{type(e).__name__}: {str(e)[:160]}"
            if not counts["exceptions"]:
                print(f"first exception ({env_id}, kwargs {kw!r}): {msg}", flush=True)
            counts["exceptions"][msg] += 1
        finally:
            env.close()
    counts["wall_s"] = round(time.perf_counter() - t0, 1)
    del counts["_t0"]
    return counts


def main(argv: list[str] | None = None) -> int:
    import vehgym

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="env steps per env (10^6)")
    ap.add_argument("--env", action="append", help="env id (repeatable; default: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--progress", type=int, default=0, help="print the running counts every N steps (0: off)"
    )
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error("--steps must be >= 1")
    ids = args.env or list(vehgym.ENV_IDS)
    unknown = [e for e in ids if e not in vehgym.ENV_IDS]
    if unknown:
        ap.error(f"unknown env ids {unknown}; registered: {list(vehgym.ENV_IDS)}")
    print(
        "| env | steps | episodes | refused kwarg draws | exceptions | NaN/inf obs | NaN/inf "
        "reward | NaN/inf info | obs outside space | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    bad = 0
    for env_id in ids:
        c = fuzz_env(env_id, args.steps, args.seed, progress_every=args.progress)
        n_exc = sum(c["exceptions"].values())
        bad += n_exc + c["nan_obs"] + c["nan_reward"] + c["nan_info"] + c["out_of_space"]
        print(_progress_line(env_id, c), flush=True)
        for msg, n in c["exceptions"].most_common(10):
            print(f"    {n} x {msg}")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())

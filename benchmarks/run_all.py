#!/usr/bin/env python
"""One benchmark command for the whole suite: env and vector-env throughput, controller time per
step, and peer anchors measured in the same run.

    python benchmarks/run_all.py [--quick] [--json results/bench.json] [--envs ID ...]

For every vehgym env id it prints:

* single-env steps/s (one ``gym.make`` env with its wrappers, random actions,
  ``scenario="random"``, rendering off, reset at each episode end; 2000 warm-up steps, then the
  best of 3 blocks of 1 s wall time);
* vector env-steps/s at N = 1, 64, 1024 for the native batch (``vectorization_mode=
  "vector_entry_point"``, where the env has one), ``SyncVectorEnv`` and ``AsyncVectorEnv``
  (AsyncVectorEnv only up to N = 64: 1024 processes do not fit a 2-core machine; 3 warm-up
  steps, then the best of 3 blocks of 1 s);
* per-step time p50 / p99 (ms) of every registered reference controller on the paper scenario;

and, as anchors in the same run, Gymnasium ``CartPole-v1`` (native and sync), ``Pendulum-v1``,
and highway-env ``lane-keeping-v0`` (if installed).  The table goes to stdout and, with
``--json``, to a JSON file with the machine, versions and date.  ``--quick`` (under a minute)
uses one block of 0.15 s, 200 warm-up steps and N = 1, 64 only.  Not a test: numbers depend on the machine and its load;
compare ratios within one run.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import vehgym


def _best_rate(step: Callable[[int], None], per_call: int, min_s: float, repeats: int) -> float:
    """Best of ``repeats`` timed blocks of at least ``min_s`` s of wall time each, in steps/s;
    ``step(i)`` does one call worth ``per_call`` steps.  Blocks run for a time, not a count:
    the former fixed 200 vector steps at N = 64 lasted ~0.1 s, and back-to-back repeats of it
    differed by 1.4x under load (a scheduling hiccup or a cluster of autoresets)."""
    best, i = 0.0, 0
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while True:
            for _ in range(10):
                step(i)
                i += 1
            n += 10
            dt = time.perf_counter() - t0
            if dt >= min_s:
                break
        best = max(best, n * per_call / dt)
    return best


def _single_rate(make: Callable[[], gym.Env], warmup: int, min_s: float, repeats: int) -> float:
    """Steps/s of one env as a user runs it: one ``gym.make`` env (its wrappers included),
    random actions (pre-drawn), reset at the end of each episode, ``warmup`` steps first (JIT
    loading, caches), then the best of ``repeats`` blocks of ``min_s`` s."""
    env = make()
    env.reset(seed=0)
    env.action_space.seed(0)
    acts = [env.action_space.sample() for _ in range(2000)]

    def step(i: int) -> None:
        _, _, te, tr, _ = env.step(acts[i % 2000])
        if te or tr:
            env.reset()

    for i in range(warmup):
        step(i)
    rate = _best_rate(step, 1, min_s, repeats)
    env.close()
    return rate


def _vector_rate(
    env_id: str, n: int, mode: str, min_s: float, repeats: int, kwargs: dict
) -> float | None:
    try:
        venv = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, **kwargs)
    except Exception as e:  # noqa: BLE001 - reported as "n/a" with the reason
        print(f"    {env_id} {mode} N={n}: n/a ({type(e).__name__}: {e})", file=sys.stderr)
        return None
    try:
        venv.reset(seed=0)
        venv.action_space.seed(0)
        acts = [venv.action_space.sample() for _ in range(16)]
        for a in acts[:3]:
            venv.step(a)
        return _best_rate(lambda i: venv.step(acts[i % 16]), n, min_s, repeats)
    finally:
        venv.close()


def _controller_times(env_id: str, episodes: int) -> dict[str, tuple[float, float]]:
    from vehgym.baselines import available, make
    from vehgym.evaluation import rollout

    out: dict[str, tuple[float, float]] = {}
    for name in available(env_id):
        t = []
        ctrl = make(name, env_id)  # unbound; rollout binds it after each reset
        # a controller made for one scenario kind (Platoon-v0: string or formation) runs there
        kinds = getattr(ctrl, "scenario_kinds", None)
        kwargs = {"scenario": kinds[0]} if kinds and "string" not in kinds else {}
        for s in range(episodes):
            env = gym.make(env_id, **kwargs)
            ep = rollout(env, ctrl, seed=s, policy_name=name)
            t.append(ep.trajectory["controller_time_s"] * 1e3)
            env.close()
        ms = np.concatenate(t)
        out[name] = (float(np.percentile(ms, 50)), float(np.percentile(ms, 99)))
    return out


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    v = {"python": platform.python_version()}
    for pkg in ("vehgym", "gymnasium", "numpy", "numba", "daqp", "osqp", "highway-env"):
        try:
            v[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            v[pkg] = "not installed"
    return v


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="fewer steps, N = 1 and 64 (< 1 min)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    ap.add_argument("--envs", nargs="*", default=None, help="vehgym env ids (default: all)")
    ap.add_argument("--no-controllers", action="store_true", help="skip controller timing")
    args = ap.parse_args(argv)
    envs = args.envs or list(vehgym.ENV_IDS)
    unknown = [e for e in envs if e not in vehgym.ENV_IDS]
    if unknown:
        ap.error(f"unknown env ids {unknown}; valid: {list(vehgym.ENV_IDS)}")
    warmup = 200 if args.quick else 2000
    min_s = 0.15 if args.quick else 1.0  # wall time per timed block
    repeats = 1 if args.quick else 3
    sizes = (1, 64) if args.quick else (1, 64, 1024)
    warnings.filterwarnings("ignore")

    results: dict[str, Any] = {
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
        },
        "versions": _versions(),
        "quick": args.quick,
        "single_steps_per_s": {},
        "vector_env_steps_per_s": {},
        "controller_ms_p50_p99": {},
    }
    anchors: dict[str, Callable[[], gym.Env]] = {
        "CartPole-v1": lambda: gym.make("CartPole-v1"),
        "Pendulum-v1": lambda: gym.make("Pendulum-v1"),
    }
    try:
        import highway_env  # noqa: F401

        anchors["lane-keeping-v0 (highway-env)"] = lambda: gym.make("lane-keeping-v0")
    except ImportError:
        print("highway-env not installed: skipping lane-keeping-v0", file=sys.stderr)

    print(f"{'single env':42s} {'steps/s':>12s}")
    for eid in envs:
        rate = _single_rate(lambda e=eid: gym.make(e, scenario="random"), warmup, min_s, repeats)
        results["single_steps_per_s"][eid] = rate
        print(f"{eid:42s} {rate:12,.0f}")
    for name, make in anchors.items():
        rate = _single_rate(make, warmup if "highway" not in name else 50, min_s, repeats)
        results["single_steps_per_s"][name] = rate
        print(f"{name:42s} {rate:12,.0f}")

    print(f"\n{'vector env-steps/s':30s} {'N':>5s} {'native':>12s} {'sync':>12s} {'async':>12s}")
    for eid in [*envs, "CartPole-v1"]:
        kwargs = {} if eid == "CartPole-v1" else {"scenario": "random"}
        for n in sizes:
            row = {}
            for mode in ("vector_entry_point", "sync", "async"):
                if mode == "async" and n > 64:
                    row[mode] = None
                    continue
                row[mode] = _vector_rate(eid, n, mode, min_s, repeats, kwargs)
            results["vector_env_steps_per_s"].setdefault(eid, {})[str(n)] = row
            cells = [f"{v:12,.0f}" if v is not None else f"{'n/a':>12s}" for v in row.values()]
            print(f"{eid:30s} {n:5d} {' '.join(cells)}")

    if not args.no_controllers:
        print(f"\n{'controller (paper scenario)':42s} {'p50 ms':>9s} {'p99 ms':>9s}")
        for eid in envs:
            times = _controller_times(eid, 1)
            results["controller_ms_p50_p99"][eid] = times
            for name, (p50, p99) in times.items():
                print(f"{eid + ' ' + name:42s} {p50:9.4f} {p99:9.4f}")

    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

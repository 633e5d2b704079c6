#!/usr/bin/env python
"""Single-env throughput (steps/s, random actions, rendering off) of the vehgym envs, side by side
in the same run with gymnasium Pendulum-v1 and highway-env lane-keeping-v0 (if installed).

    python benchmarks/bench_env_throughput.py [--steps 20000] [--repeats 3]

Prints the median over repeats of steps per wall-clock second.  Not a test: numbers depend on
the machine; compare ratios within one run.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import gymnasium as gym

import vehgym


def steps_per_second(make, steps: int, seed: int = 0) -> float:
    env = make()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(min(steps, 5000))]
    for a in actions[:200]:  # warm-up (JIT, caches)
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    t0 = time.perf_counter()
    for i in range(steps):
        _, _, te, tr, _ = env.step(actions[i % len(actions)])
        if te or tr:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cases = {
        f"{eid} (vehgym)": (lambda e=eid: gym.make(e, scenario="random")) for eid in vehgym.ENV_IDS
    }
    cases["Pendulum-v1 (gymnasium)"] = lambda: gym.make("Pendulum-v1")
    try:
        import highway_env  # noqa: F401

        warnings.filterwarnings("ignore")
        cases["lane-keeping-v0 (highway-env)"] = lambda: gym.make("lane-keeping-v0")
    except ImportError:
        print("highway-env not installed: skipping lane-keeping-v0")
    print(f"{'env':40s} {f'steps/s (median of {args.repeats})':>24s}")
    for name, make in cases.items():
        n = args.steps if "highway" not in name else max(args.steps // 4, 1000)
        rates = [steps_per_second(make, n, seed=r) for r in range(args.repeats)]
        print(f"{name:40s} {statistics.median(rates):24,.0f}")


if __name__ == "__main__":
    main()

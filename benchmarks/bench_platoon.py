#!/usr/bin/env python
"""Platoon-v0 throughput: single-env steps/s for N = 5 and N = 20 (random actions, rendering
off) and each string controller's time per step.

    python benchmarks/bench_platoon.py [--steps 20000] [--repeats 3]

Env rows: ``string`` (dt = 10 ms, 1 RK4 sub-step per step) and ``random`` (dt = 50 ms, 5
sub-steps) at N = 5 and 20 vehicles.  Controller rows: median and p99 of ``predict`` on the
``string`` scenario (N = 6) and the ``brake`` scenario (N = 10).  Not a test: numbers depend on
the machine and its load.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import vehgym  # noqa: F401
from vehgym import baselines


def steps_per_second(scenario: str, n: int, steps: int, seed: int) -> float:
    env = gym.make("Platoon-v0", scenario=scenario, n_vehicles=n)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    acts = [env.action_space.sample() * 0.2 for _ in range(1000)]
    for a in acts[:200]:  # warm-up (JIT caches)
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    t0 = time.perf_counter()
    for i in range(steps):
        _, _, te, tr, _ = env.step(acts[i % len(acts)])
        if te or tr:
            env.reset()
    return steps / (time.perf_counter() - t0)


def controller_times(name: str, scenario: str) -> tuple[float, float]:
    env = gym.make("Platoon-v0", scenario=scenario)
    obs, _ = env.reset(seed=0)
    ctrl = baselines.make(name, env)
    times = []
    done = False
    while not done:
        t0 = time.perf_counter()
        a, _ = ctrl.predict(obs)
        times.append(time.perf_counter() - t0)
        obs, _, te, tr, _ = env.step(a)
        done = te or tr
    t = np.asarray(times[5:]) * 1e3
    return float(np.percentile(t, 50)), float(np.percentile(t, 99))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"{'env case':28s} {f'steps/s (median of {args.repeats})':>24s}")
    for scen in ("string", "random"):
        for n in (5, 20):
            rates = [steps_per_second(scen, n, args.steps, r) for r in range(args.repeats)]
            print(f"{f'{scen}, N = {n}':28s} {statistics.median(rates):24,.0f}")
    print(f"\n{'controller (scenario)':28s} {'p50 ms':>10s} {'p99 ms':>10s}")
    for name in baselines.available("Platoon-v0"):
        for scen in ("string", "brake"):
            try:
                p50, p99 = controller_times(name, scen)
            except ValueError:
                continue  # a formation controller on a string scenario
            print(f"{f'{name} ({scen})':28s} {p50:10.3f} {p99:10.3f}")


if __name__ == "__main__":
    main()

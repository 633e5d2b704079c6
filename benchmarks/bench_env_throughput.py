#!/usr/bin/env python
"""Single-env throughput (steps/s, random actions, rendering off) of the vehgym envs, side by side
in the same run with gymnasium Pendulum-v1 and highway-env lane-keeping-v0 (if installed).

    python benchmarks/bench_env_throughput.py [--steps 20000] [--repeats 3] [--only SUBSTR]
        [--plot docs/figures/env_throughput.png]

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
    ap.add_argument(
        "--only",
        action="append",
        default=None,
        help="keep only the cases whose name contains this text (repeatable)",
    )
    ap.add_argument("--plot", default=None, help="write a bar chart of the medians to this PNG")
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
    if args.only:
        cases = {k: v for k, v in cases.items() if any(o in k for o in args.only)}
    print(f"{'env':40s} {f'steps/s (median of {args.repeats})':>24s}")
    medians: dict[str, float] = {}
    for name, make in cases.items():
        n = args.steps if "highway" not in name else max(args.steps // 4, 1000)
        rates = [steps_per_second(make, n, seed=r) for r in range(args.repeats)]
        medians[name] = statistics.median(rates)
        print(f"{name:40s} {medians[name]:24,.0f}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 0.5 * len(medians) + 1.2))
        names = list(medians)
        ax.barh(names, [medians[n] for n in names], color="C0")
        for i, n in enumerate(names):
            ax.text(medians[n], i, f" {medians[n]:,.0f}", va="center", fontsize=8)
        ax.set_xlim(0, 1.2 * max(medians.values()))
        ax.set_xlabel("single-env steps per second (random actions, render off)")
        ax.invert_yaxis()
        fig.suptitle("env throughput, one run (see the command in the README)", fontsize=9)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()

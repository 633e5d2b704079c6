#!/usr/bin/env python
"""TruckRollover-v0 off the paper case (issue 12): the mismatch table and the noise check.

    python benchmarks/bench_truck_offpaper.py [--seeds 50] [--first 200]

Rows: every policy on ``--seeds`` randomized scenarios (seeds ``--first`` .. ; held out from the
evaluation seeds 1000-1019; the explicit-law build draws its scenarios from its own generator)
with the env's
``param_randomization=0.2`` (true m_s, h, I_xx, k_phi, C_f, C_r within ±20 % of nominal; the
scenarios' mu in [0.8, 1] is below the controllers' nominal 1), then ``mpc`` with the documented
sensor noise (``sensor_noise=1``) on 20 seeds, and the paper scenario's final offset
(max |Y - 10| over the last 3 s) per policy.  Columns: failures, mean return, peak |LTR| (max
over seeds), final offset (mean over the seeds that did not fail of max |Y - Y_ref| over the
last 3 s).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import vehgym  # noqa: F401
from vehgym.agents import shipped_agents
from vehgym.baselines import make
from vehgym.evaluation import rollout

POLICIES = ("none", "feedback", "mpc", "mpc-paper", "ars-mpc", "empc", "empc-paper", "sb3-ppo")


def _policy(name: str, env):
    if name in shipped_agents("TruckRollover-v0"):
        return shipped_agents("TruckRollover-v0")[name]()
    return make(name, env)


def table(policies, seeds, env_kwargs, title):
    print(f"\n{title}")
    print(
        f"{'policy':12s} {'failures':>9s} {'return':>9s} {'peak LTR':>9s} {'offset m':>9s}  failed seeds"
    )
    for name in policies:
        fails, rets, peaks, offs = [], [], [], []
        for s in seeds:
            env = gym.make("TruckRollover-v0", **env_kwargs)
            ep = rollout(env, _policy(name, env), seed=s, policy_name=name)
            m = ep.metrics
            rets.append(m["return"])
            peaks.append(m["ltr_peak"])
            if m["failure"]:
                fails.append(s)
            else:
                offs.append(m["final_max_error_m"])
        print(
            f"{name:12s} {len(fails):5d}/{len(seeds):<3d} {np.mean(rets):9.2f} {np.max(peaks):9.3f} "
            f"{np.mean(offs) if offs else float('nan'):9.3f}  {fails}",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--first", type=int, default=200)
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--paper-only", action="store_true", help="only the paper-scenario offsets")
    args = ap.parse_args()
    pols = args.policies.split(",")
    seeds = range(args.first, args.first + args.seeds)
    if args.paper_only:
        args.seeds = 0
    if args.seeds:
        _tables(pols, seeds, args)
    _paper(pols)


def _tables(pols, seeds, args) -> None:
    table(
        pols,
        seeds,
        {"scenario": "random", "param_randomization": 0.2},
        f"param_randomization=0.2, randomized scenarios, seeds {args.first}-{args.first + args.seeds - 1}",
    )
    table(
        [p for p in ("mpc", "empc") if p in pols],
        range(args.first, args.first + 20),
        {"scenario": "random", "sensor_noise": 1.0},
        f"sensor_noise=1, randomized scenarios, seeds {args.first}-{args.first + 19}",
    )


def _paper(pols) -> None:
    print("\npaper scenario: max |Y - 10| over the last 3 s (m)")
    for noise in (0.0, 1.0):
        for name in pols:
            env = gym.make("TruckRollover-v0", sensor_noise=noise)
            ep = rollout(env, _policy(name, env), seed=0, policy_name=name)
            tr = ep.trajectory
            last = tr["t"] >= 12.0
            off = float(np.max(np.abs(tr["y"][last] - 10.0))) if last.any() else float("nan")
            print(
                f"  sensor_noise={noise:g} {name:12s} offset {off:8.4f}  failure {ep.metrics['failure']:.0f}"
                f"  peak LTR {ep.metrics['ltr_peak']:.3f}  lift {np.max(tr['side_lifted']):.0f}"
            )


if __name__ == "__main__":
    main()

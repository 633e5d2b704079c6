#!/usr/bin/env python
"""Per-step controller time (p50 / p99 / max, ms) of the TruckRollover-v0 reference policies on
the paper scenario, and the QP solve time of each MPC backend.

    python benchmarks/bench_truck_controllers.py [--repeats 3]

The MPCs solve once per sample Ts (every second 20 ms env step by default); "per solve" rows
count only the QP calls, "per step" rows every predict() call.
"""

from __future__ import annotations

import argparse
import dataclasses

import gymnasium as gym
import numpy as np

import vehgym  # noqa: F401
from vehgym.baselines import available, make
from vehgym.baselines.truck_mpc import TruckMPC, TruckMPCDesign
from vehgym.evaluation import rollout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    policies = {
        name: (lambda n=name: make(n, "TruckRollover-v0")) for name in available("TruckRollover-v0")
    }
    policies["mpc (osqp)"] = lambda: TruckMPC(
        dataclasses.replace(TruckMPCDesign(), backend="osqp"), name="mpc-osqp"
    )
    policies["ars-mpc (osqp)"] = lambda: TruckMPC(
        dataclasses.replace(TruckMPCDesign(), backend="osqp", braking=False)
    )
    print(
        f"{'policy':18s} {'step p50':>9s} {'step p99':>9s} {'solve p50':>10s} {'solve p99':>10s} {'solve max':>10s}  (ms)"
    )
    for name, factory in policies.items():
        steps, solves = [], []
        for _ in range(args.repeats):
            env = gym.make("TruckRollover-v0")
            ctrl = factory()
            ep = rollout(env, ctrl, seed=0, policy_name=name)
            steps.append(ep.trajectory["controller_time_s"] * 1e3)
            if getattr(ctrl, "mpc", None) is not None:
                solves.append(np.asarray(ctrl._times[:: ctrl._every]) * 1e3)
        st = np.concatenate(steps)
        so = np.concatenate(solves) if solves else np.array([np.nan])
        print(
            f"{name:18s} {np.percentile(st, 50):9.4f} {np.percentile(st, 99):9.4f} "
            f"{np.percentile(so, 50):10.4f} {np.percentile(so, 99):10.4f} {np.max(so):10.4f}"
        )


if __name__ == "__main__":
    main()

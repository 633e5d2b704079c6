#!/usr/bin/env python
"""Per-step controller time (p50 / p99 / max, ms) of the TruckRollover-v0 reference policies on
the paper scenario, the per-solve time of the MPCs with and without the estimator, the explicit
law's point location (walk vs scan) and the cost of building ``empc`` instances.

    python benchmarks/bench_truck_controllers.py [--repeats 3] [--held-out 20]

The MPCs solve once per sample Ts (every second 20 ms env step by default); "per solve" rows
time ``solve_qp`` (QP assembly + solve for ``mpc``; point location + affine map, or the
implicit fallback, for ``empc``), "per step" rows every predict() call.  Point location is
measured over the paper scenario and ``--held-out`` randomized seeds from 1000 (not used to
build the laws).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import gymnasium as gym
import numpy as np

import vehgym  # noqa: F401
from vehgym.baselines import available, make
from vehgym.baselines.truck_empc import TruckEMPC
from vehgym.baselines.truck_mpc import TruckMPC, TruckMPCDesign
from vehgym.evaluation import rollout


def _timed(ctrl):
    """Wrap ``solve_qp``: wall time and this thread's CPU time per solve (s).  The CPU time
    (``time.thread_time``) leaves out the time the OS ran other processes, so on a loaded
    machine it is the better measure of the work a solve costs."""
    times: list[float] = []
    cpu: list[float] = []
    inner = ctrl.solve_qp

    def solve_qp(args):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        u = inner(args)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        return u

    ctrl.solve_qp = solve_qp
    return times, cpu


def _row(name, t_ms, extra=""):
    t = np.asarray(t_ms)
    print(
        f"{name:28s} {np.percentile(t, 50):9.4f} {np.percentile(t, 99):9.4f} {t.max():9.4f}  {extra}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--held-out", type=int, default=20)
    ap.add_argument("--only", default="", help="run only the per-solve variants containing this")
    args = ap.parse_args()

    print("building controllers in a fresh process (ms)")
    env = gym.make("TruckRollover-v0")
    env.reset(seed=0)
    for name in ("empc", "empc", "empc", "mpc"):
        t0 = time.perf_counter()
        make(name, env)  # binds and builds (env is reset): the law's regions on the first
        print(f"  make({name!r}, env): {1e3 * (time.perf_counter() - t0):9.2f}")

    print("\nper step on the paper scenario (ms):      p50       p99       max")
    for name in available("TruckRollover-v0") if args.repeats else []:
        steps = []
        for _ in range(args.repeats):
            env = gym.make("TruckRollover-v0")
            ep = rollout(env, make(name, env), seed=0, policy_name=name)
            steps.append(ep.trajectory["controller_time_s"] * 1e3)
        _row(name, np.concatenate(steps))

    print(
        "\nper solve, paper + held-out seeds (ms):   p50       p99       max   "
        "(wall; then thread CPU time p50 / p99 / max)"
    )
    seeds = [(0, "paper")] + [(1000 + i, "random") for i in range(args.held_out)]
    variants = {
        "mpc (daqp, estimator)": lambda: make("mpc", "TruckRollover-v0"),
        "mpc (daqp, no estimator)": lambda: make("mpc-paper", "TruckRollover-v0"),
        "mpc (osqp, estimator)": lambda: TruckMPC(
            dataclasses.replace(TruckMPCDesign(), backend="osqp")
        ),
        "empc (walk, estimator)": lambda: make("empc", "TruckRollover-v0"),
        "empc (walk, no estimator)": lambda: make("empc-paper", "TruckRollover-v0"),
        "empc (walk + scan on a miss, estimator)": lambda: _scan(
            make("empc", "TruckRollover-v0"), miss_only=True
        ),
        "empc (scan, estimator)": lambda: _scan(make("empc", "TruckRollover-v0")),
    }
    for label, factory in variants.items():
        if args.only not in label:
            continue
        t_all, c_all, steps_all, fallbacks, solves, misses = [], [], [], 0, 0, 0
        for seed, sc in seeds:
            ctrl = factory()
            times, cpu = _timed(ctrl)
            rollout(gym.make("TruckRollover-v0", scenario=sc), ctrl, seed=seed)
            t_all += times
            c_all += cpu
            if isinstance(ctrl, TruckEMPC):
                fallbacks += ctrl.fallbacks
                solves += len(ctrl.regions)
                steps_all += ctrl.law.walk_steps
                misses += ctrl.law.walk_misses
        c = np.asarray(c_all) * 1e3
        extra = f"cpu {np.percentile(c, 50):.4f} / {np.percentile(c, 99):.4f} / {c.max():.4f}"
        if solves:
            w = np.asarray(steps_all) if steps_all else np.zeros(1)
            extra += (
                f"; fallbacks {fallbacks}/{solves}; walk misses (scan) {misses}; facets crossed"
                f" p50 {np.percentile(w, 50):.0f} p99 {np.percentile(w, 99):.0f} max {w.max():.0f}"
            )
        _row(label, np.asarray(t_all) * 1e3, extra)


def _scan(ctrl: TruckEMPC, miss_only: bool = False) -> TruckEMPC:
    """``empc`` with the old scan point location (last region, neighbours, every region), or
    (``miss_only``) the walk with the scan instead of the QP on a walk miss."""
    inner = ctrl.reset

    def reset(env):
        inner(env)
        if ctrl.law is not None:
            if miss_only:
                ctrl.law.on_miss = "scan"
            else:
                ctrl.law.method = "scan"

    ctrl.reset = reset
    return ctrl


if __name__ == "__main__":
    main()

#!/usr/bin/env python
"""Stopping distances of every WheelSlip-v0 reference controller against the surface's bounds.

    python benchmarks/wheel_slip_stopping_table.py [--v0 20] [--actuator lagged|ideal]
                                                   [--model quarter-car|half-car] [--csv out.csv]

One deterministic episode per (controller, surface) on the ``emergency`` scenario (full braking
authority from t = 0, slip target 0.1), plus the ``mu-jump`` and ``paper`` scenarios.  Columns:
stopping distance to u_stop = 2 m/s (m), ratio to the ideal bound (v0² − u_stop²)/(2 μ_max g),
ratio to the locked-wheel bound (v0² − u_stop²)/(2 μ(1) g), peak slip, slip-error RMS after the
first 0.5 s, time locked, controller time per step (median, ms).  Not a test.
"""

from __future__ import annotations

import argparse
import csv
import time

import gymnasium as gym
import numpy as np

import vehgym  # noqa: F401
from vehgym import baselines

ENV_ID = "WheelSlip-v0"
SURFACES = ("dry-asphalt", "wet-asphalt", "cobblestone", "snow")


def episode(controller: str, **kw) -> dict:
    env = gym.make(ENV_ID, **kw)
    ctrl = baselines.make(controller, env)
    obs, info = env.reset(seed=0)
    ctrl.reset(env)
    slips, errs, times = [], [], []
    done = False
    while not done:
        t0 = time.perf_counter()
        a, _ = ctrl.predict(obs)
        times.append(time.perf_counter() - t0)
        obs, _, te, tr, info = env.step(a)
        slips.append(info["slip"])
        if info["t"] > 0.5:
            errs.append(info["slip_error"])
        done = te or tr
    env.close()
    return {
        "controller": controller,
        "case": kw.get("surface") or kw.get("scenario"),
        "distance": info.get("stopping_distance", float("nan")),
        "ideal": info["ideal_distance"],
        "locked": info["locked_distance"],
        "vs_ideal": info.get("stopping_distance", float("nan")) / info["ideal_distance"],
        "vs_locked": info.get("stopping_distance", float("nan")) / info["locked_distance"],
        "peak_slip": float(np.max(slips)),
        "slip_rmse": float(np.sqrt(np.mean(np.square(errs)))) if errs else float("nan"),
        "locked_s": info["lock_time"],
        "ms_p50": float(np.median(times) * 1e3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--v0", type=float, default=None, help="initial speed, m/s (default: scenario's)"
    )
    ap.add_argument("--actuator", default="lagged", choices=["lagged", "ideal"])
    ap.add_argument("--model", default="quarter-car", choices=["quarter-car", "half-car"])
    ap.add_argument("--csv", default=None, help="also write the rows to this CSV file")
    args = ap.parse_args()
    kw = {"actuator": args.actuator, "model": args.model}
    if args.v0 is not None:
        kw["v0"] = args.v0
    cases = [{"scenario": "emergency", "surface": s} for s in SURFACES]
    cases += [{"scenario": "mu-jump"}, {"scenario": "paper"}]
    rows = []
    for name in baselines.available(ENV_ID):
        for c in cases:
            rows.append(episode(name, **c, **kw))
    head = (
        f"{'controller':20s} {'case':12s} {'dist m':>8s} {'ideal m':>8s} {'locked m':>8s} {'/ideal':>7s} "
        f"{'/locked':>7s} {'peak λ':>7s} {'λ rmse':>7s} {'lock s':>6s} {'ms/step':>7s}"
    )
    print(
        f"WheelSlip-v0 stopping distances to u_stop = 2 m/s, model = {args.model}, actuator = {args.actuator}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['controller']:20s} {r['case']:12s} {r['distance']:8.2f} {r['ideal']:8.2f} {r['locked']:8.2f} "
            f"{r['vs_ideal']:7.3f} {r['vs_locked']:7.3f} {r['peak_slip']:7.3f} {r['slip_rmse']:7.4f} "
            f"{r['locked_s']:6.2f} {r['ms_p50']:7.3f}"
        )
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()

#!/usr/bin/env python
"""Stopping distances of every WheelSlip-v0 reference controller against the surface's bounds.

    python benchmarks/wheel_slip_stopping_table.py [--v0 20] [--actuator lagged|ideal]
                                                   [--model quarter-car|half-car] [--csv out.csv]
                                                   [--accel-noise 0.3] [--seeds 20]
                                                   [--controllers pid,abs] [--optimal]

One deterministic episode per (controller, surface) on the ``emergency`` scenario (full braking
authority from t = 0, slip target 0.1), plus the ``mu-jump``, ``snow-dry`` (snow, dry asphalt
from 30 m) and ``paper`` scenarios, for every registered controller: the thesis laws and the
surface-adaptive ``abs-*`` variants (:mod:`vehgym.baselines.wheel_slip_abs`).  ``oracle`` rows:
exact cancellation with the *true* surface as its nominal road and the true peak as target (a
known-surface reference, not a controller that could ship); ``lower bound`` rows (quarter car):
the proved bound of :func:`vehgym.baselines.wheel_slip_bounds.stopping_distance_lower_bound`
over every torque signal the actuator can produce; ``--optimal`` adds ``optimal`` rows, the
direct optimal-control solve on the env's plant (:func:`~vehgym.baselines.wheel_slip_bounds.
optimal_stop`, minutes per surface; snow is left out, its 11 s stop makes it too long).
``--actuator lag-only``: the spec's optional actuator (spec §8.1: 20 ms lag, no rate limit).
Then the randomized family
(``--seeds`` held-out seeds from 1000): mean and max distance ratio, episodes longer than the
open-loop (driver-demand) stop, failures (a locked wheel or no stop).  Columns:
stopping distance to u_stop = 2 m/s (m), ratio to the ideal bound (v0² − u_stop²)/(2 μ_max g),
ratio to the locked-wheel bound (v0² − u_stop²)/(2 μ(1) g), peak slip, slip-error RMS after the
first 0.5 s, time locked, controller time per step (median, ms).  Not a test.
"""

from __future__ import annotations

import argparse
import csv
import math
import time

import gymnasium as gym
import numpy as np

import vehgym  # noqa: F401
from vehgym import baselines
from vehgym.baselines.wheel_slip_bounds import optimal_stop, stopping_distance_lower_bound
from vehgym.envs.wheel_slip_scenarios import WheelSlipScenario, surface_params
from vehgym.models import wheel_slip as wsm

ENV_ID = "WheelSlip-v0"
SURFACES = ("dry-asphalt", "wet-asphalt", "cobblestone", "snow")


def episode(controller: str, seed: int = 0, **kw) -> dict:
    oracle = controller == "oracle"
    if oracle:  # known surface: nominal road = true road, target = its peak (single surface)
        surf = kw["surface"]
        kw = dict(kw, nominal_surface=surf, target_slip=surface_params(surf).lambda_star)
    env = gym.make(ENV_ID, **kw)
    ctrl = baselines.make("exact-cancellation" if oracle else controller, env)
    obs, info = env.reset(seed=seed)
    ctrl.reset(env)
    slips, errs, times = [], [], []
    done = te = False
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
    case = kw.get("surface") or kw.get("scenario")
    return {
        "controller": controller,
        "case": case if isinstance(case, str) else case.name,
        "distance": info.get("stopping_distance", float("nan")),
        "ideal": info["ideal_distance"],
        "locked": info["locked_distance"],
        "vs_ideal": info.get("stopping_distance", float("nan")) / info["ideal_distance"],
        "vs_locked": info.get("stopping_distance", float("nan")) / info["locked_distance"],
        "peak_slip": float(np.max(slips)),
        "slip_rmse": float(np.sqrt(np.mean(np.square(errs)))) if errs else float("nan"),
        "locked_s": info["lock_time"],
        "ms_p50": float(np.median(times) * 1e3),
        "failed": float((not te) or info["lock_time"] > 0.0),
    }


def bound_row(name: str, surface: str, b) -> dict:
    """A table row for a distance bound (no episode: NaN where a column needs one)."""
    nan = float("nan")
    return {
        "controller": name,
        "case": surface,
        "distance": b.distance,
        "ideal": b.ideal,
        "locked": nan,
        "vs_ideal": b.ratio,
        "vs_locked": nan,
        "peak_slip": nan,
        "slip_rmse": nan,
        "locked_s": 0.0,
        "ms_p50": nan,
        "failed": 0.0,
    }


SNOW_DRY = WheelSlipScenario(
    name="snow-dry", surfaces=("snow", "dry-asphalt"), switch_distances=(30.0,)
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--v0", type=float, default=None, help="initial speed, m/s (default: scenario's)"
    )
    ap.add_argument("--actuator", default="lagged", choices=["lagged", "ideal", "lag-only"])
    ap.add_argument("--model", default="quarter-car", choices=["quarter-car", "half-car"])
    ap.add_argument("--accel-noise", type=float, default=0.0, help="accelerometer noise, m/s^2")
    ap.add_argument("--seeds", type=int, default=20, help="randomized-family seeds (0: none)")
    ap.add_argument("--controllers", default=None, help="comma-separated (default: all)")
    ap.add_argument("--csv", default=None, help="also write the rows to this CSV file")
    ap.add_argument("--optimal", action="store_true", help="add the optimal-control rows (slow)")
    args = ap.parse_args()
    act = (
        wsm.BrakeActuatorParams(rate_max=math.inf) if args.actuator == "lag-only" else args.actuator
    )
    kw: dict = {"actuator": act, "model": args.model, "accel_noise": args.accel_noise}
    if args.v0 is not None:
        kw["v0"] = args.v0
    names = args.controllers.split(",") if args.controllers else baselines.available(ENV_ID)
    cases: list[dict] = [{"scenario": "emergency", "surface": s} for s in SURFACES]
    cases += [{"scenario": "mu-jump"}, {"scenario": SNOW_DRY}, {"scenario": "paper"}]
    rows = []
    for name in names:
        for c in cases:
            rows.append(episode(name, **c, **kw))
    if not args.controllers:
        for s in SURFACES:
            rows.append(episode("oracle", scenario="emergency", surface=s, **kw))
        if args.model == "quarter-car":
            actp = act if isinstance(act, wsm.BrakeActuatorParams) else None
            actp = actp or {"lagged": wsm.DEFAULT_ACTUATOR, "ideal": wsm.IDEAL_ACTUATOR}[act]
            params = wsm.QuarterCarParams(actuator=actp)
            v0 = args.v0 if args.v0 is not None else 20.0
            for s in SURFACES:
                sp = surface_params(s)
                rows.append(
                    bound_row("lower bound", s, stopping_distance_lower_bound(sp, v0, 2.0, params))
                )
                if args.optimal and s != "snow":
                    rows.append(bound_row("optimal", s, optimal_stop(sp, v0, 2.0, params)))
    head = (
        f"{'controller':24s} {'case':12s} {'dist m':>8s} {'ideal m':>8s} {'locked m':>8s} {'/ideal':>7s} "
        f"{'/locked':>7s} {'peak λ':>7s} {'λ rmse':>7s} {'lock s':>6s} {'ms/step':>7s}"
    )
    print(
        f"WheelSlip-v0 stopping distances to u_stop = 2 m/s, model = {args.model}, "
        f"actuator = {args.actuator}, accel noise = {args.accel_noise} m/s^2"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['controller']:24s} {r['case']:12s} {r['distance']:8.2f} {r['ideal']:8.2f} {r['locked']:8.2f} "
            f"{r['vs_ideal']:7.3f} {r['vs_locked']:7.3f} {r['peak_slip']:7.3f} {r['slip_rmse']:7.4f} "
            f"{r['locked_s']:6.2f} {r['ms_p50']:7.3f}"
        )
    if args.seeds:
        seeds = range(1000, 1000 + args.seeds)
        ref = {s: episode("open-loop", s, scenario="random", **kw)["distance"] for s in seeds}
        print(f"\nrandomized family, seeds {seeds.start}-{seeds.stop - 1}")
        print(
            f"{'controller':24s} {'mean /ideal':>11s} {'max /ideal':>10s} {'> open-loop':>11s} {'failures':>8s}"
        )
        for name in names:
            rr = [episode(name, s, scenario="random", **kw) for s in seeds]
            ratio = np.array([r["vs_ideal"] for r in rr])
            longer = [s for s, r in zip(seeds, rr, strict=True) if r["distance"] > ref[s]]
            fails = int(sum(r["failed"] for r in rr))
            print(
                f"{name:24s} {np.nanmean(ratio):11.4f} {np.nanmax(ratio):10.4f} "
                f"{len(longer):11d} {fails:8d}" + (f"  (longer: {longer})" if longer else "")
            )
            for r, s in zip(rr, seeds, strict=True):
                rows.append(dict(r, case=f"random-{s}"))
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()

#!/usr/bin/env python
"""Accuracy and cost of the wheel-slip plants' integrators (the evidence for the env's default).

    python benchmarks/bench_wheel_slip_integrators.py [--episodes 10] [--n 1024] [--steps 200]

Accuracy: ``--episodes`` random-command episodes per plant (quarter car, half car; the episodes
of ``tests/test_wheel_slip_etd.py``: commands uniform in [0, 3000] N m in half of the periods,
lagged or ideal actuator, a surface change, from 12 m/s to the slip guard) integrated by each
integrator and by the hybrid Radau reference (rtol 1e-9, wheel locks as events): max error of
u, the wheel speeds and s relative to each one's range.

Cost, A/B in one process: the integrator's CPU time per 10 ms period on random commands
(best of 5), the single env's steps/s (``gym.make``, random actions, best of 3) and the native
vector env's env-steps/s at ``--n`` sub-envs, for ``integrator="rk4"`` (20 sub-steps, the
reference) and ``"etdrk4"`` (the default, :mod:`vehgym.models.wheel_slip_etd`).  Not a test:
the timings depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import vehgym  # noqa: F401  (registers the envs)
from vehgym.models import burckhardt as bk
from vehgym.models import wheel_slip as ws
from vehgym.models import wheel_slip_etd as wse

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import test_wheel_slip_etd as episodes  # noqa: E402  (the tests' episodes and Radau reference)

INTEGRATORS = {"rk4": ws.DEFAULT_N_SUBSTEPS, "etdrk4": 2}


def accuracy(n_episodes: int) -> dict[tuple[bool, str], float]:
    worst: dict[tuple[bool, str], float] = {}
    for half in (False, True):
        for seed in range(n_episodes):
            params, roads, cmds = episodes._episode(seed, half)
            x0 = (ws.half_car_initial_state if half else ws.quarter_car_initial_state)(
                episodes.V0, params
            )
            if half:
                ref = episodes._radau_rollout(
                    lambda y, c, lk, k=0, P=params, R=roads: ws.half_car_deriv(
                        y, c, P, R[k], wheel_locked=lk
                    ),
                    x0, cmds, wheels=(1, 2), torques=(3, 4), torque_max=3000.0,
                    ideal=params.actuator.is_ideal, per_period=True, stop=0.9,
                )  # fmt: skip
                cols: tuple[int, ...] = (0, 1, 2, 5)
            else:
                ref = episodes._radau_rollout(
                    lambda y, c, lk, k=0, P=params, R=roads: ws.quarter_car_deriv(
                        y, c, P, R[k], wheel_locked=lk[0]
                    ),
                    x0, cmds, wheels=(1,), torques=(2,), torque_max=3000.0,
                    ideal=params.actuator.is_ideal, per_period=True, stop=0.9,
                )  # fmt: skip
                cols = (0, 1, 3)
            keep = ref[:, 0] > 1.0
            row = []
            for name, n_sub in INTEGRATORS.items():
                tr = episodes._kernel(half, params, roads, cmds[: len(ref) - 1], name, n_sub)
                e = episodes._rel_err(tr[keep], ref[keep], cols)
                worst[(half, name)] = max(worst.get((half, name), 0.0), e)
                row.append(f"{name} {e:.1e}")
            plant = "half car" if half else "quarter car"
            print(f"  {plant:11s} episode {seed:2d} ({keep.sum():3d} periods): " + ", ".join(row))
    return worst


def kernel_cost() -> None:
    rng = np.random.default_rng(0)
    for half in (False, True):
        for act_name, act in (("lagged", ws.DEFAULT_ACTUATOR), ("ideal", ws.IDEAL_ACTUATOR)):
            P = (ws.HalfCarParams if half else ws.QuarterCarParams)(actuator=act)
            p = (
                ws.pack_half_car(P, bk.DRY_ASPHALT)
                if half
                else ws.pack_quarter_car(P, bk.DRY_ASPHALT)
            )
            x0 = (ws.half_car_initial_state if half else ws.quarter_car_initial_state)(25.0, P)
            K = 300  # 25 m/s to a stop and beyond with random commands
            cmds = rng.uniform(0, 3000, (K, 2)) if half else rng.uniform(0, 3000, K)
            roll = wse.hc_rollout if half else wse.qc_rollout
            us = {}
            for name, n_sub in INTEGRATORS.items():
                code = wse.integrator_code(name)
                roll(x0, cmds, 0.01, n_sub, p, code)
                best = np.inf
                for _ in range(5):
                    t = time.process_time()
                    for _ in range(10):
                        roll(x0, cmds, 0.01, n_sub, p, code)
                    best = min(best, (time.process_time() - t) / (10 * K))
                us[name] = best * 1e6
            plant = "half car" if half else "quarter car"
            print(
                f"  {plant:11s} {act_name:6s}: rk4 {us['rk4']:.2f} us, etdrk4 {us['etdrk4']:.2f} us"
                f" per period ({us['rk4'] / us['etdrk4']:.1f}x)"
            )


def env_cost(n: int, steps: int) -> None:
    """A/B throughput, alternating the two integrators 3 times, best of each (on a loaded
    machine run with ``NUMBA_NUM_THREADS=1``: the prange threads wait for each other)."""
    for model in ("quarter-car", "half-car"):
        single: dict[str, float] = dict.fromkeys(INTEGRATORS, 0.0)
        vec: dict[str, float] = dict.fromkeys(INTEGRATORS, 0.0)
        envs = {
            name: gym.make("WheelSlip-v0", model=model, scenario="random", integrator=name)
            for name in INTEGRATORS
        }
        venvs = {
            name: gym.make_vec(
                "WheelSlip-v0",
                num_envs=n,
                vectorization_mode="vector_entry_point",
                model=model,
                scenario="random",
                integrator=name,
            )
            for name in INTEGRATORS
        }
        for _ in range(3):
            for name in INTEGRATORS:
                env = envs[name]
                env.reset(seed=0)
                env.action_space.seed(0)
                acts = [env.action_space.sample() for _ in range(2000)]
                t = time.perf_counter()
                for a in acts:
                    _, _, te, tr, _ = env.step(a)
                    if te or tr:
                        env.reset()
                single[name] = max(single[name], len(acts) / (time.perf_counter() - t))
                venv = venvs[name]
                venv.reset(seed=0)
                venv.action_space.seed(0)
                A = [venv.action_space.sample() for _ in range(steps + 1)]
                venv.step(A[0])
                t = time.perf_counter()
                for a in A[1:]:
                    venv.step(a)
                vec[name] = max(vec[name], n * steps / (time.perf_counter() - t))
        for v in venvs.values():
            v.close()
        print(
            f"  {model:11s}: single env rk4 {single['rk4']:8.0f} / etdrk4 {single['etdrk4']:8.0f}"
            f" steps/s ({single['etdrk4'] / single['rk4']:.2f}x); native N = {n}: rk4"
            f" {vec['rk4']:9.0f} / etdrk4 {vec['etdrk4']:9.0f} env-steps/s"
            f" ({vec['etdrk4'] / vec['rk4']:.2f}x)"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=10, help="random episodes per plant")
    ap.add_argument("--n", type=int, default=1024, help="sub-envs of the native vector env")
    ap.add_argument("--steps", type=int, default=200, help="vector env steps timed")
    args = ap.parse_args(argv)
    if args.episodes:
        print(f"accuracy against Radau ({args.episodes} random episodes per plant):")
        worst = accuracy(args.episodes)
        for (half, name), e in sorted(worst.items()):
            print(f"  worst {'half car' if half else 'quarter car':11s} {name:6s}: {e:.1e}")
    print("integrator CPU time per 10 ms period (random commands, dry asphalt, best of 5):")
    kernel_cost()
    print("env throughput (random actions, scenario random):")
    env_cost(args.n, args.steps)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

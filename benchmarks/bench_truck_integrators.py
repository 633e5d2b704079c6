#!/usr/bin/env python
"""Accuracy and cost of the truck plant's integrators (the evidence for the default).

    python benchmarks/bench_truck_integrators.py [--episodes 20] [--steps 0]

For the three accuracy cases of ``tests/test_truck_integration.py`` (paper, benign, benign with
hard switching brakes) and ``--episodes`` random-action episodes (scenario ``"random"``, seed
i, brake and steer commands redrawn every 10 steps; ``--steps`` caps their length, 0: to the
end), it integrates the env's own inputs and disturbances with each integrator and with
``scipy.integrate.solve_ivp(method="Radau", rtol=1e-9)``, and prints the max state error relative
to each state's range, and the integrator's time per 20 ms control step (best of 7, CPU time)
on the random episodes' states.

Integrators: ``rk4`` at 1 ms (20 sub-steps, the reference) and the default ``etdrk4`` (4 ms
base sub-step, shortened where a wheel's Jacobian moves; ``vehgym.models.truck``).  Not a test:
the timings depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from scipy.integrate import solve_ivp

import vehgym  # noqa: F401  (registers the envs)
from vehgym.models import truck as tm


def _episode(scenario, seed, steps, random_actions, act_seed):
    env = gym.make("TruckRollover-v0", scenario=scenario, integrator="rk4")
    env.reset(seed=seed)
    u = env.unwrapped
    rng = np.random.default_rng(act_seed)
    xs, ds, us, a, k = [u.state], [], [], np.zeros(3), 0
    while True:
        ds.append(u._d_grid[u._k].copy())
        if random_actions and k % 10 == 0:
            a = rng.uniform(-1, 1, 3) * [0.5, 1, 1]
        _, _, te, tr, _ = env.step(a)
        us.append(u._u[0].copy())
        xs.append(u.state)
        k += 1
        if te or tr or (steps and k >= steps):
            break
    return np.array(xs), np.array(ds), np.array(us), u._P.copy(), u.dt


def _radau(x0, ds, us, P, dt):
    out, x = [x0], x0.copy()
    for d, u in zip(ds, us, strict=True):
        sol = solve_ivp(
            lambda t, y, U=u[None], D=d[None]: tm.deriv_batch(y[None], U, D, P)[0][0],
            (0.0, dt),
            x,
            method="Radau",
            rtol=1e-9,
            atol=1e-9,
        )
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


def _integrate(name, x0, ds, us, P, dt):
    code, h_max, _ = tm.INTEGRATORS[name]
    n = max(1, int(np.ceil(dt / h_max - 1e-9)))
    x, out = x0.copy(), [x0.copy()]
    for d, u in zip(ds, us, strict=True):
        tm._integrate(x, u, d, P[0], dt / n, n, code)
        out.append(x.copy())
    return np.array(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--steps", type=int, default=0, help="cap per random episode (0: none)")
    args = ap.parse_args(argv)
    cases = {
        "paper": ("paper", 0, None, False, 3),
        "benign": ("benign", 0, 400, False, 3),
        "benign, switching brakes": ("benign", 0, 200, True, 3),
    }
    for i in range(args.episodes):
        cases[f"random {i}"] = ("random", i, args.steps or None, True, 100 + i)
    names = ("rk4", "etdrk4")
    worst = dict.fromkeys(names, 0.0)
    pool: list = []
    print(f"{'case':28s} {'steps':>6s} " + " ".join(f"{n:>10s}" for n in names))
    for label, (scenario, seed, steps, rand, act) in cases.items():
        xs, ds, us, P, dt = _episode(scenario, seed, steps, rand, act)
        ref = _radau(xs[0], ds, us, P, dt)
        scale = np.maximum(np.max(np.abs(ref), axis=0), 1.0)
        errs = {}
        for n in names:
            errs[n] = float(np.max(np.abs(_integrate(n, xs[0], ds, us, P, dt) - ref) / scale))
            if label.startswith("random"):
                worst[n] = max(worst[n], errs[n])
        if label.startswith("random"):
            pool.append((ref[:-1], us, ds, P, dt))
        print(f"{label:28s} {len(us):6d} " + " ".join(f"{errs[n]:10.1e}" for n in names))
    print(f"{'worst random episode':35s} " + " ".join(f"{worst[n]:10.1e}" for n in names))
    if pool:
        states = np.concatenate([p[0] for p in pool])
        us = np.concatenate([p[1] for p in pool])
        ds = np.concatenate([p[2] for p in pool])
        dt = pool[0][4]
        P_all = np.concatenate([np.repeat(p[3], len(p[1]), axis=0) for p in pool])
        costs = {}
        for n in names:
            code, h_max, _ = tm.INTEGRATORS[n]
            m = max(1, int(np.ceil(dt / h_max - 1e-9)))
            best = np.inf
            for _ in range(7):
                t0 = time.process_time()
                for x0, u, d, p in zip(states, us, ds, P_all, strict=True):
                    tm._integrate(x0.copy(), u, d, p, dt / m, m, code)
                best = min(best, (time.process_time() - t0) / len(states))
            costs[n] = best * 1e6
        print(f"{'us per 20 ms step (CPU)':35s} " + " ".join(f"{costs[n]:10.2f}" for n in names))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

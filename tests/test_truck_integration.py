"""The env's RK4 (1 ms sub-steps) against scipy's Radau at rtol 1e-9 on the same equations.

Bounds are 10x the measured max relative state errors (2.3e-7 paper, 1.7e-11 benign, 2.7e-5
benign with hard switching brakes; measured 2026-12-14), so an integrator that is merely
first- or second-order accurate (e.g. wrong RK4 weights: ~1e-4) fails."""

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vehgym.models import truck as tm


def _env_trajectory(scenario, steps=None, random_actions=False):
    env = gym.make("TruckRollover-v0", scenario=scenario)
    env.reset(seed=0)
    u = env.unwrapped
    rng = np.random.default_rng(3)
    xs, ds, us = [u.state], [], []
    k = 0
    while True:
        ds.append(u._d_grid[u._k].copy())
        # Random steer and hard, switching brake commands (held 10 steps): stiff wheel modes at their worst.
        if not random_actions:
            a = np.zeros(3)
        elif k % 10 == 0:
            a = rng.uniform(-1, 1, 3) * [0.5, 1, 1]
        _, _, term, trunc, _ = env.step(a)
        us.append(u._u[0].copy())
        xs.append(u.state)
        k += 1
        if term or trunc or (steps and k >= steps):
            break
    return np.array(xs), np.array(ds), np.array(us), u._P.copy(), u.dt


def _radau(x0, ds, us, P, dt):
    xs = [x0]
    x = x0.copy()
    for d, u in zip(ds, us, strict=True):
        D, U = d[None, :], u[None, :]
        sol = solve_ivp(
            lambda t, y, U=U, D=D: tm.deriv_batch(y[None, :], U, D, P)[0][0],
            (0.0, dt),
            x,
            method="Radau",
            rtol=1e-9,
            atol=1e-9,
        )
        assert sol.success
        x = sol.y[:, -1]
        xs.append(x)
    return np.array(xs)


@pytest.mark.parametrize(
    "scenario,steps,random_actions,bound",
    [
        ("paper", None, False, 2.3e-6),
        ("benign", 400, False, 1.7e-10),
        ("benign", 200, True, 2.7e-4),
    ],
)
def test_rk4_matches_radau(scenario, steps, random_actions, bound):
    xs, ds, us, P, dt = _env_trajectory(scenario, steps, random_actions)
    ref = _radau(xs[0], ds, us, P, dt)
    scale = np.maximum(np.max(np.abs(ref), axis=0), 1.0)
    rel = np.max(np.abs(xs - ref) / scale)
    assert rel <= bound, f"max relative state error {rel:.2e} > {bound:.1e}"

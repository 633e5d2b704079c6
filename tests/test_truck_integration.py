"""The env's plant integrators against scipy's Radau at rtol 1e-9 on the same equations.

Both integrators run the env (``gym.make``) and are compared, state by state and step by step,
with Radau fed the env's own inputs and disturbances; errors are relative to each state's range
over the episode (at least 1).

* ``integrator="rk4"`` (1 ms): bounds are 10x the measured max relative state errors (2.3e-7
  paper, 1.7e-11 benign, 2.7e-5 benign with hard switching brakes; measured 2026-12-14), so an
  integrator that is merely first- or second-order accurate (e.g. wrong RK4 weights: ~1e-4)
  fails.
* ``integrator="etdrk4"`` (the default: exponential ETDRK4-B, 4 ms base sub-step, shortened where a
  wheel's Jacobian moves): the issue's bound 1e-3 on the three cases and on 20 random-action
  episodes of 2 s (measured 2026-12-15: 9.0e-6 paper, 3.0e-8 benign, 4.8e-5 benign with
  brakes, 2.6e-4 the worst random episode, where RK4 has 3.2e-4; run to their end the same
  episodes give 3.7e-4 and 6.1e-4: benchmarks/bench_truck_integrators.py).
"""

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vehgym.models import truck as tm

N_RANDOM = 20
RANDOM_STEPS = 100  # 2 s per episode: the brake steps, lock-ups and releases of the worst cases


def _env_trajectory(scenario, steps=None, random_actions=False, integrator="rk4", seed=0, act=3):
    env = gym.make("TruckRollover-v0", scenario=scenario, integrator=integrator)
    env.reset(seed=seed)
    u = env.unwrapped
    rng = np.random.default_rng(act)
    xs, ds, us = [u.state], [], []
    k = 0
    a = np.zeros(3)
    while True:
        ds.append(u._d_grid[u._k].copy())
        # Random steer and hard, switching brake commands (held 10 steps): stiff wheel modes at
        # their worst (a brake step on a free-rolling wheel, lock-up, release from lock).
        if random_actions and k % 10 == 0:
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


def _rel_error(xs, ref):
    n = min(len(xs), len(ref))  # the integrators may end an episode one step apart
    scale = np.maximum(np.max(np.abs(ref[:n]), axis=0), 1.0)
    return float(np.max(np.abs(xs[:n] - ref[:n]) / scale))


CASES = {
    "paper": ("paper", None, False, 0, 3),
    "benign": ("benign", 400, False, 0, 3),
    "benign_brakes": ("benign", 200, True, 0, 3),
    **{f"random{i}": ("random", RANDOM_STEPS, True, i, 100 + i) for i in range(N_RANDOM)},
}


@pytest.fixture(scope="module")
def runs():
    """Per case: the trajectories of both integrators and the Radau reference on the same
    inputs (the actions are open-loop, the disturbances the scenario's grid: both integrators
    see the same sequence)."""
    out = {}
    for name, (scenario, steps, rand, seed, act) in CASES.items():
        traj = {
            integ: _env_trajectory(scenario, steps, rand, integ, seed, act)
            for integ in ("rk4", "etdrk4")
        }
        xs, ds, us, P, dt = traj["rk4"]
        out[name] = (traj, _radau(xs[0], ds, us, P, dt))
    return out


@pytest.mark.parametrize(
    "case,bound",
    [("paper", 2.3e-6), ("benign", 1.7e-10), ("benign_brakes", 2.7e-4)],
)
def test_rk4_matches_radau(runs, case, bound):
    traj, ref = runs[case]
    rel = _rel_error(traj["rk4"][0], ref)
    assert rel <= bound, f"max relative state error {rel:.2e} > {bound:.1e}"


@pytest.mark.parametrize("case", ["paper", "benign", "benign_brakes"])
def test_default_integrator_within_1e3_of_radau(runs, case):
    traj, ref = runs[case]
    rel = _rel_error(traj["etdrk4"][0], ref)
    assert rel <= 1e-3, f"{case}: max relative state error {rel:.2e} > 1e-3"


def test_default_integrator_within_1e3_of_radau_on_random_episodes(runs):
    errs = {
        name: _rel_error(traj["etdrk4"][0], ref)
        for name, (traj, ref) in runs.items()
        if name.startswith("random")
    }
    assert len(errs) == N_RANDOM
    worst = max(errs, key=errs.get)
    assert errs[worst] <= 1e-3, f"{worst}: max relative state error {errs[worst]:.2e} > 1e-3"


def test_the_episodes_exercise_the_stiff_wheel_modes(runs):
    """The random episodes brake hard enough to lock a wheel (slip below -0.5) and release it;
    without that the 1e-3 check above would only see the smooth, easy regime."""
    locked = 0
    for name, (traj, _) in runs.items():
        if not name.startswith("random"):
            continue
        xs = traj["rk4"][0]
        slip = (tm.TruckParams().r_w * xs[:, 10:12] - xs[:, :1]) / np.maximum(xs[:, :1], 1.0)
        locked += bool(np.any(slip < -0.5))
    assert locked >= 5


def test_default_is_etdrk4_and_rk4_stays_selectable():
    e = gym.make("TruckRollover-v0").unwrapped
    assert (e.integrator, e._nsub, e._h) == ("etdrk4", 5, pytest.approx(0.004))
    r = gym.make("TruckRollover-v0", integrator="rk4").unwrapped
    assert (r.integrator, r._nsub, r._h) == ("rk4", 20, pytest.approx(0.001))
    with pytest.raises(ValueError, match="integrator"):
        gym.make("TruckRollover-v0", integrator="euler")
    with pytest.raises(ValueError, match="max_substep"):
        gym.make("TruckRollover-v0", integrator="rk4", max_substep=2e-3)


def test_etdrk4_is_exact_on_a_linear_wheel_mode():
    """A lifted wheel (no load) obeys J_w ω̇ = −b_w ω + T_drive: linear, so the exponential
    stages integrate it exactly even with one 20 ms step (RK4 would have an O(h^5) error)."""
    p = tm.TruckParams()
    P = p.to_array()[None, :]
    x = tm.initial_state(15.0, p)
    x[8:12] = [40.0, 40.0, 40.0, 40.0]  # spinning
    x[6] = 0.3  # roll far enough that the left wheels lift (LTR > 1)
    d = np.array([0.0, 0.0, 0.0, 0.0])  # no drive torque
    _, aux = tm.deriv_batch(x, np.zeros(3), d, P)
    assert aux[0, 0] == 0.0 and aux[0, 2] == 0.0  # left wheels lifted
    X1 = tm.integrate_batch(x, np.zeros(3), d, P, 0.02, "etdrk4", 0.02)[0]
    # The lifted front-left wheel: ω(t) = ω0 exp(−b_w t / J_w) while it stays lifted.
    want = 40.0 * np.exp(-p.b_w * 0.02 / p.J_w)
    assert X1[8] == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("z", [-30.0, -8.0, -1.0, -0.26, -0.24, -1e-3, 0.0, 1e-6, 0.2, 0.3, 1.5])
def test_phi_functions_match_their_series(z):
    """The integrator's φ_k(z) = (e^z − Σ_{j<k} z^j / j!) / z^k against exact rational
    arithmetic (e^z by 120 Taylor terms in fractions), on both sides of its series/closed-form
    switch at |z| = 0.25."""
    from fractions import Fraction
    from math import exp, factorial

    ez, p1, p2, p3 = tm._phi123(z)
    assert ez == pytest.approx(exp(z), rel=1e-15)
    zf = Fraction(z)
    e = sum(zf**j / factorial(j) for j in range(120))  # e^z to far below double precision
    want = []
    for k in (1, 2, 3):
        if z == 0.0:
            want.append(1.0 / factorial(k))
        else:
            want.append(float((e - sum(zf**j / factorial(j) for j in range(k))) / zf**k))
    assert (p1, p2, p3) == pytest.approx(want, rel=1e-13)

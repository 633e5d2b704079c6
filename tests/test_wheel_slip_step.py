"""WheelSlip-v0's compiled step kernel against the env's documented contract, recomputed here.

``vehgym/envs/wheel_slip_step.py`` computes the observation, the stage cost, the ``info`` columns
and the episode end in one numba kernel for the single and the vector env.  These tests rebuild
every one of them in plain NumPy from the true state before and after each step and from the
module docstring of ``vehgym.envs.wheel_slip`` (observation table, reward formula, info list,
episode end), for the quarter and the half car, with out-of-range actions and weights that differ
from each other.  The plant integration itself is proved against Radau in
``tests/test_wheel_slip_model.py``.  Written against the survivors of a mutation run
(``benchmarks/mutation.py``), which the env's other tests did not kill: half-car observation and
info columns, the reward's slip scale, the truncation step, the low-speed slip floor.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vehgym  # noqa: F401  (registers the envs)
from vehgym.envs.wheel_slip_scenarios import WheelSlipScenario

WEIGHTS = {"slip_weight": 0.02, "slip_scale": 0.25, "distance_weight": 0.03}


def _slips(x: np.ndarray, n_wheels: int, R_e: float, u_guard: float) -> np.ndarray:
    """λ = (u − R_e ω)/max(u, u_guard) per wheel (docstring's observation table)."""
    u = x[0]
    return (u - R_e * x[1 : 1 + n_wheels]) / max(u, u_guard)


def _expected_obs(env, x, a_clipped, accel) -> np.ndarray:
    nw = env.n_wheels
    sfx = env.wheel_suffixes
    lam = _slips(x, nw, env._R_e, env._u_guard)
    t = env._k * env.dt
    demand = float(env.scenario.driver_demand(np.array([t]), env.torque_max)[0])
    raw = {"speed": x[0], "target_slip": env.scenario.target_slip}
    raw["driver_torque"] = demand / env.torque_max
    raw["accel"] = accel
    for q in range(nw):
        raw["wheel_speed" + sfx[q]] = x[1 + q]
        raw["slip" + sfx[q]] = lam[q]
        raw["brake_torque" + sfx[q]] = x[1 + nw + q] / env.torque_max
        raw["prev_torque_cmd" + sfx[q]] = a_clipped[q]
    vec = np.array([raw[n] for n in env.obs_names], dtype=np.float32)
    return vec


def _run_and_check(env, rng: np.random.Generator, n_steps: int) -> dict:
    """Step ``env`` with random (partly out-of-range) actions and check every output."""
    nw = env.n_wheels
    sfx = env.wheel_suffixes
    T_max = env.torque_max
    lo, hi = env.observation_space.low, env.observation_space.high
    clipped_total = 0
    lock_time = 0.0
    seen = {"terminated": False, "half_split": False}
    for _ in range(n_steps):
        x_old = env.state
        k_old = env._k
        demand_old = float(env.scenario.driver_demand(np.array([k_old * env.dt]), T_max)[0])
        a = rng.uniform(-1.4, 1.4, nw).astype(np.float32)
        obs, reward, term, trunc, info = env.step(a)
        x = env.state
        a_cl = np.clip(a.astype(np.float64), -1.0, 1.0)
        n_cl = int(np.sum(a_cl != a))
        clipped_total += n_cl
        accel = (x[0] - x_old[0]) / env.dt
        raw = _expected_obs(env, x, a_cl, accel)
        np.testing.assert_array_equal(obs, np.clip(raw, lo, hi))
        assert info["obs_clipped"] == np.sum(np.clip(raw, lo, hi) != raw)
        lam = _slips(x, nw, env._R_e, env._u_guard)
        tgt = env.scenario.target_slip
        ds = x[-1] - x_old[-1]
        cost = (
            WEIGHTS["slip_weight"] * np.mean(((lam - tgt) / WEIGHTS["slip_scale"]) ** 2)
            + WEIGHTS["distance_weight"] * ds
        )
        assert reward == pytest.approx(-cost, rel=1e-12, abs=1e-15)
        assert info["stage_cost"] == pytest.approx(cost, rel=1e-12, abs=1e-15)
        cmd = np.minimum((a_cl + 1.0) * 0.5 * T_max, demand_old)
        lock_time += env.dt if lam.max() >= 0.95 else 0.0
        err = lam - tgt
        expected = {
            "t": env._k * env.dt,
            "speed": x[0],
            "wheel_speed": x[1],
            "wheel_speed_linear": x[1] * env._R_e,
            "slip": lam.max(),
            "target_slip": tgt,
            "slip_ref": tgt,
            "slip_error": err[np.argmax(np.abs(err))],
            "wheel_locked": float(lam.max() >= 0.95),
            "lock_time": lock_time,
            "brake_torque": x[1 + nw : 1 + 2 * nw].sum(),
            "brake_torque_cmd": cmd.sum(),
            "driver_torque": env.scenario.driver_demand(np.array([env._k * env.dt]), T_max)[0],
            "distance": x[-1],
            "accel": accel,
            "mu_peak": env.scenario.surface_at(x[-1]).mu_max,
            "surface_index": env.scenario.surface_index(x[-1]),
            "ideal_distance": env.scenario.ideal_distance(env.u_stop, env.model.true.g),
            "locked_distance": env.scenario.locked_distance(env.u_stop, env.model.true.g),
            "action_clipped": n_cl,
            "action_clipped_total": clipped_total,
        }
        if nw == 2:
            for q in range(2):
                expected["wheel_speed" + sfx[q]] = x[1 + q]
                expected["slip" + sfx[q]] = lam[q]
                expected["slip_error" + sfx[q]] = lam[q] - tgt
                expected["brake_torque" + sfx[q]] = x[3 + q]
                expected["brake_torque_cmd" + sfx[q]] = cmd[q]
            seen["half_split"] |= bool(abs(lam[0] - lam[1]) > 1e-3)
        for key, value in expected.items():
            assert info[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
        assert term == (x[0] < env.u_stop)
        if term:
            # stopping point interpolated linearly to the instant u = u_stop within the period
            frac = (x_old[0] - env.u_stop) / (x_old[0] - x[0])
            dist = x_old[-1] + frac * ds
            assert info["stopping_distance"] == pytest.approx(dist, rel=1e-12)
            assert info["stopping_time"] == pytest.approx((env._k - 1 + frac) * env.dt, rel=1e-12)
            assert info["distance_ratio"] == pytest.approx(dist / expected["ideal_distance"])
            seen["terminated"] = True
            break
        assert "stopping_distance" not in info
        assert not trunc
    seen["clipped"] = clipped_total
    return seen


@pytest.mark.parametrize(("model", "scenario"), [("quarter-car", "paper"), ("half-car", "mu-jump")])
def test_step_outputs_match_the_documented_contract(model, scenario):
    env = gym.make("WheelSlip-v0", model=model, scenario=scenario, **WEIGHTS).unwrapped
    env.reset(seed=3)
    seen = _run_and_check(env, np.random.default_rng(11), 3000)
    assert seen["terminated"], "random braking must stop the car within the episode"
    assert seen["clipped"] > 0
    if model == "half-car":
        assert seen["half_split"], "front and rear slips must differ somewhere (load transfer)"


def test_low_speed_slip_uses_the_guard_floor():
    """Below u_guard = 1 m/s the slip denominator is u_guard (docstring), reached with a lower
    u_stop; a locked wheel then reads λ = u/u_guard < 1, not 1."""
    env = gym.make("WheelSlip-v0", scenario="emergency", u_stop=0.5, **WEIGHTS).unwrapped
    env.reset(seed=0)
    low_speed_steps = 0
    for _ in range(3000):
        obs, _, term, trunc, info = env.step(np.ones(1, np.float32))  # full torque: locks
        x = env.state
        if x[0] < env._u_guard:
            low_speed_steps += 1
            assert info["slip"] == pytest.approx((x[0] - env._R_e * x[1]) / env._u_guard)
            assert info["slip"] < x[0] / env._u_guard + 1e-12
        if term or trunc:
            break
    assert low_speed_steps > 0
    assert term


def test_truncation_at_exactly_the_scenario_end():
    """An unbraked car is truncated at the step where t reaches the scenario's duration, never
    one step later, and not terminated."""
    sc = WheelSlipScenario(
        name="short",
        v0=20.0,
        surfaces=("snow",),
        switch_distances=(),
        target_slip=0.1,
        driver_torque=float("inf"),
        driver_ramp_time=0.0,
        driver_onset=0.0,
        duration=0.5,
    )
    env = gym.make("WheelSlip-v0", scenario=sc).unwrapped
    env.reset(seed=0)
    n = 0
    while True:
        _, _, term, trunc, info = env.step(-np.ones(1, np.float32))
        n += 1
        assert not term
        if trunc:
            break
        assert n < 60
    assert n == round(0.5 / env.dt)
    assert info["t"] == pytest.approx(0.5)


def test_ideal_and_locked_distance_closed_form_on_one_surface():
    """(v0² − u_stop²)/(2 μ g) with μ the surface's peak and its locked-wheel value μ(1)."""
    from vehgym.envs.wheel_slip_scenarios import surface_params

    env = gym.make("WheelSlip-v0", scenario="emergency", surface="wet-asphalt").unwrapped
    _, info = env.reset(seed=0)
    p = surface_params("wet-asphalt")
    g = env.model.true.g
    mu_locked = p.c1 * (1.0 - np.exp(-p.c2)) - p.c3  # Burckhardt μ(λ = 1), spec §2.3
    v0 = env.scenario.v0
    assert info["ideal_distance"] == pytest.approx((v0**2 - 4.0) / (2 * p.mu_max * g), rel=1e-9)
    assert info["locked_distance"] == pytest.approx((v0**2 - 4.0) / (2 * mu_locked * g), rel=1e-9)


@pytest.mark.parametrize(
    "integrator, rtol, atol",
    # RK4 at 0.5 ms: 1e-7; the exponential integrator (5 ms base sub-step): measured 6e-7
    # relative, 5e-5 rad/s; a wheel on the wrong surface is off by ~1e-2 relative
    [("rk4", 1e-7, 1e-6), ("etdrk4", 3e-6, 2e-4)],
)
def test_half_car_wheels_meet_a_new_surface_at_their_own_positions(integrator, rtol, atol):
    """The front wheel rolls onto a new surface a = 0.81 m before the CG does, the rear b = 1.34 m
    after (module docstring): each step of the kernel equals a tight Radau solve of the reference
    right-hand side (``half_car_deriv``) with each wheel on the surface under it at the step's
    start, across both crossings, with either integrator."""
    from scipy.integrate import solve_ivp

    from vehgym.models.wheel_slip import half_car_deriv

    sc = WheelSlipScenario(
        name="dry-to-cobblestone",
        v0=20.0,
        surfaces=("dry-asphalt", "cobblestone"),
        switch_distances=(5.0,),
        target_slip=0.1,
        driver_torque=float("inf"),
        driver_ramp_time=0.0,
        driver_onset=0.0,
        duration=2.0,
    )
    env = gym.make("WheelSlip-v0", model="half-car", scenario=sc, integrator=integrator).unwrapped
    env.reset(seed=0)
    p = env.model.true
    torque = np.array([600.0, 300.0])
    action = env.torque_to_action(torque)
    crossed = {"front": False, "rear": False}
    for _ in range(60):
        x_old = env.state
        s = x_old[-1]
        front, rear = sc.surface_at(s + p.a), sc.surface_at(s - p.b)
        ref = solve_ivp(
            lambda _t, x, f=front, r=rear: half_car_deriv(x, torque, p, f, r),
            (0.0, env.dt),
            x_old,
            method="Radau",
            rtol=1e-11,
            atol=1e-10,
        ).y[:, -1]
        env.step(action)
        x = env.state
        assert np.all((x[0] - p.R_e * x[1:3]) / x[0] < 0.5)  # no wheel near locking
        np.testing.assert_allclose(x, ref, rtol=rtol, atol=atol)
        crossed["front"] |= s + p.a >= 5.0
        crossed["rear"] |= s - p.b >= 5.0
    assert crossed["front"] and crossed["rear"]


def test_lock_time_counts_a_locked_rear_wheel_alone():
    """``lock_time`` accrues dt for every step on which *any* wheel is at λ ≥ 0.95: here only
    the rear wheel is braked (front released), so only the rear locks."""
    env = gym.make("WheelSlip-v0", model="half-car", scenario="emergency").unwrapped
    env.reset(seed=0)
    action = np.array([-1.0, 1.0], np.float32)
    expected = 0.0
    for _ in range(100):
        _, _, term, _, info = env.step(action)
        assert info["slip_front"] < 0.05
        if info["slip_rear"] >= 0.95:
            expected += env.dt
        assert info["wheel_locked"] == float(info["slip_rear"] >= 0.95)
        assert info["lock_time"] == pytest.approx(expected, abs=1e-12)
        if term:
            break
    assert expected > 0.5


def test_obs_clipped_counts_the_clipped_entries():
    """Accelerometer noise of σ = 5 m/s² pushes the observed ``accel`` past its bound (10 m/s²)
    on about 2 % of the unbraked steps; each such step reports exactly one clipped entry."""
    env = gym.make("WheelSlip-v0", scenario="emergency", accel_noise=5.0).unwrapped
    env.reset(seed=0)
    j = env.obs_index["accel"]
    lo, hi = env.observation_space.low[j], env.observation_space.high[j]
    n_at_bound = 0
    for _ in range(600):
        obs, _, term, trunc, info = env.step(-np.ones(1, np.float32))
        at_bound = int(obs[j] in (lo, hi))
        n_at_bound += at_bound
        assert info["obs_clipped"] == at_bound
        assert not (term or trunc)
    assert n_at_bound >= 3

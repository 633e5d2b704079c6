"""Rear differential braking (DBC) of the `mpc` policy: the gate, the wheel, the size (spec §4.1,
Eqs. 28-29), and a scenario where it engages and matters (the "dbc" scenario, μ = 0.35)."""

import gymnasium as gym
import numpy as np
import pytest

from vehgym.baselines import make
from vehgym.envs.truck_scenarios import SCENARIO_ENV_KWARGS, SCENARIOS
from vehgym.evaluation import rollout

GATE_15 = 0.8 * 1.0 * 9.81 / 15.0  # 0.8 μ g / v_x at 15 m/s, μ = 1: 0.5232 rad/s


@pytest.fixture(scope="module")
def dbc_controller():
    env = gym.make("TruckRollover-v0")
    ctrl = make("mpc", env)
    env.reset(seed=0)
    ctrl.reset(env)
    return ctrl


@pytest.mark.parametrize(
    "rho,yaw_rate,expected",
    [
        # ψ̇ > 0 (yawing left) above the gate; the MPC asks for a right yaw moment
        # M_z = (t_w/2)(ρ_rl − ρ_rr) < 0: brake the right rear, T_b = 2|M_z| r_w / t_w = |Δρ| r_w
        ((0.0, 20000.0), 0.6, (0.0, 20000.0 * 0.5 / 20000.0)),
        ((5000.0, 25000.0), 0.6, (0.0, 0.5)),
        # ψ̇ < 0 mirrored: brake the left rear
        ((20000.0, 0.0), -0.6, (0.5, 0.0)),
        # a moment that would push the yaw further is not applied
        ((20000.0, 0.0), 0.6, (0.0, 0.0)),
        ((0.0, 20000.0), -0.6, (0.0, 0.0)),
        ((1.0, 0.0), 0.6, (0.0, 0.0)),  # even a tiny wrong-way moment
        ((0.0, 1.0), -0.6, (0.0, 0.0)),
        # below the gate nothing is applied, whatever the MPC asks
        ((0.0, 20000.0), GATE_15 - 1e-3, (0.0, 0.0)),
        ((20000.0, 0.0), -(GATE_15 - 1e-3), (0.0, 0.0)),
        # at the gate it acts; a large request saturates at full torque
        ((0.0, 20000.0), GATE_15 + 1e-6, (0.0, 0.5)),
        ((0.0, 90000.0), 0.7, (0.0, 1.0)),
    ],
)
def test_brake_command_gate_wheel_and_size(dbc_controller, rho, yaw_rate, expected):
    out = dbc_controller.brake_command(np.array(rho), yaw_rate, 15.0)
    np.testing.assert_allclose(out, expected, rtol=1e-6, atol=1e-9)


def test_brake_gate_scales_with_speed_and_mu(dbc_controller):
    # at 20 m/s the gate is 0.8 · 9.81 / 20 = 0.3924 rad/s
    assert dbc_controller.brake_command(np.array([0.0, 2e4]), 0.40, 20.0)[1] > 0
    assert dbc_controller.brake_command(np.array([0.0, 2e4]), 0.39, 20.0)[1] == 0
    env = gym.make("TruckRollover-v0", nominal_params={"mu": 0.5})
    ctrl = make("mpc", env)
    env.reset(seed=0)
    ctrl.reset(env)  # μ = 0.5 at 15 m/s: gate 0.2616 rad/s
    assert ctrl.brake_command(np.array([0.0, 2e4]), 0.27, 15.0)[1] > 0
    assert ctrl.brake_command(np.array([0.0, 2e4]), 0.25, 15.0)[1] == 0


def test_ars_mpc_never_brakes(dbc_controller):
    env = gym.make("TruckRollover-v0")
    ars = make("ars-mpc", env)
    obs, _ = env.reset(seed=0)
    ars.reset(env)
    a, _ = ars.predict(obs)
    assert a.shape == (3,) and a[1] == 0.0 and a[2] == 0.0


@pytest.fixture(scope="module")
def dbc_runs():
    out = {}
    for name in ("ars-mpc", "mpc"):
        env = gym.make("TruckRollover-v0", scenario="dbc", **SCENARIO_ENV_KWARGS["dbc"])
        out[name] = rollout(env, make(name, env), seed=0, policy_name=name)
    return out


def test_dbc_scenario_is_the_paper_manoeuvre_on_a_low_mu_road():
    sc, paper = SCENARIOS["dbc"], SCENARIOS["paper"]
    assert sc.mu == 0.35 and SCENARIO_ENV_KWARGS["dbc"] == {"nominal_params": {"mu": 0.35}}
    for f in ("v0", "lane_offset", "lane_change_time", "wind_speed", "steer_deg", "duration"):
        assert getattr(sc, f) == getattr(paper, f), f


def test_dbc_engages_brakes_the_opposing_rear_wheel_and_keeps_yaw_within_the_bound(dbc_runs):
    tr = dbc_runs["mpc"].trajectory
    rl, rr, r = tr["brake_torque_rl"], tr["brake_torque_rr"], tr["yaw_rate"]
    braked = (rl > 0) | (rr > 0)
    assert braked.sum() >= 2  # it engages
    assert not np.any((rl > 0) & (rr > 0))  # one wheel at a time
    # the gate: each braking command was decided on a yaw rate above 0.8 μ g / v_x (μ = 0.35);
    # a command is held for the MPC period Ts = 0.04 s = 2 steps, decided on the state before
    gate = 0.8 * 0.35 * 9.81 / tr["speed"]
    for k in np.flatnonzero(braked):
        assert max(abs(r[k - 1]) / gate[k - 1], abs(r[k - 2]) / gate[k - 2]) >= 1 - 1e-6, k
        # the braked wheel opposes the yaw rate it was decided on (right rear for ψ̇ > 0)
        r_dec = r[k - 1] if abs(r[k - 1]) >= gate[k - 1] else r[k - 2]
        assert (rr[k] > 0) == (r_dec > 0), k
    # the effect: rear steering alone loses yaw stability on this road (the yaw rate stays above
    # μ g / v_x, Eq. 8, and the truck spins out); with the DBC it stays near the bound and the
    # manoeuvre completes
    m_dbc, m_ars = dbc_runs["mpc"].metrics, dbc_runs["ars-mpc"].metrics
    tr_ars = dbc_runs["ars-mpc"].trajectory
    assert np.all(tr_ars["brake_torque_rl"] == 0.0) and np.all(tr_ars["brake_torque_rr"] == 0.0)
    assert m_ars["failure"] == 1.0 and m_ars["yaw_rate_over_limit_s"] > 2.0
    assert m_dbc["failure"] == 0.0 and m_dbc["steps"] == 750
    assert m_dbc["yaw_rate_over_limit_s"] < 0.25 * m_ars["yaw_rate_over_limit_s"]
    assert np.max(np.abs(r) / tr["yaw_rate_limit"]) < 1.2


def test_uncontrolled_truck_spins_out_on_the_dbc_road():
    env = gym.make("TruckRollover-v0", scenario="dbc")
    tr = rollout(env, make("none", env), seed=0).trajectory
    assert np.max(np.abs(tr["yaw_rate"]) / tr["yaw_rate_limit"]) > 2.0


def test_no_brake_authority_means_no_brake_command():
    env = gym.make("TruckRollover-v0", brake_torque_max=0.0)
    ctrl = make("mpc", env)
    env.reset(seed=0)
    ctrl.reset(env)
    assert np.all(ctrl.brake_command(np.array([0.0, 2e4]), 0.6, 15.0) == 0.0)

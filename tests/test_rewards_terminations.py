"""Every reward term and every termination mode of TruckRollover-v0 and WheelSlip-v0 on
constructed transitions, against hand-computed values (the env docstrings and specs: truck
spec §3.4 Eq. 23 and §3.5 band 0.8, wheel-slip spec §3, §8.1)."""

import math

import gymnasium as gym
import numpy as np
import pytest

from vehgym.envs.truck_cost import TruckCostWeights

DEG = math.pi / 180.0


def F32(v: float) -> float:
    """The value an action entry really has (actions are float32)."""
    return float(np.float32(v))


# ----------------------------------------------------------------------------- truck cost
def test_truck_stage_cost_terms_by_hand():
    """S_q = diag(1, 10), S_r = diag(0.1, 1e-8, 1e-8) (spec §3.4 guess), R_u on ρ 1e-8, LTR band
    0.8 with weight 1000 (spec §3.5)."""
    c = TruckCostWeights()
    assert (c.q_y, c.q_ltr, c.r_delta_r, c.r_rho, c.u_rho) == (1.0, 10.0, 0.1, 1e-8, 1e-8)
    assert c.ltr_band == 0.8 and c.band_weight == 1000.0
    assert c.stage_cost(2.0, 0.0, 0.0, 0.0, 0.0) == 4.0
    assert c.stage_cost(0.0, 0.5, 0.0, 0.0, 0.0) == pytest.approx(2.5)
    assert c.stage_cost(0.0, 0.0, 0.1, 0.0, 0.0) == pytest.approx(1e-3)
    assert c.stage_cost(0.0, 0.0, 0.0, 1000.0, -2000.0) == pytest.approx(0.05)
    assert c.stage_cost(0.0, 0.0, 0.0, 0.0, 0.0, 3000.0, 4000.0) == pytest.approx(0.25)
    # band: nothing up to 0.8, then 1000 (|LTR| − 0.8)², both signs
    assert c.stage_cost(0.0, 0.79, 0, 0, 0) == pytest.approx(10 * 0.79**2)
    assert c.stage_cost(0.0, 0.9, 0, 0, 0) == pytest.approx(10 * 0.81 + 1000 * 0.01)
    assert c.stage_cost(0.0, -0.9, 0, 0, 0) == pytest.approx(10 * 0.81 + 1000 * 0.01)
    total = c.stage_cost(2.0, 0.9, 0.1, 1000.0, 0.0, 1000.0, 0.0)
    assert total == pytest.approx(4 + 8.1 + 1e-3 + 0.01 + 0.01 + 10.0)
    assert c.max_step_penalty == 6.0


def _truck(**kw):
    env = gym.make("TruckRollover-v0", **kw)
    env.reset(seed=0)
    return env, env.unwrapped


def _step(env, a):
    return env.step(np.asarray(a, dtype=np.float32))


def test_truck_reward_charges_moves_and_brake_levels_on_a_constructed_transition():
    """Two steps from rest: the move terms use the change of the physical inputs (rad, and
    N for ρ = T_b / r_w), the brake term the level (20 kN m full scale, r_w = 0.5 m)."""
    env, u = _truck()
    _, r1, *_, i1 = _step(env, [0.2, 0.3, -1.0])
    move1 = 0.1 * (F32(0.2) * 15 * DEG) ** 2 + 1e-8 * (F32(0.3) * 40000.0) ** 2
    level1 = 1e-8 * (F32(0.3) * 40000.0) ** 2
    track1 = i1["lateral_error"] ** 2 + 10 * i1["ltr"] ** 2
    assert i1["stage_cost"] == pytest.approx(track1 + move1 + level1, rel=1e-9)
    assert r1 == pytest.approx(-(track1 + move1 + level1) / 100.0, rel=1e-9)
    _, r2, *_, i2 = _step(env, [-0.1, 0.5, 0.4])
    d_rl, d_rr = (F32(0.5) - F32(0.3)) * 40000.0, F32(0.4) * 40000.0  # ≈ 8000 N, 16000 N
    move2 = 0.1 * ((F32(-0.1) - F32(0.2)) * 15 * DEG) ** 2 + 1e-8 * (d_rl**2 + d_rr**2)
    level2 = 1e-8 * ((F32(0.5) * 40000.0) ** 2 + (F32(0.4) * 40000.0) ** 2)
    track2 = i2["lateral_error"] ** 2 + 10 * i2["ltr"] ** 2
    assert abs(i2["ltr"]) < 0.8
    assert r2 == pytest.approx(-(track2 + move2 + level2) / 100.0, rel=1e-9)


def test_truck_reward_band_cap_and_lift_penalty_on_constructed_states():
    env, u = _truck()
    u._x[0, 6] = 0.12  # rolled: LTR above the 0.8 band
    _, r, term, _, i = _step(env, [0, -1, -1])
    assert 0.8 < abs(i["ltr"]) < 1.0 and not term and i["side_lifted"] == 0.0
    cost = i["lateral_error"] ** 2 + 10 * i["ltr"] ** 2 + 1000 * (abs(i["ltr"]) - 0.8) ** 2
    assert r == pytest.approx(-cost / 100.0, rel=1e-9)
    # a lifted side: capped cost plus the 1 / step lift penalty, not yet a rollover
    env, u = _truck()
    u._x[0, 6], u._x[0, 7] = 0.2, 0.5
    _, r, term, _, i = _step(env, [0, -1, -1])
    assert i["side_lifted"] == 1.0 and not term and i["lift_time"] == pytest.approx(0.02)
    cost = i["lateral_error"] ** 2 + 10 * i["ltr"] ** 2 + 1000 * (abs(i["ltr"]) - 0.8) ** 2
    assert r == pytest.approx(-min(cost / 100.0, 5.0) - 1.0, rel=1e-9)
    # a 25 m lateral error costs 625 / 100 = 6.25 per step: capped at 5
    env, u = _truck()
    u._x[0, 3] = 25.0
    _, r, term, _, i = _step(env, [0, -1, -1])
    assert not term and r == -5.0


# ----------------------------------------------------------------------------- truck ends
def test_rollover_is_half_a_second_of_continuous_lift_not_the_first_lift(
    uncontrolled_paper_episode,
):
    tr = uncontrolled_paper_episode.trajectory
    lifted = tr["side_lifted"] > 0
    n = lifted.size
    assert tr["rollover"][-1] == 1.0 and np.all(tr["rollover"][:-1] == 0.0)
    # the last uninterrupted run of lifted steps ends the episode after exactly 0.5 s = 25 steps
    start = n - 1
    while start > 0 and lifted[start - 1]:
        start -= 1
    assert np.all(lifted[start:]) and n - start == 25
    assert tr["lift_time"][start] == pytest.approx(0.02)
    assert tr["lift_time"][-1] == pytest.approx(0.5)
    first = int(np.argmax(lifted))
    assert tr["rollover"][first] == 0.0  # the first lift alone does not end the episode
    # the termination step is charged for every remaining step at the maximum per-step penalty
    cost = tr["stage_cost"][-1]
    remaining = 750 - n
    assert tr["reward"][-1] == pytest.approx(-min(cost / 100, 5.0) - 1.0 - 6.0 * remaining)


def test_rollover_lift_time_is_configurable():
    env, u = _truck(rollover_lift_time=0.0)
    u._x[0, 6], u._x[0, 7] = 0.2, 0.5
    _, r, term, _, i = _step(env, [0, -1, -1])
    assert term and i["rollover"] == 1.0 and i["side_lifted"] == 1.0
    assert r == pytest.approx(-5.0 - 1.0 - 6.0 * 749)


@pytest.mark.parametrize("offset,departs", [(30.5, True), (29.5, False), (-30.5, True)])
def test_road_departure_beyond_30_m(offset, departs):
    env, u = _truck()
    u._x[0, 3] = offset  # Y_ref = 0 before 0.5 s
    _, r, term, _, i = _step(env, [0, -1, -1])
    assert term == departs and i["road_departure"] == float(departs)
    assert i["rollover"] == 0.0 and i["stalled"] == 0.0
    if departs:
        assert r == pytest.approx(-5.0 - 6.0 * 749)


@pytest.mark.parametrize("speed,stalls", [(1.5, True), (3.0, False)])
def test_stall_below_2_m_per_s(speed, stalls):
    env, u = _truck()
    u._x[0, 0] = speed
    u._x[0, 8:12] = speed / 0.5
    _, _, term, _, i = _step(env, [0, -1, -1])
    assert i["speed"] < 2.0 if stalls else i["speed"] > 2.0
    assert term == stalls and i["stalled"] == float(stalls)
    assert i["rollover"] == 0.0 and i["road_departure"] == 0.0


# ----------------------------------------------------------------------------- wheel slip
def test_wheel_slip_reward_is_squared_scaled_slip_error_plus_distance():
    """cost = 0.01 ((λ − λ_d)/0.1)² + 0.1 Δs (WheelSlip-v0 docstring), reward = −cost."""
    env = gym.make("WheelSlip-v0")
    _, info = env.reset(seed=0)
    s_prev = info["distance"]
    seen = []
    for a in [1.0] * 12:  # full brake: the slip passes the target and grows toward lock
        _, r, term, _, info = env.step(np.array([a], np.float32))
        e = info["slip"] - 0.1
        ds = info["distance"] - s_prev
        s_prev = info["distance"]
        assert r == pytest.approx(-(0.01 * (e / 0.1) ** 2 + 0.1 * ds), rel=1e-12, abs=1e-15)
        seen.append(abs(e))
    assert max(seen) > 0.15 and min(seen) < 0.05  # both sides of |e| = 0.1, where e² = |e|


def test_half_car_slip_term_is_the_mean_over_wheels():
    env = gym.make("WheelSlip-v0", model="half-car")
    _, info = env.reset(seed=0)
    s_prev = info["distance"]
    gap = 0.0
    for a in [[1.0, -1.0]] * 8:  # front braked hard, rear released
        _, r, _, _, info = env.step(np.array(a, np.float32))
        ef, er = info["slip_front"] - 0.1, info["slip_rear"] - 0.1
        ds = info["distance"] - s_prev
        s_prev = info["distance"]
        gap = max(gap, abs(ef - er))
        expected = 0.01 * 0.5 * ((ef / 0.1) ** 2 + (er / 0.1) ** 2) + 0.1 * ds
        assert r == pytest.approx(-expected, rel=1e-12)
    assert gap > 0.05  # the two wheels really differ (mean ≠ either wheel)


def test_wheel_slip_locked_wheel_is_flagged_but_does_not_end_the_episode():
    env = gym.make("WheelSlip-v0", actuator="ideal")
    env.reset(seed=0)
    u = env.unwrapped
    u._x[:] = [15.0, 0.0, 3000.0, 0.0]  # wheel stopped, full torque
    _, _, term, _, info = env.step(np.array([1.0], np.float32))
    assert info["slip"] >= 0.95 and info["wheel_locked"] == 1.0
    assert info["lock_time"] == pytest.approx(0.01)
    assert not term


@pytest.mark.parametrize("speed,stops", [(2.05, True), (2.6, False)])
def test_wheel_slip_terminates_when_the_vehicle_stops_below_u_stop(speed, stops):
    env = gym.make("WheelSlip-v0", actuator="ideal")
    env.reset(seed=0)
    u = env.unwrapped
    u._x[:] = [speed, 0.0, 3000.0, 40.0]  # locked, 40 m travelled
    _, _, term, _, info = env.step(np.array([1.0], np.float32))
    assert term == stops and (info["speed"] < 2.0) == stops
    if stops:
        # stopping distance interpolated to the instant u = 2 m/s
        frac = (speed - 2.0) / (speed - info["speed"])
        assert info["stopping_distance"] == pytest.approx(40.0 + frac * (info["distance"] - 40.0))
        assert info["stopping_time"] == pytest.approx(frac * 0.01)
        assert info["distance_ratio"] == pytest.approx(
            info["stopping_distance"] / info["ideal_distance"]
        )
    else:
        assert "stopping_distance" not in info


# ----------------------------------------------------------------------------- step bookkeeping
def test_truck_step_bookkeeping_on_constructed_transitions():
    from vehgym.envs.truck_rollover import TruckRolloverEnv

    with pytest.raises(RuntimeError, match="reset"):
        TruckRolloverEnv().step(np.zeros(3, np.float32))
    env, u = _truck()
    obs, _, term, trunc, i = _step(env, [2.0, 0.5, -3.0])  # two entries out of range
    assert i["action_clipped"] == 2.0 and i["action_clipped_total"] == 2.0
    assert term is False and trunc is False
    ix = u.obs_index
    assert obs[ix["prev_delta_r"]] == 1.0 and obs[ix["prev_brake_rl"]] == 0.5
    assert obs[ix["prev_brake_rr"]] == 0.0  # a negative brake command is "no brake"
    assert i["delta_r"] == pytest.approx(15 * DEG) and i["brake_torque_rl"] == 10000.0
    _, _, _, _, i = _step(env, [0.0, 0.0, 1.5])
    assert i["action_clipped"] == 1.0 and i["action_clipped_total"] == 3.0
    assert i["t"] == pytest.approx(0.04)
    # lift time accumulates only while a side stays lifted
    env, u = _truck()
    u._x[0, 6], u._x[0, 7] = 0.2, 0.5
    _, _, _, _, i = _step(env, [0, -1, -1])
    assert i["side_lifted"] == 1.0 and i["lift_time"] == pytest.approx(0.02)
    u._x[0, 6], u._x[0, 7] = 0.0, 0.0
    _, _, _, _, i = _step(env, [0, -1, -1])
    assert i["side_lifted"] == 0.0 and i["lift_time"] == 0.0
    # a non-finite plant state is reported, not propagated
    u._x[0, 1] = np.nan
    with pytest.raises(FloatingPointError, match="non-finite"):
        _step(env, [0, -1, -1])


def test_wheel_slip_step_bookkeeping():
    from vehgym.envs.wheel_slip import WheelSlipEnv

    with pytest.raises(RuntimeError, match="reset"):
        WheelSlipEnv().step(np.zeros(1, np.float32))
    env = gym.make("WheelSlip-v0", scenario="paper", actuator="ideal")
    _, info0 = env.reset(seed=0)
    _, _, term, trunc, info = env.step(np.array([1.5], np.float32))
    assert info["action_clipped"] == 1.0 and info["action_clipped_total"] == 1.0
    assert term is False and trunc is False
    # the applied command is min(policy, driver demand); the paper driver ramps up from 0
    assert info["brake_torque_cmd"] == pytest.approx(min(3000.0, info0["driver_torque"]))
    assert info["accel"] == pytest.approx((info["speed"] - info0["speed"]) / 0.01)
    # the surface switches when the distance passes a switch point (mu-jump: wet from 5 m)
    env = gym.make("WheelSlip-v0", scenario="mu-jump")
    _, info = env.reset(seed=0)
    u = env.unwrapped
    assert info["surface_index"] == 0.0
    u._x[:] = [20.0, 80.0, 0.0, 4.9]
    _, _, _, _, info = env.step(np.array([-1.0], np.float32))
    assert info["distance"] > 5.0 and info["surface_index"] == 1.0
    assert info["mu_peak"] == pytest.approx(0.8039, abs=1e-3)  # wet asphalt (spec §2.3 table)


def test_wheel_slip_half_car_commands_are_per_wheel_and_a_finished_episode_refuses_steps():
    env = gym.make("WheelSlip-v0", model="half-car", actuator="ideal")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0, -0.5], np.float32))
    assert info["brake_torque_cmd_front"] == pytest.approx(1500.0)  # (a + 1) / 2 · 3000 N m
    assert info["brake_torque_cmd_rear"] == pytest.approx(750.0)
    assert info["brake_torque_cmd"] == pytest.approx(2250.0)
    with pytest.raises(ValueError, match="WheelSlip-v0"):
        env.step(np.array([np.nan, 0.0], np.float32))
    env = gym.make("WheelSlip-v0", actuator="ideal")
    env.reset(seed=0)
    env.unwrapped._x[:] = [2.05, 0.0, 3000.0, 40.0]
    _, _, term, _, _ = env.step(np.array([1.0], np.float32))
    assert term
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.array([1.0], np.float32))


@pytest.mark.parametrize("env_id", ["TruckRollover-v0", "WheelSlip-v0"])
def test_human_render_mode_draws_every_step(env_id, monkeypatch):
    from vehgym.envs._rendering import RenderMixin

    frames = []
    monkeypatch.setattr(RenderMixin, "render", lambda self: frames.append(self.time))
    env = gym.make(env_id, render_mode="human")
    env.reset(seed=0)
    env.step(env.action_space.sample() * 0)
    env.step(env.action_space.sample() * 0)
    assert len(frames) == 3  # reset and both steps
    env = gym.make(env_id)
    env.reset(seed=0)
    env.step(env.action_space.sample() * 0)
    assert len(frames) == 3  # no render_mode: nothing drawn


def test_truck_brake_moves_from_a_nonzero_level_and_a_right_side_lift():
    env, u = _truck()
    _step(env, [0.0, 0.3, 0.4])
    _, r, *_, i = _step(env, [0.0, 0.1, 0.1])  # both brakes released part-way
    d_rl, d_rr = (F32(0.1) - F32(0.3)) * 40000.0, (F32(0.1) - F32(0.4)) * 40000.0
    cost = i["lateral_error"] ** 2 + 10 * i["ltr"] ** 2
    cost += 1e-8 * (d_rl**2 + d_rr**2) + 1e-8 * 2 * (F32(0.1) * 40000.0) ** 2
    assert r == pytest.approx(-cost / 100.0, rel=1e-9)
    # rolled the other way: the right wheels lift (LTR < −1)
    env, u = _truck()
    u._x[0, 6], u._x[0, 7] = -0.2, -0.5
    _, _, term, _, i = _step(env, [0, -1, -1])
    assert i["side_lifted"] == 1.0 and i["wheel_lift_fr"] == 1.0 and i["wheel_lift_rr"] == 1.0
    assert i["wheel_lift_fl"] == 0.0 and i["wheel_lift_rl"] == 0.0
    assert i["lift_time"] == pytest.approx(0.02) and not term


def test_truck_env_truncates_itself_at_the_scenario_end():
    """Without a TimeLimit wrapper the env ends the episode at the scenario's 15 s itself."""
    from vehgym.envs.truck_rollover import TruckRolloverEnv
    from vehgym.envs.truck_scenarios import TruckScenario

    calm = TruckScenario(name="calm", lane_offset=0.0, wind_speed=0.0, steer_deg=0.0)
    env = TruckRolloverEnv(scenario=calm)
    env.reset(seed=0)
    for k in range(1, 751):
        _, _, term, trunc, info = env.step(np.zeros(3, np.float32))
        assert not term and trunc == (k == 750), k
    assert info["t"] == pytest.approx(15.0)


def test_truck_info_fields_are_the_plant_state():
    """info (what the metrics read) carries the plant's own numbers, slot by slot."""
    from vehgym.models import truck as tm

    env, u = _truck()
    u._x[0, 6], u._x[0, 7] = 0.05, 0.1
    for _ in range(110):  # past the 2 s steer step
        _, _, _, _, i = _step(env, [0.05, -1, -1])
    x = u.state
    aux = tm.aux_batch(x, u._u[0], u._d_grid[u._k], u.model.true)[0]
    fz = aux[0:4]
    assert i["y"] == x[3] and i["roll_angle"] == x[6] and i["yaw_rate"] == x[5]
    assert i["speed"] == x[0] and i["lateral_error"] == pytest.approx(x[3] - 10.0)
    assert i["delta_f"] == pytest.approx(10 * DEG) and i["y_ref"] == 10.0
    assert i["ltr_force"] == pytest.approx((fz[1] + fz[3] - fz[0] - fz[2]) / fz.sum())
    assert i["ltr"] == pytest.approx(aux[tm.AUX_NAMES.index("ltr_dynamic")])
    assert i["delta_r"] == pytest.approx(F32(0.05) * 15 * DEG)
    assert [i[f"wheel_lift_{w}"] for w in ("fl", "fr", "rl", "rr")] == [0.0] * 4
    assert i["side_lifted"] == 0.0

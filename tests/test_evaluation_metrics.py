"""Every metric of vehgym/evaluation.py on a hand-made episode, against values worked out by hand.

The episode uses dt = 0.5 s so that a metric forgetting dt (counting steps instead of seconds)
is off by a factor of 2, and errors whose RMS differs from their mean absolute value.
"""

import dataclasses
import math

import numpy as np
import pytest

from vehgym.evaluation import METRIC_SPECS, Episode, cvar, episode_metrics, mean_ci, summarize

DT = 0.5


def _truck_traj(**overrides):
    traj = {
        "t": [0.5, 1.0, 1.5, 2.0, 2.5],
        "lateral_error": [5.0, -4.0, 1.0, -2.0, 0.5],
        "ltr": [0.5, -1.2, 1.0, 0.99, -1.5],
        "yaw_rate": [0.1, -0.7, 0.6, 0.2, 0.0],
        "yaw_rate_limit": [0.65] * 5,
        "rollover": [0, 0, 0, 0, 1],
        "road_departure": [0] * 5,
        "stalled": [0] * 5,
        "reward": [-1.0, -2.0, -3.0, -4.0, -10.0],
        "delta_r": [0.1, -0.1, 0.1, -0.1, 0.1],
        "brake_torque_rl": [0.0, 0.0, 3.0, 4.0, 0.0],
        "brake_torque_rr": [0.0] * 5,
        "controller_time_s": [0.001, 0.002, 0.003, 0.004, 0.1],
    }
    traj.update(overrides)
    return {k: np.asarray(v, float) for k, v in traj.items()}


def test_truck_metrics_on_a_hand_made_episode():
    spec = dataclasses.replace(METRIC_SPECS["TruckRollover-v0"], settle_window_s=1.0)
    m = episode_metrics(_truck_traj(), spec, DT, terminated=True)
    assert m["return"] == -20.0
    assert m["steps"] == 5.0 and m["duration_s"] == 2.5
    assert m["failure"] == 1.0
    # RMS, not the mean absolute error (12.5 / 5 = 2.5): sqrt((25 + 16 + 1 + 4 + 0.25) / 5)
    assert m["tracking_rmse_m"] == pytest.approx(math.sqrt(9.25), rel=1e-12)
    assert m["tracking_max_m"] == 5.0
    assert m["final_max_error_m"] == 2.0  # window t >= 2.5 - 1.0: errors 1, -2, 0.5
    assert m["ltr_peak"] == 1.5
    assert m["ltr_violation_s"] == 1.5  # |LTR| >= 1 on 3 steps of 0.5 s (1.0 counts: the threshold)
    assert m["yaw_rate_over_limit_s"] == 0.5  # one step above 0.65 rad/s
    assert (m["rollover"], m["road_departure"], m["stalled"]) == (1.0, 0.0, 0.0)
    assert m["delta_r_rms"] == pytest.approx(0.1, rel=1e-12)
    assert m["brake_torque_rl_rms"] == pytest.approx(math.sqrt(5.0), rel=1e-12)
    assert m["brake_torque_rr_rms"] == 0.0
    assert m["controller_ms_p50"] == pytest.approx(3.0)
    assert m["controller_ms_p99"] == pytest.approx(4.0 + 0.96 * 96.0)  # linear interpolation
    # the default truck window is 3 s: the whole episode
    m3 = episode_metrics(_truck_traj(), METRIC_SPECS["TruckRollover-v0"], DT, terminated=False)
    assert m3["final_max_error_m"] == 5.0 and m3["failure"] == 0.0


def _slip_traj(locked, stop_distance=None):
    n = len(locked)
    traj = {
        "t": np.arange(1, n + 1) * 0.01,
        "slip_error": np.full(n, 0.02),
        "slip": np.full(n, 0.12),
        "wheel_locked": np.asarray(locked, float),
        "brake_torque": np.full(n, 1000.0),
        "reward": np.full(n, -0.1),
        "controller_time_s": np.full(n, 1e-4),
    }
    if stop_distance is not None:
        traj["stopping_distance"] = np.array([stop_distance])  # only the last step sets it
    return traj


@pytest.mark.parametrize(
    "locked,terminated,failure",
    [
        ([0, 0, 0], True, 0.0),  # stopped without locking: success
        ([0, 1, 0], True, 1.0),  # stopped, but locked on the way
        ([0, 0, 0], False, 1.0),  # never stopped (truncated): a failure, not a success
    ],
)
def test_wheel_slip_failure_means_locked_or_never_stopped(locked, terminated, failure):
    spec = METRIC_SPECS["WheelSlip-v0"]
    m = episode_metrics(
        _slip_traj(locked, 41.5 if terminated else None), spec, 0.01, terminated=terminated
    )
    assert m["failure"] == failure
    assert m["wheel_locked"] == float(any(locked))
    assert m["slip_violation_s"] == pytest.approx(0.0)  # slip 0.12 < 0.95
    if terminated:
        assert m["stopping_distance"] == 41.5
    else:
        assert math.isnan(m["stopping_distance"])


def test_wheel_slip_lock_time_uses_dt():
    spec = METRIC_SPECS["WheelSlip-v0"]
    traj = _slip_traj([0, 1, 1, 1])
    traj["slip"] = np.array([0.2, 0.96, 1.0, 0.95])
    m = episode_metrics(traj, spec, 0.01, terminated=True)
    assert m["slip_violation_s"] == pytest.approx(0.03)
    assert m["slip_peak"] == 1.0


def test_mean_ci_is_student_t_with_ddof_1():
    # s = sqrt(5/3) = 1.290994, t_{0.975, 3} = 3.182446 (table): 3.182446 · 1.290994 / 2
    mean, half = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5
    assert half == pytest.approx(3.182446 * 1.290994 / 2, rel=1e-6)
    _, half90 = mean_ci([1.0, 2.0, 3.0, 4.0], level=0.9)
    assert half90 == pytest.approx(2.353363 * 1.290994 / 2, rel=1e-6)  # t_{0.95, 3}
    _, half2 = mean_ci([0.0, 2.0])
    assert half2 == pytest.approx(12.706205 * math.sqrt(2.0) / math.sqrt(2.0), rel=1e-6)
    m1, h1 = mean_ci([3.0])
    assert m1 == 3.0 and math.isnan(h1)
    assert all(math.isnan(v) for v in mean_ci([]))


def test_cvar_is_the_mean_of_the_worst_share():
    x = [5, -1, 3, -7, 2, 0, 8, -2, 4, 1]
    assert cvar(x, 0.1, "low") == -7.0
    assert cvar(x, 0.2, "low") == -4.5
    assert cvar(x, 0.25, "low") == pytest.approx(-10.0 / 3.0)  # ceil(2.5) = 3 worst
    assert cvar(x, 0.2, "high") == 6.5
    assert cvar(x[:3], 0.1, "low") == -1.0  # at least one
    assert math.isnan(cvar([], 0.1))
    assert cvar(x) == -7.0 and cvar(list(range(20))) == 0.5  # defaults: worst 10 %, "low"


def test_summarize_groups_by_policy_and_scenario():
    def ep(policy, scenario, ret):
        return Episode(policy, 0, scenario, {}, {"return": ret, "failure": 0.0})

    rows = summarize([ep("a", "paper", -10.0), ep("a", "paper", -20.0), ep("b", "paper", -1.0)])
    by = {r["policy"]: r for r in rows}
    assert [(r["policy"], r["scenario"]) for r in rows] == [("a", "paper"), ("b", "paper")]
    assert by["a"]["episodes"] == 2.0 and by["a"]["return"] == -15.0
    assert by["a"]["return_ci95"] == pytest.approx(12.706205 * math.sqrt(50.0) / math.sqrt(2.0))
    assert by["a"]["return_cvar10"] == -20.0
    assert by["b"]["episodes"] == 1.0 and math.isnan(by["b"]["return_ci95"])

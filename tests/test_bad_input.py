"""Bad input to the envs, scenarios and parameters (issue 8 items 1, 2, 6-9, 13) and the whole
bad-input probe (benchmarks/bad_input_probe.py, the table of docs/bad-input.md)."""

import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import vehgym  # noqa: F401
from vehgym.envs._validation import check_action, check_number, episode_steps
from vehgym.envs.truck_rollover import TruckRolloverEnv
from vehgym.envs.truck_scenarios import TruckScenario
from vehgym.envs.wheel_slip import WheelSlipEnv
from vehgym.envs.wheel_slip_scenarios import WheelSlipScenario

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import bad_input_probe  # noqa: E402

CASES = bad_input_probe.cases()
# The controller and CLI classes need every controller built and the CLIs' imports (tens of
# seconds); tests/test_controller_misuse.py and tests/test_cli_errors.py cover them in CI, and
# `python benchmarks/bad_input_probe.py` runs all 630 cases.
ELSEWHERE = {
    "controller fed a bad observation",
    "controller misuse",
    "evaluate.py bad argument",
    "train.py bad argument",
}
HERE = [c for c in CASES if c.kind not in ELSEWHERE]


@pytest.mark.parametrize("case", HERE, ids=[c.what for c in HERE])
def test_every_probed_bad_input_gets_a_clear_answer(case):
    ok, what = bad_input_probe.run_case(case)
    assert ok, f"[{case.kind}] {case.what}: {what}"


def test_probe_covers_every_documented_class():
    kinds = {c.kind for c in CASES}
    assert kinds == set(bad_input_probe.ANSWERS)


# ------------------------------------------------------------------ validation helpers


def test_numbers_checked_for_type_then_finiteness_then_range():
    with pytest.raises(ValueError, match=r"x: x must be a real number, got str '1'"):
        check_number("x", "x", "1", 0.0, 2.0)
    with pytest.raises(ValueError, match="must be finite"):
        check_number("x", "x", math.nan, 0.0, 2.0)  # NaN fails before the range check
    with pytest.raises(ValueError, match=r"must be in \(0, 2\] m, got 0.0"):
        check_number("x", "x", 0.0, 0.0, 2.0, unit="m", low_open=True)
    with pytest.raises(ValueError, match="real number"):
        check_number("x", "x", True)  # a bool is not a number here
    assert check_number("x", "x", np.float32(1.5), 0.0, 2.0) == 1.5
    assert check_number("x", "x", math.inf, 0.0, None, allow_inf=True) == math.inf


def test_episode_steps_bounds_the_horizon():
    assert episode_steps("e", 15.0, 0.02) == 750
    with pytest.raises(ValueError, match="at most"):
        episode_steps("e", 1e9, 0.02)


# ------------------------------------------------------------------ item 1: μ reaches the plant


def test_item1_params_mu_is_refused_and_the_scenario_mu_reaches_the_plant():
    with pytest.raises(ValueError, match=r"comes from the\s+scenario.*TruckScenario\(mu="):
        gym.make("TruckRollover-v0", params={"mu": 0.3})
    env = gym.make("TruckRollover-v0", scenario=TruckScenario(mu=0.3), nominal_params={"mu": 0.5})
    _, info = env.reset(seed=0)
    u = env.unwrapped
    assert u.model.true.mu == 0.3 and u.model.nominal.mu == 0.5
    # info reports the true bound mu g / v_x (paper Eq. 8) with the scenario's mu
    assert info["yaw_rate_limit"] == pytest.approx(0.3 * 9.81 / 15.0)


# ------------------------------------------------------------------ item 2: physical ranges


@pytest.mark.parametrize("v0", [1e6, 100.0, 36.0, 2.0])
def test_item2_truck_scenario_speed_outside_its_range_is_refused(v0):
    with pytest.raises(ValueError, match=r"v0 must be in \(2, 35\] m/s"):
        TruckScenario(v0=v0)


def test_item2_fastest_allowed_truck_is_observed_unclipped():
    env = gym.make("TruckRollover-v0", scenario=TruckScenario(v0=35.0))
    obs, info = env.reset(seed=0)
    assert info["obs_clipped"] == 0 and obs[0] == pytest.approx(35.0)


# ------------------------------------------------------------------ item 6: the env ends episodes


def test_item6_raw_env_truncates_at_the_scenario_end_and_refuses_to_go_on():
    sc = TruckScenario(name="benign5", lane_offset=3.5, lane_change_ramp=3.0, wind_speed=5.0,
                       steer_deg=2.0, steer_ramp=0.5, duration=5.0)  # fmt: skip
    env = TruckRolloverEnv(scenario=sc)  # no TimeLimit
    env.reset(seed=0)
    n, term, trunc = 0, False, False
    while not (term or trunc):
        _, _, term, trunc, _ = env.step(np.zeros(3))
        n += 1
    assert (n, term, trunc) == (250, False, True)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(3))


def test_item6_default_scenario_unwrapped_stops_at_750_steps():
    from vehgym import baselines

    env = gym.make("TruckRollover-v0").unwrapped  # the paper scenario, 15 s, no TimeLimit
    obs, _ = env.reset(seed=0)
    ctrl = baselines.make("feedback", env)  # keeps the truck upright to the end
    for k in range(750):
        obs, _, term, trunc, _ = env.step(ctrl.predict(obs)[0])
        assert not term
        assert trunc == (k == 749)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(3))


def test_item6_huge_duration_is_refused_and_the_longest_is_cheap():
    with pytest.raises(ValueError, match="duration must be in"):
        TruckScenario(duration=1e9)
    env = TruckRolloverEnv(scenario=TruckScenario(duration=600.0))
    env.reset(seed=0)
    assert env.max_steps == 30000 and env._d_grid.nbytes < 2e6


def test_item6_wheel_slip_env_truncates_at_its_scenario_duration():
    env = WheelSlipEnv(scenario=WheelSlipScenario(duration=1.0))
    env.reset(seed=0)
    n, trunc = 0, False
    while not trunc:
        _, _, term, trunc, _ = env.step(np.array([-1.0]))  # brake released: never stops
        assert not term
        n += 1
    assert n == 100


# ------------------------------------------------------------------ item 7: strings for numbers


@pytest.mark.parametrize(
    "name", ["delta_r_max_deg", "preview_horizon", "max_lateral_error", "rollover_lift_time",
             "max_substep"],
)  # fmt: skip
def test_item7_a_string_for_a_number_is_named(name):
    with pytest.raises(ValueError, match=rf"{name} must be a real number, got str '15'"):
        gym.make("TruckRollover-v0", **{name: "15"})


# ------------------------------------------------------------------ items 8, 9


def test_item8_max_substep_has_a_lower_bound():
    with pytest.raises(ValueError, match=r"max_substep must be in \[0.0001, 0.004\] s"):
        gym.make("TruckRollover-v0", max_substep=1e-8)  # the default integrator, etdrk4
    with pytest.raises(ValueError, match=r"max_substep must be in \[0.0001, 0.001\] s"):
        gym.make("TruckRollover-v0", integrator="rk4", max_substep=1e-8)
    env = gym.make("TruckRollover-v0", max_substep=1e-4)
    assert env.unwrapped._nsub == 200


def test_item9_impossible_overrides_are_refused_at_construction():
    with pytest.raises(ValueError, match=r"J_w must be in \[5, 40\] kg m\^2"):
        gym.make("TruckRollover-v0", params={"J_w": 1e-9})
    with pytest.raises(ValueError, match=r"wind_speed must be in \[-40, 40\] m/s"):
        TruckScenario(wind_speed=1e5)
    with pytest.raises(ValueError, match="I_w"):
        gym.make("WheelSlip-v0", params={"I_w": 1e-9})


def test_item9_the_rk4_bound_is_the_slip_pole():
    """n_substeps is refused exactly when h |pole| exceeds 2.5 (RK4 stability on the real axis)."""
    from vehgym.envs.wheel_slip import _fastest_slip_pole
    from vehgym.models.wheel_slip import QuarterCarParams

    pole = _fastest_slip_pole(QuarterCarParams(), half=False)
    # Fastest: dry asphalt (spec Table 2.1: c1 = 1.2801, c2 = 23.99, c3 = 0.52) at zero slip and
    # the guard speed u = 1 m/s: |pole| = mu'(0) F_z (1/m_c + R_e^2/I_w) / u, mu'(0) = c1 c2 - c3
    c1, c2, c3 = 1.2801, 23.99, 0.52
    expected = (c1 * c2 - c3) * 186.75 * 9.81 * (1 / 186.75 + 0.25**2 / 2.1)
    assert pole == pytest.approx(expected, rel=1e-3)
    need = math.ceil(0.01 * pole / 2.5)
    gym.make("WheelSlip-v0", integrator="rk4", n_substeps=need)
    with pytest.raises(ValueError, match=f"n_substeps >= {need}"):
        gym.make("WheelSlip-v0", integrator="rk4", n_substeps=need - 1)
    # the exponential integrator (the default) has no such bound: its slip poles are exact
    gym.make("WheelSlip-v0", n_substeps=1)


# ------------------------------------------------------------------ item 13: one action shape


def test_item13_action_shape_is_exact_and_the_docstring_says_so():
    assert "refused, not reshaped" in check_action.__doc__
    for bad in (np.zeros((1, 3)), np.zeros((3, 1)), np.zeros(9)):
        with pytest.raises(ValueError, match="shape"):
            check_action("e", bad, (3,))
    a, n = check_action("e", [2.0, -0.5, 0.0], (3,))
    assert a.tolist() == [1.0, -0.5, 0.0] and n == 1

"""LateralTracking-v0 env: paper scenario behaviour, constraint reporting, previews, arguments."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from vehgym.baselines.lateral_lqr import paper_lqr
from vehgym.envs.lateral_roads import paper_scenario
from vehgym.envs.lateral_tracking import OBS_INDEX, OBS_NAMES, PAPER_Q, PAPER_R
from vehgym.models.lateral_linear import lateral_linear_model
from vehgym.models.lateral_params import PAPER_SPEED, STATE_NAMES, LateralParams

ENV_ID = "LateralTracking-v0"


def _clipped_lqr_run(**kw) -> list[dict]:
    env = gym.make(ENV_ID, **kw)
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    K, _, _ = paper_lqr(u.model.nominal, u.v_x, u.dt)
    infos = []
    while True:
        a = np.clip(K[0] @ obs[:5] / u.delta_rate_max, -1, 1)
        obs, _, term, trunc, info = env.step(np.array([a], np.float32))
        infos.append(info)
        if term or trunc:
            return infos


@pytest.fixture(scope="module")
def lqr_paper() -> list[dict]:
    # a wide termination band to watch the oscillation grow (spec §6: "unstable oscillations")
    return _clipped_lqr_run(termination_multiple=25.0)


def test_clipped_lqr_leaves_the_constraint_set_on_the_paper_road(lqr_paper) -> None:
    """Spec §5/§8.2: the clipped LQR leaves the constraints at t ≈ 10.6 s (there on the linear
    model; the nonlinear plant agrees) and then oscillates with growing amplitude."""
    t_first = next(i["t"] for i in lqr_paper if i["constraint_violated"])
    assert 10.3 <= t_first <= 10.9
    e_y = np.array([i["e_y"] for i in lqr_paper])
    t = np.array([i["t"] for i in lqr_paper])
    # growing oscillation: successive half-wave peaks of e_y grow (0.37 m, 2.7 m, 5.2 m)
    peaks, start = [], 0
    for k in range(1, len(e_y)):
        if t[k] > 10.0 and np.sign(e_y[k]) != np.sign(e_y[k - 1]):
            peaks.append(np.max(np.abs(e_y[start:k])))
            start = k
    peaks.append(np.max(np.abs(e_y[start:])))
    peaks = peaks[1:]  # the first segment is the pre-violation steady offset
    assert len(peaks) >= 3 and all(b > 1.5 * a for a, b in zip(peaks, peaks[1:], strict=False))
    assert abs(e_y[-1]) > 4.9  # until it leaves the road (25 x 0.2 m)
    # the steering rate sits on its limit most of the time once it diverges (spec §8.2: ~97 %)
    sat = np.mean([abs(i["delta_rate"]) >= 0.05 - 1e-12 for i in lqr_paper if i["t"] > t_first])
    assert sat > 0.9  # measured 0.987


def test_clipped_lqr_is_fine_below_the_instability_threshold() -> None:
    """A small curvature (half the paper's) keeps the clipped LQR inside every bound: the
    violation above is the saturation-induced instability, not a plant bug."""
    sc = paper_scenario(PAPER_SPEED, gamma_s=0.0012)
    infos = _clipped_lqr_run(scenario=sc)
    assert len(infos) == 1200
    assert max(i["max_constraint_ratio"] for i in infos) < 1.0


def test_default_termination_is_five_times_the_lateral_bound() -> None:
    infos = _clipped_lqr_run()
    last = infos[-1]
    assert last["off_track"] == 1.0 and abs(last["e_y"]) > 1.0
    assert abs(infos[-2]["e_y"]) <= 1.0


def test_truncates_at_scenario_end_by_itself() -> None:
    env = gym.make(ENV_ID, scenario="step", max_episode_steps=None)
    env.reset(seed=0)
    n, trunc = 0, False
    K, _, _ = paper_lqr()
    obs = env.reset(seed=0)[0]
    while not trunc:
        a = np.clip(K[0] @ obs[:5] / 0.05, -1, 1)
        obs, _, term, trunc, _ = env.step(np.array([a], np.float32))
        assert not term
        n += 1
    assert n == 800  # 20 s at 25 ms


def test_info_reports_every_constraint_with_bound_and_flag() -> None:
    env = gym.make(ENV_ID, v_x=30.0, mu=0.5)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.5], np.float32))
    for name in (*STATE_NAMES, "delta_rate", "a_y"):
        assert {name, name + "_bound", name + "_violated"} <= set(info)
    assert info["yaw_rate_bound"] == pytest.approx(3.0 / 30.0)  # recomputed, not 0.144
    assert info["delta_rate"] == pytest.approx(0.025)
    assert info["a_y_paper"] == pytest.approx(30.0 * info["yaw_rate"])


def test_reward_is_minus_scaled_stage_cost() -> None:
    env = gym.make(ENV_ID, violation_penalty=0.0)
    env.reset(seed=0, options={"state": [0.1, 0.05, 0.01, 0.02, 0.005]})
    _, r, _, _, info = env.step(np.array([0.4], np.float32))
    x = np.array([info[n] for n in STATE_NAMES])
    u = float(np.float32(0.4)) * 0.05
    ell = float(x @ (PAPER_Q * x) + PAPER_R * u**2)
    assert info["stage_cost"] == pytest.approx(ell, rel=1e-12)
    assert r == pytest.approx(-ell / (40 * 0.2**2), rel=1e-12)


def test_termination_charges_remaining_steps() -> None:
    env = gym.make(ENV_ID, termination_multiple=1.0, cost_cap=10.0, violation_penalty=1.0)
    env.reset(seed=0, options={"state": [0.199, 0, 0.01, 0, 0]})  # ė_y = v_x e_ψ = 0.2 m/s
    _, r, term, _, info = env.step(np.array([-1.0], np.float32))
    assert term and info["off_track"] == 1.0
    assert r < -(10.0 + 1.0) * (1200 - 1) + 1e-9


def test_preview_is_the_zoh_disturbance_of_the_linear_model() -> None:
    """On a curvature step the preview averages the interval that contains it, and the linear
    heading-error update with that preview equals the plant's path-heading change."""
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    u = env.unwrapped
    pv = u.preview(200)
    ds = u.v_x * u.dt
    s_break = 2.0 * u.v_x
    j = int(s_break // ds)
    assert np.all(pv[:j] == 0.0)
    assert 0.0 < pv[j] < 0.0025 or math.isclose(pv[j], 0.0025)
    assert np.allclose(pv[j + 1 :], 0.0025)
    obs = u._observe(0)
    np.testing.assert_allclose(obs[OBS_INDEX["gamma_preview_1"] :], pv[:20], atol=1e-9)


def test_observation_names_and_order() -> None:
    assert OBS_NAMES[:6] == (*STATE_NAMES, "gamma")
    assert len(OBS_NAMES) == 26
    env = gym.make(ENV_ID, preview_points=5, preview_stride=4)
    assert env.observation_space.shape == (11,)
    assert env.unwrapped.obs_index["gamma_preview_5"] == 10


def test_controller_attributes() -> None:
    u = gym.make(ENV_ID, v_x=25.0).unwrapped
    assert u.dt == 0.025 and u.v_x == 25.0 and u.delta_rate_max == 0.05
    assert isinstance(u.model.nominal, LateralParams)
    assert u.constraints.yaw_rate_max == pytest.approx(3.0 / 25.0)


def test_nominal_differs_from_true_when_asked() -> None:
    u = gym.make(ENV_ID, params={"C_r": 100000.0}).unwrapped
    assert u.model.true.C_r == 100000.0 and u.model.nominal.C_r == 100000.0
    u = gym.make(ENV_ID, params={"C_r": 100000.0}, nominal_params={"C_r": 122380.0}).unwrapped
    assert u.model.true.C_r == 100000.0 and u.model.nominal.C_r == 122380.0


def test_linear_prediction_matches_plant_for_small_motions() -> None:
    """One 25 ms step of model (10) with the preview as w equals the plant to second order."""
    env = gym.make(ENV_ID)
    env.reset(seed=0, options={"state": [0.02, 0.01, 0.002, 0.003, 0.001]})
    u = env.unwrapped
    d = lateral_linear_model(u.model.nominal, u.v_x).discretize(u.dt)
    x0 = u.state[:5]
    w = u.preview(1)[0]
    env.step(np.array([0.3], np.float32))
    pred = d.step(x0, 0.3 * 0.05, w)
    np.testing.assert_allclose(u.state[:5], pred, atol=2e-6)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"v_x": 0.0}, r"v_x must be in \[5, 40\] m/s"),
        ({"v_x": float("nan")}, "v_x"),
        ({"v_x": "fast"}, "v_x"),
        ({"mu": 3.0}, "mu"),
        ({"dt": True}, "dt"),
        ({"preview_points": 2.5}, "preview_points"),
        ({"preview_points": 0}, "preview_points"),
        ({"scenario": "moon"}, "unknown scenario"),
        ({"bounds": {"e_y_max": -1.0}}, "bounds"),
        ({"bounds": {"e_y": 0.3}}, "unknown argument"),
        ({"bounds": [1]}, "bounds must be a dict"),
        ({"params": {"m": -5.0}}, "m must be > 0"),
        ({"params": {"wheels": 3}}, "unknown argument"),
        ({"termination_multiple": 0.5}, "termination_multiple"),
    ],
)
def test_bad_arguments_fail_at_make(kw: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make(ENV_ID, **kw)


def test_bad_reset_options_and_actions() -> None:
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match="unknown argument"):
        env.reset(seed=0, options={"bogus": 1})
    with pytest.raises(ValueError, match="state"):
        env.reset(seed=0, options={"state": [0, 0, np.nan, 0, 0]})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"LateralTracking-v0.*non-finite"):
        env.step(np.array([np.nan], np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.unwrapped.step(np.zeros(2, np.float32))
    _, _, _, _, info = env.unwrapped.step(
        [2.0]
    )  # a list goes through the shared validation and clips
    assert info["action_clipped"] == 1.0 and info["delta_rate"] == 0.05


def test_bounds_kwarg_changes_the_constraint_set() -> None:
    u = gym.make(ENV_ID, bounds={"e_y_max": 0.3, "a_y_max": 2.0}).unwrapped
    assert u.constraints.e_y_max == 0.3
    assert u.constraints.yaw_rate_max == pytest.approx(2.0 / PAPER_SPEED)
    u = gym.make(ENV_ID, bounds={"delta_rate_max": 0.1}).unwrapped
    assert u.delta_rate_max == 0.1


def test_random_roads_stay_inside_the_curvature_bound_unless_scaled() -> None:
    env = gym.make(ENV_ID, scenario="random")
    for seed in range(10):
        env.reset(seed=seed)
        sc = env.unwrapped.scenario
        assert sc.max_abs_curvature() <= 0.0025 + 1e-15 and not sc.outside_guarantee
    env = gym.make(ENV_ID, scenario="random", curvature_scale=2.0)
    gmax = 0.0
    for seed in range(10):
        _, info = env.reset(seed=seed)
        gmax = max(gmax, env.unwrapped.scenario.max_abs_curvature())
        assert info["outside_guarantee"] == 1.0
    assert 0.0025 < gmax <= 0.005


def test_spin_terminates_when_the_rear_axle_passes_its_force_peak() -> None:
    """A 0.25 rad steer step at 75 km/h (far beyond the friction limit): the rear axle saturates
    and the env ends the episode as a spin, with the rear slip past the Magic-Formula peak."""
    env = gym.make(ENV_ID, termination_multiple=25.0)
    env.reset(seed=0, options={"state": [0, 0, 0, 0, 0.25]})
    peak = LateralParams().peak_slip[1]
    for _ in range(400):
        _, _, term, _, info = env.step(np.array([1.0], np.float32))
        if term:
            break
    assert term and info["spin"] == 1.0 and info["off_track"] == 0.0
    assert abs(info["alpha_r"]) > peak and info["sat_r"] > 0.999

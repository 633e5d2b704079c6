"""LateralTracking-v0 reference controllers: clipped LQR (paper baseline) and the Stanley tracker."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from vehgym import baselines
from vehgym.baselines.lateral_lqr import ClippedLQR

ENV_ID = "LateralTracking-v0"
K_PRINTED = np.array([3.6538, -0.5135, 27.9792, -1.5585, -14.6065])


def _episode(name: str, **kw) -> list[dict]:
    env = gym.make(ENV_ID, **kw)
    obs, _ = env.reset(seed=3)
    ctrl = baselines.make(name, env)
    infos = []
    while True:
        a, _ = ctrl.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        infos.append(info)
        if term or trunc:
            return infos


def test_registered_names() -> None:
    assert {"none", "lqr-clipped", "stanley"} <= set(baselines.available(ENV_ID))


def test_lqr_clipped_gain_is_the_papers_at_75_kmh_and_recomputed_at_other_speeds() -> None:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    ctrl = baselines.make("lqr-clipped", env)
    assert isinstance(ctrl, ClippedLQR)
    np.testing.assert_allclose(ctrl.K.ravel(), K_PRINTED, atol=0.5e-4)
    assert ctrl.P[2, 2] == pytest.approx(11976.83, rel=1e-6)
    env = gym.make(ENV_ID, v_x=30.0)
    env.reset(seed=0)
    assert np.max(np.abs(baselines.make("lqr-clipped", env).K.ravel() - K_PRINTED)) > 0.1


def test_lqr_clipped_action_is_clipped_K_x() -> None:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    ctrl = baselines.make("lqr-clipped", env)
    obs = np.zeros(env.observation_space.shape)
    obs[0] = 0.001  # K e_y = 0.00365 rad/s → a = 0.073
    assert ctrl.predict(obs)[0][0] == pytest.approx(K_PRINTED[0] * 0.001 / 0.05, rel=1e-4)
    obs[0] = 0.1
    assert ctrl.predict(obs)[0][0] == 1.0


def test_lqr_clipped_diverges_and_stanley_holds_the_bounds_on_the_paper_road() -> None:
    lqr = _episode("lqr-clipped")
    assert lqr[-1]["off_track"] == 1.0 and len(lqr) < 1200
    st = _episode("stanley")
    assert len(st) == 1200
    assert max(i["max_constraint_ratio"] for i in st) < 0.8  # measured 0.64


def test_stanley_on_random_roads_within_the_bound() -> None:
    for seed in range(3):
        env = gym.make(ENV_ID, scenario="random")
        obs, _ = env.reset(seed=seed)
        ctrl = baselines.make("stanley", env)
        worst = 0.0
        while True:
            obs, _, term, trunc, info = env.step(ctrl.predict(obs)[0])
            worst = max(worst, info["max_constraint_ratio"])
            assert not term
            if trunc:
                break
        assert worst < 1.0


def test_controllers_reject_other_envs() -> None:
    env = gym.make("WheelSlip-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="lqr-clipped"):
        ClippedLQR().reset(env)


def test_paper_figures_show_lqr_leaving_and_stanley_inside_the_bounds(tmp_path) -> None:
    from vehgym.evaluation import rollout
    from vehgym.plots.lateral import paper_figures

    env = gym.make(ENV_ID, scenario="paper")
    eps = [
        rollout(env, baselines.make(n, ENV_ID), seed=0, policy_name=n)
        for n in ("lqr-clipped", "stanley")
    ]
    stats = paper_figures(eps, tmp_path)
    for name in ("fig3_curvature", "fig4_safety", "fig5_comfort", "fig6_actuator"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    assert stats["gamma_max_abs"] == pytest.approx(0.0025)
    assert stats["lqr-clipped/e_y"] > 5.0  # left the 0.2 m bound (5x: off track)
    assert stats["stanley/e_y"] < 1.0 and stats["stanley/yaw_rate"] < 1.0
    assert stats["stanley/delta_rate"] <= 1.0 + 1e-12  # the rate limit is the action bound
    assert eps[0].metrics["failure"] == 1.0 and eps[1].metrics["failure"] == 0.0
    assert eps[1].metrics["max_constraint_ratio_violation_s"] == 0.0

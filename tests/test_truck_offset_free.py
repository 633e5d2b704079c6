"""Issue 12: offset-free truck MPC (estimator), sensor noise, parameter mismatch (spec §7, §9).

Expected values come from the task's acceptance numbers (spec §6 scenario, |Y - 10| over the last
3 s), not from the code.  The full >= 50-seed mismatch table is benchmarks/bench_truck_offpaper.py.
"""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from vehgym.baselines import make
from vehgym.baselines.truck_mpc import PAPER_DESIGN, TruckMPCDesign
from vehgym.envs.truck_rollover import SENSOR_NOISE_STD
from vehgym.evaluation import rollout


def _offset(ep) -> float:
    tr = ep.trajectory
    return float(np.max(np.abs(tr["y"][tr["t"] >= 12.0] - 10.0)))


@pytest.fixture(scope="module")
def paper():
    out = {}
    for name, kw in (("mpc", {}), ("mpc-paper", {}), ("mpc-noisy", {"sensor_noise": 1.0})):
        env = gym.make("TruckRollover-v0", **kw)
        ctrl = make(name.replace("-noisy", ""), env)
        out[name] = (rollout(env, ctrl, seed=0, policy_name=name), ctrl)
    return out


def test_paper_scenario_with_estimator_is_offset_free_and_safe(paper):
    ep, ctrl = paper["mpc"]
    tr = ep.trajectory
    assert ep.metrics["failure"] == 0 and ep.metrics["steps"] == 750
    assert np.all(tr["side_lifted"] == 0) and np.max(np.abs(tr["ltr"])) < 1.0
    assert _offset(ep) <= 0.03
    # the wind (spec §2.6: 0.5 rho C_y A v^2 = 1.23 kN toward +Y, moment 0.61 kN m) is what the
    # estimator sees, plus the tire and mass errors of the linear model: same sign, same order
    w = ctrl._w_est
    assert 0.5 < w[0] < 6.0 and 0.1 < w[1] < 2.0


def test_without_estimator_the_wind_leaves_an_offset(paper):
    """The printed design (wind unmodelled, A9) keeps the issue's 0.12-0.21 m offset."""
    ep, ctrl = paper["mpc-paper"]
    assert ctrl.kf is None and ctrl.design.estimator is None
    assert 0.1 < _offset(ep) < 0.3


def test_sensor_noise_default_level_keeps_the_offset_small(paper):
    ep, _ = paper["mpc-noisy"]
    assert ep.metrics["failure"] == 0
    assert np.all(ep.trajectory["side_lifted"] == 0)
    assert _offset(ep) <= 0.05


def test_mpc_with_noise_does_not_fail_on_randomized_scenarios():
    """4 seeds here (held out from the evaluation seeds 1000-1019); 20 in the benchmark."""
    for seed in range(300, 304):
        env = gym.make("TruckRollover-v0", scenario="random", sensor_noise=1.0)
        ep = rollout(env, make("mpc", env), seed=seed)
        assert ep.metrics["failure"] == 0, seed


def test_mpc_survives_parameter_mismatch_where_the_paper_design_rolls_over():
    """param_randomization = 0.2 (8 seeds here, 50 more in benchmarks/bench_truck_offpaper.py):
    seeds 103, 116, 127, 128, 132, 135, 149 roll the printed design over during the lane change
    (true h up, k_phi down, mu < nominal: the true LTR runs ~30 % above the model's); `mpc`
    (estimator + reference governor) keeps every one upright, and its mean return is not worse
    than `feedback`'s on the same seeds."""
    seeds = (103, 116, 127, 128, 132, 135, 149, 110)
    ret = {"mpc": [], "feedback": []}
    for name in ret:
        for seed in seeds:
            env = gym.make("TruckRollover-v0", scenario="random", param_randomization=0.2)
            ep = rollout(env, make(name, env), seed=seed)
            assert ep.metrics["failure"] == 0, (name, seed)
            ret[name].append(ep.metrics["return"])
    assert np.mean(ret["mpc"]) >= np.mean(ret["feedback"])
    env = gym.make("TruckRollover-v0", scenario="random", param_randomization=0.2)
    assert rollout(env, make("mpc-paper", env), seed=103).metrics["rollover"] == 1.0


def test_mpc_paper_design_is_the_printed_one():
    assert PAPER_DESIGN.estimator is None
    assert PAPER_DESIGN.y_ref_speed is None  # the raw step reference (A15)
    assert dataclasses.replace(TruckMPCDesign(), estimator=None, y_ref_speed=None) == PAPER_DESIGN


# ------------------------------------------------------------------ sensor noise (env)
def test_sensor_noise_statistics_and_consistency():
    """Same seed, same plant: the noisy observation minus the clean one is zero-mean with the
    documented standard deviation per channel; y_ref_rel carries the position noise negated."""
    e0 = gym.make("TruckRollover-v0", scenario="benign")
    e1 = gym.make("TruckRollover-v0", scenario="benign", sensor_noise=2.0)
    o0, _ = e0.reset(seed=3)
    o1, _ = e1.reset(seed=3)
    idx = e0.unwrapped.obs_index
    diffs = []
    for _ in range(350):  # the uncontrolled truck ends the benign episode at ~8 s
        diffs.append(o1.astype(float) - o0.astype(float))
        a = np.zeros(3, np.float32)
        o0, *_ = e0.step(a)
        o1, *_ = e1.step(a)
    d = np.array(diffs)
    for name, sd in SENSOR_NOISE_STD.items():
        col = d[:, idx[name]]
        assert abs(col.mean()) < 4 * 2 * sd / np.sqrt(len(col)) + 1e-6, name
        assert col.std() == pytest.approx(2 * sd, rel=0.12), name
    for name in ("prev_delta_r", "yaw_rate_limit", "delta_f_preview_1"):
        assert np.all(d[:, idx[name]] == 0.0), name
    np.testing.assert_allclose(d[:, idx["y_ref_rel_1"]], -d[:, idx["lateral_error"]], atol=1e-4)


def test_zero_sensor_noise_is_the_noise_free_env():
    e0 = gym.make("TruckRollover-v0", scenario="random")
    e1 = gym.make("TruckRollover-v0", scenario="random", sensor_noise=0.0)
    o0, _ = e0.reset(seed=5)
    o1, _ = e1.reset(seed=5)
    np.testing.assert_array_equal(o0, o1)


@pytest.mark.parametrize(
    "bad", [-0.1, float("nan"), 11.0, "1", True, {"yaw": 0.1}, {"v_y": -1.0}, {"v_y": np.inf}]
)
def test_bad_sensor_noise_is_rejected(bad):
    with pytest.raises(ValueError, match="sensor_noise"):
        gym.make("TruckRollover-v0", sensor_noise=bad)


def test_per_channel_sensor_noise_dict():
    env = gym.make("TruckRollover-v0", sensor_noise={"yaw_rate": 0.01})
    assert env.unwrapped.sensor_noise_std == {"yaw_rate": 0.01}


def test_second_instance_reuses_the_design_but_not_the_state():
    """Process caches (model, Kalman gain, condensed QP) are shared; solver and filter state
    are not: two controllers stepped in lockstep on two identical envs act identically."""
    envs = [gym.make("TruckRollover-v0") for _ in range(2)]
    obs = [e.reset(seed=0)[0] for e in envs]
    ctrls = [make("mpc", e) for e in envs]
    a, b = ctrls
    assert a.mpc is not b.mpc and a.mpc._H is b.mpc._H
    assert a.kf is not b.kf and a.kf.L is b.kf.L
    for _ in range(60):
        acts = [c.predict(o)[0] for c, o in zip(ctrls, obs, strict=True)]
        np.testing.assert_array_equal(acts[0], acts[1])
        obs = [e.step(u)[0] for e, u in zip(envs, acts, strict=True)]
    assert a.stats()["qp_n_solves"] == b.stats()["qp_n_solves"] == 30


def test_vector_env_draws_the_same_sensor_noise_as_single_envs():
    venv = gym.make_vec(
        "TruckRollover-v0", num_envs=2, vectorization_mode="vector_entry_point", sensor_noise=1.0
    )
    singles = [gym.make("TruckRollover-v0", sensor_noise=1.0) for _ in range(2)]
    ov, _ = venv.reset(seed=[7, 8])
    os_ = [e.reset(seed=s)[0] for e, s in zip(singles, (7, 8), strict=True)]
    np.testing.assert_array_equal(ov, np.stack(os_))
    a = np.zeros((2, 3), np.float32)
    for _ in range(5):
        ov, *_ = venv.step(a)
        os_ = [e.step(a[0])[0] for e in singles]
        np.testing.assert_array_equal(ov, np.stack(os_))
    assert np.any(ov[0] != ov[1])
    venv.close()

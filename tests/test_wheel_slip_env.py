"""WheelSlip-v0: env-specific behaviour, the reference controllers and the stopping-distance bounds.

The generic contracts (checkers, determinism, vector env, NaN actions, unknown kwargs) run in
tests/test_env_contracts.py.
"""

import math

import gymnasium as gym
import numpy as np
import pytest

import vehgym  # noqa: F401
from vehgym import baselines
from vehgym.envs.wheel_slip import LOCK_SLIP, OBS_INDEX, OBS_NAMES
from vehgym.envs.wheel_slip_scenarios import SCENARIOS, WheelSlipScenario, stopping_distance_bound
from vehgym.evaluation import METRIC_SPECS, rollout
from vehgym.models import burckhardt as bk

ENV_ID = "WheelSlip-v0"
SURFACES = ("dry-asphalt", "wet-asphalt", "cobblestone", "snow")
SLIP_CONTROLLERS = ("adaptive", "onoff-abs", "pid", "mpc")
G = 9.81


def run(controller: str, **kw):
    """Roll out a registered controller; returns (per-step infos, last info)."""
    env = gym.make(ENV_ID, **kw)
    ctrl = baselines.make(controller, env)
    obs, info = env.reset(seed=0)
    ctrl.reset(env)
    infos = []
    done = False
    while not done:
        action, _ = ctrl.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        info["reward"] = reward
        infos.append(info)
        done = terminated or truncated
    env.close()
    return infos, info


def settled_slip_error(infos, settle=0.5):
    """Slip errors after ``settle`` s from the start and from every surface change."""
    t = np.array([i["t"] for i in infos])
    seg = np.array([i["surface_index"] for i in infos])
    starts = [0.0] + [t[k] for k in range(1, len(t)) if seg[k] != seg[k - 1]]
    keep = np.ones(len(t), bool)
    for s in starts:
        keep &= ~((t >= s) & (t < s + settle))
    return np.array([i["slip_error"] for i in infos])[keep]


# ------------------------------------------------------------------ spaces, maps, info


def test_spaces_and_named_observation():
    env = gym.make(ENV_ID)
    u = env.unwrapped
    assert (
        env.action_space.shape == (1,)
        and env.action_space.low[0] == -1
        and env.action_space.high[0] == 1
    )
    assert (
        u.observation_space.shape == (len(OBS_NAMES),) and u.observation_space.dtype == np.float32
    )
    assert np.all(np.isfinite(u.observation_space.low)) and np.all(
        np.isfinite(u.observation_space.high)
    )
    # the road (surface / friction) is not observed
    assert not any("mu" in n or "surface" in n or "friction" in n for n in OBS_NAMES)
    obs, info = env.reset(seed=0)
    assert obs[OBS_INDEX["speed"]] == pytest.approx(20.0)
    assert obs[OBS_INDEX["wheel_speed"]] == pytest.approx(20.0 / 0.25)
    assert obs[OBS_INDEX["slip"]] == 0.0 and obs[OBS_INDEX["target_slip"]] == pytest.approx(0.1)
    assert obs[OBS_INDEX["driver_torque"]] == pytest.approx(1.0)  # emergency: full authority


def test_action_map_and_actuator():
    env = gym.make(ENV_ID, actuator="ideal")
    u = env.unwrapped
    assert u.action_to_torque([-1.0]) == 0.0
    assert u.action_to_torque([0.0]) == pytest.approx(1500.0)
    assert u.action_to_torque([1.0]) == pytest.approx(3000.0)
    assert u.torque_to_action(750.0)[0] == pytest.approx(-0.5)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0], np.float32))
    assert info["brake_torque"] == pytest.approx(1500.0)  # ideal actuator: instantaneous
    lagged = gym.make(ENV_ID)
    lagged.reset(seed=0)
    _, _, _, _, info = lagged.step(np.array([1.0], np.float32))
    assert info["brake_torque"] == pytest.approx(150.0)  # 15 kN m/s rate limit over 10 ms


def test_reward_terms_and_termination_info():
    env = gym.make(ENV_ID, slip_weight=0.0, distance_weight=1.0)
    ctrl = baselines.make("pid", env)
    obs, info = env.reset(seed=0)
    assert info["ideal_distance"] < info["locked_distance"]
    ret, term, s_prev = 0.0, False, info["distance"]
    while not term:
        obs, r, term, trunc, info = env.step(ctrl.predict(obs)[0])
        # slip_weight 0, distance_weight 1: the reward is minus the metres of this step
        assert r == pytest.approx(-(info["distance"] - s_prev), rel=1e-12, abs=1e-15)
        s_prev = info["distance"]
        assert not trunc
        ret += r
        if not term:
            assert "stopping_distance" not in info
    assert info["speed"] < 2.0
    # with only the distance term, the return is minus the distance travelled
    assert ret == pytest.approx(-info["distance"])
    assert (
        math.isfinite(info["stopping_distance"]) and info["stopping_distance"] <= info["distance"]
    )
    assert info["stopping_time"] > 0 and info["distance_ratio"] == pytest.approx(
        info["stopping_distance"] / info["ideal_distance"]
    )
    assert all(type(v) is float for v in info.values())


def test_braking_well_beats_locking_and_not_braking():
    good = sum(i["reward"] for i in run("pid")[0])
    locked = sum(i["reward"] for i in run("open-loop")[0])
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    no_brake, done = 0.0, False
    while not done:
        _, r, te, tr, _ = env.step(np.array([-1.0], np.float32))
        no_brake += r
        done = te or tr
    assert tr and not te  # never stops: truncated at max_episode_steps
    assert good > locked and good > no_brake


# ------------------------------------------------------------------ bounds


def test_stopping_distance_bounds():
    for name in SURFACES:
        env = gym.make(ENV_ID, surface=name)
        _, info = env.reset(seed=0)
        p = bk.SURFACES[name.replace("-", "_")]
        assert info["ideal_distance"] == pytest.approx((20.0**2 - 2.0**2) / (2 * p.mu_max * G))
        assert info["locked_distance"] == pytest.approx((20.0**2 - 2.0**2) / (2 * p.mu_locked * G))
    # mu-jump, piecewise by hand: dry 0-5 m, wet 5-10 m, snow beyond
    sc = SCENARIOS["mu-jump"]
    v2 = 400.0 - 2 * bk.DRY_ASPHALT.mu_max * G * 5 - 2 * bk.WET_ASPHALT.mu_max * G * 5
    assert sc.ideal_distance(2.0, G) == pytest.approx(10 + (v2 - 4.0) / (2 * bk.SNOW.mu_max * G))
    # a stop that ends inside the first segment ignores the later ones
    seg = ((0.0, bk.DRY_ASPHALT), (1000.0, bk.SNOW))
    assert stopping_distance_bound(20.0, 2.0, seg, G) == pytest.approx(
        (400 - 4) / (2 * bk.DRY_ASPHALT.mu_max * G)
    )


# ------------------------------------------------------------------ controllers


def test_registry_lists_the_controllers():
    names = baselines.available(ENV_ID)
    for n in ("open-loop", "exact-cancellation", "adaptive", "onoff-abs", "pid", "mpc"):
        assert n in names


def test_open_loop_paper_scenario_locks_the_wheel():
    infos, last = run("open-loop", scenario="paper")
    assert max(i["slip"] for i in infos) >= LOCK_SLIP
    assert last["lock_time"] > 1.0
    assert last["stopping_distance"] > 1.4 * last["ideal_distance"]
    assert last["stopping_distance"] == pytest.approx(last["locked_distance"], rel=0.05)


@pytest.mark.parametrize("controller", SLIP_CONTROLLERS)
@pytest.mark.parametrize(
    "case",
    [{"surface": s} for s in SURFACES] + [{"scenario": "mu-jump"}],
    ids=[*SURFACES, "mu-jump"],
)
def test_slip_controllers_hold_target_without_lockup(controller, case):
    infos, last = run(controller, **case)
    slips = np.array([i["slip"] for i in infos])
    assert "stopping_distance" in last  # the vehicle stopped
    assert slips.max() < 0.6 and last["lock_time"] == 0.0
    e = settled_slip_error(infos)
    assert np.sqrt(np.mean(e**2)) < 0.03, (controller, case)
    if case.get("surface") != "cobblestone":
        # On cobblestone λ_d = 0.1 is far below the peak (0.40): μ(0.1) = 0.585 < μ(1) = 0.698,
        # so holding the thesis's target stops *longer* than a locked wheel (see the benchmark).
        assert last["stopping_distance"] < last["locked_distance"]


@pytest.mark.parametrize("surface", SURFACES)
def test_exact_cancellation_holds_target_when_the_surface_is_known(surface):
    infos, last = run("exact-cancellation", surface=surface, nominal_surface=surface)
    assert last["lock_time"] == 0.0
    assert np.sqrt(np.mean(settled_slip_error(infos) ** 2)) < 0.01


def test_exact_cancellation_does_not_lock_across_the_mu_jump():
    infos, last = run("exact-cancellation", scenario="mu-jump")
    assert max(i["slip"] for i in infos) < LOCK_SLIP and "stopping_distance" in last


def test_emergency_stop_best_controller_within_10_percent_of_ideal():
    ratios = {}
    for name in ("exact-cancellation", *SLIP_CONTROLLERS):
        _, last = run(name, scenario="emergency", surface="dry-asphalt")
        ratios[name] = last["distance_ratio"]
        assert last["stopping_distance"] < last["locked_distance"]
    assert min(ratios.values()) <= 1.10, ratios
    _, ol = run("open-loop", scenario="emergency", surface="dry-asphalt")
    assert ol["distance_ratio"] > 1.4


def test_controllers_do_not_read_the_true_surface():
    """Same observation, different true road: same action (controllers see nominal data only)."""
    for name in ("exact-cancellation", "adaptive", "onoff-abs", "pid", "mpc", "open-loop"):
        acts = []
        for surface in ("dry-asphalt", "snow"):
            env = gym.make(ENV_ID, surface=surface)
            ctrl = baselines.make(name, env)
            obs, _ = env.reset(seed=0)
            ctrl.reset(env)
            acts.append(ctrl.predict(obs)[0])
        assert np.array_equal(acts[0], acts[1]), name


def test_mpc_reports_solver_stats():
    env = gym.make(ENV_ID)
    ctrl = baselines.make("mpc", env)
    ep = rollout(env, ctrl, seed=0, policy_name="mpc")
    assert ep.controller_stats["qp_solves"] > 0 and ep.controller_stats["qp_fallbacks"] == 0


# ------------------------------------------------------------------ evaluation


def test_metric_spec_and_rollout():
    spec = METRIC_SPECS[ENV_ID]
    env = gym.make(ENV_ID)
    ep = rollout(env, baselines.make("pid", env), seed=0, policy_name="pid")
    assert ep.metrics["failure"] == 0.0 and ep.metrics["stopping_distance"] > 0
    assert ep.metrics["distance_ratio"] < 1.15
    ep_ol = rollout(env, baselines.make("open-loop", env), seed=0, policy_name="open-loop")
    assert ep_ol.metrics["failure"] == 1.0 and ep_ol.metrics["slip_violation_s"] > 0.5
    for _, keys, _, _ in spec.plots:
        for k in keys:
            assert k in ep.trajectory


# ------------------------------------------------------------------ scenarios, model, bad input


def test_random_scenarios_are_valid_and_vary():
    env = gym.make(ENV_ID, scenario="random")
    seen = set()
    for seed in range(20):
        env.reset(seed=seed)
        sc = env.unwrapped.scenario
        assert 10.0 <= sc.v0 <= 30.0 and len(sc.surfaces) in (1, 2)
        seen.add(sc.surfaces[0])
    assert len(seen) >= 3


def test_overrides_and_paper_driver_ramp():
    env = gym.make(ENV_ID, scenario="paper", v0=15.0, target_slip=0.08)
    obs, _ = env.reset(seed=0)
    assert obs[OBS_INDEX["speed"]] == pytest.approx(15.0) and obs[
        OBS_INDEX["target_slip"]
    ] == pytest.approx(0.08)
    assert env.unwrapped.preview(100)["driver_torque"][-1] == pytest.approx(1500.0)
    sc = WheelSlipScenario(
        name="x", v0=12.0, surfaces=("snow", "dry_asphalt"), switch_distances=(3.0,)
    )
    env = gym.make(ENV_ID, scenario=sc)
    env.reset(seed=0)
    assert env.unwrapped.scenario.surfaces == ("snow", "dry-asphalt")


def test_model_object():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    m = env.unwrapped.model
    x = env.unwrapped.state
    A, B, Bd = m.linearize(x, 500.0)
    assert A.shape == (4, 4) and B.shape == (4, 1) and Bd.shape == (4, 3)
    dx = m.f(x, 500.0)
    assert dx.shape == (4,) and dx[3] == pytest.approx(20.0)
    assert m.nominal_surface == bk.DRY_ASPHALT


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"scenario": "ice"}, "unknown scenario"),
        ({"surface": "ice"}, "unknown road surface"),
        ({"nominal_surface": "gravel"}, "unknown road surface"),
        ({"v0": 100.0}, "v0"),
        ({"v0": 1.0}, "v0"),
        ({"target_slip": 1.5}, "target_slip"),
        ({"model": "bicycle"}, "unknown model"),
        ({"actuator": "magic"}, "unknown actuator"),
        ({"params": {"mass": 1.0}}, "unknown argument"),
        ({"params": {"m_c": -1.0}}, "m_c"),
        ({"model": "half-car", "params": {"h": 1.0}}, "lifts off|too high"),
        ({"model": "half-car", "params": {"m_c": 1.0}}, "unknown argument"),
        ({"dt": 0.0}, "dt"),
        ({"n_substeps": 0}, "n_substeps"),
        ({"u_stop": 0.0}, "u_stop"),
        ({"slip_scale": 0.0}, "slip_scale"),
    ],
)
def test_bad_arguments_fail_at_make(kw, match):
    with pytest.raises(ValueError, match=match):
        gym.make(ENV_ID, **kw)


def test_bad_render_mode():
    from vehgym.envs.wheel_slip import WheelSlipEnv

    with pytest.raises(ValueError, match="render_mode"):
        WheelSlipEnv(render_mode="ascii")


def test_bad_reset_options_and_wrong_action_shape():
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match="unknown argument"):
        env.reset(seed=0, options={"bogus": 1})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="WheelSlip-v0.*shape"):
        env.step(np.zeros(3, np.float32))


# ------------------------------------------------------------------ half car


def test_half_car_passes_the_checkers_without_warnings():
    import warnings

    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from vehgym.envs.wheel_slip import HALF_CAR_OBS_NAMES

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ENV_ID, model="half-car", scenario="random", render_mode="rgb_array")
        gym_check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(env.unwrapped, warn=True)
    u = env.unwrapped
    assert env.action_space.shape == (2,) and u.obs_names == HALF_CAR_OBS_NAMES
    assert len(u.model.state_names) == len(u.state) == 6
    assert u.model.linearize(u.state, [300.0, 200.0])[1].shape == (6, 2)


def test_half_car_same_seed_same_trajectory():
    rng = np.random.default_rng(0)
    acts = [rng.uniform(-1, 1, 2).astype(np.float32) for _ in range(200)]
    out = []
    for _ in range(2):
        env = gym.make(ENV_ID, model="half-car", scenario="random")
        obs, _ = env.reset(seed=3)
        traj = [obs]
        for a in acts:
            obs, r, te, tr, _ = env.step(a)
            traj.append(np.append(obs, r))
            if te or tr:
                traj.append(env.reset()[0])
        out.append(traj)
    assert len(out[0]) == len(out[1])
    assert all(np.array_equal(x, y) for x, y in zip(*out, strict=True))


def test_half_car_open_loop_locks_and_load_transfer_shows():
    infos, last = run("open-loop", model="half-car", scenario="paper")
    assert last["lock_time"] > 1.0 and last["stopping_distance"] > 1.4 * last["ideal_distance"]
    # braking moves load to the front: the front wheel needs more torque to hold the same slip
    infos, last = run("pid", model="half-car")
    mid = infos[len(infos) // 2]
    assert mid["brake_torque_front"] > 1.5 * mid["brake_torque_rear"]


@pytest.mark.parametrize("controller", SLIP_CONTROLLERS)
@pytest.mark.parametrize(
    "case",
    [{"surface": "dry-asphalt"}, {"surface": "snow"}, {"scenario": "mu-jump"}],
    ids=["dry-asphalt", "snow", "mu-jump"],
)
def test_half_car_slip_controllers_hold_target_without_lockup(controller, case):
    infos, last = run(controller, model="half-car", **case)
    assert "stopping_distance" in last and last["lock_time"] == 0.0
    for sfx in ("_front", "_rear"):
        assert max(i["slip" + sfx] for i in infos) < 0.6
    assert np.sqrt(np.mean(settled_slip_error(infos, settle=0.6) ** 2)) < 0.03, (controller, case)
    assert last["stopping_distance"] < last["locked_distance"]
    if case.get("surface") == "dry-asphalt":
        assert last["distance_ratio"] < 1.2


# ------------------------------------------------------------------ integration (DESIGN "Integration")


@pytest.mark.parametrize("controller", ["open-loop", "pid"])
def test_paper_scenario_trajectory_matches_radau(controller):
    """The env's paper-scenario trajectory against the hybrid Radau reference of the model tests."""
    from test_wheel_slip_model import _radau_rollout, _rel_err

    from vehgym.models import wheel_slip as ws

    env = gym.make(ENV_ID, scenario="paper")
    ctrl = baselines.make(controller, env)
    obs, _ = env.reset(seed=0)
    ctrl.reset(env)
    xs, cmds, done = [env.unwrapped.state], [], False
    while not done:
        obs, _, te, tr, info = env.step(ctrl.predict(obs)[0])
        cmds.append(info["brake_torque_cmd"])
        xs.append(env.unwrapped.state)
        done = te or tr
    xs = np.array(xs)
    params = env.unwrapped.model.true
    ref = _radau_rollout(
        lambda y, c, lk: ws.quarter_car_deriv(y, c, params, bk.DRY_ASPHALT, wheel_locked=lk[0]),
        xs[0],
        np.array(cmds),
        wheels=(1,),
        torques=(2,),
        torque_max=params.actuator.torque_max,
        ideal=params.actuator.is_ideal,
    )
    err = _rel_err(xs, ref, cols=(0, 1, 3))
    print(f"{controller}: max relative error vs Radau {err:.2e}")
    assert err < 1e-5


def test_policy_cannot_brake_harder_than_the_driver_demand():
    """ABS only modulates the driver's demand down: full action during the paper ramp is capped."""
    env = gym.make("WheelSlip-v0", scenario="paper")
    env.reset(seed=0)
    for _ in range(20):
        _, _, _, _, info = env.step(np.ones(1, dtype=np.float32))
        assert info["brake_torque_cmd"] <= info["driver_torque"] + 1e-9
    assert 0 < info["brake_torque_cmd"] < env.unwrapped.torque_max

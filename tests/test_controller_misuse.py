"""Controllers: bad observations, binding misuse, empc outside its band or design (issue 8
items 3, 4, 10, 11)."""

import dataclasses
import warnings
from contextlib import nullcontext
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from vehgym import baselines
from vehgym.baselines.base import env_id_of
from vehgym.baselines.truck_empc import SpeedBandWarning, TruckEMPC
from vehgym.envs.truck_rollover import OBS_NAMES, TruckRolloverEnv
from vehgym.envs.truck_scenarios import TruckScenario
from vehgym.evaluation import rollout

ALL = [(e, n) for e in ("TruckRollover-v0", "WheelSlip-v0") for n in baselines.available(e)]


@pytest.fixture(scope="module")
def bound():
    """One reset env and bound controller per (env id, name)."""
    out = {}
    for env_id, name in ALL:
        env = gym.make(env_id)
        obs, _ = env.reset(seed=0)
        out[(env_id, name)] = (env, baselines.make(name, env), obs)
    return out


@pytest.mark.parametrize("env_id,name", ALL)
def test_item3_non_finite_or_misshapen_observation_raises_before_the_law(bound, env_id, name):
    env, ctrl, obs = bound[(env_id, name)]
    calls = ctrl.stats()["calls"]
    bad = obs.copy()
    bad[1] = np.nan
    names = env.unwrapped.obs_names
    with pytest.raises(ValueError, match=rf"{name}.*non-finite entries \['{names[1]}'\]"):
        ctrl.predict(bad)
    with pytest.raises(ValueError, match="shape"):
        ctrl.predict(obs[:-1])
    with pytest.raises(ValueError, match="not a batch"):
        ctrl.predict(obs[None, :])
    with pytest.raises(ValueError, match="numeric"):
        ctrl.predict("obs")
    assert ctrl.stats()["calls"] == calls  # the law never ran
    a, _ = ctrl.predict(obs)  # and the controller still works
    assert a.shape == env.action_space.shape and np.all(np.isfinite(a))


# ------------------------------------------------------------------ item 4: empc out of band


@pytest.fixture(scope="module")
def fast_truck():
    sc = dataclasses.replace(TruckScenario(), v0=25.0)
    out = {}
    for name in ("empc", "mpc"):
        with pytest.warns(SpeedBandWarning) if name == "empc" else nullcontext():
            out[name] = rollout(
                gym.make("TruckRollover-v0", scenario=sc),
                baselines.make(name, "TruckRollover-v0"),
                seed=0,
                policy_name=name,
            )
    return out


def test_item4_empc_outside_its_band_warns_and_runs_the_implicit_mpc(fast_truck):
    e, m = fast_truck["empc"], fast_truck["mpc"]
    s = e.controller_stats
    assert s["out_of_band"] == 1.0 and s["fallbacks"] == s["solves"] > 0 and s["coverage"] == 0.0
    # the implicit MPC of the true speed is `mpc` exactly: the same design at v_design = v0
    for key in ("y", "ltr", "delta_r", "brake_torque_rl"):
        assert np.max(np.abs(e.trajectory[key] - m.trajectory[key])) < 1e-9, key
    assert e.metrics["failure"] == 0.0


def test_item4_in_band_speed_uses_the_law_without_warning(bound):
    ctrl = bound[("TruckRollover-v0", "empc")][1]  # its 15 m/s law is loaded already
    env = gym.make("TruckRollover-v0", scenario=dataclasses.replace(TruckScenario(), v0=15.7))
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SpeedBandWarning)
        ctrl.reset(env)
    assert not ctrl.out_of_band and ctrl.design.v_design == 15.0 and ctrl.law is not None
    env2 = gym.make("TruckRollover-v0", scenario=dataclasses.replace(TruckScenario(), v0=11.0))
    env2.reset(seed=0)
    with pytest.warns(SpeedBandWarning, match="11 m/s is outside"):
        ctrl.reset(env2)  # below the lowest band (12 - 0.75 m/s)
    assert ctrl.out_of_band


# ------------------------------------------------------------------ item 10: misuse


def test_item10_env_built_without_make_resolves_its_id_from_the_class():
    env = TruckRolloverEnv()
    obs, _ = env.reset(seed=0)
    assert env.spec is None and env_id_of(env) == "TruckRollover-v0"
    ctrl = baselines.make("feedback", env)
    assert ctrl.predict(obs)[0].shape == (3,)


def test_item10_make_with_none_or_an_unknown_id_names_what_is_expected():
    with pytest.raises(ValueError, match="expected a Gymnasium env"):
        baselines.make("feedback", None)
    with pytest.raises(ValueError, match="no controllers for env id 'Nope-v0'"):
        baselines.make("feedback", "Nope-v0")


def test_item10_a_controller_bound_to_the_wrong_env_says_which_it_is_for():
    truck = gym.make("TruckRollover-v0")
    truck.reset(seed=0)
    pid = baselines.make("pid", "WheelSlip-v0")
    with pytest.raises(ValueError, match=r"'pid' is for \['WheelSlip-v0'\].*TruckRollover-v0"):
        pid.reset(truck)
    with pytest.raises(ValueError, match="is for"):
        baselines.make("none", "TruckRollover-v0").reset(gym.make("WheelSlip-v0"))


def test_item10_predict_before_reset_or_before_the_env_reset():
    with pytest.raises(RuntimeError, match="reset"):
        baselines.make("feedback", "TruckRollover-v0").predict(np.zeros(len(OBS_NAMES)))
    env = gym.make("TruckRollover-v0")
    mpc = baselines.make("mpc", env)  # bound before the env's reset: built at the wrong time
    with pytest.raises(RuntimeError, match="env has not been reset"):
        mpc.predict(np.zeros(len(OBS_NAMES)))
    obs, _ = env.reset(seed=0)
    with pytest.raises(RuntimeError, match=r"after env\.reset\(\)"):
        mpc.predict(obs)
    mpc.reset(env)
    assert np.all(np.isfinite(mpc.predict(obs)[0]))


# ------------------------------------------------------------------ item 11: empc of another design


def test_item11_empc_with_other_nominal_params_says_the_law_is_for_another_design():
    env = gym.make("TruckRollover-v0", nominal_params={"m": 15000.0})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"built for another design.*nominal_params.*build_law"):
        baselines.make("empc", env)
    fresh = gym.make("TruckRollover-v0")
    fresh.reset(seed=0)
    with pytest.raises(FileNotFoundError, match="truck_empc build"):
        TruckEMPC(law_path=Path("/nonexistent/law.json")).reset(fresh)

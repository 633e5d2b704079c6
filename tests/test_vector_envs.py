"""Native batched vector envs (``vectorization_mode="vector_entry_point"``).

For every env id with a native vector env: N sub-envs seeded s..s+N-1 and fed the same actions
give the same observations, rewards, terminations, truncations and info values as N single envs
(``gym.make``) with those seeds, across autoresets, in both of Gymnasium's autoreset modes; the
SB3 adapter trains; bad input raises.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import vehgym
from vehgym.envs._batch import check_batch_actions

NATIVE = [eid for eid in vehgym.ENV_IDS if gym.spec(eid).vector_entry_point is not None]

# Short episodes (the same time limit for single and vector envs), so that every sub-env
# crosses several episode ends within the test: one setting where the time limit truncates,
# one where the policy's random braking and steering end episodes by termination.
SHORT: dict[str, list[dict]] = {
    "TruckRollover-v0": [
        {"scenario": "random", "max_episode_steps": 40},
        {"scenario": "random", "max_episode_steps": 150, "max_lateral_error": 2.0},
    ],
    "WheelSlip-v0": [
        {"scenario": "random", "max_episode_steps": 40},
        # half car: two wheels, front and rear on their own road segments
        {"scenario": "random", "v0": 6.0, "max_episode_steps": 400, "model": "half-car"},
    ],
    "LateralTracking-v0": [
        # straight roads and a time limit: random steering rates stay on track for 40 steps
        {"scenario": "random", "curvature_scale": 0.0, "max_episode_steps": 40},
        # each sub-env its own random road; random steering leaves the lane (off track, spin)
        {"scenario": "random", "max_episode_steps": 1200},
    ],
    "Platoon-v0": [
        # string family, 5 vehicles: each sub-env its own tau, mu, spacing policy, leader
        {"scenario": "random", "n_vehicles": 5, "max_episode_steps": 40},
        # formation family: random steering ends episodes by collision or road departure
        {"scenario": "formation-random"},
    ],
}
STEPS = 500


def _single_reference(env_id, kwargs, seeds, actions, mode):
    """N single envs driven the way a vector env in ``mode`` must behave: per step, the stacked
    obs/reward/terminated/truncated, and per env its info dict (plus its final obs and info at a
    same-step reset)."""
    envs = [gym.make(env_id, **kwargs) for _ in seeds]
    obs0 = np.stack([e.reset(seed=s)[0] for e, s in zip(envs, seeds, strict=True)])
    steps = []
    pending = [False] * len(envs)
    for a in actions:
        row = []
        for j, env in enumerate(envs):
            final = None
            if mode == AutoresetMode.NEXT_STEP and pending[j]:
                o, info = env.reset()
                r, te, tr = 0.0, False, False
                pending[j] = False
            else:
                o, r, te, tr, info = env.step(a[j])
                if te or tr:
                    if mode == AutoresetMode.NEXT_STEP:
                        pending[j] = True
                    else:
                        final = (o, info)
                        o, info = env.reset()
            row.append((o, r, te, tr, info, final))
        steps.append(row)
    for env in envs:
        env.close()
    return obs0, steps


def _numeric(info):
    return {k: float(v) for k, v in info.items() if isinstance(v, (int, float, np.number))}


@pytest.mark.parametrize("setting", [0, 1], ids=["truncations", "terminations"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("env_id", NATIVE)
def test_native_vector_equals_single_envs(env_id, mode, setting):
    n, seeds = 3, [11, 12, 13]
    kwargs = SHORT[env_id][setting]
    venv = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs
    )
    assert venv.metadata["autoreset_mode"] == mode
    rng = np.random.default_rng(0)
    # beyond [-1, 1] now and then: the clipping and its count in info must match too
    actions = rng.uniform(-1.2, 1.2, size=(STEPS, n, *venv.single_action_space.shape))
    obs0, ref = _single_reference(env_id, kwargs, seeds, actions, mode)
    obs, _ = venv.reset(seed=11)
    np.testing.assert_array_equal(obs, obs0)
    ends = {"terminated": 0, "truncated": 0}
    for k, a in enumerate(actions):
        obs, rew, term, trunc, info = venv.step(a)
        want = ref[k]
        np.testing.assert_allclose(obs, np.stack([w[0] for w in want]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(rew, [w[1] for w in want], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(term, [w[2] for w in want])
        np.testing.assert_array_equal(trunc, [w[3] for w in want])
        ends["terminated"] += int(term.sum())
        ends["truncated"] += int(trunc.sum())
        for j, w in enumerate(want):
            single = _numeric(w[4])
            got = {
                key: float(info[key][j])
                for key in info
                if not key.startswith("_")
                and key not in ("final_obs", "final_info")
                and info["_" + key][j]
            }
            assert got.keys() == single.keys(), f"step {k} env {j}: info keys differ"
            np.testing.assert_allclose(
                [got[key] for key in single],
                list(single.values()),
                rtol=0,
                atol=1e-9,
                err_msg=f"step {k} env {j}: info",
            )
            if w[5] is not None:  # same-step reset: the episode's last obs and info
                assert info["_final_obs"][j] and info["_final_info"][j]
                np.testing.assert_allclose(info["final_obs"][j], w[5][0], rtol=0, atol=1e-9)
                fin = _numeric(w[5][1])
                np.testing.assert_allclose(
                    [info["final_info"][key][j] for key in fin], list(fin.values()), atol=1e-9
                )
            elif "_final_obs" in info:
                assert not info["_final_obs"][j]
    assert ends[("truncated", "terminated")[setting]] >= n, f"episode ends crossed: {ends}"
    venv.close()


@pytest.mark.parametrize("env_id", NATIVE)
def test_native_vector_env_passes_gymnasium_checks(env_id):
    venv = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point")
    assert venv.observation_space.shape == (4, *venv.single_observation_space.shape)
    assert venv.action_space.shape == (4, *venv.single_action_space.shape)
    obs, info = venv.reset(seed=0)
    assert obs.dtype == venv.single_observation_space.dtype
    assert venv.observation_space.contains(obs)
    for _ in range(20):
        obs, rew, term, trunc, info = venv.step(venv.action_space.sample())
        assert venv.observation_space.contains(obs)
        assert rew.shape == (4,) and term.dtype == bool and trunc.dtype == bool
        for key, val in info.items():
            if not key.startswith("_"):
                assert info["_" + key].shape == (4,)
                assert len(val) == 4
    venv.close()


@pytest.mark.parametrize("env_id", NATIVE)
def test_native_vector_bad_input(env_id):
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(venv.action_space.sample())
    venv.reset(seed=0)
    a = venv.action_space.sample()
    a[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"sub-envs \[1\]"):
        venv.step(a)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, *venv.single_action_space.shape)))
    with pytest.raises(ValueError, match="seeds"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="render"):
        gym.make_vec(env_id, 2, vectorization_mode="vector_entry_point", render_mode="rgb_array")
    venv.close()


@pytest.mark.parametrize("env_id", NATIVE)
def test_disabled_autoreset_needs_an_explicit_partial_reset(env_id):
    venv = gym.make_vec(
        env_id,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.DISABLED,
        **SHORT[env_id][1],
    )
    venv.reset(seed=3)
    ended = None
    for _ in range(STEPS):
        _, _, te, tr, _ = venv.step(venv.action_space.sample())
        if (te | tr).any():
            ended = te | tr
            break
    assert ended is not None
    with pytest.raises(RuntimeError, match="reset_mask"):
        venv.step(venv.action_space.sample())
    venv.reset(options={"reset_mask": ended})
    venv.step(venv.action_space.sample())
    venv.close()


def test_check_batch_actions_leaves_clipping_to_the_kernel_and_names_rows():
    # the kernels clip and count (info["action_clipped"]): out-of-range entries pass unchanged
    a = check_batch_actions("X", [[2.0, -3.0], [0.5, 0.1]], 2, (2,))
    np.testing.assert_array_equal(a, [[2.0, -3.0], [0.5, 0.1]])
    with pytest.raises(ValueError, match=r"sub-envs \[0\]"):
        check_batch_actions("X", [[np.inf, 0.0], [0.0, 0.0]], 2, (2,))


@pytest.mark.parametrize("env_id", NATIVE)
def test_sb3_adapter_trains_on_the_native_vector_env(env_id, tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from vehgym.sb3_vec import GymnasiumVecEnv

    venv = gym.make_vec(
        env_id,
        num_envs=4,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    sb3_env = VecMonitor(GymnasiumVecEnv(venv))
    sb3_env.seed(0)
    model = PPO("MlpPolicy", sb3_env, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    model.learn(256)
    obs = sb3_env.reset()
    assert obs.shape == (4, *venv.single_observation_space.shape)
    with pytest.raises(ValueError, match="SAME_STEP"):
        GymnasiumVecEnv(gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point"))
    sb3_env.close()


@pytest.mark.parametrize("env_id", NATIVE)
def test_train_py_native_vec_env_is_the_batched_env_behind_the_sb3_adapter(env_id):
    pytest.importorskip("stable_baselines3")
    import importlib.util
    from pathlib import Path

    from stable_baselines3.common.vec_env import VecMonitor

    from vehgym.sb3_vec import GymnasiumVecEnv

    path = Path(__file__).resolve().parents[1] / "train.py"
    spec = importlib.util.spec_from_file_location("vehgym_train_script", path)
    train = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train)
    venv = train.make_vec_env(env_id, 3, 5, {"scenario": "random"}, "native")
    assert isinstance(venv, VecMonitor) and isinstance(venv.venv, GymnasiumVecEnv)
    obs = venv.reset()
    # seeded like DummyVecEnv: sub-env i starts as gym.make(...).reset(seed=5 + i)
    for i in range(3):
        single = gym.make(env_id, scenario="random").reset(seed=5 + i)[0]
        np.testing.assert_array_equal(obs[i], single)
    obs, rew, done, infos = venv.step(np.zeros((3, *venv.action_space.shape)))
    assert obs.shape[0] == 3 and rew.shape == (3,) and len(infos) == 3
    venv.close()


def test_preview_walk_equals_the_direct_heading_sums():
    """mean_curvature_grid walks the segments once for all preview points (a profiled hot spot):
    each value must equal, bitwise, the direct per-point sum it replaced, and the road's heading
    change over the interval (RoadPath.heading, the closed form in numpy) to 1e-12."""
    from vehgym.envs.lateral_roads import make_scenario
    from vehgym.models.road_path import _heading_change, mean_curvature_grid

    rng = np.random.default_rng(3)
    for kind in ("random", "random-clothoid", "paper"):
        sc = make_scenario(kind, rng, 20.8, 0.01, 1.0)
        seg = sc.path.kernel_arrays
        for s0 in (0.0, 1e-3, 41.6, 207.9, 350.0, float(seg[0][-1]) + 5.0):
            ds, n = 0.52, 40
            out = np.empty(n)
            mean_curvature_grid(*seg, s0, ds, n, out)
            th = [_heading_change(*seg, s0 + j * ds) for j in range(n + 1)]
            direct = np.array([(th[j + 1] - th[j]) / ds for j in range(n)])
            np.testing.assert_array_equal(out, direct)
            heading = sc.path.heading(s0 + ds * np.arange(n + 1))
            np.testing.assert_allclose(out, np.diff(heading) / ds, rtol=0, atol=1e-12)


def test_platoon_batch_needs_one_platoon_size_and_kind():
    """Sub-envs draw their own scenarios (tau, mu, spacing, leader) within one platoon size and
    kind; a scenario that would change the spaces is refused with a clear error."""
    from vehgym.envs.platoon_step import PlatoonRows

    venv = gym.make_vec(
        "Platoon-v0", 3, vectorization_mode="vector_entry_point", scenario="random", n_vehicles=5
    )
    obs, info = venv.reset(seed=0)
    assert obs.shape == (3, 4 + 16 * 4)  # globals + 4 followers
    assert len(set(obs[:, 0].tolist())) == 3  # each sub-env its own powertrain lag tau
    assert "spacing_4" in info and "spacing_5" not in info
    with pytest.raises(ValueError, match="does not fit"):
        venv.reset(options={"scenario": "formation"})
    with pytest.raises(ValueError, match="same n_vehicles"):
        PlatoonRows.zeros(2, 5).copy_row(0, PlatoonRows.zeros(1, 6))
    venv.close()


def test_platoon_set_difficulty_reaches_every_sub_env():
    """``set_difficulty`` (direct, ``call`` and SB3's ``env_method``) reaches the sub-envs at
    their next reset: the batch then draws what single envs made with that difficulty draw."""
    from vehgym.envs.platoon_scenarios import PlatoonScenario
    from vehgym.sb3_vec import GymnasiumVecEnv

    n, kw = 3, dict(scenario="random", n_vehicles=5)
    venv = gym.make_vec(
        "Platoon-v0", n, vectorization_mode="vector_entry_point", autoreset_mode="SameStep", **kw
    )
    assert venv.unwrapped.difficulty == 1.0
    venv.unwrapped.set_difficulty(0.0)
    assert venv.get_attr("difficulty") == (0.0,) * n
    venv.call("set_difficulty", 0.4)
    assert venv.unwrapped.difficulty == 0.4
    obs, _ = venv.reset(seed=10)
    for i, sub in enumerate(venv.unwrapped.core._envs):  # the scenario each sub-env drew
        assert sub.scenario == PlatoonScenario.sample(np.random.default_rng(10 + i), 5, 0.4)
    ref = []
    for i in range(n):
        e = gym.make("Platoon-v0", difficulty=0.4, **kw)
        ref.append(e.reset(seed=10 + i)[0])
    np.testing.assert_array_equal(obs, np.array(ref))
    venv.set_attr("difficulty", [0.1, 0.2, 0.3])
    assert venv.unwrapped.difficulty == (0.1, 0.2, 0.3)
    with pytest.raises(ValueError, match="difficulty must be a number in"):
        venv.call("set_difficulty", 1.5)
    with pytest.raises(ValueError, match="not supported on the native vector env"):
        venv.call("step", np.zeros(4))
    sb3 = GymnasiumVecEnv(venv)
    sb3.env_method("set_difficulty", 0.75)
    assert sb3.get_attr("difficulty") == [0.75] * n
    venv.close()


@pytest.mark.parametrize("env_id", ["LateralTracking-v0", "Platoon-v0"])
def test_train_py_cli_trains_on_the_native_vector_env(env_id, tmp_path):
    """train.py --vec-env native end to end: a few PPO updates on the batched env, saved."""
    pytest.importorskip("stable_baselines3")
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "train.py"
    spec = importlib.util.spec_from_file_location("vehgym_train_script_cli", path)
    train = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train)
    argv = ["--env", env_id, "--algo", "ppo", "--timesteps", "256", "--n-envs", "4"]
    argv += ["--vec-env", "native", "--out", str(tmp_path / "a"), "--run-dir", str(tmp_path)]
    argv += ["--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress"]
    argv += ["--hyperparams", "n_steps=64", "batch_size=64", "n_epochs=1"]
    model, record = train.train(train.parse_args(argv), argv)
    assert (tmp_path / "a" / env_id / "ppo.zip").exists()
    assert model.num_timesteps >= 256 and model.get_env().num_envs == 4


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("env_id", NATIVE)
def test_native_vector_env_matches_gymnasiums_sync_vector_env(env_id, mode):
    """Gymnasium's own SyncVectorEnv is the reference of the vector conventions (seeding s + i,
    autoreset, info arrays with `_key` masks, final_obs / final_info): the native env must give
    the same arrays and the same info dict, masks included, step for step."""
    n, steps = 3, 120
    kwargs = SHORT[env_id][0]
    native = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs
    )
    sync = gym.make_vec(
        env_id,
        num_envs=n,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": mode},
        **kwargs,
    )
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == mode
    assert native.single_observation_space == sync.single_observation_space
    assert native.single_action_space == sync.single_action_space
    assert native.observation_space == sync.observation_space
    assert native.action_space == sync.action_space

    def same_info(a, b, where):
        assert set(a) == set(b), f"{where}: info keys differ: {set(a) ^ set(b)}"
        for key in b:
            if key.startswith("_") or key in ("final_obs", "final_info"):
                continue
            mask = b["_" + key]
            np.testing.assert_array_equal(a["_" + key], mask, err_msg=f"{where}: _{key}")
            np.testing.assert_allclose(
                np.asarray(a[key], float)[mask], np.asarray(b[key], float)[mask], atol=1e-9
            )

    (o1, i1), (o2, i2) = native.reset(seed=5), sync.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    same_info(i1, i2, "reset")
    rng = np.random.default_rng(1)
    for k in range(steps):
        a = rng.uniform(-1.0, 1.0, (n, *native.single_action_space.shape))
        r1, r2 = native.step(a), sync.step(a)
        names = ("obs", "reward", "terminated", "truncated")
        for x, y, name in zip(r1[:4], r2[:4], names, strict=True):
            np.testing.assert_allclose(x, y, atol=1e-9, err_msg=f"step {k}: {name}")
        same_info(r1[4], r2[4], f"step {k}")
        if "final_obs" in r2[4]:
            done = r2[4]["_final_obs"]
            np.testing.assert_array_equal(r1[4]["_final_obs"], done)
            for j in np.flatnonzero(done):
                np.testing.assert_allclose(r1[4]["final_obs"][j], r2[4]["final_obs"][j])
            same_info(r1[4]["final_info"], r2[4]["final_info"], f"step {k} final_info")
    native.close()
    sync.close()

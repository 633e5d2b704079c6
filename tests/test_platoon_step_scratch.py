"""The Platoon-v0 step kernel without numba reference counting (issue 11 follow-up): its reused
scratch (``PlatoonStepConfig.scratch``, one set per config) against fresh garbage before every
call, and its refusal of scratch too short for the platoon (it indexes the scratch unchecked)."""

import gymnasium as gym
import numpy as np
import pytest

import vehgym  # noqa: F401  (registers the envs)
from vehgym.envs.platoon_step import (
    _observe_rows,
    _step_rows,
    observe_rows,
    scratch_size,
    step_rows,
)


def _platoon_batch(n, **kwargs):
    venv = gym.make_vec("Platoon-v0", n, vectorization_mode="vector_entry_point", **kwargs)
    venv.reset(seed=3)
    rng = np.random.default_rng(5)
    for _ in range(30):  # away from the start: the platoons have spread out
        venv.step(rng.uniform(-1.0, 1.0, venv.action_space.shape))
    return venv


def _fill(scratch, k):
    """Garbage of kind ``k`` in every scratch entry: 0, NaN / -1, 1e300 / a large index."""
    w, wi, cc = scratch
    w[:] = (0.0, np.nan, 1e300)[k]
    cc[:] = (0.0, np.nan, -1e300)[k]
    wi[:] = (0, 1, 10**9)[k]  # 1: "has a predecessor" and an order that points at vehicle 1


@pytest.mark.parametrize("scenario", ["random", "formation-random"])
def test_platoon_step_kernel_never_reads_its_scratch_before_writing_it(scenario):
    """The serial step kernel and the reset's observation take their scratch from the config
    (reused by every call): the results are the same whatever it held before, NaN included,
    so no row sees another row's or call's leftovers.  ``formation-random``: every vehicle
    controlled and steered (the clipped action's part of the scratch is twice as long)."""
    n = 8
    venv = _platoon_batch(n, scenario=scenario)
    core = venv.unwrapped.core
    s, cfg = core._rows, core._cfg
    saved = {k: v.copy() for k, v in vars(s).items() if isinstance(v, np.ndarray)}
    rows = np.arange(n, dtype=np.int64)
    # gentle actions, so that the stage costs stay under their cap (which would hide a stale
    # spacing error); a clipped acceleration in every third platoon
    actions = np.random.default_rng(9).uniform(-0.05, 0.05, (40, n, cfg.n_act))
    actions[:, ::3, 0] = 1.5
    results = []
    for k in range(3):
        for name, v in saved.items():
            getattr(s, name)[...] = v
        _fill(cfg.scratch, k)
        out = [b.copy() for b in observe_rows(s, rows, cfg)]
        for a in actions:
            _fill(cfg.scratch, k)
            out += [b.copy() for b in step_rows(s, a, rows, cfg, "test")]
            out += [s.X.copy(), s.ACC.copy(), s.AUX.copy(), s.MIN_GAP.copy()]
        results.append(out)
    for other in results[1:]:
        for a, b in zip(results[0], other, strict=True):
            np.testing.assert_array_equal(a, b)
    # the kernel works in the config's scratch (the fills above reached what it uses)
    _fill(cfg.scratch, 1)
    step_rows(s, actions[0], rows, cfg, "test")
    assert np.isfinite(cfg.scratch[0]).any() and (cfg.scratch[1] != 1).any()


def test_platoon_step_kernel_refuses_scratch_too_short_for_the_platoon():
    """The kernels check the scratch's lengths once per call (they index it unchecked): a set
    sized for a smaller platoon or fewer actions raises instead of writing past its end."""
    n = 3
    venv = _platoon_batch(n, scenario="random")
    core = venv.unwrapped.core
    s, cfg = core._rows, core._cfg
    nv, nc = s.n_vehicles, len(cfg.ctrl)
    nf, ni = scratch_size(nv, nc, cfg.n_act)
    assert (len(cfg.scratch[0]), len(cfg.scratch[1])) == (nf, ni)
    rows = np.arange(n, dtype=np.int64)
    a = np.zeros((n, cfg.n_act))
    obs, info, rew, term, trunc = (np.empty_like(b) for b in step_rows(s, a, rows, cfg, "t"))
    head = (rows, a, s.X, s.U, s.AUX, s.ACC, s.P, s.LX, s.LV, s.LA, s.SC, s.K, s.MAX_STEPS,
            s.TRUNC_STEPS, s.UCMD_PREV, s.DPREV, s.AP_OLD, s.D_OLD, s.MIN_GAP, s.CLIPPED,
            cfg.scalars, cfg.n_sub, cfg.prescribed, cfg.steer, cfg.ctrl, cfg.weights,
            cfg.obs_low, cfg.obs_high, obs, info, rew, term, trunc)  # fmt: skip
    w, wi, cc = np.empty(nf), np.empty(ni, dtype=np.int64), np.empty((8, 2))
    assert _step_rows(*head, w, wi, cc) == -1  # exactly scratch_size: accepted
    short = [
        (np.empty(nf - 1), wi, cc),  # one float short (the clipped action's last entry)
        (np.empty(scratch_size(nv - 1, nc, cfg.n_act)[0]), wi, cc),
        (w, np.empty(ni - 1, dtype=np.int64), cc),
        (w, wi, np.empty((7, 2))),
    ]
    for bad in short:
        with pytest.raises(ValueError, match="scratch too short"):
            _step_rows(*head, *bad)
    obs_args = (rows, cfg.dt, s.X, s.U, s.AUX, s.ACC, s.P, s.LX, s.LV, s.LA, s.SC, s.K,
                s.UCMD_PREV, s.DPREV, s.AP_OLD, s.D_OLD, s.MIN_GAP, s.CLIPPED, cfg.prescribed,
                cfg.ctrl, cfg.weights, cfg.obs_low, cfg.obs_high, obs, info)  # fmt: skip
    _observe_rows(*obs_args, np.empty(nf - cfg.n_act), wi, cc)  # a reset needs no action part
    with pytest.raises(ValueError, match="scratch too short"):
        _observe_rows(*obs_args, np.empty(nf - cfg.n_act - 1), wi, cc)


def test_platoon_single_env_step_outputs_are_not_overwritten_by_the_next_step():
    """The single env reuses its kernel's info / reward / flag arrays between steps
    (``step_rows(out=...)``); what a step returned (observation, reward, flags, info dict)
    must not change when the env steps on or resets."""
    env = gym.make("Platoon-v0", scenario="random")
    env.reset(seed=1)
    a = np.full(env.action_space.shape, 0.7, dtype=np.float32)
    obs, rew, term, trunc, info = env.step(a)
    kept = (obs.copy(), rew, term, trunc, dict(info))
    for v in (-1.0, 0.3, 2.0):
        env.step(np.full(env.action_space.shape, v, dtype=np.float32))
    env.reset(seed=2)
    env.step(a)
    np.testing.assert_array_equal(obs, kept[0])
    assert (rew, term, trunc) == kept[1:4]
    assert type(rew) is float and type(term) is bool and type(trunc) is bool
    assert info == kept[4] and all(type(v) is float for v in info.values())

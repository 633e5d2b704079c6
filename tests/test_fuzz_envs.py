"""Property-based fuzzing of each env over kwargs, scenarios and actions (Hypothesis; small fixed
budget, derandomized, so CI is reproducible).  benchmarks/fuzz_envs.py runs the same kind of
draws for 10^6 steps per env.

Properties: construction either succeeds or raises the documented ``ValueError``; after that no
exception at all, every observation inside ``observation_space``, no NaN/inf in observation,
reward or any numeric ``info`` value, and ``terminated``/``truncated`` end the episode.
"""

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vehgym  # noqa: F401
from vehgym.envs import lateral_tracking, platoon, truck_rollover, wheel_slip

FUZZ = {
    "TruckRollover-v0": truck_rollover.fuzz_kwargs,
    "WheelSlip-v0": wheel_slip.fuzz_kwargs,
    "LateralTracking-v0": lateral_tracking.fuzz_kwargs,
    "Platoon-v0": platoon.fuzz_kwargs,
}
SETTINGS = settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
# Actions: ordinary values, the box corners, far outside (clipped and counted), subnormals.
ACTION = st.one_of(
    st.floats(-1.5, 1.5, allow_nan=False),
    st.sampled_from([-1.0, 1.0, 0.0, -1e9, 1e9, 5e-324]),
)


def _finite_info(info: dict) -> bool:
    return all(
        math.isfinite(float(v))
        for v in info.values()
        if isinstance(v, (int, float, np.floating, np.integer))
    )


@pytest.mark.parametrize("env_id", sorted(FUZZ))
@SETTINGS
@given(data=st.data())
def test_random_kwargs_scenarios_and_actions_never_break_the_env(env_id, data):
    kw = FUZZ[env_id](np.random.default_rng(data.draw(st.integers(0, 2**32 - 1), "kwargs seed")))
    try:
        env = gym.make(env_id, **kw)
    except ValueError:
        return  # a refused combination: the documented answer
    n = int(np.prod(env.action_space.shape))
    actions = data.draw(
        st.lists(st.lists(ACTION, min_size=n, max_size=n), min_size=1, max_size=40), "actions"
    )
    obs, info = env.reset(seed=data.draw(st.integers(0, 2**31 - 1), "reset seed"))
    assert env.observation_space.contains(obs) and _finite_info(info)
    for a in actions:
        obs, reward, term, trunc, info = env.step(np.asarray(a, np.float32))
        assert env.observation_space.contains(obs), obs
        assert np.all(np.isfinite(obs)) and math.isfinite(reward) and _finite_info(info)
        assert info["action_clipped"] == sum(abs(x) > 1.0 for x in np.float32(a))
        if term or trunc:
            with pytest.raises(RuntimeError, match="reset"):
                env.unwrapped.step(np.zeros(env.action_space.shape, np.float32))
            break

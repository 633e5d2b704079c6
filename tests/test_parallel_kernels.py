"""The vector envs' parallel step kernels (numba ``prange`` over sub-envs, used from
``PARALLEL_MIN_ROWS`` rows up) give bit-identical results to the serial kernel the single env
and small batches use: same observations, rewards, terminations, truncations and info, step for
step, across autoresets."""

import gymnasium as gym
import numpy as np
import pytest

from vehgym.envs import lateral_step, platoon_step, truck_step, wheel_slip_step

KERNELS = {
    "TruckRollover-v0": truck_step,
    "WheelSlip-v0": wheel_slip_step,
    "LateralTracking-v0": lateral_step,
    "Platoon-v0": platoon_step,
}


def _rollout(env_id, n, steps, parallel_from):
    mod = KERNELS[env_id]
    saved = mod.PARALLEL_MIN_ROWS
    mod.PARALLEL_MIN_ROWS = parallel_from
    try:
        venv = gym.make_vec(env_id, n, vectorization_mode="vector_entry_point", scenario="random")
        obs, _ = venv.reset(seed=7)
        rng = np.random.default_rng(1)
        out = [obs]
        ended = 0
        for _ in range(steps):
            a = rng.uniform(-1.0, 1.0, (n, *venv.single_action_space.shape))
            obs, rew, term, trunc, info = venv.step(a)
            ended += int(np.sum(term | trunc))
            keys = sorted(k for k in info if not k.startswith("_"))
            out += [obs, rew, term, trunc] + [np.asarray(info[k], dtype=float) for k in keys]
        venv.close()
        return out, ended
    finally:
        mod.PARALLEL_MIN_ROWS = saved


@pytest.mark.parametrize(
    "env_id,steps",
    [
        ("TruckRollover-v0", 150),
        ("WheelSlip-v0", 250),
        ("LateralTracking-v0", 150),
        ("Platoon-v0", 150),
    ],
)
def test_parallel_kernel_is_bit_identical_to_serial(env_id, steps):
    serial, ended = _rollout(env_id, 24, steps, parallel_from=10**9)
    parallel, ended_p = _rollout(env_id, 24, steps, parallel_from=1)
    assert ended == ended_p and ended >= 2  # autoresets happened in both
    assert len(serial) == len(parallel)
    for a, b in zip(serial, parallel, strict=True):
        np.testing.assert_array_equal(a, b)

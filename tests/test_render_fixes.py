"""Rendering: pickling after render, the history strip, the header columns, both half-car
wheels, one pygame distribution (issue 8 items 12, 21, 24)."""

import copy
import pickle
import re
from importlib import metadata
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import vehgym  # noqa: F401
from vehgym import baselines

pytest.importorskip("pygame")
ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(
    "env_id,kw",
    [("TruckRollover-v0", {}), ("WheelSlip-v0", {}), ("WheelSlip-v0", {"model": "half-car"})],
)
def test_item12_env_pickles_and_deep_copies_after_render(env_id, kw):
    env = gym.make(env_id, render_mode="rgb_array", **kw)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))
    frame = env.render()
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    twin = copy.deepcopy(env)
    a = np.zeros(env.action_space.shape, np.float32)
    o1, *_ = env.step(a)
    o2, *_ = clone.step(a)
    o3, *_ = twin.step(a)
    assert np.array_equal(o1, o2) and np.array_equal(o1, o3)  # same state carried over
    assert np.array_equal(clone.render(), twin.render())  # each makes its own renderer
    assert frame.shape[2] == 3


def _truck_run(render_every: int) -> list:
    env = gym.make("TruckRollover-v0", render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    ctrl = baselines.make("feedback", env)
    for k in range(120):
        obs, *_ = env.step(ctrl.predict(obs)[0])
        if render_every and k % render_every == 0:
            env.render()
    env.render()
    return list(env.unwrapped._renderer._hist)


def test_item24_truck_history_strip_is_recorded_in_step():
    once = _truck_run(render_every=0)  # one render() at the end
    every = _truck_run(render_every=1)
    assert len(once) == 121 and once == every  # t = 0 .. 2.4 s, every step
    t = [h[0] for h in once]
    assert np.allclose(np.diff(t), 0.02)


def test_item24_truck_header_columns_hold_their_widest_values():
    from vehgym.envs.truck_render import TruckRenderer

    r = TruckRenderer(None)
    cols = r._header_cols
    widest = ["t = 599.99 s", "v = 39.99 m/s", "a_y = -29.99 m/s\u00b2"]
    for i, text in enumerate(widest):
        assert cols[i] + r._font.size(text)[0] < cols[i + 1], text
    assert cols[0] + r._font.size("LTR = -1.99")[0] < cols[1]


def test_item24_half_car_render_draws_both_wheels():
    """Front locked / rear rolling and the mirror case give different frames (the old renderer
    drew only the wheel closest to locking, so both frames were the same)."""
    from vehgym.envs.wheel_slip_render import WheelSlipRenderer

    r = WheelSlipRenderer()
    common = dict(t=1.0, speed=10.0, target_slip=0.1, driver_torque=3000.0, torque_max=3000.0,
                  v0=20.0, distance=5.0, surfaces=("dry-asphalt",), switch_distances=(),
                  surface_index=0, ideal_distance=17.0, locked_distance=26.0)  # fmt: skip
    f1 = r.render_frame(wheel_speed_linear=[0.0, 9.0], slip=[1.0, 0.1], torque=[2000.0, 300.0],
                        torque_cmd=[2000.0, 300.0], **common)  # fmt: skip
    r.reset()
    f2 = r.render_frame(wheel_speed_linear=[9.0, 0.0], slip=[0.1, 1.0], torque=[300.0, 2000.0],
                        torque_cmd=[300.0, 2000.0], **common)  # fmt: skip
    assert not np.array_equal(f1, f2)
    env = gym.make("WheelSlip-v0", model="half-car", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([0.5, -1.0], np.float32))
    env.render()
    assert len(env.unwrapped._renderer._hist[-1]) == 5  # t, target, torque, slip front, slip rear


def test_item21_render_extra_is_the_pygame_distribution_highway_env_uses():
    # (a regex, not tomllib: vehgym supports Python 3.10)
    line = re.search(r"^render = \[(.*)\]$", (ROOT / "pyproject.toml").read_text(), re.M)
    assert line is not None
    names = [re.split(r"[<>=!~ ]", r.strip().strip('"'))[0] for r in line.group(1).split(",")]
    assert "pygame-ce" in names and "pygame" not in names
    try:
        reqs = metadata.requires("highway-env") or []
    except metadata.PackageNotFoundError:
        pytest.skip("highway-env not installed")
    assert any(r.startswith("pygame-ce") for r in reqs)


@pytest.mark.parametrize("env_id", ["TruckRollover-v0", "WheelSlip-v0"])
def test_item21_rendering_works(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # a drawing, not a blank surface

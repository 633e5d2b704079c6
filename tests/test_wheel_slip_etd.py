"""The exponential integrator ``"etdrk4"`` of the wheel-slip plants (vehgym/models/wheel_slip_etd.py).

References from outside the code: a hybrid Radau solve (rtol 1e-9, wheel lock/unlock as events,
tests/test_wheel_slip_model.py) of the numpy reference right-hand sides, and the method's order
(4: halving the step divides the error by ~16).  The fixed emergency-stop cases are in
tests/test_wheel_slip_model.py (both integrators against one reference).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_wheel_slip_model import DT, _radau_rollout, _rel_err  # noqa: I001  (tests/ on sys.path)

from vehgym.models import burckhardt as bk
from vehgym.models import wheel_slip as ws
from vehgym.models import wheel_slip_etd as wse

SURFACES = list(bk.SURFACES.values())
V0 = 12.0  # m/s: the episodes' initial speed (short enough for the test budget)


def _episode(seed: int, half: bool):
    """Random brake commands (half of the periods uniform in [0, 3000] N m per wheel, else 0)
    from V0, lagged (even seed) or ideal (odd) actuator, and a surface change at a random period:
    wheel locks, releases and the road's friction jump in one episode."""
    rng = np.random.default_rng(seed)
    act = ws.IDEAL_ACTUATOR if seed % 2 else ws.DEFAULT_ACTUATOR
    params = (ws.HalfCarParams if half else ws.QuarterCarParams)(actuator=act)
    first, second = rng.choice(len(SURFACES), size=2, replace=False)
    k_switch = int(rng.integers(20, 80))
    roads = [SURFACES[first] if k < k_switch else SURFACES[second] for k in range(600)]
    nw = 2 if half else 1
    cmds = rng.uniform(0.0, 3000.0, (600, nw)) * (rng.uniform(size=(600, 1)) < 0.5)
    return params, roads, cmds if half else cmds[:, 0]


def _kernel(half, params, roads, cmds, integrator, n_sub):
    x = ws.half_car_initial_state(V0, params) if half else ws.quarter_car_initial_state(V0, params)
    traj = [x]
    for k, c in enumerate(cmds):
        if half:
            x = ws.step_half_car(x, c, DT, n_sub, params, roads[k], roads[k], integrator)
        else:
            x = ws.step_quarter_car(x, c, DT, n_sub, params, roads[k], integrator)
        traj.append(x)
    return np.array(traj)


@pytest.mark.parametrize("half, seed", [(False, 2), (False, 5), (False, 7), (True, 3)])
def test_random_commands_with_a_surface_change_match_radau(half, seed):
    """Measured (max error relative to each state's range, u > u_guard): 6.7e-6, 2.3e-5,
    1.4e-6, 2.6e-5; RK4 at 0.5 ms on the same episodes 2.2e-6, 8.7e-6, 1.1e-3 (seed 7: 126
    locks, the RK4 clamp at omega = 0 every 0.5 ms), 3.3e-6."""
    params, roads, cmds = _episode(seed, half)
    x0 = ws.half_car_initial_state(V0, params) if half else ws.quarter_car_initial_state(V0, params)
    if half:
        ref = _radau_rollout(
            lambda y, c, lk, k=0: ws.half_car_deriv(y, c, params, roads[k], wheel_locked=lk),
            x0, cmds, wheels=(1, 2), torques=(3, 4), torque_max=3000.0,
            ideal=params.actuator.is_ideal, per_period=True, stop=0.9,
        )  # fmt: skip
        cols = (0, 1, 2, 5)
    else:
        ref = _radau_rollout(
            lambda y, c, lk, k=0: ws.quarter_car_deriv(y, c, params, roads[k], wheel_locked=lk[0]),
            x0, cmds, wheels=(1,), torques=(2,), torque_max=3000.0,
            ideal=params.actuator.is_ideal, per_period=True, stop=0.9,
        )  # fmt: skip
        cols = (0, 1, 3)
    n = len(ref)
    keep = ref[:, 0] > 1.0  # down to the slip guard
    assert keep.sum() > 100 and roads[0] != roads[n - 2]  # the surface changed
    locks = np.count_nonzero(np.diff((ref[keep][:, 1] == 0.0).astype(int)) == 1)
    assert locks >= 3  # really locking and releasing
    etd = _kernel(half, params, roads, cmds[: n - 1], "etdrk4", 2)
    err = _rel_err(etd[keep], ref[keep], cols)
    assert err <= 1e-3
    assert err <= 1e-4  # measured <= 2.6e-5


def test_fourth_order_in_the_base_step():
    """Error of one 10 ms period (brake step 1500 N m, ideal actuator, slip 0 -> 0.07) against
    RK4 at 4000 sub-steps: ~h^4 (step control off: the pole moves too little at these h)."""
    params = ws.QuarterCarParams(actuator=ws.IDEAL_ACTUATOR)
    p = ws.pack_quarter_car(params, bk.DRY_ASPHALT)
    x0 = ws.quarter_car_initial_state(20.0, params)
    c = np.array([1500.0])
    ref = wse.qc_rollout(x0, c, DT, 4000, p, 0)[-1]
    errs = [
        np.abs(wse.qc_rollout(x0, c, DT, n, p, 1)[-1] - ref)[[0, 1, 3]].max() for n in (8, 16, 32)
    ]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(12.0 < r < 20.0 for r in ratios), (errs, ratios)  # 2^4 = 16


def test_env_integrator_choice_and_default():
    """``integrator="rk4"`` is the RK4 kernel bit for bit; the default is the exponential one,
    and the env's compiled step equals the model-level period function."""
    kw = dict(model="half-car", scenario="mu-jump")
    env_e = gym.make("WheelSlip-v0", **kw).unwrapped
    env_r = gym.make("WheelSlip-v0", integrator="rk4", **kw).unwrapped
    assert (env_e.integrator, env_e.n_substeps) == ("etdrk4", 2)
    assert (env_r.integrator, env_r.n_substeps) == ("rk4", 20)
    assert gym.make("WheelSlip-v0", dt=0.02).unwrapped.n_substeps == 4  # 5 ms base sub-step
    rng = np.random.default_rng(5)
    for env, name in ((env_e, "etdrk4"), (env_r, "rk4")):
        env.reset(seed=1)
        for _ in range(120):
            x = env.state
            a = rng.uniform(-1.0, 1.0, 2)
            cmd = np.minimum((a + 1.0) * 0.5 * env.torque_max, env._drv)
            _, _, term, trunc, _ = env.step(a)
            want = ws.step_half_car(
                x, cmd, env.dt, env.n_substeps, env.model.true,
                *_surfaces_of(env, x), integrator=name,
            )  # fmt: skip
            np.testing.assert_array_equal(env.state, want)
            if term or trunc:
                break


def _surfaces_of(env, x):
    """(front, rear) Burckhardt parameters under the wheels at distance x[-1] (the scenario)."""
    p = env.model.true
    sc = env.scenario
    return sc.surface_at(x[-1] + p.a), sc.surface_at(x[-1] - p.b)


def test_step_control_finds_the_lock_and_the_integrator_refuses_unknown_names():
    """A wheel that locks within a period ends exactly at omega = 0, as Radau's lock event."""
    params = ws.QuarterCarParams(actuator=ws.IDEAL_ACTUATOR)
    x = np.array([3.0, 11.0, 0.0, 0.0])  # slow, rolling; 3000 N m locks it within ~2 ms
    out = ws.step_quarter_car(x, 3000.0, DT, 2, params, bk.DRY_ASPHALT, "etdrk4")
    assert out[1] == 0.0
    with pytest.raises(ValueError, match="integrator must be one of"):
        ws.step_quarter_car(x, 3000.0, DT, 2, params, bk.DRY_ASPHALT, "euler")
    with pytest.raises(ValueError, match="integrator"):
        gym.make("WheelSlip-v0", integrator="euler")

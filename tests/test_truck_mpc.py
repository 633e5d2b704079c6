"""Implicit MPC reference policies of TruckRollover-v0 on the nonlinear plant (spec §3-§4, §7)."""

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

from vehgym.baselines import make
from vehgym.baselines.truck_mpc import TruckMPC, TruckMPCDesign
from vehgym.evaluation import rollout


@pytest.fixture(scope="module")
def paper_runs():
    out = {}
    for name in ("mpc", "ars-mpc"):
        env = gym.make("TruckRollover-v0")
        ctrl = make(name, env)
        out[name] = (rollout(env, ctrl, seed=0, policy_name=name), ctrl)
    return out


# Spec §3.5: the LTR band ±0.8 is the MPC's soft output constraint, |LTR| < 1 the physical
# rollover threshold (§2.4).  With braking the MPC keeps the band; rear steering alone reaches
# 0.802 on the placeholder vehicle (soft band + linear-model mismatch), so for `ars-mpc` only
# the physical threshold is a requirement.
@pytest.mark.parametrize("name,band", [("mpc", 0.8), ("ars-mpc", 1.0)])
def test_paper_scenario_no_wheel_lift_tracks_and_keeps_yaw_stable(paper_runs, name, band):
    ep, _ = paper_runs[name]
    tr, m = ep.trajectory, ep.metrics
    assert m["failure"] == 0.0 and m["steps"] == 750
    assert np.all(tr["side_lifted"] == 0) and m["ltr_violation_s"] == 0.0
    assert m["ltr_peak"] < band
    last3 = tr["t"] >= 12.0
    assert np.max(np.abs(tr["y"][last3] - 10.0)) < 0.5
    assert np.all(np.abs(tr["yaw_rate"]) <= tr["yaw_rate_limit"])


def test_mpc_respects_input_and_rate_bounds_every_step(paper_runs):
    ep, ctrl = paper_runs["mpc"]
    d = ctrl.design
    dr = ep.trajectory["delta_r"]
    assert np.max(np.abs(dr)) <= math.radians(d.delta_r_max_deg) + 1e-9
    # moves change only every Ts and by at most the rate bound per sample
    # (1e-6 rad: the float32 action quantizes the command)
    assert np.max(np.abs(np.diff(dr))) <= math.radians(d.delta_r_rate_deg) * d.Ts + 1e-6
    for side in ("brake_torque_rl", "brake_torque_rr"):
        assert np.all(ep.trajectory[side] >= 0.0)
    assert ctrl.stats()["qp_n_fallback"] == 0.0


def test_infeasible_ltr_band_keeps_running_on_soft_constraint():
    env = gym.make("TruckRollover-v0")
    ctrl = TruckMPC(dataclasses.replace(TruckMPCDesign(), ltr_band=0.01))
    ep = rollout(env, ctrl, seed=0, policy_name="tight")
    assert ep.metrics["steps"] > 0
    assert ctrl.last_solution.slack.max() >= 0.0
    s = ctrl.stats()
    assert (
        s["qp_n_solves"] > 0
        and s["qp_n_solves"] == s.get("qp_n_status_solved", 0) + s["qp_n_fallback"]
    )


def test_forced_solver_failure_falls_back_and_is_counted(monkeypatch):
    env = gym.make("TruckRollover-v0")
    ctrl = make("mpc", env)
    obs, _ = env.reset(seed=0)
    ctrl.reset(env)
    for _ in range(10):
        obs, *_ = env.step(ctrl.predict(obs)[0])
    backend = ctrl.mpc._backend

    def broken(*a, **k):
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(backend, "solve", broken)
    for _ in range(10):
        obs, _, term, _, _ = env.step(ctrl.predict(obs)[0])
        assert not term
    assert ctrl.stats()["qp_n_fallback"] >= 1


def test_osqp_and_daqp_backends_give_the_same_closed_loop(paper_runs):
    assert paper_runs["mpc"][1].design.backend == "daqp"  # the shared run is the DAQP one
    daqp = paper_runs["mpc"][0].trajectory
    env = gym.make("TruckRollover-v0")
    ctrl = TruckMPC(dataclasses.replace(TruckMPCDesign(), backend="osqp"))
    osqp = rollout(env, ctrl, seed=0, policy_name="osqp").trajectory
    assert np.max(np.abs(daqp["y"] - osqp["y"])) < 0.05
    assert np.max(np.abs(daqp["ltr"] - osqp["ltr"])) < 0.02


def test_mpc_reads_nominal_not_true_parameters():
    env = gym.make("TruckRollover-v0", params={"m_s": 12000.0, "m": 13706.0})
    ctrl = make("mpc", env)
    env.reset(seed=0)
    ctrl.reset(env)
    assert ctrl._p is env.unwrapped.model.nominal
    assert env.unwrapped.model.nominal.m_s == 12000.0  # nominal defaults to the given plant
    env2 = gym.make("TruckRollover-v0", nominal_params={"m_s": 12000.0, "m": 13706.0})
    env2.reset(seed=0)
    ctrl.reset(env2)
    assert ctrl._p.m_s == 12000.0 and env2.unwrapped.model.true.m_s == 12487.0


def _closed_loop(ctrl, env, seed, fail_at=()):
    """Closed loop of ``ctrl``: the MPC input u after every sample, its last_solution at every
    sample, and the episode; DAQP raises at the samples in ``fail_at`` (the fallback plan)."""
    us, sols = [], []
    inner = ctrl._solve
    k = [0]

    def _solve(obs):
        backend = ctrl.mpc._backend
        real = type(backend).solve.__get__(backend)
        if k[0] in fail_at:
            backend.solve = lambda *a, **kw: (_ for _ in ()).throw(RuntimeError("down"))
        try:
            a = inner(obs)
        finally:
            backend.solve = real
        k[0] += 1
        us.append(np.array(ctrl._u_prev, float))
        sols.append(ctrl.last_solution)
        return a

    ctrl._solve = _solve
    ep = rollout(env, ctrl, seed=seed)
    return np.array(us), sols, ep


@pytest.mark.parametrize(
    "name, seed, kwargs, fail_at",
    [
        ("mpc", 0, {}, ()),
        ("mpc", 1001, {"scenario": "random", "param_randomization": 0.2, "sensor_noise": 1.0}, ()),
        ("mpc-paper", 1012, {"scenario": "random"}, (60, 61, 62, 63, 64, 65, 200)),
        ("ars-mpc", 0, {}, (100, 101)),
    ],
)
def test_fused_sample_equals_the_python_path(name, seed, kwargs, fail_at):
    """TruckMPC.FUSED (θ and the condensed QP's vectors compiled, DAQP, compiled action) gives
    the Python path's closed loop: the same float32 actions, the MPC inputs and every
    last_solution (plan, predicted outputs, slack, cost) to rounding, the same counters, with
    forced solver failures included (the plan shifted, then held: LinearMPC's fallback)."""
    runs = {}
    for fused in (True, False):
        ctrl = make(name, "TruckRollover-v0")
        ctrl.FUSED = fused
        runs[fused] = (
            *_closed_loop(ctrl, gym.make("TruckRollover-v0", **kwargs), seed, fail_at),
            ctrl,
        )
        assert (ctrl._qb is not None) == fused
    (uf, sf, ef, cf), (up, sp, ep, cp) = runs[True], runs[False]
    assert uf.shape == up.shape and np.max(np.abs(uf - up)) <= 1e-12
    for j in range(3):
        assert np.array_equal(ef.trajectory[f"action_{j}"], ep.trajectory[f"action_{j}"])
    for a, b in zip(sf, sp, strict=True):
        assert a.status == b.status and a.used_fallback == b.used_fallback
        assert np.max(np.abs(a.U - b.U)) <= 1e-12
        assert np.max(np.abs(a.Y_pred - b.Y_pred)) <= 1e-9
        assert np.max(np.abs(a.slack - b.slack)) <= 1e-9
        assert abs(a.cost - b.cost) <= 1e-9 * max(1.0, abs(b.cost))
    s_f, s_p = cf.stats(), cp.stats()
    for key in ("qp_n_solves", "qp_n_fallback", "qp_iterations_max"):
        assert s_f[key] == s_p[key], key
    assert s_f["qp_n_fallback"] == len(fail_at)

"""Safety filter (vehgym.safety) on LateralTracking-v0's linear model and sets.

* The DAQP projection equals the closed-form interval projection (one input: the safe inputs
  are an interval), an independent oracle.
* A uniformly random policy, filtered, never leaves the filter set over 50 episodes of
  admissible curvature (0 exits), every QP is feasible, and the intervention rate is reported;
  unfiltered, the same policy leaves it (so the check can fail).
"""

from __future__ import annotations

import numpy as np
import pytest

from vehgym.baselines.lateral_guarantee import GuaranteeDesign, paper_sets
from vehgym.safety import SafetyFilter


def _filter(s):
    S = s.filter_set
    margin = np.abs(S.A * s.eps[None, :]).sum(axis=1)
    return SafetyFilter(s.A, s.B, S.A, S.b, [-s.u_max], [s.u_max], E=s.E, margin=margin, K=s.K)


def _admissible_sequence(rng, s, n):
    g = np.empty(n)
    gk = rng.uniform(-s.gamma_max, s.gamma_max)
    target = gk
    for i in range(n):
        if rng.random() < 0.02:
            target = rng.uniform(-1, 1) * s.gamma_max
        gk += np.clip(target - gk, -s.delta_step, s.delta_step)
        g[i] = gk
    return g


@pytest.fixture(scope="module", params=[True, False], ids=["tube", "nominal"])
def sets(request):
    return paper_sets(GuaranteeDesign(tube=request.param))


def test_daqp_projection_equals_interval_projection(sets):
    s = sets
    f = _filter(s)
    rng = np.random.default_rng(0)
    V = s.filter_set.vertices()
    n_int = 0
    for _ in range(300):
        lam = rng.dirichlet(np.ones(V.shape[0]) * 0.3)
        g0 = rng.uniform(-1, 1) * s.gamma_max
        g1 = g0 + rng.uniform(-1, 1) * s.delta_step
        x = lam @ V + s.xbar * g0
        u_des = rng.uniform(-2, 2) * s.u_max
        res = f.filter(x, [u_des], d=[g0], center=s.xbar * g0, center_next=s.xbar * g1)
        assert res.feasible
        # oracle: {u : FB u <= r} ∩ [-u_max, u_max] is an interval; project onto it
        r = f.safe_rhs(x, [g0], s.xbar * g1)
        b = f.FB[:, 0]
        hi = min(s.u_max, np.min(r[b > 1e-14] / b[b > 1e-14]))
        lo = max(-s.u_max, np.max(r[b < -1e-14] / b[b < -1e-14]))
        assert lo <= hi + 1e-12
        assert res.u[0] == pytest.approx(np.clip(u_des, lo, hi), abs=1e-9)
        n_int += res.intervened
    assert n_int > 30


def _episodes(s, filtered, n_ep=50, steps=120, seed=7):
    f = _filter(s)
    rng = np.random.default_rng(seed)
    exits = 0
    for _ in range(n_ep):
        gam = _admissible_sequence(rng, s, steps + 1)
        x = s.xbar * gam[0]
        for k in range(steps):
            u_des = rng.uniform(-1, 1) * s.u_max
            if filtered:
                res = f.filter(
                    x, [u_des], d=[gam[k]], center=s.xbar * gam[k], center_next=s.xbar * gam[k + 1]
                )
                assert res.feasible
                u = res.u[0]
            else:
                u = u_des
            x = s.A @ x + s.B[:, 0] * u + s.E[:, 0] * gam[k]
            if not f.contains(x, s.xbar * gam[k + 1], tol=1e-9):
                exits += 1
                break
    return exits, f.stats()


def test_random_policy_with_filter_never_leaves_the_set(sets):
    exits, st = _episodes(sets, filtered=True)
    assert exits == 0
    assert st["filter_infeasible"] == 0
    assert 0.01 < st["filter_intervention_rate"] < 0.99
    print(f"intervention rate {st['filter_intervention_rate']:.3f}")


def test_predictive_filter_random_policy_linear_model_always_feasible(sets):
    """The predictive filter (MPC horizon + terminal set) on the linear model: 50 episodes of
    admissible curvature, every QP feasible with the terminal set (never relaxed), X held."""
    from vehgym.safety import PredictiveSafetyFilter

    s, N = sets, sets.design.N
    f = PredictiveSafetyFilter(
        s.A,
        s.B,
        s.E,
        s.C_out,
        s.stage_y_max,
        s.stage_u_max,
        s.terminal.A,
        s.terminal.b,
        s.xbar[:, None],
        K=s.K,
    )
    rng = np.random.default_rng(11)
    for _ in range(50):
        gam = _admissible_sequence(rng, s, 80 + N + 1)
        x = s.xbar * gam[0]
        for k in range(80):
            r = f.filter_preview(x, rng.uniform(-1, 1) * s.u_max, gam[k : k + N + 1])
            assert r.feasible
            x = s.A @ x + s.B[:, 0] * r.u[0] + s.E[:, 0] * gam[k]
            assert np.all(np.abs(x) <= s.y_max[:5] + 1e-12)
    st = f.stats()
    assert st["filter_terminal_relaxed"] == 0 and st["filter_infeasible"] == 0
    assert 0.05 < st["filter_intervention_rate"] < 1.0


def test_random_policy_without_filter_leaves_the_set(sets):
    exits, _ = _episodes(sets, filtered=False, n_ep=10)
    assert exits >= 5


# ------------------------------------------------------------------------------------------
# on the env (nonlinear plant): policy wrapper (SB3 signature) and Gymnasium wrapper
# ------------------------------------------------------------------------------------------


class _RandomPolicy:
    """Uniform random actions behind SB3's predict signature."""

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.rng.uniform(-1, 1, size=(1,)).astype(np.float32), state


def _short_road(seed, duration=5.0):
    from vehgym.envs.lateral_roads import random_clothoid_scenario
    from vehgym.models.lateral_params import PAPER_SPEED

    return random_clothoid_scenario(
        np.random.default_rng(seed), PAPER_SPEED, 0.0025, duration=duration
    )


@pytest.mark.parametrize("mode", ["predictive", "one-step"])
@pytest.mark.parametrize("road", ["random-clothoid", "paper"])
def test_filtered_random_policy_on_the_nonlinear_plant_stays_in_the_set(mode, road):
    """No §2.6 violation; on rate-bounded roads every QP feasible and the one-step filter's state
    stays in its set.  On the paper S-curve (curvature jumps, outside the rate assumption) only
    the predictive filter, which previews the jumps and hands over to the MPC backup while the
    terminal set is unreachable, is required to hold."""
    import gymnasium as gym

    from vehgym.safety import FilteredPolicy

    if road == "paper" and mode == "one-step":
        pytest.skip("a curvature jump leaves the one-step filter infeasible (documented)")
    exits = viol = 0
    pol = FilteredPolicy(_RandomPolicy(1), name="random+filter", mode=mode)
    seeds = range(6000, 6008) if road != "paper" else [0]
    for seed in seeds:
        sc = _short_road(seed) if road != "paper" else "paper"
        env = gym.make("LateralTracking-v0", scenario=sc)
        obs, _ = env.reset(seed=seed)
        pol.reset(env)
        done = False
        while not done:
            a, _ = pol.predict(obs)
            obs, _, term, trunc, info = env.step(a)
            done = term or trunc
            viol += int(info["constraint_violated"]) + int(info["delta_rate_violated"])
            if mode == "one-step":
                x = pol.adapter.state_from_obs(obs)
                exits += int(not pol.adapter.inside(x, tol=1e-7))
            assert not term
    st = pol.stats()
    assert exits == 0 and viol == 0
    if road != "paper":
        # inside the rate assumption: every QP feasible with the terminal set
        assert st["filter_infeasible"] == 0
        assert st.get("filter_terminal_relaxed", 0.0) == 0
    else:
        # jumps: the MPC backup takes over for the few steps the terminal set is unreachable
        assert 0 < st["filter_terminal_relaxed"] < 0.05 * st["filter_steps"]
    assert st["filter_intervention_rate"] > 0.05


def test_gymnasium_wrapper_and_sb3_policy():
    import gymnasium as gym
    from stable_baselines3 import PPO

    from vehgym.safety import FilteredPolicy, SafetyFilterWrapper

    env = SafetyFilterWrapper(gym.make("LateralTracking-v0", scenario=_short_road(7, 3.0)))
    obs, _ = env.reset(seed=7)
    seen = 0
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        done = term or trunc
        seen += info["safety_filter"]["intervened"]
        assert not info["constraint_violated"]
    assert seen > 0
    # an (untrained) SB3 model behind the filter: same predict signature in and out
    base = gym.make("LateralTracking-v0", scenario=_short_road(8, 2.0))
    model = PPO("MlpPolicy", base, n_steps=64, batch_size=64, seed=0, device="cpu")
    pol = FilteredPolicy(model, name="ppo+filter")
    obs, _ = base.reset(seed=8)
    pol.reset(base)
    a, state = pol.predict(obs, deterministic=True)
    assert a.shape == (1,) and a.dtype == np.float32 and state is None


def test_shipped_ppo_agent_with_filter_linear_model_0_exits():
    """The shipped PPO agent (agents/LateralTracking-v0/ppo.zip, once trained) behind the
    predictive filter on the linear model: 50 episodes of admissible curvature, every QP
    feasible with the terminal set, X held (skipped while no agent is shipped)."""
    from vehgym.agents import AGENTS_DIR, load_agent
    from vehgym.envs.lateral_tracking import OBS_INDEX, OBS_NAMES
    from vehgym.safety import PredictiveSafetyFilter

    path = AGENTS_DIR / "LateralTracking-v0" / "ppo.zip"
    if not path.exists():
        pytest.skip("no shipped PPO agent for LateralTracking-v0 yet")
    agent = load_agent(path)
    s = paper_sets(GuaranteeDesign(tube=True))
    N = s.design.N
    f = PredictiveSafetyFilter(
        s.A,
        s.B,
        s.E,
        s.C_out,
        s.stage_y_max,
        s.stage_u_max,
        s.terminal.A,
        s.terminal.b,
        s.xbar[:, None],
        K=s.K,
    )
    n_prev = sum(1 for n in OBS_NAMES if n.startswith("gamma_preview_"))
    keys = ("e_y", "v_y", "e_psi", "yaw_rate", "delta")
    rng = np.random.default_rng(21)
    for _ in range(50):
        gam = _admissible_sequence(rng, s, 50 + max(N, n_prev) + 1)
        x = s.xbar * gam[0]
        for k in range(50):
            obs = np.zeros(len(OBS_NAMES), dtype=np.float32)
            obs[[OBS_INDEX[n] for n in keys]] = x
            obs[OBS_INDEX["gamma"]] = gam[k]
            for j in range(1, n_prev + 1):
                obs[OBS_INDEX[f"gamma_preview_{j}"]] = gam[k + j - 1]
            a, _ = agent.predict(obs, deterministic=True)
            r = f.filter_preview(
                x, float(np.asarray(a).reshape(-1)[0]) * s.u_max, gam[k : k + N + 1]
            )
            assert r.feasible
            x = s.A @ x + s.B[:, 0] * r.u[0] + s.E[:, 0] * gam[k]
            assert np.all(np.abs(x) <= s.y_max[:5] + 1e-12)
    st = f.stats()
    assert st["filter_terminal_relaxed"] == 0
    print(f"PPO + filter intervention rate {st['filter_intervention_rate']:.3f}")

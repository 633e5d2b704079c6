"""The formation paper's planning level (vehgym.baselines.flocking) and tracking MPC
(vehgym.baselines.formation_mpc), tested apart from the env.

Expected values come from specs/platoon-formation.md (σ-norms, γ_max table, a_x window), from
analytic identities (φ(0) = 0, Ẇ = η under the inverse map, the α-lattice equilibrium) and from
the plant's own Jacobian (``PlatoonModel.linearize``).  The kinematic runs are the paper's
planning level on its own point-mass model (references applied exactly), with the spec §6
placeholder layout in the ISO frame (Y left: A, D at +3.75 m, C at −3.75 m).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehgym.baselines.flocking import (
    CONTROLLER_II_GAINS,
    FlockingParams,
    FlockingPlanner,
    accel_bounds,
    action_phi,
    bump,
    formation_metrics,
    inverse_map,
    near_identity,
    sigma_norm,
    simulate_kinematic,
    yaw_rate_bound,
)
from vehgym.baselines.formation_mpc import TrackingMPC, mpc_state
from vehgym.models.platoon import PlatoonModel, initial_state

X0 = np.array([40.0, 30.0, 20.0, 10.0, 0.0])  # A..E, spec §6 placeholder
Y0 = np.array([3.75, 0.0, -3.75, 3.75, 0.0])
V0 = np.array([18.0, 25.0, 24.0, 22.0, 27.0])  # spec §6 [paper]
LANE_CHANGERS = [0, 2, 3]  # A, C, D


# ------------------------------------------------------------------ primitives (spec §3, §4.1)
def test_sigma_norm_values_from_spec():
    assert sigma_norm(np.array([10.0])) == pytest.approx(23.166, abs=1e-3)
    assert sigma_norm(np.array([12.0])) == pytest.approx(29.243, abs=1e-3)
    assert sigma_norm(np.array([6.0, 8.0])) == pytest.approx(23.166, abs=1e-3)  # a 2-D 10 m


def test_bump_shape():
    assert bump(np.array([0.0, 0.1]), 0.2).tolist() == [1.0, 1.0]
    assert bump(np.array([0.6]), 0.2)[0] == pytest.approx(0.5)  # midpoint of the cosine
    assert bump(np.array([1.0, 1.5, -0.1]), 0.2).tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(("a", "b"), [(0.5, 2.0), (2.0, 0.5), (1.0, 1.0), (0.01, 2.0)])
def test_phi_vanishes_at_zero_for_any_gains(a, b):
    """Signed c (spec §8 item 8): φ(0) = 0, attraction bounded by a, repulsion by b."""
    assert action_phi(np.array(0.0), a, b) == pytest.approx(0.0, abs=1e-12)
    assert action_phi(np.array(1e6), a, b) == pytest.approx(a, rel=1e-6)
    assert action_phi(np.array(-1e6), a, b) == pytest.approx(-b, rel=1e-6)


def test_stability_boundaries_match_spec_table():
    # spec §3 derived table: γ_max(18) = 0.1851, (23) = 0.1449, (27) = 0.1234 rad/s
    np.testing.assert_allclose(
        yaw_rate_bound(np.array([18.0, 23.0, 27.0])), [0.1851, 0.1449, 0.1234], atol=1e-4
    )
    lo, hi = accel_bounds()
    assert hi == pytest.approx(6.79, abs=5e-3) and lo == pytest.approx(-6.79, abs=5e-3)


def test_lambda_must_satisfy_euler_stability():
    with pytest.raises(ValueError, match="lam"):
        FlockingParams(lam=0.5)  # spec §2.1: λ = 0.5 m diverges at 27 m/s


def test_inverse_map_gives_W_dot_equal_eta():
    """Eq. (11) repaired: with v̇ = ζ1, ω̇ = ζ2, θ̇ = ω, the point S has Ẇ = η exactly."""
    rng = np.random.default_rng(3)
    lam = 0.9
    for _ in range(5):
        th, v, w = rng.uniform(-0.5, 0.5), rng.uniform(15, 28), rng.uniform(-0.2, 0.2)
        eta = rng.normal(size=2)
        z1, z2 = inverse_map(np.array(th), np.array(v), np.array(w), eta, lam)
        h = 1e-6

        def W(th, v, w):
            return near_identity(
                np.zeros(1), np.zeros(1), np.array([th]), np.array([v]), np.array([w]), lam
            )[1][0]

        Wdot = (W(th + h * w, v + h * z1, w + h * z2) - W(th - h * w, v - h * z1, w - h * z2)) / (
            2 * h
        )
        np.testing.assert_allclose(Wdot, eta, atol=1e-6)


def test_planner_step_uses_the_inverse_map():
    """The compiled roll-out's first step is v + T ζ1, ω + T ζ2 with ζ from Eq. (11)."""
    from vehgym.baselines.flocking import flocking_eta

    pl = FlockingPlanner(stable=False)
    pl.reset(5)
    th = np.array([0.02, -0.01, 0.0, 0.03, 0.0])
    w = np.array([0.05, 0.0, -0.02, 0.01, 0.0])
    plan = pl.plan(X0, Y0, th, V0, w)
    p = pl.params
    S, W = near_identity(X0, Y0, th, V0, w, p.lam)
    eta = flocking_eta(S, W, pl.gains, p, np.arange(5) - 1)
    zeta = inverse_map(th, V0, w, eta, p.lam)
    np.testing.assert_allclose(plan.v_ref[:, 0], V0 + p.T * zeta[:, 0], atol=1e-12)
    np.testing.assert_allclose(plan.yaw_ref[:, 0], w + p.T * zeta[:, 1], atol=1e-12)


def test_lattice_equilibrium_is_a_fixed_point():
    """A string at d = 10 m, v_d = 23 m/s in the ideal lane: η = 0, so v* = 23, γ* = 0."""
    for stable in (False, True):
        pl = FlockingPlanner(stable=stable, initial_gains="upper")
        pl.reset(5)
        X = 40.0 - 10.0 * np.arange(5)
        plan = pl.plan(X, np.zeros(5), np.zeros(5), np.full(5, 23.0), np.zeros(5))
        np.testing.assert_allclose(plan.v_ref, 23.0, atol=1e-9)
        np.testing.assert_allclose(plan.yaw_ref, 0.0, atol=1e-9)
        assert not plan.optimized.any() or stable


def test_spacing_error_pulls_towards_ten_metres():
    """A follower 2 m too close gets a braking reference, 2 m too far an accelerating one."""
    pl = FlockingPlanner(stable=False)
    for gap, sign in ((8.0, -1.0), (11.0, 1.0)):  # both inside r = 12 m
        pl.reset(2)
        plan = pl.plan(
            np.array([gap, 0.0]), np.zeros(2), np.zeros(2), np.full(2, 23.0), np.zeros(2)
        )
        assert sign * (plan.v_ref[1, 0] - 23.0) > 0
        assert -sign * (plan.v_ref[0, 0] - 23.0) > 0  # the leader reacts the other way


# ------------------------------------------------------------------ Algorithm 1
def test_algorithm1_repairs_violating_gains():
    """From the most aggressive gains, the step-0 roll-out leaves the boundaries; Algorithm 1
    returns gains whose roll-out is inside (or saturated references that are)."""
    pl = FlockingPlanner(stable=True, initial_gains="upper")
    pl.reset(5)
    plan = pl.plan(X0, Y0, np.zeros(5), V0, np.zeros(5))
    assert plan.optimized.all()  # every vehicle violates with all gains at 2
    p = pl.params
    gmax = yaw_rate_bound(plan.v_ref, p)
    assert np.all(np.abs(plan.yaw_ref) <= gmax * (1 + 1e-6))
    assert np.all(plan.accel >= p.ax_min - 1e-6) and np.all(plan.accel <= p.ax_max + 1e-6)
    assert np.all(plan.gains >= 0.01 - 1e-12) and np.all(plan.gains <= 2.0 + 1e-12)
    # Controller II with the same state is outside (what the repair was needed for)
    pl2 = FlockingPlanner(stable=False, fixed_gains=(2.0,) * 6)
    pl2.reset(5)
    plan2 = pl2.plan(X0, Y0, np.zeros(5), V0, np.zeros(5))
    assert np.any(np.abs(plan2.accel) > p.ax_max)


# ------------------------------------------------------------------ kinematic formation runs
@pytest.fixture(scope="module")
def kinematic_runs():
    out = {}
    for name, stable in (("II", False), ("I", True)):
        run = simulate_kinematic(FlockingPlanner(stable=stable), X0, Y0, V0, 30.0)
        out[name] = (run, formation_metrics(run.t, run.X, run.Y, run.v, run.w, run.v_ref))
    return out


@pytest.mark.parametrize("name", ["I", "II"])
def test_kinematic_formation_converges(kinematic_runs, name):
    """The paper's planning level on its point-mass model: one lane, 23 m/s, 10 m, no crash."""
    run, m = kinematic_runs[name]
    assert m["CT"] < 30.0
    assert m["final_speed_err_max"] < 0.05
    assert m["final_spacing_err_max"] < 0.1
    assert m["final_lateral_err_max"] < 0.05
    assert m["MVS"] > 2.0  # L_c = 2 m (paper's collision threshold)
    order = np.argsort(-run.X[-1])
    assert order.tolist() == [0, 1, 2, 3, 4]  # A leads, E last: initial X order kept


def test_kinematic_controller_II_leaves_and_I_keeps_the_yaw_boundary(kinematic_runs):
    ratio = {
        k: (np.abs(r.w) / yaw_rate_bound(r.v)).max(axis=0) for k, (r, _) in kinematic_runs.items()
    }
    assert np.all(ratio["II"][LANE_CHANGERS] > 1.1)
    assert np.all(ratio["I"] <= 1.0 + 1e-6)
    # and I is the slower one (paper Table 2: 14 s vs about 12 s)
    assert kinematic_runs["I"][1]["CT"] > kinematic_runs["II"][1]["CT"]


def test_controller_II_gains_are_scalar_c1_c2():
    g = CONTROLLER_II_GAINS  # Eq. (6): p11 = p12 = c1, p21 = p22 = c2
    assert g[2] == g[3] and g[4] == g[5]


# ------------------------------------------------------------------ tracking MPC (spec §4.5)
def test_mpc_jacobians_equal_plant_linearize():
    model = PlatoonModel()
    mpc = TrackingMPC(model)
    x = np.array([23.0, 0.3, 0.1, 0.2, 0.0])
    u = np.array([0.4, 0.03])
    A, B = mpc.jacobians(x, u)
    Ac, Bc = model.linearize(np.r_[0.0, 0.0, 0.0, x[:4]], u)
    idx = [3, 4, 5, 6]
    np.testing.assert_allclose(A[:4, :4], np.eye(4) + 0.05 * Ac[np.ix_(idx, idx)], atol=1e-12)
    np.testing.assert_allclose(B[:4], 0.05 * Bc[idx], atol=1e-12)
    assert B[4].tolist() == [0.0, 1.0] and not A[4].any()


def _track(mpc: TrackingMPC, model: PlatoonModel, v_ref: float, yaw_ref: float, steps: int):
    x = initial_state(0.0, 0.0, 23.0)
    u = np.zeros(2)
    us, alphas, xs = [], [], []
    for _ in range(steps):
        u_new = mpc.step(mpc_state(x, u[1]), u, np.full(4, v_ref), np.full(4, yaw_ref))
        us.append(u_new - u)
        u = u_new
        x = model.step(x, u, 0.05)
        a = model.aux(x, u)
        alphas.append((a["alpha_f"], a["alpha_r"]))
        xs.append(x.copy())
    return np.array(xs), np.array(us), np.array(alphas)


def test_mpc_tracks_a_speed_step_within_rate_bounds():
    model = PlatoonModel()
    mpc = TrackingMPC(model)
    xs, du, _ = _track(mpc, model, 24.0, 0.0, 40)
    t_reach = 0.05 * (1 + np.flatnonzero(np.abs(xs[:, 3] - 24.0) < 0.05)[0])
    assert t_reach < 1.2  # rate bound 1.16 m/s² per step and τ = 0.1 s allow ~0.6 s
    assert abs(xs[-1, 3] - 24.0) < 0.02 and np.abs(xs[-10:, 3] - 24.0).max() < 0.05
    assert np.all(np.abs(du[:, 0]) <= mpc.da_step + 1e-9)
    assert np.all(np.abs(du[:, 1]) <= 0.01 + 1e-9)
    assert mpc.n_fallback == 0


def test_mpc_tracks_yaw_rate_and_keeps_slip_bound():
    model = PlatoonModel()
    mpc = TrackingMPC(model)
    xs, _, _ = _track(mpc, model, 23.0, 0.1, 40)
    assert np.abs(xs[-10:, 5] - 0.1).max() < 0.005
    # an unreachable yaw reference (0.5 rad/s at 23 m/s needs a_y = 11.5 m/s² > μ g): the ±5°
    # slip bound (soft, exact penalty) holds on the plant up to the one-sample model lag
    mpc = TrackingMPC(model)
    _, _, alphas = _track(mpc, model, 23.0, 0.5, 60)
    assert np.abs(alphas).max() < math.radians(5.0) * 1.1
    assert np.abs(alphas).max() > math.radians(4.0)  # the bound is what limits it


def test_formation_figures_are_written(kinematic_runs, tmp_path):
    from vehgym.plots.platoon_formation import (
        FormationTrace,
        contiguous_spacings,
        formation_figures,
    )

    traces = {
        k: FormationTrace(
            r.t, r.X, r.Y, r.v, r.w, tuple("ABCDE"), tuple(LANE_CHANGERS), (3.75, 0, -3.75), r.v_ref
        )
        for k, (r, _) in kinematic_runs.items()
    }
    paths = formation_figures(traces, tmp_path)
    assert sorted(paths) == ["fig6", "fig7", "fig8", "fig9"]
    for p in paths.values():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    r = kinematic_runs["II"][0]
    sp = contiguous_spacings(r.X, r.Y)
    assert sp.shape == (r.t.size, 4) and sp[0, 0] == pytest.approx(np.hypot(10.0, 3.75))

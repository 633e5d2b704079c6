"""Nonlinear LateralTracking-v0 plant: integrator vs Radau, Jacobian vs model (4), exact kinematics,
saturating tire."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vehgym.baselines.lateral_lqr import paper_lqr
from vehgym.models import lateral as lm
from vehgym.models.lateral_linear import lateral_linear_model
from vehgym.models.lateral_params import PAPER_SPEED, LateralParams
from vehgym.models.road_path import RoadPath

VX = PAPER_SPEED
DT = 0.025
P = LateralParams().to_array()[None, :]


def _rk4_run(path: RoadPath, us: np.ndarray, x0: np.ndarray) -> np.ndarray:
    xs = [x0]
    x = x0
    for u in us:
        x = lm.step_batch(x, u, VX, P, path.kernel_arrays, DT)[0]
        xs.append(x)
    return np.array(xs)


def _radau_run(path: RoadPath, us: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Reference: Radau at rtol 1e-9 on each curvature segment, with an event at each breakpoint."""
    seg_s, seg_k, seg_dk = path.kernel_arrays
    xs = [x0]
    x = x0.copy()
    k = int(np.searchsorted(seg_s, x[5], side="right") - 1)
    for u in us:
        t0 = 0.0
        while True:

            def rhs(t: float, y: np.ndarray, kk: int = k, u: float = u) -> np.ndarray:
                g = seg_k[kk] + seg_dk[kk] * (y[5] - seg_s[kk])
                return lm.deriv_batch(y, u, g, VX, P)[0][0]

            events = []
            if k + 1 < len(seg_s):

                def hit(t: float, y: np.ndarray, kk: int = k) -> float:
                    return y[5] - seg_s[kk + 1]

                hit.terminal = True  # type: ignore[attr-defined]
                hit.direction = 1  # type: ignore[attr-defined]
                events = [hit]
            sol = solve_ivp(rhs, (t0, DT), x, method="Radau", rtol=1e-9, atol=1e-11, events=events)
            assert sol.success
            x = sol.y[:, -1]
            if sol.status == 1:  # crossed a breakpoint: continue on the next segment
                t0, k = float(sol.t[-1]), k + 1
                continue
            break
        xs.append(x)
    return np.array(xs)


@pytest.fixture(scope="module")
def lqr_on_short_s_curve() -> tuple[RoadPath, np.ndarray]:
    """Clipped-LQR actions on a compressed S-curve (curvature steps at 1, 3 and 5 s)."""
    path = RoadPath.piecewise_constant([0, 1 * VX, 3 * VX, 5 * VX], [0, 0.0025, -0.0025, 0], 8 * VX)
    K, _, _ = paper_lqr()
    x = np.zeros(6)
    us = []
    for _ in range(240):
        u = float(np.clip(K[0] @ x[:5], -0.05, 0.05))
        us.append(u)
        x = lm.step_batch(x, u, VX, P, path.kernel_arrays, DT)[0]
    return path, np.array(us)


def test_rk4_matches_radau_on_curvature_steps(lqr_on_short_s_curve) -> None:
    path, us = lqr_on_short_s_curve
    x0 = np.zeros(6)
    err = np.abs(_rk4_run(path, us, x0) - _radau_run(path, us, x0)).max(axis=0)
    # measured (5 ms sub-steps, breakpoint splitting): [2.2e-10, 3.1e-9, 5.1e-11, 3.5e-10, 1e-16,
    # 1.1e-11]; without the Newton-corrected crossing time e_y was off by 5e-8
    assert np.all(err <= [3e-9, 3e-8, 5e-10, 4e-9, 1e-14, 2e-10]), err


def test_rk4_matches_radau_through_tire_saturation() -> None:
    """Clothoids, large held steering rates: the rear axle saturates (friction use → 1) and spins."""
    path = RoadPath(
        ((30, 0, 0), (40, 0, 0.02), (60, 0.02, 0.02), (40, 0.02, -0.01), (200, -0.01, -0.01))
    )
    rng = np.random.default_rng(0)
    us = np.repeat(rng.uniform(-0.3, 0.3, 16), 10)
    x0 = np.array([0.1, 0.0, 0.01, 0.0, 0.0, 0.0])
    ref = _radau_run(path, us, x0)
    aux = lm.deriv_batch(ref, np.zeros(len(ref)), 0.0, VX, P)[1]
    assert aux[:, lm.AUX_NAMES.index("sat_r")].max() > 0.999  # the test does cover saturation
    err = np.abs(_rk4_run(path, us, x0) - ref).max(axis=0)
    # measured: [2.5e-8, 1.8e-7, 1.4e-8, 3.0e-8, 5e-16, 2.1e-8]
    assert np.all(err <= [3e-7, 2e-6, 2e-7, 3e-7, 1e-14, 3e-7]), err


def test_breakpoint_splitting_matters() -> None:
    """Without splitting, a curvature step inside a sub-step costs accuracy: locate the step so it
    falls mid-sub-step and compare one control step against Radau."""
    path = RoadPath.piecewise_constant([0.0, 0.3 * VX * DT], [0.0, 0.01], 100.0)
    x0 = np.zeros(6)
    ref = _radau_run(path, np.array([0.0]), x0)[-1]
    split = lm.step_batch(x0, 0.0, VX, P, path.kernel_arrays, DT)[0]
    # treating the whole step with the curvature found at its start (no split) is far off
    naive = lm.step_batch(x0, 0.0, VX, P, RoadPath(((100.0, 0.0, 0.0),)).kernel_arrays, DT)[0]
    assert abs(split[2] - ref[2]) < 1e-10
    assert abs(naive[2] - ref[2]) > 1e-4


def test_jacobian_equals_linear_model_at_straight_running() -> None:
    model = lm.LateralModel(VX)
    A, B, E = model.linearize(np.zeros(6), [0.0], [0.0])
    lin = lateral_linear_model(LateralParams(), VX)
    np.testing.assert_allclose(A[:5, :5], lin.A, atol=1e-6 * np.abs(lin.A).max())
    np.testing.assert_allclose(B[:5, 0], lin.B[:, 0], atol=1e-9)
    np.testing.assert_allclose(E[:5, 0], lin.E[:, 0], rtol=1e-8)


@pytest.mark.parametrize("speed", [15.0, 30.0])
def test_jacobian_equals_linear_model_at_small_lateral_acceleration(speed: float) -> None:
    """Steady cornering at a_y ≈ 0.2 m/s²: the tire slope is still C_f, C_r within 0.5 %."""
    gamma = 0.2 / speed**2
    lin = lateral_linear_model(LateralParams(), speed)
    xs = np.concatenate([lin.steady_state(gamma), [0.0]])
    A, _, E = lm.LateralModel(speed).linearize(xs, [0.0], [gamma])
    # relative per entry, with an absolute floor for the near-cancelling C_f l_f − C_r l_r terms
    np.testing.assert_allclose(A[:5, :5], lin.A, rtol=5e-3, atol=1e-4)
    np.testing.assert_allclose(E[2, 0], lin.E[2, 0], rtol=1e-3)


def test_jacobian_departs_from_linear_model_near_the_friction_limit() -> None:
    """At a_y ≈ 7 m/s² the saturating tire's slope is far below C: the same check must fail."""
    speed = 20.0
    gamma = 7.0 / speed**2
    lin = lateral_linear_model(LateralParams(), speed)
    xs = np.concatenate([lin.steady_state(gamma), [0.0]])
    A, _, _ = lm.LateralModel(speed).linearize(xs, [0.0], [gamma])
    assert abs(A[1, 1] / lin.A[1, 1] - 1) > 0.2


def test_tire_initial_slope_is_axle_stiffness_and_force_is_friction_limited() -> None:
    p = LateralParams()
    model = lm.LateralModel(VX)
    h = 1e-7
    x = np.zeros(6)
    # δ = h → α_f = −h: F_yf / h → C_f
    x[4] = h
    assert model.aux(x, 0.0, 0.0)["F_yf"] / h == pytest.approx(p.C_f, rel=1e-6)
    x = np.zeros(6)
    x[1] = -h * VX  # v_y = −h v_x → α_r = −h
    assert model.aux(x, 0.0, 0.0)["F_yr"] / h == pytest.approx(p.C_r, rel=1e-6)
    for alpha in np.linspace(-1.2, 1.2, 49):
        x = np.zeros(6)
        x[4] = -alpha
        a = model.aux(x, 0.0, 0.0)
        assert a["sat_f"] <= 1.0 + 1e-12
    x = np.zeros(6)
    x[4] = -p.peak_slip[0]
    assert model.aux(x, 0.0, 0.0)["sat_f"] == pytest.approx(1.0, abs=1e-9)
    ice = lm.LateralModel(VX, nominal=p.replace(mu=0.3))
    assert abs(ice.aux(x, 0.0, 0.0)["F_yf"]) <= 0.3 * p.axle_loads[0] * (1 + 1e-12)


def test_curvilinear_kinematics_against_global_frame_on_an_arc() -> None:
    """Integrate the same body dynamics in the global frame (Ẋ = v_x cos ψ − v_y sin ψ, ...) and
    project analytically onto a circle: e_y, e_ψ and s must agree with the path-frame plant.  Large
    offsets (n = 3 m) and heading errors (0.3 rad) make the exact 1/(1 − γ n) and sin/cos forms
    matter."""
    R = 60.0
    gamma = 1.0 / R
    model = lm.LateralModel(VX)
    x0 = np.array([-3.0, 0.2, -0.3, 0.1, 0.01, 0.0])  # n = 3 m left, θ = 0.3 rad
    u = 0.02

    def body(y: np.ndarray) -> np.ndarray:
        return model.f(np.array([0, y[0], 0, y[1], y[2], 0]), [u], [0.0])[[1, 3, 4]]

    def glob(t: float, z: np.ndarray) -> np.ndarray:
        X, Y, psi, vy, r, d = z
        dv = body(np.array([vy, r, d]))
        return np.array(
            [
                VX * math.cos(psi) - vy * math.sin(psi),
                VX * math.sin(psi) + vy * math.cos(psi),
                r,
                *dv,
            ]
        )

    # circle centred at (0, R): path starts at the origin heading +x, turning left
    n0, th0 = 3.0, 0.3
    z0 = np.array([0.0, n0, th0, x0[1], x0[3], x0[4]])
    T = 1.0
    sol = solve_ivp(glob, (0, T), z0, method="Radau", rtol=1e-10, atol=1e-12)
    X, Y, psi = sol.y[0, -1], sol.y[1, -1], sol.y[2, -1]
    rho = math.hypot(X, Y - R)
    phi = math.atan2(X, R - Y)  # angle travelled along the circle
    n_ref, s_ref, th_ref = R - rho, R * phi, psi - phi

    path = RoadPath(((500.0, gamma, gamma),))
    x = x0.copy()
    for _ in range(int(T / DT)):
        x = model.step(x, [u], path.kernel_arrays, DT)
    assert -x[0] == pytest.approx(n_ref, abs=1e-7)
    assert -x[2] == pytest.approx(th_ref, abs=1e-8)
    assert x[5] == pytest.approx(s_ref, abs=1e-7)
    np.testing.assert_allclose(x[[1, 3, 4]], sol.y[3:, -1], atol=1e-8)


def test_batched_step_equals_single_steps() -> None:
    path = RoadPath.piecewise_constant([0, 20], [0.0, 0.003], 500.0)
    rng = np.random.default_rng(1)
    X = rng.normal(scale=[0.1, 0.1, 0.02, 0.05, 0.01, 5.0], size=(4, 6))
    X[:, 5] = np.abs(X[:, 5])
    U = rng.uniform(-0.05, 0.05, size=(4, 1))
    batch = lm.step_batch(X, U, VX, P, path.kernel_arrays, DT)
    for i in range(4):
        np.testing.assert_array_equal(
            batch[i], lm.step_batch(X[i], U[i], VX, P, path.kernel_arrays, DT)[0]
        )


def test_bad_shapes_and_speeds_raise() -> None:
    with pytest.raises(ValueError, match="shape"):
        lm.deriv_batch(np.zeros(5), 0.0, 0.0, VX, P)
    with pytest.raises(ValueError, match="v_x"):
        lm.deriv_batch(np.zeros(6), 0.0, 0.0, -1.0, P)
    with pytest.raises(ValueError, match="max_substep"):
        lm.LateralModel(VX, max_substep=0.0)

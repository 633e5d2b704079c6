"""Platoon plant: integrator against Radau, the textbook's linear lag model as an exact special
case, the formation paper's derived handling numbers, tire saturation, footprint collisions."""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from vehgym.models import platoon as pm
from vehgym.models.platoon_params import PlatoonVehicleParams

P = PlatoonVehicleParams()


def _radau(x0, inputs, dt, p):
    """Reference: solve_ivp(Radau, rtol 1e-9) of the same right-hand side, ZOH inputs."""
    x = np.asarray(x0, float)
    out = [x]
    for u in inputs:
        sol = solve_ivp(
            lambda _t, s, uu=u: pm.deriv_batch(s, uu, p)[0][0],
            (0.0, dt),
            x,
            method="Radau",
            rtol=1e-9,
            atol=1e-9,
        )
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


def test_rk4_matches_radau_on_a_lane_change_with_acceleration_and_braking():
    dt, n = 0.05, 120  # 6 s at the formation paper's T
    t = np.arange(n) * dt
    # A double lane change that saturates the front axle (0.05 rad at 25 m/s: 0.7 mu g) and a
    # throttle/brake sequence: the tire and friction nonlinearities are all exercised.
    steer = 0.05 * np.sin(2 * np.pi * t / 3.0) * (t < 3.0)
    accel = np.where(t < 3.0, 1.5, np.where(t < 5.0, -5.0, 0.5))
    inputs = np.stack([accel, steer], axis=1)
    x0 = pm.initial_state(0.0, 0.0, 25.0)
    ref = _radau(x0, inputs, dt, P)
    x = x0[None, :].copy()
    traj = [x[0].copy()]
    for u in inputs:
        x = pm.rk4_batch(x, u[None, :], P, dt)  # the env default, 10 ms sub-steps
        traj.append(x[0].copy())
    traj = np.array(traj)
    aux = pm.deriv_batch(ref[:-1], inputs, P)[1]
    # the manoeuvre really reaches the nonlinear tire range
    assert np.max(np.abs(aux[:, pm.AUX_NAMES.index("a_y")])) > 0.6 * P.mu * P.g
    scale = np.maximum(np.abs(ref).max(axis=0), 1.0)
    assert np.max(np.abs(traj - ref) / scale) < 1e-6


def test_straight_run_with_drag_compensation_is_exactly_the_textbook_lag_model():
    """String spec §2.3.1: ȧ = (u − a)/τ, v̇ = a, ẋ = v (exact ZOH discretisation here)."""
    for tau in (0.1, 0.5):
        p = P.replace(tau=tau)
        dt = 0.01
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / tau]])
        B = np.array([0.0, 0.0, 1.0 / tau])
        M = scipy.linalg.expm(np.block([[A, B[:, None]], [np.zeros((1, 4))]]) * dt)
        Ad, Bd = M[:3, :3], M[:3, 3]
        rng = np.random.default_rng(0)
        u_seq = rng.uniform(-3.0, 2.0, 400)
        z = np.array([0.0, 30.0, 0.0])  # x, v, a
        x = pm.initial_state(0.0, 0.0, 30.0)[None, :]
        err = 0.0
        for u in u_seq:
            z = Ad @ z + Bd * u
            x = pm.rk4_batch(x, np.array([[u, 0.0]]), p, dt)
            err = max(err, abs(x[0, 0] - z[0]), abs(x[0, 3] - z[1]), abs(x[0, 6] - z[2]))
        assert err < 1e-6
        assert np.all(x[0, [1, 2, 4, 5]] == 0.0)  # lateral states stay exactly zero


def test_without_compensation_the_resistance_decelerates_by_table1_value():
    """Formation spec §5.1: F_R(23 m/s) = 1689 + 10 = 1699 N, about 0.99 m/s² (as printed)."""
    p = P.replace(drag_compensation=0.0)
    dx, aux = pm.deriv_batch(pm.initial_state(0, 0, 23.0), np.zeros(2), p)
    assert aux[0, pm.AUX_NAMES.index("F_R")] == pytest.approx(1699.0, abs=1.0)
    assert dx[0, 3] == pytest.approx(-1699.0 / 1723.0, rel=1e-3)
    dx_c, _ = pm.deriv_batch(pm.initial_state(0, 0, 23.0), np.zeros(2), P)
    assert dx_c[0, 3] == pytest.approx(0.0, abs=1e-12)


def test_steady_yaw_gain_matches_the_formation_spec_derivation():
    """Formation spec §2.3: K_us = 2.71e-3 rad/(m/s²), γ/δ ≈ 5.19 1/s at 23 m/s (linear range)."""
    delta = 0.004
    x = pm.initial_state(0.0, 0.0, 23.0)[None, :]
    for _ in range(300):  # 3 s; hold the speed with the throttle
        x = pm.rk4_batch(x, np.array([[0.0, delta]]), P, 0.01)
        x[0, 3] = 23.0
    L = P.l_f + P.l_r
    kus = (P.M / L) * (P.l_r / (2 * P.C_f) - P.l_f / (2 * P.C_r))
    assert kus == pytest.approx(2.71e-3, rel=0.01)
    assert x[0, 5] / delta == pytest.approx(23.0 / (L + kus * 23.0**2), rel=0.01)
    assert x[0, 5] / delta == pytest.approx(5.19, rel=0.01)


def test_tires_saturate_at_the_friction_limit():
    x = pm.initial_state(0.0, 0.0, 23.0)[None, :]
    ay = []
    for _ in range(200):
        _, aux = pm.deriv_batch(x, np.array([0.0, 0.3]), P)
        ay.append(aux[0, pm.AUX_NAMES.index("a_y")])
        x = pm.rk4_batch(x, np.array([[0.0, 0.3]]), P, 0.01)
    assert max(np.abs(ay)) <= P.mu * P.g * 1.01
    assert max(np.abs(ay)) > 0.8 * P.mu * P.g
    # braking on a low-friction road: the tires, not the command, set the deceleration
    low = P.replace(mu=0.3)
    xs = pm.initial_state(0.0, 0.0, 20.0)
    xs[6] = -8.0
    dx, _ = pm.deriv_batch(xs, np.array([-8.0, 0.0]), low)
    fr = low.resistance(20.0)
    assert dx[0, 3] == pytest.approx((-0.3 * low.M * low.g - fr) / low.M, rel=1e-6)


def test_vehicles_stop_and_never_reverse():
    x = pm.initial_state(0.0, 0.0, 3.0)[None, :]
    for _ in range(300):
        x = pm.rk4_batch(x, np.array([[-8.0, 0.0]]), P, 0.01)
        assert x[0, 3] >= 0.0
    assert x[0, 3] == 0.0
    X_stop = x[0, 0]
    for _ in range(50):
        x = pm.rk4_batch(x, np.array([[-8.0, 0.0]]), P, 0.01)
    assert x[0, 0] == X_stop


def test_actuator_limits_clip_the_command():
    xs = pm.initial_state(0.0, 0.0, 20.0)
    dx, _ = pm.deriv_batch(xs, np.array([50.0, 0.0]), P)
    assert dx[0, 6] == pytest.approx(P.u_max / P.tau)
    dx, _ = pm.deriv_batch(xs, np.array([-50.0, 0.0]), P)
    assert dx[0, 6] == pytest.approx(P.u_min / P.tau)


def test_footprint_collisions_separating_axes():
    L, W = 4.6, 1.8
    # bumper to bumper 0.1 m apart: no collision; 0.1 m overlap: collision
    X = np.array([pm.initial_state(0, 0, 20), pm.initial_state(-4.7, 0, 20)])
    assert pm.footprint_overlaps(X, L, W)[1] == 0
    X[1, 0] = -4.5
    flags, pairs = pm.footprint_overlaps(X, L, W)
    assert pairs == 1 and flags.tolist() == [1.0, 1.0]
    # side by side in adjacent lanes (3.75 m): no collision
    X = np.array([pm.initial_state(0, 0, 20), pm.initial_state(0.5, 3.75, 20)])
    assert pm.footprint_overlaps(X, L, W)[1] == 0
    # bounding circles overlap, but a 45° rotated car sits in the gap beside the corner
    X = np.array([pm.initial_state(0, 0, 20), pm.initial_state(3.6, 2.2, 20, psi=math.pi / 4)])
    assert math.hypot(3.6, 2.2) < math.hypot(L, W)  # the cheap circle test cannot decide
    flags, pairs = pm.footprint_overlaps(X, L, W)
    # brute-force check by dense sampling of the rotated rectangle
    s = np.linspace(-0.5, 0.5, 81)
    pts = np.array([[a * L, b * W] for a in s for b in s])
    c, sn = math.cos(math.pi / 4), math.sin(math.pi / 4)
    world = X[1, :2] + pts @ np.array([[c, sn], [-sn, c]])
    inside = np.any((np.abs(world[:, 0]) < L / 2) & (np.abs(world[:, 1]) < W / 2))
    assert pairs == int(inside)
    # three vehicles, one pair overlapping
    X = np.array(
        [pm.initial_state(0, 0, 20), pm.initial_state(-4.0, 0.3, 20), pm.initial_state(-30, 0, 20)]
    )
    flags, pairs = pm.footprint_overlaps(X, L, W)
    assert pairs == 1 and flags.tolist() == [1.0, 1.0, 0.0]


def test_params_validate_and_keep_provenance():
    doc = PlatoonVehicleParams.describe()
    assert all(doc[k] for k in doc)
    assert "Table 1" in doc["C_r"] and "Example 19.2" in doc["tau"]
    with pytest.raises(ValueError, match="tau"):
        P.replace(tau=0.0)
    with pytest.raises(ValueError, match="unknown"):
        P.replace(bogus=1.0)
    with pytest.raises(ValueError, match="finite"):
        P.replace(M=float("nan"))
    # formation spec §3 derived numbers
    assert P.yaw_rate_limit(23.0) == pytest.approx(0.1449, abs=1e-4)
    assert P.accel_window[1] == pytest.approx(6.79, abs=0.01)

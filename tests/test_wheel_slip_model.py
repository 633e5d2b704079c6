"""Physics layer of WheelSlip-v0: Burckhardt friction, quarter car, half car, integrator.

Reference numbers: specs/wheel-slip.md §2.3 (derived friction table), §2.4 (equilibria at
600 N m), §4.1 (vehicle); SURVEY.md §5 (stopping distances 17.43 m ideal, 26.83 m locked).
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from vehgym.models import burckhardt as bk
from vehgym.models import wheel_slip as ws

DT = 0.01  # control period, s
G = 9.81


# ------------------------------------------------------------------------------------------------
# Burckhardt (spec §2.3)
# ------------------------------------------------------------------------------------------------

# spec §2.3 [DERIVED] table: lambda*, mu_max, mu(1), dmu/dlambda at 0
SPEC_TABLE = {
    "dry_asphalt": (0.1700, 1.1699, 0.7600, 30.19),
    "wet_asphalt": (0.1307, 0.8039, 0.5100, 28.74),
    "cobblestone": (0.3995, 0.9986, 0.6979, 8.18),
    # the spec prints 17.83; c1 c2 - c3 = 0.19*94.13 - 0.06 = 17.8247 (spec rounding), tol 0.01
    "snow": (0.0605, 0.1857, 0.1300, 17.83),
}


@pytest.mark.parametrize("name", sorted(SPEC_TABLE))
def test_burckhardt_derived_table(name):
    p = bk.get_surface(name)
    lam_s, mu_max, mu_1, slope0 = SPEC_TABLE[name]
    assert p.lambda_star == pytest.approx(lam_s, abs=5e-5)
    assert p.mu_max == pytest.approx(mu_max, abs=5e-5)
    assert p.mu_locked == pytest.approx(mu_1, abs=5e-5)
    assert float(bk.dmu(0.0, p)) == pytest.approx(slope0, abs=0.01)
    assert p.slope0 == pytest.approx(float(bk.dmu(0.0, p)))
    # closed forms agree with the curve: zero slope at the peak, the peak is the max on a grid
    assert abs(float(bk.dmu(p.lambda_star, p))) < 1e-12
    grid = np.linspace(0.0, 1.0, 200001)
    assert np.max(bk.mu(grid, p)) == pytest.approx(p.mu_max, abs=1e-9)
    assert float(bk.mu(p.lambda_star, p)) == pytest.approx(p.mu_max, rel=1e-14)
    assert float(bk.mu(1.0, p)) == pytest.approx(p.mu_locked, rel=1e-14)


def test_burckhardt_vectorized_derivative_and_signed_extension():
    p = bk.DRY_ASPHALT
    lam = np.linspace(0.0, 1.0, 101)
    h = 1e-6
    fd = (bk.mu(lam + h, p) - bk.mu(lam - h, p)) / (2 * h)
    np.testing.assert_allclose(bk.dmu(lam, p), fd, rtol=1e-6, atol=1e-6)
    assert bk.mu(lam.reshape(101, 1), p).shape == (101, 1)
    # odd extension, equal to mu on [0, 1], saturated beyond |lambda| = 1
    np.testing.assert_array_equal(bk.mu_signed(lam, p), bk.mu(lam, p))
    np.testing.assert_array_equal(bk.mu_signed(-lam, p), -bk.mu(lam, p))
    assert float(bk.mu_signed(1.7, p)) == pytest.approx(p.mu_locked)
    assert float(bk.dmu_signed(-0.1, p)) == pytest.approx(float(bk.dmu(0.1, p)))
    assert float(bk.dmu_signed(1.5, p)) == 0.0
    with pytest.raises(ValueError, match="valid surfaces"):
        bk.get_surface("ice")


# ------------------------------------------------------------------------------------------------
# Single-corner equilibria (spec §2.4)
# ------------------------------------------------------------------------------------------------

IDEAL = ws.QuarterCarParams(actuator=ws.IDEAL_ACTUATOR)


def _slip_rate_from_model(lam, u, T_b, params=IDEAL, mu=bk.DRY_ASPHALT):
    """d(lambda)/dt by the chain rule through the full model's reference derivative."""
    w = u * (1.0 - lam) / params.R_e
    dx = ws.quarter_car_deriv(np.array([u, w, T_b, 0.0]), T_b, params, mu)
    du, dw = dx[0], dx[1]
    return (-params.R_e * dw * u + params.R_e * w * du) / u**2  # d/dt (u - R_e w)/u


def test_equilibria_at_600_Nm_dry_asphalt():
    p, mu, T_b, u = IDEAL, bk.DRY_ASPHALT, 600.0, 20.0
    assert p.m_c == pytest.approx(747.0 / 4) and p.F_z == pytest.approx(1832.0, abs=0.05)
    # equilibria computed from the plant itself (not from the §2.4 formula)
    f = lambda l: _slip_rate_from_model(l, u, T_b)  # noqa: E731
    grid = np.linspace(1e-4, 0.999, 2000)
    vals = np.array([f(l) for l in grid])
    idx = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    roots = [brentq(f, grid[i], grid[i + 1], xtol=1e-13) for i in idx]
    assert len(roots) == 2
    assert roots[0] == pytest.approx(0.1086, abs=5e-4)
    assert roots[1] == pytest.approx(0.2379, abs=5e-4)
    # stability from the sign of d(lambda_dot)/d(lambda) at each equilibrium
    h = 1e-6
    slopes = [(f(r + h) - f(r - h)) / (2 * h) for r in roots]
    assert slopes[0] < 0 < slopes[1]
    # ... agrees with the analysis helpers and the spec's pole * u values
    np.testing.assert_allclose(ws.slip_equilibria(T_b, p, mu), roots, atol=1e-9)
    poles_u = ws.slip_pole(np.array(roots), u, p, mu) * u
    np.testing.assert_allclose(poles_u, [-99.6, 37.2], atol=0.1)
    np.testing.assert_allclose(np.array(slopes) * u, poles_u, rtol=1e-5)
    # (2.2.6) is the same function as the chain rule through the plant
    for lam in (0.05, 0.17, 0.5):
        assert float(ws.slip_rate(lam, u, T_b, p, mu)) == pytest.approx(f(lam), rel=1e-12)
    # regimes: max equilibrium torque 616.5 N m at lambda 0.1575, locked-wheel torque 348.1 N m
    T_top, lam_top = ws.max_equilibrium_torque(p, mu)
    assert T_top == pytest.approx(616.5, abs=0.05) and lam_top == pytest.approx(0.1575, abs=5e-4)
    assert float(ws.equilibrium_torque(1.0, p, mu)) == pytest.approx(348.1, abs=0.05)
    assert len(ws.slip_equilibria(300.0, p, mu)) == 1
    assert len(ws.slip_equilibria(700.0, p, mu)) == 0


def test_equilibria_dynamics_in_simulation():
    """Held at 600 N m, slip below the unstable equilibrium settles at 0.1086; above it locks."""
    p = ws.pack_quarter_car(IDEAL, bk.DRY_ASPHALT)
    for lam0, expect_lock in ((0.22, False), (0.26, True)):
        x = np.array([20.0, 20.0 * (1 - lam0) / 0.25, 600.0, 0.0])
        tr = ws.quarter_car_rollout_kernel(x, np.full(150, 600.0), DT, 20, p)  # 20 -> ~3 m/s
        lam = (tr[:, 0] - 0.25 * tr[:, 1]) / tr[:, 0]
        if expect_lock:
            assert tr[-1, 1] == 0.0 and lam[-1] == 1.0
        else:
            assert lam[-1] == pytest.approx(0.1086, abs=5e-4)


# ------------------------------------------------------------------------------------------------
# Integrator against Radau (DESIGN.md "Integration")
# ------------------------------------------------------------------------------------------------


def _radau_rollout(
    deriv,
    x0,
    cmds,
    wheels,
    torques,
    torque_max,
    ideal,
    rtol=1e-9,
    atol=1e-10,
    per_period=False,
    stop=None,
):
    """Hybrid Radau reference: wheel lock/unlock handled as events, restart every period.

    ``deriv(y, c, locked)`` is the model's reference RHS with forced wheel modes (with
    ``per_period``: ``deriv(y, c, locked, k=k)`` in period k, e.g. the road under the wheels);
    ``stop``: end after the first period whose final speed is below it (m/s).
    """
    y = np.array(x0, dtype=float)
    locked = [False] * len(wheels)
    traj = [y.copy()]
    for k, c in enumerate(cmds):
        dk = partial(deriv, k=k) if per_period else deriv
        t, t_end = k * DT, (k + 1) * DT
        if ideal:
            y[list(torques)] = np.clip(c, 0.0, torque_max)
        while t < t_end - 1e-14:
            # re-evaluate the modes where the torque jumped (ideal actuator, period start)
            free = np.zeros(len(wheels), dtype=bool)
            for j, wj in enumerate(wheels):
                if locked[j] and (y[wj] > 0.0 or dk(y, c, free)[wj] > 0.0):
                    locked[j] = False
            lk = np.array(locked)

            def make_event(j, lk=lk, c=c, dk=dk):
                if locked[j]:

                    def ev(tt, yy, j=j, lk=lk, c=c):
                        free = lk.copy()
                        free[j] = False
                        return dk(yy, c, free)[wheels[j]]  # net torque - brake torque

                    ev.direction = 1
                else:

                    def ev(tt, yy, j=j):
                        return yy[wheels[j]]

                    ev.direction = -1
                ev.terminal = True
                return ev

            events = [make_event(j) for j in range(len(wheels))]
            sol = solve_ivp(
                lambda tt, yy, c=c, lk=lk, dk=dk: dk(yy, c, lk),
                (t, t_end),
                y,
                method="Radau",
                rtol=rtol,
                atol=atol,
                events=events,
            )
            assert sol.status >= 0, sol.message
            y, t = sol.y[:, -1].copy(), sol.t[-1]
            if sol.status == 1:
                for j, te in enumerate(sol.t_events):
                    if len(te):
                        locked[j] = not locked[j]
                        if locked[j]:
                            y[wheels[j]] = 0.0
        traj.append(y.copy())
        if stop is not None and y[0] < stop:
            break
    return np.array(traj)


def _rel_err(a, b, cols):
    return max(np.max(np.abs(a[:, i] - b[:, i])) / np.max(np.abs(b[:, i])) for i in cols)


def _onoff_quarter(params, mu, K, T_on=1500.0, lam_off=0.2):
    """Bang-bang (on/off ABS) command sequence, generated in closed loop with the kernel."""
    p = ws.pack_quarter_car(params, mu)
    x = ws.quarter_car_initial_state(20.0, params)
    cmds = np.empty(K)
    for k in range(K):
        lam = (x[0] - params.R_e * x[1]) / max(x[0], params.u_guard)
        cmds[k] = T_on if lam < lam_off else 0.0
        x = ws.quarter_car_step_kernel(x, cmds[k], DT, 20, p)
    return cmds


@pytest.mark.parametrize(
    "case",
    ["smooth-lagged", "bangbang-lagged", "bangbang-ideal"],
)
def test_quarter_car_kernel_matches_radau(case):
    kind, act = case.split("-")
    params = ws.QuarterCarParams(
        actuator=ws.DEFAULT_ACTUATOR if act == "lagged" else ws.IDEAL_ACTUATOR
    )
    mu = bk.DRY_ASPHALT
    K = 240
    if kind == "smooth":
        cmds = 450.0 + 120.0 * np.sin(2 * np.pi * 2.0 * DT * np.arange(K))
    else:
        cmds = _onoff_quarter(params, mu, K)
        assert 10 < np.count_nonzero(np.diff(cmds)) < K  # really switching
    x0 = ws.quarter_car_initial_state(20.0, params)
    ref = _radau_rollout(
        lambda y, c, lk: ws.quarter_car_deriv(y, c, params, mu, wheel_locked=lk[0]),
        x0,
        cmds,
        wheels=(1,),
        torques=(2,),
        torque_max=params.actuator.torque_max,
        ideal=params.actuator.is_ideal,
    )
    tr = ws.rollout_quarter_car(x0, cmds, DT, ws.DEFAULT_N_SUBSTEPS, params, mu)
    keep = ref[:, 0] > params.u_guard  # emergency stop from 20 m/s down to the slip guard
    assert keep.sum() > 150 and ref[keep][-1, 0] < 1.5
    err = _rel_err(tr[keep], ref[keep], cols=(0, 1, 3))  # u, omega, s
    assert err <= 1e-3
    assert err <= 1e-5  # measured: <= 4e-6 (RK4, 0.5 ms)
    if not params.actuator.is_ideal:
        np.testing.assert_allclose(tr[keep][:, 2], ref[keep][:, 2], rtol=1e-6, atol=1e-6)
    # the env's default integrator (exponential, 5 ms base sub-step) against the same reference
    te = ws.rollout_quarter_car(x0, cmds, DT, 2, params, mu, integrator="etdrk4")
    err = _rel_err(te[keep], ref[keep], cols=(0, 1, 3))
    assert err <= 1e-3
    assert err <= 3e-4  # measured: 1.1e-6 smooth, 4.4e-6 / 8.0e-5 bang-bang lagged / ideal
    np.testing.assert_array_equal(te[:, 2], tr[:, 2])  # the same closed-form actuator


def test_half_car_kernel_matches_radau():
    params = ws.HalfCarParams()
    mu = bk.DRY_ASPHALT
    K = 230
    p = ws.pack_half_car(params, mu)
    x = ws.half_car_initial_state(20.0, params)
    cmds = np.empty((K, 2))
    for k in range(K):  # on/off per wheel, front and rear with different torques
        lam = (x[0] - params.R_e * x[1:3]) / max(x[0], params.u_guard)
        cmds[k] = np.where(lam < 0.2, [1500.0, 900.0], 0.0)
        x = ws.half_car_step_kernel(x, cmds[k], DT, 20, p)
    x0 = ws.half_car_initial_state(20.0, params)
    ref = _radau_rollout(
        lambda y, c, lk: ws.half_car_deriv(y, c, params, mu, wheel_locked=lk),
        x0,
        cmds,
        wheels=(1, 2),
        torques=(3, 4),
        torque_max=params.actuator.torque_max,
        ideal=False,
    )
    tr = ws.rollout_half_car(x0, cmds, DT, ws.DEFAULT_N_SUBSTEPS, params, mu)
    keep = ref[:, 0] > params.u_guard
    assert keep.sum() > 150
    assert _rel_err(tr[keep], ref[keep], cols=(0, 1, 2, 5)) <= 1e-3
    te = ws.rollout_half_car(x0, cmds, DT, 2, params, mu, integrator="etdrk4")
    assert _rel_err(te[keep], ref[keep], cols=(0, 1, 2, 5)) <= 1e-4  # measured 8.4e-6


def test_kernel_rhs_equals_numpy_reference():
    """One RK4 substep of the numpy RHS equals the compiled kernel (ideal actuator)."""

    def rk4(f, y, h):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    h = 5e-4
    qp = ws.QuarterCarParams(actuator=ws.IDEAL_ACTUATOR)
    for mu in bk.SURFACES.values():
        for x in ([20.0, 70.0, 0.0, 0.0], [5.0, 19.0, 0.0, 3.0], [0.5, 1.5, 0.0, 9.0]):
            x = np.array(x)
            x[2] = 800.0
            got = ws.step_quarter_car(x, 800.0, h, 1, qp, mu)
            want = rk4(lambda y, mu=mu: ws.quarter_car_deriv(y, 800.0, qp, mu), x, h)
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)
    hp = ws.HalfCarParams(actuator=ws.IDEAL_ACTUATOR)
    x = np.array([18.0, 60.0, 70.0, 900.0, 400.0, 1.0])
    got = ws.step_half_car(x, [900.0, 400.0], h, 1, hp, bk.WET_ASPHALT, bk.SNOW)
    want = rk4(lambda y: ws.half_car_deriv(y, [900.0, 400.0], hp, bk.WET_ASPHALT, bk.SNOW), x, h)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)


def test_batched_step_and_deriv_shapes():
    rng = np.random.default_rng(0)
    X = np.column_stack(
        [rng.uniform(1, 30, 7), rng.uniform(0, 120, 7), rng.uniform(0, 2000, 7), np.zeros(7)]
    )
    C = rng.uniform(0, 2500, 7)
    out = ws.step_quarter_car(X, C)
    for i in range(7):
        np.testing.assert_array_equal(out[i], ws.step_quarter_car(X[i], C[i]))
    assert ws.quarter_car_deriv(X, C).shape == (7, 4)
    XH = np.column_stack([X[:, 0], X[:, 1], X[:, 1], X[:, 2], X[:, 2], X[:, 3]])
    CH = np.column_stack([C, C / 2])
    outh = ws.step_half_car(XH, CH)
    for i in range(7):
        np.testing.assert_array_equal(outh[i], ws.step_half_car(XH[i], CH[i]))
    assert ws.half_car_deriv(XH, CH).shape == (7, 6)


@pytest.mark.parametrize(
    "act",
    [
        ws.DEFAULT_ACTUATOR,
        ws.BrakeActuatorParams(tau=0.05, rate_max=math.inf),
        ws.BrakeActuatorParams(tau=0.0, rate_max=8000.0),
        ws.IDEAL_ACTUATOR,
    ],
)
def test_actuator_closed_form_matches_ode(act):
    for T0, c in ((0.0, 2500.0), (1800.0, 100.0), (300.0, 340.0), (0.0, 5000.0), (200.0, -50.0)):
        cs = min(max(c, 0.0), act.torque_max)
        t = np.linspace(0.0, 0.3, 31)
        got = ws.actuator_torque(T0, c, t, act)
        if act.tau > 0:
            sol = solve_ivp(
                lambda tt, y, cs=cs: np.clip((cs - y) / act.tau, -act.rate_max, act.rate_max),
                (0, 0.3),
                [T0],
                t_eval=t,
                rtol=1e-10,
                atol=1e-9,
                max_step=1e-3,
            )
            want = sol.y[0]
        elif math.isinf(act.rate_max):
            want = np.full_like(t, cs)
        else:  # pure rate limiter: ramp, then hold
            want = T0 + np.clip(cs - T0, -act.rate_max * t, act.rate_max * t)
        np.testing.assert_allclose(got[1:], want[1:], atol=1e-5)
        # kernel's final torque is the closed form at t = dt
        x = ws.step_quarter_car([20.0, 80.0, T0, 0.0], c, DT, 20, ws.QuarterCarParams(actuator=act))
        assert x[2] == pytest.approx(float(ws.actuator_torque(T0, c, DT, act)), abs=1e-9)
        assert 0.0 <= x[2] <= act.torque_max


# ------------------------------------------------------------------------------------------------
# Stopping distances (SURVEY.md §5)
# ------------------------------------------------------------------------------------------------


def test_reference_stopping_distances_from_20_mps():
    dry = bk.DRY_ASPHALT
    assert 20.0**2 / (2 * dry.mu_max * G) == pytest.approx(17.43, abs=0.005)
    assert 20.0**2 / (2 * dry.mu_locked * G) == pytest.approx(26.83, abs=0.005)
    # constant-slip reasoning through the plant: at constant slip lambda the deceleration is
    # mu(lambda) g at every speed (F_z = m_c g), so s = v0^2 / (2 mu(lambda) g)
    for lam, mu_val in ((dry.lambda_star, dry.mu_max), (1.0, dry.mu_locked)):
        for u in (20.0, 7.0, 1.5):
            x = np.array([u, u * (1 - lam) / 0.25, 0.0, 0.0])
            assert ws.quarter_car_deriv(x, 0.0)[0] == pytest.approx(-mu_val * G, rel=1e-12)


def test_locked_wheel_stopping_distance():
    mu = bk.DRY_ASPHALT
    s_locked = 20.0**2 / (2 * mu.mu_locked * G)  # 26.83 m
    params = ws.QuarterCarParams()
    # locked from t = 0: constant deceleration mu(1) g down to the slip guard
    x0 = np.array([20.0, 0.0, 3000.0, 0.0])
    tr = ws.rollout_quarter_car(x0, np.full(400, 3000.0), DT, ws.DEFAULT_N_SUBSTEPS, params, mu)
    assert np.all(tr[:, 1] == 0.0)
    m = tr[:, 0] >= params.u_guard
    expect = (20.0**2 - tr[m, 0] ** 2) / (2 * mu.mu_locked * G)
    np.testing.assert_allclose(tr[m, 3], expect, rtol=1e-9, atol=1e-9)
    # to standstill: only the last metre per second (below the guard) differs, < 0.3 %
    assert tr[-1, 0] < 1e-3 and np.all(np.diff(tr[:, 0]) <= 0) and np.all(tr[:, 0] >= 0)
    assert tr[-1, 3] == pytest.approx(s_locked, rel=3e-3)
    # rolling start, torque step (rate-limited): the wheel locks; the transient through the
    # friction peak shortens the stop slightly
    tr2 = ws.rollout_quarter_car(
        ws.quarter_car_initial_state(20.0),
        np.full(400, 3000.0),
        DT,
        ws.DEFAULT_N_SUBSTEPS,
        params,
        mu,
    )
    assert tr2[-1, 1] == 0.0
    assert 0.95 * s_locked < tr2[-1, 3] < s_locked


def test_ideal_stopping_distance_with_slip_held_at_peak():
    """Exact-cancellation slip control at lambda* (spec §3.1 law, K_P = 50 1/s, spec §8.1)."""
    mu = bk.DRY_ASPHALT
    params = IDEAL
    pk = ws.pack_quarter_car(params, mu)
    lam_ref, K_P, u_stop = mu.lambda_star, 50.0, 2.0
    x = ws.quarter_car_initial_state(20.0, params)
    while x[0] > u_stop:
        lam = (x[0] - params.R_e * x[1]) / x[0]
        T = (
            float(ws.equilibrium_torque(lam, params, mu))
            + params.I_w * x[0] * K_P * (lam_ref - lam) / params.R_e
        )
        x_prev, x = x, ws.quarter_car_step_kernel(x, T, DT, ws.DEFAULT_N_SUBSTEPS, pk)
    # distance at u_stop by linear interpolation in u^2 within the last period
    a = (x_prev[0] ** 2 - u_stop**2) / (x_prev[0] ** 2 - x[0] ** 2)
    s_stop = x_prev[3] + a * (x[3] - x_prev[3])
    ideal = (20.0**2 - u_stop**2) / (2 * mu.mu_max * G)
    assert 1.0 - 1e-6 <= s_stop / ideal <= 1.01  # SURVEY §5: 1.003x with no actuator lag


# ------------------------------------------------------------------------------------------------
# Half car loads (spec §2.5, §4.1)
# ------------------------------------------------------------------------------------------------


def test_half_car_loads():
    p = ws.HalfCarParams()
    assert p.l == pytest.approx(2.15)
    F_f0, F_r0 = p.static_loads
    assert F_f0 == pytest.approx(2289.4, abs=0.05) and F_r0 == pytest.approx(1374.6, abs=0.05)
    mf = np.linspace(-1.1, 1.1, 23)[:, None]
    mr = np.linspace(-1.1, 1.1, 23)[None, :]
    F_zf, F_zr, a_x = ws.half_car_loads(mf, mr, p)
    np.testing.assert_allclose(F_zf + F_zr, p.m * p.g / 2, rtol=1e-12)
    # a_x solves the implicit (m/2) a_x = F_xf + F_xr with loads depending on a_x (Eq. 2.2.8-9)
    np.testing.assert_allclose(p.m / 2 * a_x, -mf * F_zf - mr * F_zr, rtol=1e-12, atol=1e-9)
    # braking moves load forward
    F_zf, F_zr, a_x = ws.half_car_loads(1.0, 1.0, p)
    assert a_x == pytest.approx(-p.g) and F_zf > F_f0 and F_zr < F_r0


# ------------------------------------------------------------------------------------------------
# Validation
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: ws.QuarterCarParams(m_c=-1.0), "m_c must be > 0"),
        (lambda: ws.QuarterCarParams(I_w=0.0), "I_w must be > 0"),
        (lambda: ws.QuarterCarParams(R_e=float("nan")), "R_e must be finite"),
        (lambda: ws.QuarterCarParams(u_guard=0.0), "u_guard"),
        (lambda: ws.QuarterCarParams(g="9.81"), "g must be a real number"),
        (lambda: ws.QuarterCarParams(actuator=0.02), "actuator"),
        (lambda: ws.HalfCarParams(m=0.0), "m must be > 0"),
        (lambda: ws.HalfCarParams(h=-0.1), "h must be >= 0"),
        (lambda: ws.HalfCarParams(a=math.inf), "a must be finite"),
        (lambda: ws.BrakeActuatorParams(tau=-0.01), "tau must be >= 0"),
        (lambda: ws.BrakeActuatorParams(rate_max=0.0), "rate_max must be > 0"),
        (lambda: ws.BrakeActuatorParams(torque_max=math.inf), "torque_max must be finite"),
        (lambda: bk.BurckhardtParams(1.28, 23.99, -0.52), "c3"),
        (lambda: bk.BurckhardtParams(0.01, 1.0, 0.5), "c1\\*c2 > c3"),
        (lambda: bk.BurckhardtParams(True, 1.0, 0.5), "real number"),
        (lambda: ws.step_quarter_car([20.0, 80.0, 0.0, 0.0], 100.0, 0.01, 0), "n_substeps"),
        (lambda: ws.step_quarter_car([20.0, 80.0, 0.0, 0.0], 100.0, -0.01), "dt_control"),
        (lambda: ws.step_quarter_car([20.0, 80.0, 0.0], 100.0), "4 entries"),
        (
            lambda: ws.step_half_car(np.zeros(6), [1.0, 2.0], params=ws.HalfCarParams(h=1.2)),
            "lifts off|too high",
        ),
        (lambda: ws.step_half_car(np.zeros(6), [1.0]), "6 entries"),
    ],
)
def test_bad_parameters_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_parameters_are_frozen_and_documented():
    p = ws.QuarterCarParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.m_c = 1.0  # type: ignore[misc]
    assert p.replace(m_c=200.0).m_c == 200.0
    for cls in (ws.QuarterCarParams, ws.HalfCarParams, ws.BrakeActuatorParams, bk.BurckhardtParams):
        for name, doc in cls.field_docs().items():
            assert "spec §" in doc or "placeholder" in doc or "see " in doc, (cls.__name__, name)

"""Physics sanity of the nonlinear truck model (specs/truck-rollover.md §2)."""

import math

import numpy as np
import pytest

from vehgym.models import truck as tm
from vehgym.models.truck_linear import linear_truck_model
from vehgym.models.truck_params import TruckParams

P = TruckParams()


def simulate(d_fn, T, u=(0.0, 0.0, 0.0), dt=0.02, v0=15.0):
    x = tm.initial_state(v0, P)
    xs, auxs = [x], [tm.aux_batch(x, u, d_fn(0.0), P)[0]]
    for k in range(int(round(T / dt))):
        d = d_fn(k * dt)
        x = tm.rk4_batch(x, u, d, P, dt)[0]
        xs.append(x)
        auxs.append(tm.aux_batch(x, u, d, P)[0])
    return np.array(xs), np.array(auxs)


def test_straight_running_stays_straight():
    xs, auxs = simulate(lambda t: [0.0, 0.0, 0.0, 15.0], 5.0)
    for name in ("Y", "psi", "phi", "v_y", "yaw_rate"):
        assert np.max(np.abs(xs[:, tm.STATE_NAMES.index(name)])) == 0.0, name
    assert np.allclose(xs[:, 0], 15.0, atol=0.05)  # driver holds speed (spec §6)
    assert np.max(np.abs(auxs[:, tm.AUX_NAMES.index("ltr_dynamic")])) == 0.0


@pytest.mark.parametrize("steer_deg", [2.0, 10.0])
def test_mirroring_the_steer_mirrors_the_response(steer_deg):
    Fw, Mw = tm.wind_force_moment(10.0, P)

    def d(sign):
        return lambda t: [
            sign * math.radians(steer_deg) * (t >= 1.0),
            sign * Fw * (t >= 0.5),
            sign * Mw * (t >= 0.5),
            15.0,
        ]

    xp, ap = simulate(d(+1), 4.0)
    xm, am = simulate(d(-1), 4.0)
    for name in ("Y", "psi", "phi", "v_y", "yaw_rate", "roll_rate"):
        i = tm.STATE_NAMES.index(name)
        scale = max(np.max(np.abs(xp[:, i])), 1e-12)
        assert np.max(np.abs(xp[:, i] + xm[:, i])) <= 1e-12 * scale + 1e-300, name
    i = tm.STATE_NAMES.index("v_x")
    assert np.max(np.abs(xp[:, i] - xm[:, i])) <= 1e-12 * 15
    for name in ("ltr_dynamic", "ltr_force", "a_y"):
        j = tm.AUX_NAMES.index(name)
        assert np.max(np.abs(ap[:, j] + am[:, j])) <= 1e-12 * max(
            np.max(np.abs(ap[:, j])), 1e-12
        ), name
    # left and right wheels swap roles
    assert np.allclose(xp[:, 8], xm[:, 9], rtol=0, atol=1e-9)


def test_small_steer_steady_state_matches_linear_3dof_model():
    delta = math.radians(0.5)
    xs, auxs = simulate(lambda t: [delta * (t >= 0.1), 0.0, 0.0, 15.0], 12.0)
    r_nl, phi_nl = xs[-1, 5], xs[-1, 6]
    assert abs(xs[-1, 5] - xs[-50, 5]) < 1e-4 * abs(r_nl)  # settled
    lin = linear_truck_model(P, v_x=xs[-1, 0]).steady_state(delta)
    assert r_nl == pytest.approx(lin[2], rel=0.05)
    assert phi_nl == pytest.approx(lin[5], rel=0.05)


def test_ltr_force_ratio_agrees_with_dynamic_formula_in_steady_turn():
    delta = math.radians(2.0)
    _, auxs = simulate(lambda t: [delta, 0.0, 0.0, 15.0], 8.0)
    f, dyn = auxs[-1, tm.AUX_NAMES.index("ltr_force")], auxs[-1, tm.AUX_NAMES.index("ltr_dynamic")]
    assert 0.1 < f < 1.0
    assert f == pytest.approx(dyn, rel=0.02)


def test_positive_steer_turns_left_and_rolls_body_outward():
    _, auxs = simulate(lambda t: [math.radians(2.0), 0.0, 0.0, 15.0], 3.0)
    xs, _ = simulate(lambda t: [math.radians(2.0), 0.0, 0.0, 15.0], 3.0)
    assert xs[-1, 5] > 0 and xs[-1, 3] > 0  # yaw rate and Y to the left
    assert xs[-1, 6] > 0  # φ > 0: body rolls toward -y (spec §2.2 note)
    fz = auxs[-1, :4]
    assert fz[1] > fz[0] and fz[3] > fz[2]  # outer (right) wheels carry more load


def test_uncontrolled_paper_scenario_lifts_wheels_after_the_steer_step(uncontrolled_paper_episode):
    tr = uncontrolled_paper_episode.trajectory
    ltr, t = np.abs(tr["ltr"]), tr["t"]
    assert tr["rollover"][-1] == 1.0  # Fig. 5: one side's tires off the ground
    assert np.max(ltr[t < 2.0]) < 0.2  # nothing happens before the steer step
    first = t[np.argmax(ltr >= 1.0)]
    assert 2.0 < first < 3.0
    assert tr["yaw_rate"][-1] > tr["yaw_rate_limit"][-1]  # yaw stability lost too


def test_linear_model_total_mass_reproduces_printed_equations():
    v = 15.0
    lin = linear_truck_model(P, v, roll_mass="total")
    m, h, Ixx, Cf, Cr = P.m, P.h, P.I_xx, P.C_f, P.C_r
    J = Ixx + m * h * h  # A5
    assert lin.A[0, 0] == pytest.approx(-(Cf + Cr) * J / (m * Ixx * v))
    assert lin.A[0, 2] == pytest.approx((Cr * P.l_r - Cf * P.l_f) * J / (m * Ixx * v) - v)
    assert lin.A[0, 5] == pytest.approx(h * (m * P.g * h - P.k_phi) / Ixx)
    assert lin.B[0, 0] == pytest.approx(Cr * J / (m * Ixx))  # A2: + sign
    assert lin.B[2, 1] == pytest.approx(P.t_w / (2 * P.I_zz))
    assert lin.A[4, 5] == pytest.approx((m * P.g * h - P.k_phi) / Ixx)
    assert lin.B[4, 0] == pytest.approx(Cr * h / Ixx)
    assert lin.B_d[4, 0] == pytest.approx(Cf * h / Ixx)
    assert lin.A[1, 3] == v and lin.A[1, 0] == 1.0  # A12


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="m must be > 0"):
        TruckParams(m=-1.0)
    with pytest.raises(ValueError, match="mu"):
        TruckParams(mu=0.0)
    with pytest.raises(ValueError, match="exceed"):
        TruckParams(m_s=20000.0)
    with pytest.raises(ValueError, match="unknown truck parameter"):
        P.replace(mass=1.0)


def test_plant_jacobian_equals_linear_design_model_under_its_assumptions():
    """With I_xz = 0 and no unsprung first moment (the §3.1 simplifications), the nonlinear plant's
    Jacobian at straight running is the linear 3-DoF model (sprung roll mass) exactly."""
    m_ur = P.m_uf * P.l_f / P.l_r
    p = P.replace(I_xz=0.0, m_ur=m_ur, m=P.m_s + P.m_uf + m_ur)
    A, B, Bd = tm.TruckModel(p).linearize(tm.initial_state(15.0, p), [0, 0, 0], [0, 0, 0, 15.0])
    lin = linear_truck_model(p, 15.0)
    nl, li = [1, 5, 7, 6], [0, 2, 4, 5]  # (v_y, yaw rate, roll rate, roll) in each ordering
    np.testing.assert_allclose(A[np.ix_(nl, nl)], lin.A[np.ix_(li, li)], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B[nl, 0], lin.B[li, 0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(Bd[nl, 0], lin.B_d[li, 0], rtol=1e-6, atol=1e-6)

"""Truck plant behaviour against values computed outside the code (specs/truck-rollover.md §2, §5.3).

Every expected number here is typed from the spec (equations, the §5.3 table, the §5.3 sanity
check) or worked out by hand from them; none is read back from the model.  The states are
constructed, so each test pins one mechanism (a braked wheel's yaw moment, the friction ellipse,
Eq. 14, the wheel resistances) and would fail if that mechanism were broken.
"""

import math

import numpy as np
import pytest

from vehgym.models import tires
from vehgym.models import truck as tm
from vehgym.models.truck_linear import linear_truck_model
from vehgym.models.truck_params import TruckParams

P = TruckParams()
A = {name: i for i, name in enumerate(tm.AUX_NAMES)}
L = 1.95 + 1.54  # wheelbase from the §5.3 table, m
M_U = 706.0 + 1000.0  # m_u = m_uf + m_ur in Eq. 14 (spec §5.3 note), kg
FZ_REAR = 14193.0 * 9.81 * 1.95 / (2 * L)  # static load per rear wheel (spec §2.5 fallback), N
FZ_FRONT = 14193.0 * 9.81 * 1.54 / (2 * L)


def _state(vx=15.0, vy=0.0, r=0.0, phi=0.0, p=0.0, omega=None):
    x = np.zeros(12)
    x[0], x[1], x[5], x[6], x[7] = vx, vy, r, phi, p
    x[8:12] = vx / 0.5 if omega is None else omega
    return x


def _deriv(x, u=(0.0, 0.0, 0.0), d=(0.0, 0.0, 0.0, 0.0), p=P):
    dx, aux = tm.deriv_batch(x, u, d, p)
    return dx[0], aux[0]


def _spec_accelerations(p: TruckParams, sfy: float, m_tire: float, x: np.ndarray, Fw=0.0, Mw=0.0):
    """Rows 2-4 of the spec's §2.2 mass-matrix form (s = −1, A1), solved with numpy.

    The unsprung first moment m_uf l_f − m_ur l_r replaces m_u (l_f − l_r) (spec §5.3 note)."""
    vx, r, phi, pr = x[0], x[5], x[6], x[7]
    m1 = p.m_uf * p.l_f - p.m_ur * p.l_r
    msh = p.m_s * p.h
    s = -1.0
    M = np.array(
        [
            [p.m, m1, -msh],
            [m1, p.I_zz, -p.I_xz],
            [s * msh, -p.I_xz, p.I_xx + p.m_s * p.h**2],
        ]
    )
    rhs = np.array(
        [
            sfy - p.m * vx * r - msh * phi * r**2 - msh * phi * pr**2 + Fw,
            m_tire - m1 * vx * r + Mw,
            msh * p.g * phi - p.k_phi * phi - p.b_phi * pr - s * msh * vx * r,
        ]
    )
    return np.linalg.solve(M, rhs)  # (v̇_y, ψ̈, φ̈)


# ----------------------------------------------------------------------------- parameters
def test_truck_params_match_the_spec_table_5_3():
    """Every value the spec's §5.3 placeholder table recalls, typed from the table."""
    p = TruckParams()
    assert p.m == 14193.0
    assert p.m_s == 12487.0
    assert (p.m_uf, p.m_ur) == (706.0, 1000.0)
    assert p.h == 1.15
    assert p.h_u == 0.53
    assert p.I_xx == 24201.0
    assert p.I_xz == 4200.0
    assert p.I_zz == 34917.0
    assert (p.l_f, p.l_r) == (1.95, 1.54)
    assert (p.C_f, p.C_r) == (582e3, 783e3)
    assert p.k_phi == pytest.approx(380e3 + 684e3, abs=1e-6)  # front + rear, N m/rad
    assert p.b_phi == pytest.approx(100e3 + 100e3, abs=1e-6)  # front + rear, N m s/rad
    assert (p.r_w, p.J_w, p.b_w) == (0.5, 10.0, 1.0)  # [GUESS] row of the table
    # Magic Formula shape factors of the spec's §2.5 fallback, μ = 1 (§2.4, A6), g (§5.1).
    assert (p.C_y, p.C_x, p.E_y) == (1.3, 1.65, 0.0)
    assert p.mu == 1.0 and p.g == 9.81
    # Track width: the table's 2.0 m is a [GUESS] ("not recalled"); the code uses 1.86 m from a
    # secondary copy of the same truck, a deviation its provenance string must say.
    assert p.t_w == 1.86
    assert "spec §5.3 did not recall it" in TruckParams.describe()["t_w"]
    # Derived values the model uses, from the table by hand.
    assert p.m_u == M_U
    assert p.static_wheel_loads == pytest.approx((FZ_FRONT, FZ_REAR), rel=1e-12)
    assert p.yaw_rate_limit(15.0) == pytest.approx(0.654, abs=5e-4)  # spec §2.4 / §6


def test_linear_model_reproduces_the_spec_5_3_sanity_check():
    """Spec §5.3: with t_w = 2 m and the total mass in the roll row, δ_f = 10° at 15 m/s gives
    eigenvalues 0, 0, −14.3, −8.0, −2.53 ± 3.23j, yaw rate 0.72 rad/s, a_y ≈ 10.8 m/s² and
    LTR = 2 k_φ φ / (m g t_w) ≈ 1.49."""
    p = P.replace(t_w=2.0)
    lin = linear_truck_model(p, 15.0, roll_mass="total")
    eig = np.sort_complex(np.linalg.eigvals(lin.A))
    expected = np.sort_complex(np.array([0, 0, -14.3, -8.0, -2.53 + 3.23j, -2.53 - 3.23j]))
    np.testing.assert_allclose(eig, expected, atol=0.05)
    xs = lin.steady_state(math.radians(10.0))
    assert xs[2] == pytest.approx(0.72, abs=0.005)
    assert 15.0 * xs[2] == pytest.approx(10.8, abs=0.05)
    assert 2 * p.k_phi * xs[5] / (p.m * p.g * p.t_w) == pytest.approx(1.49, abs=0.005)


# ----------------------------------------------------------------------------- tires
def test_magic_formula_values_by_hand_including_curvature():
    """F = D sin(C atan(Bx − E(Bx − atan Bx))) (spec §2.5), values worked out by hand for
    B = 10, C = 1.3, D = 1000 N: E = 0 and E = 0.5 (the curved branch)."""
    # E = 0, x = 0.1: sin(1.3 atan(1)) = sin(1.3 π/4) = 0.85264
    assert tires.magic_formula(0.1, 10.0, 1.3, 1000.0, 0.0) == pytest.approx(852.640, abs=1e-3)
    # E = 0.5, x = 0.1: atan(1 − 0.5 (1 − π/4)) = 0.728956, sin(1.3 · 0.728956) = 0.811899
    assert tires.magic_formula(0.1, 10.0, 1.3, 1000.0, 0.5) == pytest.approx(811.899, abs=1e-3)
    assert tires.magic_formula(0.05, 10.0, 1.3, 1000.0, 0.5) == pytest.approx(551.116, abs=1e-3)
    assert tires.magic_formula(0.3, 10.0, 1.3, 1000.0, 0.5) == pytest.approx(994.937, abs=1e-3)
    assert tires.magic_formula(-0.3, 10.0, 1.3, 1000.0, 0.5) == pytest.approx(-994.937, abs=1e-3)
    np.testing.assert_allclose(
        tires.magic_formula_np(np.array([0.05, 0.1, 0.3]), 10.0, 1.3, 1000.0, 0.5),
        [551.116, 811.899, 994.937],
        atol=1e-3,
    )
    # Peak at x = tan(π/2C)/B for E = 0, where F = D.
    x_pk = tires.magic_formula_peak_slip(10.0, 1.3)
    assert x_pk == pytest.approx(math.tan(math.pi / 2.6) / 10.0, rel=1e-12)
    assert tires.magic_formula(x_pk, 10.0, 1.3, 1000.0, 0.0) == pytest.approx(1000.0, rel=1e-12)
    # Stiffness factor: B C D equals the slip stiffness.
    assert tires.stiffness_factor(2.0e5, 1.3, 1.0, 3.0e4) == pytest.approx(2.0e5 / (1.3 * 3.0e4))


def test_friction_ellipse_scales_combined_slip_onto_mu_fz():
    """Eq. 9: inside the circle the pure-slip forces pass unchanged; outside both are scaled by
    the same factor onto √(F_x² + F_y²) = μ F_z."""
    Fz, mu = 30000.0, 0.8
    Bx, Cx, By, Cy = 12.0 / (1.65 * mu), 1.65, 8.0, 1.3
    D = mu * Fz
    # combined: κ = −0.1, α = 0.1 rad
    fx0 = D * math.sin(Cx * math.atan(Bx * -0.1))
    fy0 = D * math.sin(Cy * math.atan(By * 0.1))
    assert math.hypot(fx0, fy0) > D  # the case is really outside the circle
    fx, fy = tires.combined_forces(-0.1, 0.1, Fz, mu, Bx, Cx, 0.0, By, Cy, 0.0)
    assert math.hypot(fx, fy) == pytest.approx(D, rel=1e-12)
    assert fx / fy == pytest.approx(fx0 / fy0, rel=1e-12)
    assert fx < 0 < fy
    # small combined slip: inside, unchanged
    fx, fy = tires.combined_forces(-0.01, 0.005, Fz, mu, Bx, Cx, 0.0, By, Cy, 0.0)
    assert fx == pytest.approx(D * math.sin(Cx * math.atan(Bx * -0.01)), rel=1e-12)
    assert fy == pytest.approx(D * math.sin(Cy * math.atan(By * 0.005)), rel=1e-12)
    # elliptic (unequal semi-axes) and an unloaded wheel
    gx, gy = tires.friction_ellipse(3.0, 4.0, 2.0, 4.0)
    assert (gx / 2.0) ** 2 + (gy / 4.0) ** 2 == pytest.approx(1.0)
    assert gx / gy == pytest.approx(0.75)
    assert tires.friction_ellipse(3.0, 4.0, 0.0, 0.0) == (0.0, 0.0)
    assert tires.combined_forces(-0.1, 0.1, 0.0, mu, Bx, Cx, 0.0, By, Cy, 0.0) == (0.0, 0.0)


def test_plant_longitudinal_peak_is_mu_fz_and_combined_slip_saturates():
    """In the plant: a rear-left wheel at the peak slip tan(π/2C_x)/B_x carries F_x = −μ F_z with
    F_z the static rear load; with a rear slip angle too, the force sits on the circle."""
    kappa_pk = -math.tan(math.pi / (2 * 1.65)) / (12.0 / 1.65)
    omega = np.full(4, 30.0)
    omega[2] = 15.0 * (1 + kappa_pk) / 0.5  # (r_w ω − v_x)/v_x = κ (Eqs. 11-12)
    _, a = _deriv(_state(omega=omega))
    assert a[A["kappa_rl"]] == pytest.approx(kappa_pk, rel=1e-12)
    assert a[A["Fz_rl"]] == pytest.approx(FZ_REAR, rel=1e-12)
    assert a[A["Fx_rl"]] == pytest.approx(-FZ_REAR, rel=1e-9)
    assert a[A["Fx_fl"]] == 0.0 and a[A["Fy_rl"]] == 0.0
    # add a rear slip angle: δ_r = 0.15 rad, straight running, so α_r = 0.15
    _, a = _deriv(_state(omega=omega), u=(0.15, 0.0, 0.0))
    assert a[A["alpha_r"]] == pytest.approx(0.15, rel=1e-12)
    fx, fy, fz = a[A["Fx_rl"]], a[A["Fy_rl"]], a[A["Fz_rl"]]
    assert math.hypot(fx, fy) == pytest.approx(fz, rel=1e-9)  # μ = 1
    assert fx < 0 < fy


# ----------------------------------------------------------------------------- braking
@pytest.mark.parametrize("side", ["rl", "rr"])
def test_braked_rear_wheel_yaw_moment_sign_and_size(side):
    """A braked rear-left wheel (F_x < 0 at y = +t_w/2) yaws the truck left (ψ̈ > 0); rear-right
    yaws it right.  Size: M_z = (t_w/2)|F_x| into the spec's mass-matrix rows; the wheel slip
    κ = −0.05 gives F_x = μ F_z sin(C_x atan(B_x κ)) = −21169.3 N (by hand)."""
    i = {"rl": 2, "rr": 3}[side]
    omega = np.full(4, 30.0)
    omega[i] = 15.0 * 0.95 / 0.5
    T_b = 8000.0
    u = (0.0, T_b, 0.0) if side == "rl" else (0.0, 0.0, T_b)
    dx, a = _deriv(_state(omega=omega), u=u)
    fx = a[A["Fx_" + side]]
    assert fx == pytest.approx(-21169.26, abs=0.05)
    mz = (1.86 / 2) * abs(fx) * (1.0 if side == "rl" else -1.0)
    vy_dot, r_dot, p_dot = _spec_accelerations(P, 0.0, mz, _state())
    assert dx[5] == pytest.approx(r_dot, rel=1e-9)
    assert dx[1] == pytest.approx(vy_dot, rel=1e-9, abs=1e-12)
    assert dx[7] == pytest.approx(p_dot, rel=1e-9, abs=1e-12)
    assert np.sign(dx[5]) == (1.0 if side == "rl" else -1.0)
    assert abs(dx[5]) == pytest.approx(abs(mz) / P.I_zz, rel=0.1)  # dominated by I_zz
    # row 1 at φ = ψ̇ = 0: v̇_x = ΣF_x / m
    assert dx[0] == pytest.approx(fx / 14193.0, rel=1e-12)
    # wheel Eq. 5: J_w ω̇ = −r_w F_x − T_b tanh(ω/ε) − b_w ω (the brake acts on this wheel only)
    w = omega[i]
    assert dx[8 + i] == pytest.approx((-0.5 * fx - T_b * math.tanh(w / 2.0) - w) / 10.0, rel=1e-12)
    others = [j for j in range(4) if j != i]
    np.testing.assert_allclose(dx[8 + np.array(others)], -30.0 / 10.0, rtol=1e-12)


def test_coasting_truck_decelerates_at_the_wheel_resistance_rate():
    """No drive (v_set = 0), no brake, straight: the only resistance is the wheel viscous friction
    b_w ω (spec Eq. 5; no drag or rolling resistance in Eq. 1).  Each wheel's force
    F_x = −(J_w ω̇ + b_w ω)/r_w needs a slip κ_i = F_x / (k_x F_z,i) (k_x = 12, slope of the
    longitudinal Magic Formula at 0), so ω_i = v (1 + κ_i)/r_w and, to first order in κ,

        (m + 4 J_w/r_w²) v̇ = −(4 b_w / r_w²) v (1 − c v),  c = b_w/(k_x r_w²) · mean(1/F_z,i),

    a Bernoulli equation: v(t) = 1 / (c + (1/v0 − c) e^{a t}), a = 4 b_w / (r_w² m_eff).
    b_w = 50 N m s makes a = 0.0557 /s, measurable in 5 s (the slip term is 0.7 %, J_w 1.1 %)."""
    p = P.replace(b_w=50.0)
    a = 4 * 50.0 / (0.25 * (14193.0 + 4 * 10.0 / 0.25))
    c = 50.0 / (12.0 * 0.25) * 0.5 * (1 / FZ_FRONT + 1 / FZ_REAR)
    x = tm.rk4_batch(_state(), [0, 0, 0], [0, 0, 0, 0.0], p, 5.0)[0]
    assert x[0] == pytest.approx(1 / (c + (1 / 15.0 - c) * math.exp(a * 5.0)), rel=2e-4)
    assert x[8] * 0.5 == pytest.approx(x[0], rel=1e-2)  # still rolling
    assert x[3] == 0.0 and x[5] == 0.0  # straight
    # The driver's speed hold (spec §6; rear drive force m k_v (v_set − v_x), k_v = 1/s) balances
    # the same resistance at the default b_w = 1: m k_v (15 − v) = 4 b_w v / r_w².
    x = tm.rk4_batch(_state(), [0, 0, 0], [0, 0, 0, 15.0], P, 8.0)[0]
    assert x[0] == pytest.approx(15.0 * 14193.0 / (14193.0 + 16.0), abs=2e-4)


# ----------------------------------------------------------------------------- load transfer
def _turning_state():
    return _state(vy=-0.3, r=0.35, phi=0.06, p=0.2)


def test_ltr_eq14_with_roll_acceleration_on_a_constructed_state():
    """Eq. 14: LTR = 2 [b_φ φ̇ + k_φ φ + h_u m_u (a_y − h φ̈)] / (m g t_w), a_y = v̇_y + v_x ψ̇,
    with the accelerations from the model's own ẋ (independent of its aux outputs)."""
    x = _state(vy=-0.3, r=0.35, phi=0.1, p=0.3)  # rolled past its equilibrium: large φ̈
    d = (math.radians(5.0), 0.0, 0.0, 15.0)
    dx, a = _deriv(x, d=d)
    a_y = dx[1] + 15.0 * 0.35
    phi_dd = dx[7]
    ltr = (
        2
        * (200e3 * 0.3 + 1064e3 * 0.1 + 0.53 * M_U * (a_y - 1.15 * phi_dd))
        / (14193.0 * 9.81 * 1.86)
    )
    assert a[A["ltr_dynamic"]] == pytest.approx(ltr, rel=1e-10)
    assert a[A["a_y"]] == pytest.approx(a_y, rel=1e-12)
    # the roll-acceleration term matters at this state (dropping −hφ̈ moves LTR by > 1 %)
    no_roll_acc = 2 * (200e3 * 0.3 + 1064e3 * 0.1 + 0.53 * M_U * a_y) / (14193.0 * 9.81 * 1.86)
    assert abs(no_roll_acc - ltr) > 0.01 * abs(ltr)


def test_ltr_eq14_without_roll_acceleration_in_a_steady_turn():
    """In a steady turn (φ̈ = φ̇ = 0) Eq. 14 reduces to 2 (k_φ φ + h_u m_u a_y) / (m g t_w), and the
    force ratio of Eq. 13 from the loads agrees with it (the loads are built from it)."""
    x = tm.initial_state(15.0, P)
    d = [math.radians(2.0), 0.0, 0.0, 15.0]
    x = tm.rk4_batch(x, [0, 0, 0], d, P, 8.0)[0]
    dx, a = _deriv(x, d=d)
    assert abs(dx[7]) < 1e-4 and abs(x[7]) < 1e-4  # steady
    a_y = dx[1] + x[0] * x[5]
    ltr = 2 * (1064e3 * x[6] + 0.53 * M_U * a_y) / (14193.0 * 9.81 * 1.86)
    assert a[A["ltr_dynamic"]] == pytest.approx(ltr, rel=1e-3)
    assert a[A["ltr_force"]] == pytest.approx(ltr, rel=0.02)
    assert 0.2 < ltr < 1.0


def test_normal_loads_follow_the_documented_transfer():
    """Loads: static split ± LTR_load × static (spec §2.5 fallback) with LTR_load =
    2 (b_φ φ̇ + k_φ φ)/(m g t_w) + 2 h_u (m_u/m) (ΣF_y + F_w)/(m g t_w), ΣF_y at the static split
    (E = 0, no braking: exact); F_zR − F_zL = LTR_load · m g; a side lifts at |LTR_load| ≥ 1."""
    x = _turning_state()
    Fw = 1500.0
    dx, a = _deriv(x, d=(math.radians(5.0), Fw, 0.0, 15.0))
    mgt = 14193.0 * 9.81 * 1.86
    By_f = (582e3 / 2) / (1.3 * FZ_FRONT)
    By_r = (783e3 / 2) / (1.3 * FZ_REAR)
    af = math.radians(5.0) - math.atan((-0.3 + 1.95 * 0.35) / 15.0)  # Eq. 10
    ar = -math.atan((-0.3 - 1.54 * 0.35) / 15.0)
    assert a[A["alpha_f"]] == pytest.approx(af, rel=1e-12)
    assert a[A["alpha_r"]] == pytest.approx(ar, rel=1e-12)
    sfy = 2 * FZ_FRONT * math.sin(1.3 * math.atan(By_f * af)) + 2 * FZ_REAR * math.sin(
        1.3 * math.atan(By_r * ar)
    )
    ltr = 2 * (200e3 * 0.2 + 1064e3 * 0.06) / mgt + 2 * 0.53 * (M_U / 14193.0) * (sfy + Fw) / mgt
    assert a[A["ltr_load"]] == pytest.approx(ltr, rel=1e-10)
    fz = a[0:4]
    np.testing.assert_allclose(
        fz, [FZ_FRONT * (1 - ltr), FZ_FRONT * (1 + ltr), FZ_REAR * (1 - ltr), FZ_REAR * (1 + ltr)]
    )
    assert (fz[1] + fz[3]) - (fz[0] + fz[2]) == pytest.approx(ltr * 14193.0 * 9.81, rel=1e-10)
    assert a[A["Fy_fl"]] + a[A["Fy_fr"]] + a[A["Fy_rl"]] + a[A["Fy_rr"]] == pytest.approx(sfy)
    # beyond the threshold the inner side carries nothing
    _, a = _deriv(_state(vy=-0.3, r=0.35, phi=0.2, p=0.5), d=(math.radians(5.0), 0.0, 0.0, 15.0))
    assert a[A["ltr_load"]] > 1.0 and a[A["Fz_fl"]] == 0.0 and a[A["Fz_rl"]] == 0.0
    assert a[A["ltr_force"]] == 1.0


def test_curved_tire_branch_evaluates_forces_at_the_suspension_split():
    """E_y ≠ 0 (spec §2.5 fallback allows any E): the first pass takes ΣF_y at the
    suspension-only load split, then the loads at the resulting LTR; forces follow the curved
    Magic Formula at those loads."""
    p = P.replace(E_y=0.4)
    x = _turning_state()
    d = (math.radians(5.0), 0.0, 0.0, 15.0)
    _, a = _deriv(x, d=d, p=p)
    mgt = 14193.0 * 9.81 * 1.86
    By_f = (582e3 / 2) / (1.3 * FZ_FRONT)
    By_r = (783e3 / 2) / (1.3 * FZ_REAR)
    af, ar = a[A["alpha_f"]], a[A["alpha_r"]]

    def mf(alpha, B, fz):
        bx = B * alpha
        return fz * math.sin(1.3 * math.atan(bx - 0.4 * (bx - math.atan(bx))))

    l_s = 2 * (200e3 * 0.2 + 1064e3 * 0.06) / mgt

    def loads(ltr):
        return [
            FZ_FRONT * (1 - ltr),
            FZ_FRONT * (1 + ltr),
            FZ_REAR * (1 - ltr),
            FZ_REAR * (1 + ltr),
        ]

    Bs = [By_f, By_f, By_r, By_r]
    als = [af, af, ar, ar]
    sfy1 = sum(mf(al, B, fz) for al, B, fz in zip(als, Bs, loads(l_s), strict=True))
    ltr = l_s + 2 * 0.53 * (M_U / 14193.0) * sfy1 / mgt
    assert a[A["ltr_load"]] == pytest.approx(ltr, rel=1e-10)
    fy = [mf(al, B, fz) for al, B, fz in zip(als, Bs, loads(ltr), strict=True)]
    np.testing.assert_allclose(a[8:12], fy, rtol=1e-10)


def test_slip_angles_and_slip_ratios_follow_eqs_10_to_12():
    x = _state(vx=12.0, vy=0.4, r=-0.2, omega=np.array([25.0, 24.0, 22.0, 26.0]))
    _, a = _deriv(x, u=(0.03, 0, 0), d=(0.02, 0, 0, 0))
    assert a[A["alpha_f"]] == pytest.approx(0.02 - math.atan((0.4 - 1.95 * 0.2) / 12.0))
    assert a[A["alpha_r"]] == pytest.approx(0.03 - math.atan((0.4 + 1.54 * 0.2) / 12.0))
    # braking (r_w ω < v_x): r_w ω / v_x − 1; driving (r_w ω > v_x): 1 − v_x / (r_w ω)
    assert a[A["kappa_fl"]] == pytest.approx(1.0 - 12.0 / 12.5)
    assert a[A["kappa_rl"]] == pytest.approx(11.0 / 12.0 - 1.0)
    assert a[A["kappa_rr"]] == pytest.approx(1.0 - 12.0 / 13.0)


def test_kinematics_and_wind_by_hand():
    """Ẋ = v_x cos ψ − v_y sin ψ, Ẏ = v_x sin ψ + v_y cos ψ (spec §2.3); F_w = ½ ρ C A v|v|,
    M_w = F_w e_w (spec §2.6 fallback): 10 m/s gives 0.5 · 1.225 · 1 · 20 · 100 = 1225 N."""
    x = _state(vy=0.5)
    x[4] = 0.3
    dx, _ = _deriv(x)
    assert dx[2] == pytest.approx(15.0 * math.cos(0.3) - 0.5 * math.sin(0.3))
    assert dx[3] == pytest.approx(15.0 * math.sin(0.3) + 0.5 * math.cos(0.3))
    Fw, Mw = tm.wind_force_moment(10.0, P)
    assert (Fw, Mw) == pytest.approx((1225.0, 612.5))
    assert tm.wind_force_moment(-10.0, P)[0] == pytest.approx(-1225.0)
    # the wind enters rows 2 and 3 (lateral force and yaw moment) as the spec's mass matrix says
    dx, _ = _deriv(_state(), d=(0.0, Fw, Mw, 0.0))
    np.testing.assert_allclose(
        [dx[1], dx[5], dx[7]], _spec_accelerations(P, 0.0, 0.0, _state(), Fw, Mw), rtol=1e-9
    )


def test_full_mass_matrix_rows_on_a_general_state():
    """Rows 1-4 of spec §2.2 on a general moving, rolling, yawing state: the tire forces from the
    model's aux outputs, every inertial and gyroscopic term from the spec's equations."""
    x = _turning_state()
    x[8:12] = [29.0, 31.0, 28.0, 30.5]
    d = (math.radians(4.0), 800.0, 400.0, 15.0)
    dx, a = _deriv(x, u=(0.02, 3000.0, 0.0), d=d)
    fx, fy = a[4:8], a[8:12]
    m_tire = (1.86 / 2) * (-fx[0] + fx[1] - fx[2] + fx[3]) + 1.95 * (fy[0] + fy[1])
    m_tire -= 1.54 * (fy[2] + fy[3])
    vy_dot, r_dot, p_dot = _spec_accelerations(P, fy.sum(), m_tire, x, 800.0, 400.0)
    np.testing.assert_allclose([dx[1], dx[5], dx[7]], [vy_dot, r_dot, p_dot], rtol=1e-9)
    m1 = 706.0 * 1.95 - 1000.0 * 1.54
    msh = 12487.0 * 1.15
    vx_dot = (
        fx.sum() + 14193.0 * -0.3 * 0.35 - 2 * msh * 0.2 * 0.35 + m1 * 0.35**2 - msh * 0.06 * r_dot
    ) / 14193.0
    assert dx[0] == pytest.approx(vx_dot, rel=1e-9)
    assert dx[4] == 0.35 and dx[6] == 0.2


# ----------------------------------------------------------------------------- less common paths
def test_slip_ratio_denominator_uses_magnitudes_when_reversing():
    """Eqs. 11-12 unified as (r_w ω − v_x) / max(|v_x|, |r_w ω|, v_min) (A22): reversing at
    5 m/s with the wheels turning backwards."""
    x = _state(vx=-5.0, omega=np.array([-10.0, -8.0, -14.0, -10.0]))
    _, a = _deriv(x)
    assert a[A["kappa_fl"]] == pytest.approx(0.0, abs=1e-15)
    assert a[A["kappa_fr"]] == pytest.approx((-4.0 + 5.0) / 5.0)
    assert a[A["kappa_rl"]] == pytest.approx((-7.0 + 5.0) / 7.0)
    # standstill: the v_min = 1 m/s guard
    _, a = _deriv(_state(vx=0.0, omega=np.array([0.0, 1.0, 0.0, 0.0])))
    assert a[A["kappa_fr"]] == pytest.approx(0.5 / 1.0)


def test_ltr_with_the_sprung_mass_option():
    """A4: ``ltr_mass_sprung = 1`` puts m_s (12 487 kg) in Eq. 14 instead of m_u."""
    p = P.replace(ltr_mass_sprung=1.0)
    x = _state(vy=-0.3, r=0.35, phi=0.1, p=0.3)
    dx, a = _deriv(x, d=(math.radians(5.0), 0.0, 0.0, 15.0), p=p)
    a_y = dx[1] + 15.0 * 0.35
    ltr = (
        2
        * (200e3 * 0.3 + 1064e3 * 0.1 + 0.53 * 12487.0 * (a_y - 1.15 * dx[7]))
        / (14193.0 * 9.81 * 1.86)
    )
    assert a[A["ltr_dynamic"]] == pytest.approx(ltr, rel=1e-10)


def test_braking_does_not_change_the_first_pass_lateral_force():
    """With E = 0 the load loop's first pass takes ΣF_y of the pure-slip tires at the static
    split, braked or not (the documented approximation); the friction ellipse only enters the
    forces at the final loads."""
    x = _turning_state()
    x[10] = 15.0 * 0.85 / 0.5  # rear-left braked to κ = −0.15: outside the friction circle
    d = (math.radians(5.0), 0.0, 0.0, 15.0)
    _, a_free = _deriv(_turning_state(), d=d)
    _, a_brk = _deriv(x, u=(0.0, 8000.0, 0.0), d=d)
    assert a_brk[A["ltr_load"]] == pytest.approx(a_free[A["ltr_load"]], rel=1e-12)
    assert abs(a_brk[A["Fy_rl"]]) < abs(a_free[A["Fy_rl"]])  # the ellipse takes lateral force


def test_wheel_brake_fades_below_the_smoothing_speed():
    """Eq. 5 with T_b tanh(ω/ε), ε = 2 rad/s: at ω = 1.5 rad/s only tanh(0.75) of T_b acts."""
    omega = np.full(4, 30.0)
    omega[3] = 1.5
    dx, a = _deriv(_state(omega=omega), u=(0.0, 0.0, 5000.0))
    fx = a[A["Fx_rr"]]
    assert dx[11] == pytest.approx((-0.5 * fx - 5000.0 * math.tanh(0.75) - 1.5) / 10.0, rel=1e-12)


def test_aux_outputs_are_the_accelerations_and_the_force_ratio():
    x = _turning_state()
    dx, a = _deriv(x, u=(0.02, 0.0, 0.0), d=(math.radians(5.0), 500.0, 200.0, 15.0))
    assert a[A["roll_acc"]] == dx[7] and a[A["yaw_acc"]] == dx[5]
    fz = a[0:4]
    assert a[A["ltr_force"]] == pytest.approx((fz[1] + fz[3] - fz[0] - fz[2]) / fz.sum())


def test_rk4_converges_at_fourth_order():
    """Halving the step of classical RK4 divides the error by ~2⁴ = 16 (a first- or
    second-order scheme: 2 or 4), measured against a 1/32-step solution on a turning state.
    J_w = 1000 kg m² slows the stiff wheel modes so that 10-20 ms steps are stable and the
    body modes' truncation error stands well above round-off."""
    p = P.replace(J_w=1000.0)
    x0 = _state(vy=-0.3, r=0.35, phi=0.06, p=0.2)
    u, d = [0.02, 0.0, 0.0], [math.radians(5.0), 500.0, 200.0, 15.0]
    ref = tm.rk4_batch(x0, u, d, p, 0.4, 0.01 / 32)[0]
    e1 = np.max(np.abs(tm.rk4_batch(x0, u, d, p, 0.4, 0.02)[0] - ref)[[1, 5, 6, 7]])
    e2 = np.max(np.abs(tm.rk4_batch(x0, u, d, p, 0.4, 0.01)[0] - ref)[[1, 5, 6, 7]])
    assert 10.0 < e1 / e2 < 24.0, e1 / e2


def test_tire_helpers_reject_impossible_inputs():
    with pytest.raises(ValueError, match="1 < C < 2"):
        tires.magic_formula_peak_slip(10.0, 2.5)
    with pytest.raises(ValueError, match="positive"):
        tires.stiffness_factor(1e5, 1.3, 1.0, 0.0)
    assert tires.stiffness_factor(0.5, 1.25, 0.8, 0.5) == pytest.approx(1.0)  # small is valid

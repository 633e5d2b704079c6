"""Linear model (4), ZOH (10), LQ design and the §2.6 constraint set of LateralTracking-v0.

Expected numbers are the spec's (specs/lateral-tracking.md §2.3, §2.4, §2.5, §3.1, §10), which
reproduce the paper's printed K and P.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehgym.baselines.lateral_lqr import PAPER_Q, PAPER_R, lqr_design, paper_lqr
from vehgym.models.lateral_linear import continuous_matrices, lateral_linear_model, zoh
from vehgym.models.lateral_params import (
    PAPER_DT,
    PAPER_SPEED,
    STATE_NAMES,
    LateralConstraints,
    LateralParams,
)

# spec §2.3, implementation order, 75 km/h
A_SPEC = np.array(
    [
        [0, -1, 20.83333, 0, 0],
        [0, -6.053678, 0, -20.83542, 69.56562],
        [0, 0, 0, -1, 0],
        [0, -1.034069e-3, 0, -6.597607, 46.07426],
        [0, 0, 0, 0, 0],
    ]
)
# spec §2.4
AD_SPEC = np.array(
    [
        [1, -2.320015e-2, 5.208333e-1, -3.030664e-4, -2.077143e-2],
        [0, 8.595595e-1, 0, -4.446997e-1, 1.343771e0],
        [0, 2.910174e-7, 1, -2.304713e-2, -1.363803e-2],
        [0, -2.207060e-5, 0, 8.479502e-1, 1.061859e0],
        [0, 0, 0, 0, 1],
    ]
)
BD_SPEC = np.array([-1.7496e-4, 1.837153e-2, -1.1520e-4, 1.363803e-2, 2.5e-2])
ED_SPEC = np.array([1.356337e-1, 0, 5.208333e-1, 0, 0])
# spec §3.1 (printed, 10^4 x 4 decimals) and printed K
P_PRINTED = 1e4 * np.array(
    [
        [0.0588, -0.0057, 0.2098, -0.0040, -0.0360],
        [-0.0057, 0.0011, -0.0273, 0.0001, 0.0050],
        [0.2098, -0.0273, 1.1977, -0.0358, -0.2660],
        [-0.0040, 0.0001, -0.0358, 0.0036, 0.0145],
        [-0.0360, 0.0050, -0.2660, 0.0145, 0.1311],
    ]
)
K_PRINTED = np.array([3.6538, -0.5135, 27.9792, -1.5585, -14.6065])


def test_state_order_is_the_papers_printed_order() -> None:
    assert STATE_NAMES == ("e_y", "v_y", "e_psi", "yaw_rate", "delta")


def test_continuous_matrices_match_spec() -> None:
    A, B, E = continuous_matrices(LateralParams(), PAPER_SPEED)
    np.testing.assert_allclose(A, A_SPEC, rtol=2e-6, atol=1e-9)
    np.testing.assert_array_equal(B.ravel(), [0, 0, 0, 0, 1])
    np.testing.assert_allclose(E.ravel(), [0, 0, PAPER_SPEED, 0, 0])
    ev = np.sort(np.linalg.eigvals(A).real)
    np.testing.assert_allclose(ev, [-6.6347, -6.0166, 0, 0, 0], atol=1e-4)


def test_zoh_matches_spec() -> None:
    d = lateral_linear_model(LateralParams(), PAPER_SPEED).discretize(PAPER_DT)
    np.testing.assert_allclose(d.A, AD_SPEC, rtol=5e-6, atol=1e-12)
    np.testing.assert_allclose(d.B.ravel(), BD_SPEC, rtol=5e-5, atol=1e-12)
    np.testing.assert_allclose(d.E.ravel(), ED_SPEC, rtol=5e-6, atol=1e-12)


def test_zoh_is_exact_against_fine_integration() -> None:
    """Independent check of the ZOH: integrate ẋ = Ax + Bu + Ew with held u, w by fine RK4."""
    A, B, E = continuous_matrices(LateralParams(), 30.0)
    Ad, Bd, Ed = zoh(A, B, E, 0.05)
    x0 = np.array([0.1, -0.2, 0.03, 0.05, 0.01])
    u, w = 0.04, 0.002
    x = x0.copy()
    h = 0.05 / 2000

    def f(z: np.ndarray) -> np.ndarray:
        return A @ z + B[:, 0] * u + E[:, 0] * w

    for _ in range(2000):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(Ad @ x0 + Bd[:, 0] * u + Ed[:, 0] * w, x, rtol=1e-10, atol=1e-13)


def test_lqr_reproduces_printed_K_and_P() -> None:
    K, P, _ = paper_lqr()
    np.testing.assert_allclose(K.ravel(), K_PRINTED, atol=0.5e-4)
    # printed P is 10^4 x (4 decimals): absolute resolution 0.5
    np.testing.assert_allclose(P, P_PRINTED, atol=0.5)
    # full-precision values of spec §3.1
    np.testing.assert_allclose(
        np.diag(P), [588.1011, 10.73697, 11976.83, 35.61933, 1311.450], rtol=1e-6
    )


def test_lqr_closed_loop_eigenvalues_match_spec() -> None:
    K, _, d = paper_lqr()
    ev = np.linalg.eigvals(d.A + d.B @ K)
    np.testing.assert_allclose(np.sort(np.abs(ev)), [0.791, 0.836, 0.836, 0.938, 0.938], atol=6e-4)


def test_factor_two_reading_does_not_reproduce_K() -> None:
    """Spec A3: with the printed factor 2 (i.e. doubled stiffnesses) K differs from the print."""
    p2 = LateralParams().replace(C_f=2 * 150540.0, C_r=2 * 122380.0)
    d = lateral_linear_model(p2, PAPER_SPEED).discretize(PAPER_DT)
    K, P = lqr_design(d, PAPER_Q, PAPER_R)
    np.testing.assert_allclose(K.ravel(), [3.596, -0.2983, 21.8445, -0.8862, -15.641], atol=2e-3)
    assert abs(P[2, 2] - 5788) < 2


def test_steady_state_per_unit_curvature() -> None:
    """Spec §2.5: ψ̇ = 20.833 γ, δ = 2.982 γ, v_y = −37.43 γ, e_ψ = −1.797 γ at 75 km/h."""
    xs = lateral_linear_model(LateralParams(), PAPER_SPEED).steady_state(1.0)
    np.testing.assert_allclose(xs, [0, -37.43, -1.797, 20.833, 2.982], atol=6e-3)


def test_constraints_at_paper_speed() -> None:
    c = LateralConstraints.from_params(LateralParams(), PAPER_SPEED)
    np.testing.assert_allclose(
        c.x_max, [0.2, 0.4, math.radians(5), 3 / PAPER_SPEED, math.radians(2.5)]
    )
    assert c.yaw_rate_max == pytest.approx(0.144)
    assert c.u_max == 0.05
    H, h = c.state_polytope()
    assert np.all(H @ (0.99 * c.x_max) <= h)
    assert np.any(H @ (1.01 * c.x_max) > h)


def test_speed_and_friction_dependent_bounds() -> None:
    p = LateralParams()
    c = LateralConstraints.from_params(p, 30.0)
    assert c.yaw_rate_max == pytest.approx(3.0 / 30.0)
    ice = LateralConstraints.from_params(p.replace(mu=0.2), 30.0)
    assert ice.a_y_max == pytest.approx(0.8 * 0.2 * 9.81)
    assert ice.yaw_rate_max == pytest.approx(0.8 * 0.2 * 9.81 / 30.0)


def test_lqr_changes_with_speed() -> None:
    K75, _, _ = paper_lqr(v_x=PAPER_SPEED)
    K100, _, _ = paper_lqr(v_x=100 / 3.6)
    assert np.max(np.abs(K75 - K100)) > 0.1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"m": -1.0}, "m must be > 0"),
        ({"C_f": float("nan")}, "finite"),
        ({"C_tire": 2.5}, "C_tire"),
        ({"bogus": 1.0}, "unknown lateral parameter"),
    ],
)
def test_params_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LateralParams().replace(**kwargs)


def test_constraints_validation() -> None:
    with pytest.raises(ValueError, match="v_x"):
        LateralConstraints.from_params(LateralParams(), 0.0)
    with pytest.raises(ValueError, match="e_y_max"):
        LateralConstraints.from_params(LateralParams(), 20.0, e_y_max=-0.1)
    with pytest.raises(ValueError, match="yaw_rate_max"):
        LateralConstraints(v_x=20.0, yaw_rate_max=0.5)

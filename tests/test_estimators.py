"""Steady-state Kalman filter of an augmented disturbance model (vehgym.control.estimators)."""

import numpy as np
import pytest

from vehgym.control.estimators import SteadyStateKalman


def _double_integrator(Ts=0.1):
    A = np.array([[1.0, Ts], [0.0, 1.0]])
    B = np.array([[0.5 * Ts * Ts], [Ts]])
    return A, B


def test_gain_equals_the_converged_riccati_recursion():
    """Independent check of the DARE: iterate the Kalman covariance recursion to convergence."""
    A, B = _double_integrator()
    C = np.array([[1.0, 0.0]])
    Bw = B.copy()  # input disturbance (a constant force)
    kf = SteadyStateKalman(A, B, C, Bw=Bw, Q_x=[1e-4, 1e-4], Q_w=1e-3, R=1e-2)
    Aa = np.block([[A, Bw], [np.zeros((1, 2)), np.eye(1)]])
    Ca = np.hstack([C, np.zeros((1, 1))])
    Q = np.diag([1e-4, 1e-4, 1e-3])
    P = np.eye(3)
    for _ in range(5000):  # a-priori covariance: P+ = A (P - P C' S^-1 C P) A' + Q
        S = Ca @ P @ Ca.T + 1e-2
        P = Aa @ (P - P @ Ca.T @ np.linalg.solve(S, Ca @ P)) @ Aa.T + Q
    L = P @ Ca.T @ np.linalg.inv(Ca @ P @ Ca.T + 1e-2)
    np.testing.assert_allclose(kf.L, L, rtol=1e-8, atol=1e-12)
    assert kf.error_dynamics_radius < 1.0


def test_constant_input_disturbance_is_estimated_exactly():
    """A constant unknown force on a double integrator: the estimate converges to it and the
    state estimate to the true state (position measured only)."""
    A, B = _double_integrator()
    C = np.array([[1.0, 0.0]])
    kf = SteadyStateKalman(A, B, C, Bw=B, Q_x=1e-6, Q_w=1e-2, R=1e-4)
    x = np.array([0.3, -0.1])
    w_true = 0.7
    kf.reset()
    for k in range(400):
        u = np.array([np.sin(0.05 * k)])
        xh, wh = kf.update(C @ x)
        if k >= 300:  # after the transient: the filtered state is the true one
            np.testing.assert_allclose(xh, x, atol=1e-6)
        kf.predict(u)
        x = A @ x + B @ (u + w_true)
    assert wh[0] == pytest.approx(w_true, abs=1e-6)


def test_measured_input_enters_the_time_update():
    A, B = _double_integrator()
    Bm = np.array([[0.0], [1.0]])
    kf = SteadyStateKalman(A, B, np.eye(2), Bw=B, Bm=Bm)
    kf.reset(x0=[0.0, 0.0])
    kf.predict([0.0], [2.0])
    np.testing.assert_allclose(kf.x_hat, Bm[:, 0] * 2.0)
    with pytest.raises(ValueError, match="measured input"):
        kf.predict([0.0])


def test_undetectable_disturbance_model_is_rejected():
    """An input and an output disturbance on a measured position cannot be told apart at
    steady state when only that output is measured (rank test, Pannocchia & Rawlings 2003)."""
    A = np.array([[0.9]])
    B = np.array([[1.0]])
    C = np.array([[1.0]])
    with pytest.raises(ValueError, match="not detectable"):
        SteadyStateKalman(A, B, C, Bw=[[0.1, 0.0]], Cw=[[0.0, 1.0]])
    with pytest.raises(ValueError, match="positive definite"):
        SteadyStateKalman(A, B, C, Bw=[[1.0]], R=0.0)
    kf = SteadyStateKalman(A, B, C, Bw=[[1.0]])
    with pytest.raises(ValueError, match="finite"):
        kf.update([np.nan])

"""Best achievable emergency stop of the quarter car: a proved lower bound and an optimal control.

The env's ``ideal_distance`` (v0² − u_stop²)/(2 μ_max g) assumes the peak friction from t = 0.
No brake reaches it: the slip starts at 0 and the torque can only rise through the actuator
(lag τ, rate limit R, spec §8.1 and :class:`~vehgym.models.wheel_slip.BrakeActuatorParams`).
This module computes, for a known single surface, two numbers that bracket the best any
controller can do:

* :func:`stopping_distance_lower_bound` — a **proved lower bound** on the stopping distance
  over *every* brake-torque signal the actuator can produce (continuous time, any controller,
  told the road).  Comparison principle:

  1. the actuator ODE ``dT/dt = clip((c − T)/τ, −R, R)`` is monotone in the command, so every
     admissible torque satisfies ``T(t) ≤ T_full(t)``, the response to the full command from
     T(0) = 0 (closed form, :func:`~vehgym.models.wheel_slip.actuator_torque`);
  2. the vehicle deceleration is μ(λ) g ≤ μ_max g, so ``u(t) ∈ [u_lb(t), v0]`` with
     ``u_lb = v0 − μ_max g t``;
  3. the slip obeys spec Eq. 2.2.6, ``dλ/dt = B(λ, T)/u`` with
     ``B = −((1 − λ)/m_c + R_e²/I_w) F_z μ(λ) + R_e T / I_w`` increasing in T; hence
     ``dλ/dt ≤ F(t, λ) = B(λ, T_full)/u_lb`` where B ≥ 0 and ``B/v0`` where B < 0, and λ(t) ≤
     Λ(t), the solution of ``Λ' = F(t, Λ)``, Λ(0) = 0;
  4. μ rises up to λ* (the model is concave), so ``μ(λ(t)) ≤ M(t) = μ(min(Λ(t), λ*))``; the
     vehicle decelerating at g M(t) is never slower than the real one, so the distance it
     needs to reach u_stop is a lower bound.

  The bound is integrated by ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-10), independent of
  the env's compiled RK4 kernel.  It is tight: the known-surface reference (exact cancellation
  told the road and its peak) stops within 0.001-0.13 % of it on the four surfaces from 20 m/s
  (``tests/test_wheel_slip_abs.py``).

* :func:`optimal_stop` — a **direct optimal-control solve** on the env's own plant (the compiled
  quarter-car kernel, zero-order-hold command every control period): single shooting over the
  whole stop, every period's command a decision variable in [0, T_max], objective the env's
  stopping distance (interpolated to u = u_stop exactly as the env does), exact forward-difference
  gradients from the stored trajectory (one re-simulation from period k onward per variable),
  ``scipy.optimize.minimize(method="L-BFGS-B")`` with box bounds.  Its distance is achievable
  (the env replays the sequence, ``tests/test_wheel_slip_abs.py``), so

      lower bound ≤ best achievable ≤ optimal_stop ≤ any controller.

Units: SI (m, s, N m); ratios are to the env's ideal bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from vehgym.models import burckhardt as bk
from vehgym.models import wheel_slip as wsm
from vehgym.models.burckhardt import BurckhardtParams

__all__ = ["StopBound", "ideal_stopping_distance", "stopping_distance_lower_bound", "optimal_stop"]


@dataclass(frozen=True)
class StopBound:
    """A stopping distance (m) and its ratio to the ideal bound; ``commands`` (N m per period)
    and ``iterations`` for :func:`optimal_stop`."""

    distance: float
    ideal: float
    commands: np.ndarray | None = None
    iterations: int = 0

    @property
    def ratio(self) -> float:
        return self.distance / self.ideal


def ideal_stopping_distance(surface: BurckhardtParams, v0: float, u_stop: float, g: float) -> float:
    """(v0² − u_stop²) / (2 μ_max g), m: the env's ``ideal_distance`` on one surface."""
    return (v0**2 - u_stop**2) / (2.0 * float(bk.peak_mu(surface)) * g)


def stopping_distance_lower_bound(
    surface: BurckhardtParams,
    v0: float = 20.0,
    u_stop: float = 2.0,
    params: wsm.QuarterCarParams | None = None,
) -> StopBound:
    """Proved lower bound on the quarter car's stopping distance (see the module docstring).

    Starts free rolling at ``v0`` (m/s) with zero brake torque, like the env's reset.
    """
    p = params or wsm.QuarterCarParams()
    act = p.actuator
    m_c, g, R_e, I_w = p.m_c, p.g, p.R_e, p.I_w
    F_z = m_c * g
    lam_s = float(bk.peak_slip(surface))
    mu_max = float(bk.peak_mu(surface))
    c1, c2, c3 = surface.c1, surface.c2, surface.c3

    def mu(lam: float) -> float:
        lam = min(max(lam, 0.0), 1.0)
        return c1 * (1.0 - math.exp(-c2 * lam)) - c3 * lam

    def rhs(t: float, y: np.ndarray) -> list[float]:
        lam, u = float(y[0]), float(y[1])
        T = float(wsm.actuator_torque(0.0, act.torque_max, t, act))
        u_lb = max(v0 - mu_max * g * t, u_stop)  # the real u stays above it until u_stop
        lc = min(max(lam, 0.0), 1.0)
        B = -((1.0 - lc) / m_c + R_e**2 / I_w) * F_z * mu(lc) + R_e * T / I_w
        M = mu_max if lam >= lam_s else mu(lam)
        return [B / u_lb if B >= 0.0 else B / v0, -g * M, u]

    def stopped(t: float, y: np.ndarray) -> float:
        return float(y[1]) - u_stop

    stopped.terminal = True  # type: ignore[attr-defined]
    # max_step: the actuator's ramp/exponential kink at t1 must not be stepped over blindly.
    sol = solve_ivp(
        rhs,
        (0.0, 10.0 * v0 / (mu_max * g)),
        [0.0, v0, 0.0],
        events=stopped,
        rtol=1e-10,
        atol=1e-12,
        max_step=2e-3,
    )
    t_ev, y_ev = sol.t_events, sol.y_events
    if t_ev is None or y_ev is None or not t_ev[0].size:
        raise RuntimeError("stopping_distance_lower_bound: the bound vehicle did not stop")
    return StopBound(float(y_ev[0][0][2]), ideal_stopping_distance(surface, v0, u_stop, g))


@numba.njit(cache=True)
def _distance_from(x, cmds, k0, dt, n_sub, p, u_stop, tail_decel):
    """Stopping distance applying cmds[k0:] from state x at period k0 (env interpolation)."""
    K = cmds.shape[0]
    cur = x.copy()
    nxt = np.empty(4)
    for k in range(k0, K):
        wsm._qc_step_into(cur, cmds[k], dt, n_sub, p, nxt)
        if nxt[0] < u_stop:
            du = cur[0] - nxt[0]
            frac = (cur[0] - u_stop) / du if du > 0 else 1.0
            frac = min(max(frac, 0.0), 1.0)
            return cur[3] + frac * (nxt[3] - cur[3])
        cur[:] = nxt
    # not stopped within the horizon: the rest at the ideal deceleration (keeps it smooth)
    return cur[3] + (cur[0] ** 2 - u_stop**2) / (2.0 * tail_decel)


@numba.njit(cache=True)
def _distance_and_gradient(cmds, x0, dt, n_sub, p, u_stop, tail_decel, h):
    """Distance and its forward-difference gradient w.r.t. every command (N m)."""
    K = cmds.shape[0]
    traj = np.empty((K + 1, 4))
    traj[0] = x0
    for k in range(K):
        wsm._qc_step_into(traj[k], cmds[k], dt, n_sub, p, traj[k + 1])
    f0 = _distance_from(x0, cmds, 0, dt, n_sub, p, u_stop, tail_decel)
    grad = np.zeros(K)
    c = cmds.copy()
    for k in range(K):
        if traj[k, 0] < u_stop:
            break  # commands after the stop do not matter
        c[k] = cmds[k] + h
        grad[k] = (_distance_from(traj[k], c, k, dt, n_sub, p, u_stop, tail_decel) - f0) / h
        c[k] = cmds[k]
    return f0, grad


def optimal_stop(
    surface: BurckhardtParams,
    v0: float = 20.0,
    u_stop: float = 2.0,
    params: wsm.QuarterCarParams | None = None,
    dt: float = wsm.DEFAULT_DT_CONTROL,
    n_substeps: int = wsm.DEFAULT_N_SUBSTEPS,
    initial: np.ndarray | None = None,
    maxiter: int = 400,
) -> StopBound:
    """Minimum stopping distance over zero-order-hold command sequences (direct shooting).

    ``initial``: starting commands (N m per period; default: full torque for the time the
    actuator needs to reach the peak-friction torque, then that torque).  The horizon is
    1.3× the ideal stopping time plus 0.5 s.
    """
    p = params or wsm.QuarterCarParams()
    Tmax = p.actuator.torque_max
    mu_max = float(bk.peak_mu(surface))
    K = int(math.ceil((1.3 * (v0 - u_stop) / (mu_max * p.g) + 0.5) / dt))
    if initial is None:
        T_hold = float(wsm.equilibrium_torque(float(bk.peak_slip(surface)), p, surface))
        initial = np.full(K, T_hold)
        initial[: int(0.08 / dt)] = Tmax
    x0 = np.ascontiguousarray(wsm.quarter_car_initial_state(v0, p), dtype=np.float64)
    c0 = np.zeros(K)
    c0[: min(K, len(initial))] = np.asarray(initial, dtype=float)[:K]
    pk = wsm.pack_quarter_car(p, surface)
    tail = mu_max * p.g

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        f, g = _distance_and_gradient(
            np.ascontiguousarray(z * Tmax), x0, dt, int(n_substeps), pk, u_stop, tail, 1e-3
        )
        return f, g * Tmax

    res = minimize(
        fun,
        np.clip(c0 / Tmax, 0.0, 1.0),
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, 1.0)] * K,
        options={"maxiter": maxiter, "ftol": 1e-13, "gtol": 1e-10},
    )
    cmds = np.asarray(res.x) * Tmax
    d = float(_distance_from(x0, np.ascontiguousarray(cmds), 0, dt, n_substeps, pk, u_stop, tail))
    return StopBound(d, ideal_stopping_distance(surface, v0, u_stop, p.g), cmds, int(res.nit))

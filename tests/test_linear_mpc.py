"""Tests for vehgym.baselines.linear_mpc.

The reference solutions are built independently of the controller's condensing code: the
predictions come from forward-simulating the model step by step (u held after Hc), and the
optimisation is done with numpy least squares or scipy's SLSQP on those predictions.
"""

from __future__ import annotations

import dataclasses
from array import array

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize

from vehgym.baselines.linear_mpc import (
    BIG_BOUND,
    LinearModel,
    LinearMPC,
    MPCConfig,
    _QPResult,
    discretize,
)

BACKENDS = ("osqp", "daqp")


# ------------------------------------------------------------------------------- helpers
def random_model(rng: np.random.Generator, nx=4, nu=2, ny=2, nd=1, affine=True) -> LinearModel:
    """Random stable discrete model (spectral radius 0.95) with disturbance and offset."""
    A = rng.standard_normal((nx, nx))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))
    return LinearModel(
        A=A,
        B=rng.standard_normal((nx, nu)),
        C=rng.standard_normal((ny, nx)),
        Bd=rng.standard_normal((nx, nd)) if nd else None,
        Dd=0.3 * rng.standard_normal((ny, nd)) if nd else None,
        e=0.1 * rng.standard_normal(nx) if affine else None,
    )


def simulate(model: LinearModel, x0, u_prev, dU, D, Hp) -> tuple[np.ndarray, np.ndarray]:
    """Forward-simulate y[1..Hp] for moves dU (Hc, nu); D has rows d[0..Hp]."""
    Hc = dU.shape[0]
    U = np.asarray(u_prev) + np.cumsum(dU, axis=0)
    Ufull = np.vstack([U, np.repeat(U[-1:], Hp - Hc, axis=0)])
    x = np.array(x0, dtype=float)
    Y = []
    for k in range(Hp):
        x = model.A @ x + model.B @ Ufull[k] + model.Bd @ D[k] + model.e
        Y.append(model.C @ x + model.Dd @ D[k + 1])
    return np.array(Y), Ufull


def affine_prediction(model, x0, u_prev, D, Hp, Hc):
    """Y(dU) = Y0 + G dU.ravel() by finite differences of the (exactly linear) simulation."""
    nu = model.nu
    Y0, U0 = simulate(model, x0, u_prev, np.zeros((Hc, nu)), D, Hp)
    G = np.empty((Y0.size, Hc * nu))
    GU = np.empty((U0.size, Hc * nu))
    for j in range(Hc * nu):
        e = np.zeros(Hc * nu)
        e[j] = 1.0
        Yj, Uj = simulate(model, x0, u_prev, e.reshape(Hc, nu), D, Hp)
        G[:, j] = (Yj - Y0).ravel()
        GU[:, j] = (Uj - U0).ravel()
    return Y0.ravel(), G, U0.ravel(), GU


def sqrt_psd(M):
    w, V = np.linalg.eigh(M)
    return (V * np.sqrt(np.clip(w, 0, None))) @ V.T


def double_integrator(Ts=0.1):
    A, B, _ = discretize([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], None, Ts)
    return LinearModel(A=A, B=B, C=np.array([[1.0, 0.0]]))


def di_config(**kw):
    base = dict(
        Hp=20, Hc=5, Q=[1.0], R_du=[0.1], u_min=[-1.0], u_max=[1.0], du_min=[-0.2], du_max=[0.2]
    )
    base.update(kw)
    return MPCConfig(**base)


# ------------------------------------------------------------------------------- discretize
def test_discretize_double_integrator_zoh_and_euler():
    T = 0.2
    A, B, Bd = discretize([[0, 1], [0, 0]], [[0], [1]], [[1], [0]], T)
    np.testing.assert_allclose(A, [[1, T], [0, 1]], atol=1e-14)
    np.testing.assert_allclose(B, [[T**2 / 2], [T]], atol=1e-14)
    np.testing.assert_allclose(Bd, [[T], [0]], atol=1e-14)
    Ae, Be, Bde = discretize([[0, 1], [0, 0]], [[0], [1]], None, T, method="euler")
    np.testing.assert_allclose(Ae, [[1, T], [0, 1]])
    np.testing.assert_allclose(Be, [[0], [T]])
    assert Bde is None


def test_discretize_zoh_matches_integration():
    rng = np.random.default_rng(3)
    Ac = rng.standard_normal((3, 3)) - 2 * np.eye(3)
    Bc = rng.standard_normal((3, 2))
    T = 0.05
    A, B, _ = discretize(Ac, Bc, None, T)
    np.testing.assert_allclose(A, scipy.linalg.expm(Ac * T), atol=1e-12)
    # B = int_0^T expm(Ac s) ds Bc, by Simpson quadrature
    s = np.linspace(0, T, 51)
    vals = np.array([scipy.linalg.expm(Ac * si) @ Bc for si in s])
    B_ref = scipy.integrate.simpson(vals, x=s, axis=0)
    np.testing.assert_allclose(B, B_ref, atol=1e-10)


# ------------------------------------------------------------------------------- (1) unconstrained
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("d_rows", ["Hp", "Hp+1"])
def test_unconstrained_equals_least_squares(backend, d_rows):
    rng = np.random.default_rng(0)
    model = random_model(rng)
    Hp, Hc = 8, 3
    M = rng.standard_normal((2, 2))
    cfg = MPCConfig(
        Hp=Hp,
        Hc=Hc,
        Q=M @ M.T + 0.1 * np.eye(2),  # full matrix weight
        R_du=[0.3, 0.5],
        R_u=[0.05, 0.02],
        backend=backend,
    )
    mpc = LinearMPC(model, cfg)
    x0 = rng.standard_normal(4)
    u_prev = rng.standard_normal(2)
    R = rng.standard_normal((Hp, 2))
    D = rng.standard_normal((Hp + 1, 1))
    Uref = rng.standard_normal((Hp, 2))
    d_arg = D if d_rows == "Hp+1" else D[:Hp]
    if d_rows == "Hp":
        D = np.vstack([D[:Hp], D[Hp - 1 : Hp]])  # documented: d[Hp] := d[Hp-1]
    sol = mpc.solve(x0, u_prev, R, d_arg, u_ref_preview=Uref)

    Y0, G, U0, GU = affine_prediction(model, x0, u_prev, D, Hp, Hc)
    Lq = np.kron(np.eye(Hp), sqrt_psd(cfg.Q))
    Lr = np.kron(np.eye(Hc), np.diag(np.sqrt([0.3, 0.5])))
    Lu = np.kron(np.eye(Hp), np.diag(np.sqrt([0.05, 0.02])))
    Amat = np.vstack([Lq @ G, Lr, Lu @ GU])
    bvec = -np.concatenate([Lq @ (Y0 - R.ravel()), np.zeros(Hc * 2), Lu @ (U0 - Uref.ravel())])
    dU_ls, *_ = np.linalg.lstsq(Amat, bvec, rcond=None)
    U_ls = u_prev + np.cumsum(dU_ls.reshape(Hc, 2), axis=0)

    assert sol.status == "solved" and not sol.used_fallback
    np.testing.assert_allclose(sol.U, U_ls, atol=1e-6, rtol=0)
    np.testing.assert_allclose(sol.u0, U_ls[0], atol=1e-6, rtol=0)
    Y_ls = (Y0 + G @ dU_ls).reshape(Hp, 2)
    np.testing.assert_allclose(sol.Y_pred, Y_ls, atol=1e-6, rtol=0)
    J_ls = float(np.sum((Amat @ dU_ls - bvec) ** 2))
    assert sol.cost == pytest.approx(J_ls, rel=1e-6, abs=1e-8)
    assert sol.slack.shape == (0,)
    # predict() is the same map as the simulation
    np.testing.assert_allclose(mpc.predict(x0, u_prev, sol.U, d_arg), Y_ls, atol=1e-9)


# ------------------------------------------------------------------------------- (2) backends agree
def constrained_case(seed: int):
    rng = np.random.default_rng(seed)
    model = random_model(rng, nx=4, nu=2, ny=2, nd=1)
    Hp, Hc = 12, 4
    x0 = 2.0 * rng.standard_normal(4)
    Y0, *_ = affine_prediction(model, x0, np.zeros(2), np.zeros((Hp + 1, 1)), Hp, Hc)
    # output-0 upper bound placed inside the free response so it binds or is violated
    q = 0.5 if seed % 2 == 0 else 0.9
    y_max = np.array([np.quantile(Y0.reshape(Hp, 2)[:, 0], q), np.inf])
    y_min = np.array([-np.inf, np.quantile(Y0.reshape(Hp, 2)[:, 1], 0.3)])
    kw = dict(
        Hp=Hp,
        Hc=Hc,
        Q=[1.0, 2.0],
        R_du=[0.05, 0.1],
        R_u=[0.01, 0.01],
        u_min=[-0.6, -0.8],
        u_max=[0.7, 0.5],
        du_min=[-0.25, -0.3],
        du_max=[0.3, 0.2],
        y_min=y_min,
        y_max=y_max,
        # odd seeds: large exact penalty, so the bound is held exactly where reachable
        slack_l1=30.0 if seed % 2 == 0 else 3e3,
        slack_l2=10.0,
    )
    args = dict(
        x0=x0,
        u_prev=rng.uniform(-0.3, 0.3, 2),
        r_preview=3.0 * rng.standard_normal((Hp, 2)),
        d_preview=rng.standard_normal((Hp, 1)),
    )
    return model, kw, args


def independent_problem(model, kw, args, hard_outputs=False):
    """The same soft-constrained problem, built from forward simulation (not the condensing
    code): objective J(z), gradient, and linear inequalities Ain z >= bin, z = [dU, s]."""
    Hp, Hc, nu = kw["Hp"], kw["Hc"], model.nu
    D = np.vstack([args["d_preview"], args["d_preview"][-1:]])
    Y0, G, U0, GU = affine_prediction(model, args["x0"], args["u_prev"], D, Hp, Hc)
    Qb = np.kron(np.eye(Hp), np.diag(kw["Q"]))
    Rdb = np.kron(np.eye(Hc), np.diag(kw["R_du"]))
    Rub = np.kron(np.eye(Hp), np.diag(kw["R_u"]))
    r = args["r_preview"].ravel()
    y_min = (
        np.full(model.ny, -np.inf) if kw.get("y_min") is None else np.asarray(kw["y_min"], float)
    )
    y_max = np.full(model.ny, np.inf) if kw.get("y_max") is None else np.asarray(kw["y_max"], float)
    ymin, ymax = np.tile(y_min, Hp), np.tile(y_max, Hp)
    out_of = np.tile(np.arange(model.ny), Hp)
    cons_outputs = [i for i in range(model.ny) if np.isfinite(y_min[i]) or np.isfinite(y_max[i])]
    ns = 0 if hard_outputs else len(cons_outputs)
    nv = Hc * nu + ns

    def J(z):
        dU, s = z[: Hc * nu], z[Hc * nu :]
        E = Y0 + G @ dU - r
        W = U0 + GU @ dU
        return (
            E @ Qb @ E
            + dU @ Rdb @ dU
            + W @ Rub @ W
            + kw["slack_l1"] * s.sum()
            + kw["slack_l2"] * s @ s
        )

    def jac(z):
        dU, s = z[: Hc * nu], z[Hc * nu :]
        E = Y0 + G @ dU - r
        W = U0 + GU @ dU
        g = 2 * G.T @ Qb @ E + 2 * Rdb @ dU + 2 * GU.T @ Rub @ W
        return np.concatenate([g, kw["slack_l1"] + 2 * kw["slack_l2"] * s])

    rows, lb = [], []
    Tc = np.kron(np.tril(np.ones((Hc, Hc))), np.eye(nu))
    for k in range(Hc * nu):
        i = k % nu
        for sign, bound in (
            (1, kw["u_min"][i] - args["u_prev"][i]),
            (-1, -(kw["u_max"][i] - args["u_prev"][i])),
        ):
            rows.append(np.concatenate([sign * Tc[k], np.zeros(ns)]))
            lb.append(bound)
        for sign, bound in ((1, kw["du_min"][i]), (-1, -kw["du_max"][i])):
            e = np.zeros(nv)
            e[k] = sign
            rows.append(e)
            lb.append(bound)
    for j in range(ns):
        e = np.zeros(nv)
        e[Hc * nu + j] = 1
        rows.append(e)
        lb.append(0.0)
    for row in range(Y0.size):
        col = np.zeros(ns)
        if ns and out_of[row] in cons_outputs:
            col[cons_outputs.index(out_of[row])] = 1.0
        if np.isfinite(ymin[row]):
            rows.append(np.concatenate([G[row], col]))
            lb.append(ymin[row] - Y0[row])
        if np.isfinite(ymax[row]):
            rows.append(np.concatenate([-G[row], col]))
            lb.append(Y0[row] - ymax[row])
    return J, jac, np.array(rows), np.array(lb), nv


def assert_kkt_optimal(sol, model, kw, args, hard_outputs=False, tol=1e-6):
    """Certify a solution with the KKT conditions of the independently built problem:
    feasibility, and grad J = Ain_active' lambda with lambda >= 0 (found by NNLS)."""
    J, jac, Ain, bin_, nv = independent_problem(model, kw, args, hard_outputs)
    dU = np.diff(np.vstack([args["u_prev"], sol.U]), axis=0).ravel()
    z = dU if hard_outputs else np.concatenate([dU, sol.slack])
    slack = Ain @ z - bin_
    assert slack.min() >= -tol, slack.min()
    active = slack < tol
    g = jac(z)
    lam, res = scipy.optimize.nnls(Ain[active].T, g)
    assert res <= tol * (1 + np.abs(g).max()), (res, np.abs(g).max())
    # and SLSQP from scratch finds nothing feasible that is better
    out = scipy.optimize.minimize(
        J,
        np.zeros(nv),
        jac=jac,
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda x: Ain @ x - bin_, "jac": lambda x: Ain}],
        options={"ftol": 1e-10, "maxiter": 500},
    )
    if np.min(Ain @ out.x - bin_) >= -1e-9:
        assert out.fun >= J(z) - 1e-7 * (1 + abs(J(z)))
    return J(z)


def test_backends_agree_on_random_constrained_problems():
    n_active = {"u": 0, "du": 0, "slack": 0, "y_at_bound": 0, "y_at_bound_plus_slack": 0}
    for seed in range(12):
        model, kw, args = constrained_case(seed)
        sols = {b: LinearMPC(model, MPCConfig(**kw, backend=b)).solve(**args) for b in BACKENDS}
        for b, sol in sols.items():
            assert sol.status == "solved" and not sol.used_fallback, (seed, b, sol.status)
        so, sd = sols["osqp"], sols["daqp"]
        np.testing.assert_allclose(so.U, sd.U, atol=1e-5, rtol=0, err_msg=f"seed {seed}")
        np.testing.assert_allclose(so.slack, sd.slack, atol=1e-5, rtol=0, err_msg=f"seed {seed}")
        np.testing.assert_allclose(so.Y_pred, sd.Y_pred, atol=1e-5, rtol=0, err_msg=f"seed {seed}")
        assert so.cost == pytest.approx(sd.cost, rel=1e-6, abs=1e-6)

        U, ulo, uhi = sd.U, np.array(kw["u_min"]), np.array(kw["u_max"])
        dU = np.diff(np.vstack([args["u_prev"], U]), axis=0)
        tol = 1e-7
        assert np.all(U >= ulo - 1e-9) and np.all(U <= uhi + 1e-9)
        assert np.all(dU >= np.array(kw["du_min"]) - 1e-9) and np.all(
            dU <= np.array(kw["du_max"]) + 1e-9
        )
        n_active["u"] += int(np.sum((np.abs(U - ulo) < tol) | (np.abs(U - uhi) < tol)))
        n_active["du"] += int(
            np.sum((np.abs(dU - kw["du_min"]) < tol) | (np.abs(dU - kw["du_max"]) < tol))
        )
        n_active["slack"] += int(np.sum(sd.slack > 1e-6))
        y0max = kw["y_max"][0]
        if sd.slack[0] < 1e-9:
            n_active["y_at_bound"] += int(np.sum(np.abs(sd.Y_pred[:, 0] - y0max) < 1e-6))
        else:
            n_active["y_at_bound_plus_slack"] += int(
                np.sum(np.abs(sd.Y_pred[:, 0] - y0max - sd.slack[0]) < 1e-6)
            )

        # independent certificate of optimality and of the reported cost
        J_ind = assert_kkt_optimal(sd, model, kw, args)
        assert J_ind == pytest.approx(sd.cost, rel=1e-9, abs=1e-9)
    # the random set really exercises every constraint type
    assert all(v > 0 for v in n_active.values()), n_active


def test_condensed_qp_matches_solution_kkt():
    """DAQP's answer satisfies the condensed problem's constraints and is its minimiser."""
    model, kw, args = constrained_case(5)
    mpc = LinearMPC(model, MPCConfig(**kw, backend="daqp"))
    sol = mpc.solve(**args)
    qp = mpc.condensed_qp(**args)
    assert np.all(np.isfinite(qp.l)) and np.all(np.isfinite(qp.u))
    assert np.all(np.abs(qp.l) <= BIG_BOUND) and np.all(np.abs(qp.u) <= BIG_BOUND)
    dU = np.diff(np.vstack([args["u_prev"], sol.U]), axis=0).ravel()
    z = np.concatenate([dU, sol.slack])
    Az = qp.A @ z
    assert np.all(Az >= qp.l - 1e-6) and np.all(Az <= qp.u + 1e-6)
    J = 0.5 * z @ qp.H @ z + qp.f @ z + qp.c0
    assert J == pytest.approx(sol.cost, rel=1e-9)
    # no feasible random perturbation does better
    rng = np.random.default_rng(0)
    for _ in range(200):
        zp = z + 1e-3 * rng.standard_normal(z.size)
        if np.all(qp.A @ zp >= qp.l) and np.all(qp.A @ zp <= qp.u):
            assert 0.5 * zp @ qp.H @ zp + qp.f @ zp + qp.c0 >= J - 1e-9


def test_exact_penalty_recovers_hard_constrained_optimum():
    """Feasible output bound + large slack_l1: slack = 0 and U equals the hard-constrained optimum."""
    model, kw, args = constrained_case(1)
    kw = dict(kw, slack_l1=1e4)
    # a bound the inputs can satisfy: slightly below the peak of the unconstrained optimum
    sol_free = LinearMPC(
        model, MPCConfig(**dict(kw, y_min=None, y_max=None), backend="daqp")
    ).solve(**args)
    y_cap = float(sol_free.Y_pred[:, 0].max()) - 0.05
    kw = dict(kw, y_min=None, y_max=[y_cap, np.inf])
    for b in BACKENDS:
        sol = LinearMPC(model, MPCConfig(**kw, backend=b)).solve(**args)
        assert sol.slack[0] < 1e-7
        assert sol.Y_pred[:, 0].max() <= y_cap + 1e-6
        assert np.max(sol.Y_pred[:, 0]) > y_cap - 1e-6  # the bound is active
        # KKT point of the *hard*-constrained problem
        assert_kkt_optimal(sol, model, kw, args, hard_outputs=True)


# ------------------------------------------------------------------------------- (3) closed loop
@pytest.mark.parametrize("backend", BACKENDS)
def test_closed_loop_double_integrator_preview_and_bounds(backend):
    Ts, Hp, k_step, n_steps = 0.1, 20, 40, 100
    model = double_integrator(Ts)
    cfg = di_config(backend=backend, Hp=Hp)
    mpc = LinearMPC(model, cfg)
    ref = np.where(np.arange(n_steps + Hp + 1) >= k_step, 1.0, 0.0)
    x, u = np.zeros(2), np.zeros(1)
    us, ys = [], []
    for t in range(n_steps):
        sol = mpc.solve(x, u, ref[t + 1 : t + 1 + Hp, None])
        assert not sol.used_fallback
        du = sol.u0 - u
        # hard bounds hold exactly at every step (plan projected onto them)
        assert -1.0 <= sol.u0[0] <= 1.0
        assert -0.2 - 1e-12 <= du[0] <= 0.2 + 1e-12
        u = sol.u0
        x = model.A @ x + model.B @ u
        us.append(u[0])
        ys.append(x[0])
    us = np.array(us)
    # causality: nothing happens before the step enters the horizon (r[t+Hp] is the last seen)
    assert np.all(np.abs(us[: k_step - Hp]) < 1e-6)
    # preview: the input starts moving before the reference steps
    assert us[k_step - 5] > 1e-3
    assert np.max(np.abs(us[k_step - Hp : k_step])) > 0.1
    assert abs(ys[-1] - 1.0) < 1e-3
    # the bounds are actually active somewhere
    assert np.max(np.abs(np.diff(np.concatenate([[0.0], us])))) > 0.2 - 1e-6
    st = mpc.stats()
    assert st["n_solves"] == n_steps and st["n_fallback"] == 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_closed_loop_lateral_curvature_preview(backend):
    """Kinematic lateral error model; the road-curvature preview (disturbance) varies over the
    horizon, and the controller must steer into the curve before it starts."""
    v, Ts, Hp = 15.0, 0.05, 30
    Ac = np.array([[0.0, v], [0.0, 0.0]])  # x = [e_y, e_psi]
    Bc = np.array([[0.0], [v]])  # u = path curvature command [1/m]
    Bdc = np.array([[0.0], [-v]])  # d = road curvature [1/m]
    A, B, Bd = discretize(Ac, Bc, Bdc, Ts)
    model = LinearModel(A=A, B=B, C=np.eye(2), Bd=Bd)
    cfg = MPCConfig(
        Hp=Hp,
        Hc=6,
        Q=[10.0, 1.0],
        R_du=[1e3],
        u_min=[-0.02],
        u_max=[0.02],
        du_min=[-0.002],
        du_max=[0.002],
        y_min=[-0.5, -np.inf],
        y_max=[0.5, np.inf],
        backend=backend,
    )
    mpc = LinearMPC(model, cfg)
    n_steps, k_curve = 160, 60
    kappa = np.where(np.arange(n_steps + Hp + 1) >= k_curve, 0.01, 0.0)
    x, u = np.zeros(2), np.zeros(1)
    us, eys = [], []
    for t in range(n_steps):
        sol = mpc.solve(x, u, np.zeros((Hp, 2)), kappa[t : t + Hp, None])
        assert not sol.used_fallback
        assert -0.02 <= sol.u0[0] <= 0.02
        assert abs(sol.u0[0] - u[0]) <= 0.002 + 1e-12
        u = sol.u0
        x = A @ x + B @ u + Bd @ kappa[t : t + 1]
        us.append(u[0])
        eys.append(x[0])
    us, eys = np.array(us), np.array(eys)
    assert np.all(np.abs(us[: k_curve - Hp]) < 1e-8)  # curve not yet in the horizon
    assert us[k_curve - 1] > 1e-3  # steering into the curve before it starts
    assert np.max(np.abs(eys)) < 0.5  # soft bound kept
    assert abs(us[-1] - 0.01) < 1e-4 and abs(eys[-1]) < 1e-3  # steady cornering


# ------------------------------------------------------------------------------- (4) infeasible outputs
@pytest.mark.parametrize("backend", BACKENDS)
def test_unreachable_output_bound_gives_positive_slack(backend):
    model = double_integrator()
    cfg = di_config(backend=backend, y_max=[0.5], y_min=[-np.inf])
    mpc = LinearMPC(model, cfg)
    x0 = np.array([1.0, 1.0])  # already above y_max and moving up; |u|<=1 cannot fix it
    sol = mpc.solve(x0, np.zeros(1), np.zeros((20, 1)))
    assert sol.status == "solved" and not sol.used_fallback
    assert sol.slack.shape == (1,) and sol.slack[0] > 0.5
    # the shared slack is the peak predicted violation
    assert sol.slack[0] == pytest.approx(sol.Y_pred[:, 0].max() - 0.5, abs=1e-5)
    # the controller brakes as hard as it may
    assert sol.u0[0] == pytest.approx(-0.2, abs=1e-6)
    # lower-bound version and the per-solve y_bounds override
    sol2 = mpc.solve(x0, np.zeros(1), np.zeros((20, 1)), y_bounds=(None, np.full((20, 1), 0.4)))
    assert sol2.slack[0] == pytest.approx(sol.slack[0] + 0.1, abs=1e-5)
    mpc_lo = LinearMPC(model, di_config(backend=backend, y_min=[-0.5]))
    sol3 = mpc_lo.solve(-x0, np.zeros(1), np.zeros((20, 1)))
    assert sol3.slack[0] == pytest.approx(sol.slack[0], abs=1e-5)


# ------------------------------------------------------------------------------- (5) fallback
def _failing(status="max_iter", x=None):
    def solve(f, l, u, x_warm):
        return _QPResult(x=x, status=status, ok=False, iterations=7, time_s=0.0)

    return solve


@pytest.mark.parametrize("backend", BACKENDS)
def test_forced_failure_uses_shifted_plan_then_holds(backend, monkeypatch):
    model = double_integrator()
    mpc = LinearMPC(model, di_config(backend=backend))
    r = np.ones((20, 1))
    x0, u_prev = np.zeros(2), np.zeros(1)
    good = mpc.solve(x0, u_prev, r)
    assert not good.used_fallback and good.U[1, 0] > good.U[0, 0]

    real_solve = mpc._backend.solve
    monkeypatch.setattr(mpc._backend, "solve", _failing())
    u_prev = good.u0
    fb = mpc.solve(x0, u_prev, r)
    assert fb.used_fallback and fb.status == "max_iter"
    np.testing.assert_allclose(fb.u0, good.U[1])  # shifted plan (within bounds here)
    np.testing.assert_allclose(fb.U[:-1], good.U[1:])
    np.testing.assert_allclose(fb.U[-1], good.U[-1])
    # the fallback plan respects the *current* bounds: tighten u_max below the plan
    fb2 = mpc.solve(x0, fb.u0, r, u_bounds=(None, [0.05]))
    assert fb2.used_fallback and np.all(fb2.U <= 0.05)
    # after Hc consecutive shifts the plan is exhausted: hold u_prev
    hc = mpc.config.Hc
    for _ in range(hc):
        last = mpc.solve(x0, np.array([0.123]), r)
    assert last.used_fallback
    np.testing.assert_allclose(last.U, 0.123)
    st = mpc.stats()
    assert st["n_fallback"] == 2 + hc and st["n_status_max_iter"] == 2 + hc
    assert st["n_solves"] == 3 + hc and st["n_status_solved"] == 1

    # NaN from a solver that claims success and an exception are both caught
    n = mpc.n_var
    monkeypatch.setattr(
        mpc._backend,
        "solve",
        lambda f, l, u, w: _QPResult(np.full(n, np.nan), "solved", True, 1, 0.0),
    )
    assert mpc.solve(x0, u_prev, r).status == "nan_solution"

    def boom(*a):
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(mpc._backend, "solve", boom)
    s = mpc.solve(x0, u_prev, r)
    assert s.status == "solver_error" and s.used_fallback and np.all(np.isfinite(s.u0))

    # recovery once the solver works again
    monkeypatch.setattr(mpc._backend, "solve", real_solve)
    ok = mpc.solve(x0, u_prev, r)
    assert ok.status == "solved" and not ok.used_fallback
    st = mpc.stats()
    assert st["n_status_nan_solution"] == 1 and st["n_status_solver_error"] == 1
    assert all(isinstance(v, (int, float)) for v in st.values())
    # the timing keys are the percentiles of the recorded solve times (known times planted)
    mpc._times = array("d", [1e-3, 2e-3, 3e-3, 4e-3, 0.1])
    st = mpc.stats()
    assert st["solve_ms_p50"] == pytest.approx(3.0) and st["solve_ms_max"] == pytest.approx(100.0)
    assert st["solve_ms_p99"] == pytest.approx(4.0 + 0.96 * 96.0)
    assert st["solve_ms_mean"] == pytest.approx(22.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_inconsistent_hard_bounds_fall_back_without_raising(backend):
    """u_prev far above a new u_max with a small rate limit: the QP is truly infeasible."""
    model = double_integrator()
    mpc = LinearMPC(model, di_config(backend=backend))
    r = np.zeros((20, 1))
    sol = mpc.solve(np.zeros(2), np.array([0.9]), r, u_bounds=([-1.0], [0.2]))
    assert sol.used_fallback
    assert sol.status in ("infeasible", "infeasible_inaccurate", "max_iter")
    # amplitude bound wins over the rate bound in the fallback
    assert np.all(sol.U <= 0.2 + 1e-12)
    # and the solver recovers on the next consistent problem
    sol2 = mpc.solve(np.zeros(2), np.array([0.2]), r, u_bounds=([-1.0], [0.2]))
    assert not sol2.used_fallback and sol2.status == "solved"
    assert mpc.stats()["n_fallback"] == 1


# ------------------------------------------------------------------------------- per-solve bounds
@pytest.mark.parametrize("backend", BACKENDS)
def test_per_solve_input_bounds_over_horizon(backend):
    model = double_integrator()
    mpc = LinearMPC(model, di_config(backend=backend, du_min=None, du_max=None))
    r = np.ones((20, 1))
    u_max = np.full((20, 1), 1.0)
    u_max[7:] = 0.3  # tighter later in the horizon: the held input (k >= Hc-1 = 4) must obey it
    sol = mpc.solve(np.zeros(2), np.zeros(1), r, u_bounds=(None, u_max))
    assert np.all(sol.U[:4] <= 1.0 + 1e-9) and sol.U[-1, 0] <= 0.3 + 1e-9
    assert sol.U[0, 0] > 0.3  # early steps may use the looser bound
    sol_c = mpc.solve(np.zeros(2), np.zeros(1), r, u_bounds=([-1.0], [0.25]))
    assert np.all(sol_c.U <= 0.25 + 1e-9)


# ------------------------------------------------------------------------------- (6) validation
def test_config_validation():
    ok = dict(Hp=10, Hc=3, Q=[1.0], R_du=[1.0])
    MPCConfig(**ok)
    for bad in (
        dict(Hc=11),
        dict(Hp=0),
        dict(Hc=0),
        dict(Hp=2.5),
        dict(backend="cvxpy"),
        dict(u_min=[1.0], u_max=[0.0]),
        dict(du_min=[0.1]),
        dict(du_max=[-0.1]),
        dict(y_min=[1.0], y_max=[0.0]),
        dict(slack_l2=0.0),
        dict(slack_l1=-1.0),
        dict(eps_abs=0.0),
        dict(Q=[np.nan]),
        dict(max_iter=0),
    ):
        with pytest.raises(ValueError):
            MPCConfig(**{**ok, **bad})


def test_model_and_dimension_validation():
    A = np.eye(2)
    with pytest.raises(ValueError):
        LinearModel(A=np.ones((2, 3)), B=np.ones((2, 1)), C=np.ones((1, 2)))
    with pytest.raises(ValueError):
        LinearModel(A=A, B=np.ones((3, 1)), C=np.ones((1, 2)))
    with pytest.raises(ValueError):
        LinearModel(A=A, B=np.ones((2, 1)), C=np.ones((1, 3)))
    with pytest.raises(ValueError):
        LinearModel(
            A=A, B=np.ones((2, 1)), C=np.ones((1, 2)), Bd=np.ones((2, 2)), Dd=np.ones((1, 3))
        )
    with pytest.raises(ValueError):
        LinearModel(A=np.array([[np.nan, 0], [0, 1]]), B=np.ones((2, 1)), C=np.ones((1, 2)))
    model = double_integrator()
    for bad in (
        dict(Q=[1.0, 1.0]),  # ny = 1
        dict(R_du=[0.0]),  # not positive definite
        dict(R_du=[[1.0, 0.0], [0.0, 1.0]]),  # nu = 1
        dict(u_min=[-1.0, -1.0]),
        dict(y_max=[1.0, 2.0]),
        dict(R_u=[-1.0]),
    ):
        with pytest.raises(ValueError):
            LinearMPC(model, di_config(**bad))
    with pytest.raises(ValueError):
        LinearMPC(model, MPCConfig(Hp=5, Hc=2, Q=[[1.0, 2.0], [0.0, 1.0]], R_du=[1.0]))
    with pytest.raises(ValueError):
        discretize(np.eye(2), np.ones((2, 1)), None, 0.1, method="tustin")
    with pytest.raises(ValueError):
        discretize(np.eye(2), np.ones((2, 1)), None, -0.1)


@pytest.mark.parametrize("backend", BACKENDS)
def test_solve_input_validation(backend):
    model = double_integrator()
    mpc = LinearMPC(model, di_config(backend=backend, y_max=[2.0]))
    r = np.zeros((20, 1))
    x0, up = np.zeros(2), np.zeros(1)
    bad_calls = [
        dict(x0=np.array([np.nan, 0.0])),
        dict(x0=np.zeros(3)),
        dict(u_prev=np.array([np.inf])),
        dict(u_prev=np.zeros(2)),
        dict(r_preview=np.zeros((19, 1))),
        dict(r_preview=np.zeros((20, 2))),
        dict(r_preview=np.full((20, 1), np.nan)),
        dict(d_preview=np.zeros((20, 1))),  # model has no disturbance
        dict(u_bounds=([0.5], [0.1])),  # u_min > u_max
        dict(u_bounds=([0.0, 0.0], [1.0, 1.0])),
        dict(u_bounds=(np.full(3, 0.0), None)),
        dict(u_bounds=0.3),
        dict(y_bounds=([-1.0], None)),  # no y_min in the config -> no rows to override
        dict(y_bounds=(None, np.zeros((3, 1)))),
        dict(u_ref_preview=np.zeros((20, 1))),  # R_u not configured
    ]
    for kw in bad_calls:
        args = dict(x0=x0, u_prev=up, r_preview=r)
        args.update(kw)
        with pytest.raises(ValueError):
            mpc.solve(**args)
    # a model with a disturbance requires its preview
    Bd = np.array([[0.0], [1.0]])
    mpc_d = LinearMPC(LinearModel(model.A, model.B, model.C, Bd=Bd), di_config(backend=backend))
    with pytest.raises(ValueError):
        mpc_d.solve(x0, up, r)
    with pytest.raises(ValueError):
        mpc_d.solve(x0, up, r, np.zeros((5, 1)))
    # validation failures are not counted as solves
    assert mpc.stats()["n_solves"] == 0


def test_reset_and_stats_before_solving():
    mpc = LinearMPC(double_integrator(), di_config(backend="daqp"))
    st = mpc.stats()
    assert st["n_solves"] == 0 and np.isnan(st["solve_ms_p50"])
    mpc.solve(np.zeros(2), np.zeros(1), np.ones((20, 1)))
    mpc.reset()
    assert mpc._plan is None
    mpc.reset_stats()
    assert mpc.stats()["n_solves"] == 0
    # config is immutable, replace() rebuilds and re-validates
    with pytest.raises(dataclasses.FrozenInstanceError):
        mpc.config.Hp = 3  # type: ignore[misc]
    with pytest.raises(ValueError):
        dataclasses.replace(mpc.config, Hc=50)


# ------------------------------------------------------------------ terminal cost and set
def _terminal_reference(model, x0, u_prev, D, Hp, Q, QT, Ru, F, g, c, u_lim):
    """Independent solve (SLSQP on forward simulation) of the terminal-cost / terminal-set
    problem in input variables u[0..Hp-1] (Hc = Hp), hard terminal rows."""
    nu = model.nu

    def sim(u):
        U = u.reshape(Hp, nu)
        x = np.array(x0, float)
        Y, X = [], []
        for k in range(Hp):
            x = model.A @ x + model.B @ U[k] + model.Bd @ D[k] + model.e
            X.append(x.copy())
            Y.append(model.C @ x + model.Dd @ D[k + 1])
        return np.array(Y), np.array(X), U

    def cost(u):
        Y, _, U = sim(u)
        J = sum(Y[k] @ Q @ Y[k] for k in range(Hp - 1)) + Y[-1] @ QT @ Y[-1]
        return J + sum(U[k] @ Ru @ U[k] for k in range(Hp))

    cons = [{"type": "ineq", "fun": lambda u: g - F @ (sim(u)[1][-1] - c)}]
    res = scipy.optimize.minimize(
        cost,
        np.zeros(Hp * nu),
        method="SLSQP",
        constraints=cons,
        bounds=[(-u_lim, u_lim)] * (Hp * nu),
        options={"ftol": 1e-12, "maxiter": 1000},
    )
    # status 8 ("positive directional derivative") is SLSQP stalling at the optimum's precision
    assert res.success or res.status == 8, res.message
    return res.x.reshape(Hp, nu), sim(res.x)[1][-1]


@pytest.mark.parametrize("backend", BACKENDS)
def test_terminal_cost_and_terminal_set_match_independent_solve(backend):
    rng = np.random.default_rng(5)
    model = random_model(rng, nx=3, nu=1, ny=3, nd=1)
    model = dataclasses.replace(model, C=np.eye(3), Dd=np.zeros((3, 1)))
    Hp = 6
    Q = np.diag([1.0, 0.5, 0.2])
    QT = 5.0 * np.eye(3) + 0.3
    Ru = np.array([[0.1]])
    # a box terminal set around a per-solve centre, tight enough to be active
    F = np.vstack([np.eye(3), -np.eye(3)])
    g = np.full(6, 0.05)
    cfg = MPCConfig(
        Hp=Hp,
        Hc=Hp,
        Q=Q,
        Q_terminal=QT,
        R_du=[0.0],
        R_u=Ru,
        u_min=[-2.0],
        u_max=[2.0],
        terminal_F=F,
        terminal_g=g,
        backend=backend,
        slack_l1=1e5,
    )
    mpc = LinearMPC(model, cfg)
    x0, u_prev = np.array([0.8, -0.4, 0.3]), np.array([0.1])
    D = np.vstack([0.2 * np.ones((Hp + 1, 1))])
    c = np.array([0.1, 0.0, -0.05])
    sol = mpc.solve(x0, u_prev, np.zeros((Hp, 3)), D, terminal_center=c)
    U_ref, xN_ref = _terminal_reference(model, x0, u_prev, D, Hp, Q, QT, Ru, F, g, c, 2.0)
    assert not sol.used_fallback and sol.terminal_slack <= 1e-9
    assert np.allclose(sol.U, U_ref, atol=2e-5)
    xN = mpc.terminal_state(x0, u_prev, sol.U, D)
    assert np.all(F @ (xN - c) <= g + 1e-8)
    assert np.any(np.abs(F @ (xN - c) - g) <= 1e-7)  # the terminal set is active
    assert np.allclose(xN, xN_ref, atol=1e-4)
    # an unreachable terminal set is softened, and its violation reported
    far = mpc.solve(x0, u_prev, np.zeros((Hp, 3)), D, terminal_center=np.array([50.0, 0, 0]))
    assert far.terminal_slack > 1.0 and not far.used_fallback


def test_terminal_options_validation_and_default_bounds():
    rng = np.random.default_rng(6)
    model = random_model(rng, nx=3, nu=1, ny=3, nd=0, affine=False)
    base = dict(Hp=5, Hc=5, Q=[1.0, 1.0, 1.0], R_du=[0.0])
    with pytest.raises(ValueError, match="positive definite"):
        LinearMPC(model, MPCConfig(**base))  # R_du = 0 needs a PD R_u
    with pytest.raises(ValueError, match="together"):
        MPCConfig(**base, R_u=[1.0], terminal_F=np.eye(3))
    with pytest.raises(ValueError, match="terminal_F"):
        LinearMPC(model, MPCConfig(**base, R_u=[1.0], terminal_F=np.eye(2), terminal_g=[1, 1]))
    mpc = LinearMPC(
        model,
        MPCConfig(**base, R_u=[1.0], u_min=[-1.0], u_max=[1.0], y_min=[-1.0] * 3, y_max=[1.0] * 3),
    )
    with pytest.raises(ValueError, match="terminal_center"):
        mpc.solve(np.zeros(3), [0.0], np.zeros((5, 3)), terminal_center=np.zeros(3))
    # fixed per-step bounds given once equal the same bounds given per solve
    ub = (np.full((5, 1), -0.3), np.full((5, 1), 0.2))
    yb = (np.full((5, 3), -0.5), np.full((5, 3), 0.5))
    x0 = np.array([0.4, -0.2, 0.1])
    r = 0.3 * np.ones((5, 3))
    per_solve = mpc.solve(x0, [0.0], r, u_bounds=ub, y_bounds=yb).U
    mpc.set_default_bounds(u_bounds=ub, y_bounds=yb)
    assert np.allclose(mpc.solve(x0, [0.0], r).U, per_solve, atol=1e-12)

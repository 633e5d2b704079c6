"""Closed-loop solve-time benchmark of vehgym.baselines.linear_mpc for both QP backends.

Problem: random stable 6-state, 3-input, 3-output model with 2 previewed disturbances,
Hp = 30, Hc = 3, tight input/rate bounds and soft output bounds on two outputs, tracking a
piecewise-constant reference with steps that enter the horizon.  Each backend drives its own
closed loop (plant = prediction model, so the loops coincide when both solvers are exact) for
``--steps`` samples; the first ``--warmup`` solves are excluded from the statistics.

Usage::

    python benchmarks/bench_linear_mpc.py [--steps 1000] [--seed 0]

Prints median / p99 / max wall time of ``LinearMPC.solve`` (everything the caller pays:
validation, vector assembly, QP, post-processing) and of the QP solver alone, the fallback
count, the share of steps with an active bound, and the largest input difference between the
two closed loops.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import numpy as np

try:
    from vehgym.baselines.linear_mpc import LinearModel, LinearMPC, MPCConfig
except ImportError:  # running from a checkout without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from vehgym.baselines.linear_mpc import LinearModel, LinearMPC, MPCConfig

NX, NU, NY, ND, HP, HC = 6, 3, 3, 2, 30, 3


def make_problem(seed: int) -> tuple[LinearModel, dict]:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((NX, NX))
    A *= 0.97 / max(abs(np.linalg.eigvals(A)))
    model = LinearModel(
        A=A,
        B=0.5 * rng.standard_normal((NX, NU)),
        C=rng.standard_normal((NY, NX)),
        Bd=0.2 * rng.standard_normal((NX, ND)),
    )
    cfg = dict(
        Hp=HP,
        Hc=HC,
        Q=[1.0, 1.0, 0.5],
        R_du=[0.1, 0.1, 0.1],
        u_min=[-1.0, -1.0, -1.0],
        u_max=[1.0, 1.0, 1.0],
        du_min=[-0.2, -0.2, -0.2],
        du_max=[0.2, 0.2, 0.2],
        y_min=[-1.5, -np.inf, -np.inf],
        y_max=[1.5, 1.0, np.inf],
        slack_l1=1e3,
        slack_l2=1e2,
    )
    return model, cfg


def run(backend: str, steps: int, warmup: int, seed: int) -> dict:
    model, cfg = make_problem(seed)
    mpc = LinearMPC(model, MPCConfig(**cfg, backend=backend))
    rng = np.random.default_rng(seed + 1)
    n = steps + HP + 1
    # references: random levels held for 40 samples, big enough to saturate inputs / outputs
    levels = rng.uniform(-2.0, 2.0, size=(n // 40 + 1, NY))
    ref = np.repeat(levels, 40, axis=0)[:n]
    dist = np.cumsum(0.05 * rng.standard_normal((n, ND)), axis=0)  # random-walk preview
    x, u = np.zeros(NX), np.zeros(NU)
    wall, qp, us = [], [], []
    n_active = 0
    for t in range(steps):
        sol = mpc.solve(x, u, ref[t + 1 : t + 1 + HP], dist[t : t + HP])
        du = sol.u0 - u
        if (
            np.any(np.abs(sol.u0) >= 1.0 - 1e-7)
            or np.any(np.abs(du) >= 0.2 - 1e-7)
            or np.any(sol.slack > 1e-7)
        ):
            n_active += 1
        u = sol.u0
        x = model.A @ x + model.B @ u + model.Bd @ dist[t]
        if t >= warmup:
            wall.append(sol.solve_time_s)
            qp.append(sol.qp_time_s)
        us.append(u)
    st = mpc.stats()
    wall_ms, qp_ms = 1e3 * np.array(wall), 1e3 * np.array(qp)
    return dict(
        backend=backend,
        wall_p50=np.median(wall_ms),
        wall_p99=np.percentile(wall_ms, 99),
        wall_max=wall_ms.max(),
        qp_p50=np.nanmedian(qp_ms),
        qp_p99=np.nanpercentile(qp_ms, 99),
        fallbacks=st["n_fallback"],
        statuses={k[len("n_status_") :]: v for k, v in st.items() if k.startswith("n_status_")},
        iter_max=st["iterations_max"],
        active_share=n_active / steps,
        us=np.array(us),
        n_var=mpc.n_var,
        n_con=mpc.n_constraints,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"python {platform.python_version()} on {platform.machine()}, numpy {np.__version__}")
    res = [run(b, args.steps, args.warmup, args.seed) for b in ("daqp", "osqp")]
    r0 = res[0]
    print(
        f"nx={NX} nu={NU} ny={NY} nd={ND} Hp={HP} Hc={HC}: QP with {r0['n_var']} variables, "
        f"{r0['n_con']} constraint rows; {args.steps} closed-loop solves "
        f"(first {args.warmup} excluded from timings)"
    )
    print(
        f"{'backend':8s} {'solve p50':>10s} {'p99':>8s} {'max':>8s} {'| QP p50':>9s} {'p99':>8s}  (ms)"
    )
    for r in res:
        print(
            f"{r['backend']:8s} {r['wall_p50']:10.3f} {r['wall_p99']:8.3f} {r['wall_max']:8.3f} "
            f"| {r['qp_p50']:7.3f} {r['qp_p99']:8.3f}   fallbacks={r['fallbacks']} "
            f"iter_max={r['iter_max']} active={100 * r['active_share']:.0f}% statuses={r['statuses']}"
        )
    diff = np.abs(res[0]["us"] - res[1]["us"]).max()
    print(f"max |u_daqp - u_osqp| over the closed loops: {diff:.2e}")


if __name__ == "__main__":
    main()

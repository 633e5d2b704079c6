"""Cost of one 10 ms control step of the wheel-slip plant kernels (not a timed test).

Run:  python benchmarks/bench_wheel_slip_model.py [--steps 20000] [--repeats 5]

Prints microseconds per control step (median over repeats) for the compiled quarter-car kernel
at several RK4 substep counts, the Python wrapper ``step_quarter_car`` (argument checks and
parameter packing included), the half-car kernel, the batched kernels per env-step, and the
numpy reference RHS evaluated by hand-rolled RK4 for comparison.  Absolute numbers depend on the
machine: compare ratios within one run (SURVEY.md).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vehgym.models import burckhardt as bk
from vehgym.models import wheel_slip as ws

DT = ws.DEFAULT_DT_CONTROL


def _median_us(fn, steps: int, repeats: int) -> float:
    fn(1)  # warm up (compilation is cached on disk, dispatch is not)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    n, r = args.steps, args.repeats

    params, mu = ws.QuarterCarParams(), bk.DRY_ASPHALT
    p = ws.pack_quarter_car(params, mu)
    x0 = ws.quarter_car_initial_state(20.0, params)
    rng = np.random.default_rng(0)
    cmds = rng.uniform(0.0, 1500.0, size=max(n, 1))

    def qc_kernel(n_sub):
        def run(k):
            x = x0
            for i in range(k):
                x = ws.quarter_car_step_kernel(x, cmds[i], DT, n_sub, p)
                if x[0] < 2.0:
                    x = x0

        return run

    def qc_wrapper(k):
        x = x0
        for i in range(k):
            x = ws.step_quarter_car(x, cmds[i], DT, ws.DEFAULT_N_SUBSTEPS, params, mu)
            if x[0] < 2.0:
                x = x0

    hp = ws.HalfCarParams()
    ph = ws.pack_half_car(hp, mu)
    xh0 = ws.half_car_initial_state(20.0, hp)
    cmd2 = np.ascontiguousarray(np.column_stack([cmds, 0.6 * cmds]))

    def hc_kernel(k):
        x = xh0
        for i in range(k):
            x = ws.half_car_step_kernel(x, cmd2[i], DT, ws.DEFAULT_N_SUBSTEPS, ph)
            if x[0] < 2.0:
                x = xh0

    N = 64
    X = np.tile(x0, (N, 1))
    P = np.ascontiguousarray(np.tile(p, (N, 1)))
    C = np.ascontiguousarray(rng.uniform(0.0, 1500.0, size=(max(n // N, 1) + 1, N)))

    def qc_batch(k):
        x = X
        for i in range(max(k // N, 1)):
            x = ws.quarter_car_step_batch_kernel(x, C[i], DT, ws.DEFAULT_N_SUBSTEPS, P)
            x[x[:, 0] < 2.0] = x0

    def numpy_rk4(k):
        x = x0.copy()
        h = DT / ws.DEFAULT_N_SUBSTEPS
        f = ws.quarter_car_deriv
        for i in range(k):
            c = cmds[i]
            for _ in range(ws.DEFAULT_N_SUBSTEPS):
                k1 = f(x, c, params, mu)
                k2 = f(x + 0.5 * h * k1, c, params, mu)
                k3 = f(x + 0.5 * h * k2, c, params, mu)
                k4 = f(x + h * k3, c, params, mu)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if x[0] < 2.0:
                x = x0.copy()

    print(f"wheel-slip plant, one {DT * 1e3:.0f} ms control step, median of {r} x {n} steps")
    for n_sub in (5, 10, 20, 40):
        tag = " (default)" if n_sub == ws.DEFAULT_N_SUBSTEPS else ""
        us = _median_us(qc_kernel(n_sub), n, r)
        print(
            f"  quarter car kernel, {n_sub:2d} RK4 substeps{tag:10s}: {us:8.2f} us/step "
            f"({1e6 / us:9.0f} steps/s)"
        )
    us = _median_us(qc_wrapper, n, r)
    print(
        f"  step_quarter_car wrapper (default substeps)    : {us:8.2f} us/step ({1e6 / us:9.0f} steps/s)"
    )
    us = _median_us(hc_kernel, n, r)
    print(
        f"  half car kernel (default substeps)             : {us:8.2f} us/step ({1e6 / us:9.0f} steps/s)"
    )
    us = _median_us(qc_batch, n, r)  # n env-steps in n // N batched calls
    print(f"  quarter car batch kernel, {N} envs, per env-step: {us:8.2f} us")
    m = max(n // 100, 50)
    us = _median_us(numpy_rk4, m, max(1, r // 2))
    print(f"  numpy reference RHS + RK4 (comparison only)    : {us:8.2f} us/step")


if __name__ == "__main__":
    main()

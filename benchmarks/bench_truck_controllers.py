#!/usr/bin/env python
"""Per-step controller time (p50 / p99 / max, ms) of the TruckRollover-v0 reference policies on
the paper scenario, the per-solve time of the MPCs with and without the estimator, the explicit
law's point location (bounded vs exhaustive scan) and the cost of building ``empc`` instances.

    python benchmarks/bench_truck_controllers.py [--repeats 3] [--held-out 20] [--before REV]
        [--cold-start]

The MPCs solve once per sample Ts (every second 20 ms env step by default); "per solve" rows
time ``solve_qp`` (QP assembly + solve for ``mpc``; point location + affine map, or the
implicit fallback, for ``empc``), "per step" rows every predict() call.  Point location is
measured over the paper scenario and ``--held-out`` randomized seeds from 1000 (not used to
build the laws).  ``--before REV`` adds a row for git revision REV's point location
(``vehgym/baselines/explicit_mpc.py``) and stored laws, in the same run.  ``--cold-start``
times ``make("empc", env)`` in fresh processes (imports excluded) with the on-disk region cache
off, cold (first write) and warm.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import vehgym  # noqa: F401
from vehgym.baselines import available, make
from vehgym.baselines.truck_empc import TruckEMPC
from vehgym.baselines.truck_mpc import TruckMPC, TruckMPCDesign
from vehgym.evaluation import rollout


def _timed(ctrl):
    """Wrap ``solve_qp``: wall time and this thread's CPU time per solve (s).  The CPU time
    (``time.thread_time``) leaves out the time the OS ran other processes, so on a loaded
    machine it is the better measure of the work a solve costs."""
    times: list[float] = []
    cpu: list[float] = []
    inner = ctrl.solve_qp

    def solve_qp(args):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        u = inner(args)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        return u

    ctrl.solve_qp = solve_qp
    return times, cpu


def _row(name, t_ms, extra=""):
    t = np.asarray(t_ms)
    print(
        f"{name:28s} {np.percentile(t, 50):9.4f} {np.percentile(t, 99):9.4f} {t.max():9.4f}  {extra}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--held-out", type=int, default=20)
    ap.add_argument("--only", default="", help="run only the per-solve variants containing this")
    ap.add_argument("--before", default="", help="git revision to compare the point location to")
    ap.add_argument("--cold-start", action="store_true", help="time make('empc') in new processes")
    args = ap.parse_args()
    if args.cold_start:
        _cold_start()

    print("building controllers in a fresh process (ms)")
    env = gym.make("TruckRollover-v0")
    env.reset(seed=0)
    for name in ("empc", "empc", "empc", "mpc"):
        t0 = time.perf_counter()
        make(name, env)  # binds and builds (env is reset): the law's regions on the first
        print(f"  make({name!r}, env): {1e3 * (time.perf_counter() - t0):9.2f}")

    print("\nper step on the paper scenario (ms):      p50       p99       max")
    for name in available("TruckRollover-v0") if args.repeats else []:
        steps = []
        for _ in range(args.repeats):
            env = gym.make("TruckRollover-v0")
            ep = rollout(env, make(name, env), seed=0, policy_name=name)
            steps.append(ep.trajectory["controller_time_s"] * 1e3)
        _row(name, np.concatenate(steps))

    print(
        "\nper solve, paper + held-out seeds (ms):   p50       p99       max   "
        "(wall; then thread CPU time p50 / p99 / max)"
    )
    seeds = [(0, "paper")] + [(1000 + i, "random") for i in range(args.held_out)]
    variants = {
        "mpc (daqp, estimator)": lambda: make("mpc", "TruckRollover-v0"),
        "mpc (daqp, no estimator)": lambda: make("mpc-paper", "TruckRollover-v0"),
        "mpc (osqp, estimator)": lambda: TruckMPC(
            dataclasses.replace(TruckMPCDesign(), backend="osqp")
        ),
        "empc (bounded, estimator)": lambda: make("empc", "TruckRollover-v0"),
        "empc (bounded, no estimator)": lambda: make("empc-paper", "TruckRollover-v0"),
        "empc (scan, estimator)": lambda: _scan(make("empc", "TruckRollover-v0")),
    }
    if args.before:
        variants[f"empc (before: {args.before}, estimator)"] = lambda: _before(args.before)
    for label, factory in variants.items():
        if args.only not in label:
            continue
        t_all, c_all, steps_all, fallbacks, solves, misses = [], [], [], 0, 0, 0
        stages = np.zeros(4, dtype=int)
        for seed, sc in seeds:
            ctrl = factory()
            times, cpu = _timed(ctrl)
            rollout(gym.make("TruckRollover-v0", scenario=sc), ctrl, seed=seed)
            t_all += times
            c_all += cpu
            if isinstance(ctrl, TruckEMPC):
                fallbacks += ctrl.fallbacks
                solves += len(ctrl.regions)
                steps_all += ctrl.law.walk_steps
                misses += ctrl.law.walk_misses
                if hasattr(ctrl.law, "stage_counts"):
                    stages = stages + ctrl.law.stage_counts
        c = np.asarray(c_all) * 1e3
        extra = f"cpu {np.percentile(c, 50):.4f} / {np.percentile(c, 99):.4f} / {c.max():.4f}"
        if solves:
            w = np.asarray(steps_all) if steps_all else np.zeros(1)
            extra += (
                f"; fallbacks {fallbacks}/{solves} ({100 * fallbacks / solves:.2f} %); walk misses"
                f" {misses}; facets crossed p50 {np.percentile(w, 50):.0f} p99"
                f" {np.percentile(w, 99):.0f} max {w.max():.0f}"
            )
            if stages.any():
                extra += f"; found by walk / candidates / top / none {'/'.join(map(str, stages))}"
        _row(label, np.asarray(t_all) * 1e3, extra)


def _scan(ctrl: TruckEMPC) -> TruckEMPC:
    """``empc`` with the exhaustive scan point location (unbounded; for comparison)."""
    inner = ctrl.reset

    def reset(env):
        inner(env)
        if ctrl.law is not None:
            ctrl.law.method = "scan"

    ctrl.reset = reset
    return ctrl


_BEFORE: dict = {}


def _git_show(rev: str, path: str) -> str:
    root = Path(__file__).resolve().parents[1]
    return subprocess.run(
        ["git", "show", f"{rev}:{path}"], cwd=root, check=True, capture_output=True, text=True
    ).stdout


def _before(rev: str) -> TruckEMPC:
    """``empc`` with revision ``rev``'s ExplicitLaw (point location) and stored laws: the same
    controller, QP and fallback, so only the point location and the region set differ."""
    if "module" not in _BEFORE:
        # a real file: numba's cache=True needs one to locate its cache
        src = Path(tempfile.gettempdir()) / f"vehgym_before_{rev}" / "explicit_mpc_before.py"
        src.parent.mkdir(parents=True, exist_ok=True)
        src.write_text(_git_show(rev, "vehgym/baselines/explicit_mpc.py"))
        name = "vehgym.baselines._before_explicit_mpc"
        spec = importlib.util.spec_from_file_location(name, src)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
        _BEFORE["module"] = mod
    ctrl = make("empc", "TruckRollover-v0")
    assert isinstance(ctrl, TruckEMPC)
    inner = ctrl.reset

    def reset(env):
        inner(env)
        v = ctrl.design.v_design
        if ctrl.law is None or v is None:
            return
        if v not in _BEFORE:
            data = json.loads(_git_show(rev, f"vehgym/baselines/data/truck_empc_of_v{v:.1f}.json"))
            sets = [tuple(a) for a in data["active_sets"]]
            law = _BEFORE["module"].ExplicitLaw(ctrl.law.qp, sets, data["counts"], n_out=3)
            # compile its kernels now (this copy is not in numba's cache): no JIT in the timings
            warm = law.fresh()
            for th in (np.zeros(ctrl.law.qp.F.shape[1]), np.ones(ctrl.law.qp.F.shape[1])):
                warm.evaluate(th)
                warm.method = "scan"
            _BEFORE[v] = law
        ctrl.law = _BEFORE[v].fresh()

    ctrl.reset = reset
    return ctrl


_COLD = """
import time, gymnasium as gym, vehgym
from vehgym.baselines import make
import vehgym.baselines.truck_empc  # imports (scipy, numba) are not part of the build
env = gym.make("TruckRollover-v0"); env.reset(seed=0)
t0 = time.perf_counter(); c = make("empc", env); t1 = time.perf_counter()
make("empc", env); t2 = time.perf_counter()
print(f"{1e3 * (t1 - t0):.0f} {1e3 * (t2 - t1):.2f} {c.meta['regions_from']} {c.law.n_regions}")
"""


def _cold_start(repeats: int = 3) -> None:
    """make("empc", env) for the paper scenario in fresh processes: region cache off / cold
    (computed and written) / warm (read back)."""
    print("make('empc', env) in a fresh process, imports excluded (ms): first, second instance")
    with tempfile.TemporaryDirectory() as d:
        for label, cache in (("cache off", ""), ("cold cache", d), ("warm cache", d)):
            for _ in range(repeats if label != "cold cache" else 1):
                env = {**os.environ, "VEHGYM_CACHE_DIR": cache}
                out = subprocess.run(
                    [sys.executable, "-c", _COLD], env=env, capture_output=True, text=True
                )
                print(f"  {label:10s}: {out.stdout.strip() or out.stderr.strip()[-300:]}")
        sizes = [f.stat().st_size for f in Path(d).glob("*.npz")]
        print(f"  cache file: {sum(sizes) / 1e6:.1f} MB")


if __name__ == "__main__":
    main()

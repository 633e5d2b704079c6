#!/usr/bin/env python
"""Per-step controller time (p50 / p99 / max, ms) of the TruckRollover-v0 reference policies on
the paper scenario, the per-solve time of the MPCs with and without the estimator, the explicit
law's point location (bounded vs exhaustive scan) and the cost of building ``empc`` instances.

    python benchmarks/bench_truck_controllers.py [--repeats 3] [--held-out 20] [--before REV]
        [--cold-start] [--replays K]

The MPCs solve once per sample Ts (every second 20 ms env step by default); "per solve" rows
time the whole sample, observation to action (``TruckMPC._solve``: the estimator update, θ /
QP assembly, the solve, the brake gating; for ``empc`` one compiled call, for ``mpc`` two
compiled calls around DAQP (``TruckMPC.FUSED``), or the Python path for "python path"), "per
step" rows every predict() call.  Point location is
measured over the paper scenario and ``--held-out`` randomized seeds from 1000 (not used to
build the laws).  ``--before REV`` adds a row for git revision REV's point location
(``vehgym/baselines/explicit_mpc.py``) and stored laws, in the same run.  ``--cold-start``
times ``make("empc", env)`` in fresh processes (imports excluded) with the on-disk region cache
off, cold (first write) and warm.

``--replays K`` (K >= 3 for the worst case) runs the per-solve closed loops K times over the
same seeds.  The loops are deterministic, so sample i of every repeat is the same computation
(checked: the same θ, region, answer source and action bit for bit); the **minimum** of each
sample's K CPU times is what the code needs, the rest is the machine (scheduler, steal time,
cache state left by other jobs).  The report gives the raw max (machine jitter included) next
to the max over samples of the per-sample minimum, and the same two numbers for a fixed
compiled workload (:func:`_floor_work`, ~14 µs) timed the same way right after every sample:
the VM's timing floor.  Each row also names its slowest sample by that minimum (seed, sample
index, its K times, answer source), so a slow sample can be replayed and looked into.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import importlib.util
import inspect
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np

import vehgym  # noqa: F401
from vehgym.baselines import available, make
from vehgym.baselines.explicit_mpc import ExplicitLaw, active_set_of, solve_exact
from vehgym.baselines.truck_empc import TruckEMPC
from vehgym.baselines.truck_mpc import TruckMPC, TruckMPCDesign
from vehgym.evaluation import rollout

_GC = [0]  # garbage collections started so far (gc.callbacks)
gc.callbacks.append(lambda phase, info: _GC.__setitem__(0, _GC[0] + (phase == "start")))


@numba.njit(cache=True)
def _floor_work(M, x, reps):  # pragma: no cover - compiled
    """A fixed compiled workload (``reps`` products of the (202, 54) matrix M with x, the size
    of the law's b(θ); ~14 µs at reps = 2, strict IEEE order: a serial chain of adds): the same
    work on every call, so the spread of its
    timings in the closed loop is the machine's, not the code's."""
    acc = 0.0
    for r in range(reps):
        for i in range(M.shape[0]):
            s = 0.0
            for k in range(M.shape[1]):
                s += M[i, k] * x[k]
            acc += s * (r + 1)
    return acc


_FLOOR_M = np.random.default_rng(7).normal(size=(202, 54))
_FLOOR_X = np.random.default_rng(8).normal(size=54)
_FLOOR_REPS = 2


def _timed(ctrl, gc_hits: list[int] | None = None, record: dict | None = None):
    """Wrap ``_solve`` (one sample, observation to action): wall time and this thread's CPU
    time per solve (s).  The CPU time (``time.thread_time``) leaves out the time the OS ran
    other processes, so on a loaded machine it is the better measure of the work a solve
    costs.  ``gc_hits`` collects the indices of solves during which the garbage collector ran.

    ``record`` (a dict of lists; ``--replays``): per sample, the identity of the computation
    (the action, u_prev, and for the fused ``empc`` θ; region and source come from the
    controller) and the CPU time of :func:`_floor_work` run right after the sample."""
    times: list[float] = []
    cpu: list[float] = []
    inner = ctrl._solve

    def _solve(obs):
        g0 = _GC[0]
        c0 = time.thread_time()
        t0 = time.perf_counter()
        a = inner(obs)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        if gc_hits is not None and _GC[0] != g0:
            gc_hits.append(len(times) - 1)
        if record is not None:
            c1 = time.thread_time()
            _floor_work(_FLOOR_M, _FLOOR_X, _FLOOR_REPS)
            record["floor"].append(time.thread_time() - c1)
            fz = getattr(ctrl, "_fz", None)
            theta = fz.theta if fz is not None else np.zeros(0)
            record["ident"].append(
                np.concatenate([np.asarray(a, float), np.asarray(ctrl._u_prev, float), theta])
            )
        return a

    ctrl._solve = _solve
    return times, cpu


def _row(name, t_ms, extra=""):
    t = np.asarray(t_ms)
    print(
        f"{name:36s} {np.percentile(t, 50):9.4f} {np.percentile(t, 99):9.4f} {t.max():9.4f}  {extra}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--held-out", type=int, default=20)
    ap.add_argument(
        "--only",
        default="",
        help="run only the per-solve variants whose label contains one of these comma-separated "
        "parts, e.g. 'daqp,bounded,all lists' (labels hold commas themselves: 'empc (bounded' "
        "picks the bounded empc rows, ' estimator)' would pick every row with the estimator)",
    )
    ap.add_argument("--before", default="", help="git revision to compare the point location to")
    ap.add_argument("--cold-start", action="store_true", help="time make('empc') in new processes")
    ap.add_argument(
        "--gc-freeze",
        action="store_true",
        help="gc.freeze() before the per-solve runs (what a real-time loop would do)",
    )
    ap.add_argument(
        "--components",
        action="store_true",
        help="time the explicit law's pieces (b(θ), a region test, the hot-started QP) and exit",
    )
    ap.add_argument(
        "--replays",
        type=int,
        default=1,
        help="run the per-solve closed loops this many times (>= 3: the per-sample minimum, "
        "the jitter-free worst case, and the timing floor of a fixed compiled workload)",
    )
    args = ap.parse_args()
    if args.components:
        _components(args.held_out)
        return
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
        "mpc (daqp, python path, estimator)": lambda: _python_path(make("mpc", "TruckRollover-v0")),
        "mpc (osqp, estimator)": lambda: TruckMPC(
            dataclasses.replace(TruckMPCDesign(), backend="osqp")
        ),
        "empc (bounded, estimator)": lambda: make("empc", "TruckRollover-v0"),
        "empc (python path, estimator)": lambda: _python_path(make("empc", "TruckRollover-v0")),
        "empc (bounded, python miss glue, estimator)": lambda: _python_miss(
            make("empc", "TruckRollover-v0")
        ),
        "empc (bounded, no estimator)": lambda: make("empc-paper", "TruckRollover-v0"),
        "empc (scan, estimator)": lambda: _scan(make("empc", "TruckRollover-v0")),
        "empc (walk, no lists, estimator)": lambda: _lists(make("empc", "TruckRollover-v0"), 0),
        "empc (walk, all lists, estimator)": lambda: _lists(
            make("empc", "TruckRollover-v0"), 1 << 30
        ),
    }
    if args.before:
        variants[f"empc (before: {args.before}, estimator)"] = lambda: _before(args.before)
    wanted = args.only.split(",")
    variants = {k: v for k, v in variants.items() if any(w in k for w in wanted)}
    acc = {
        label: {
            "t": [],
            "c": [],
            "steps": [],
            "qp": 0,
            "n": 0,
            "misses": 0,
            "outside": 0,
            "gc": [],
            "src": [],
        }
        for label in variants
    }
    stages = {label: np.zeros(4, dtype=int) for label in variants}
    if args.gc_freeze:
        gc.collect()
        gc.freeze()  # everything built so far leaves the collector's generations
    # Seeds outer, variants inner: the load of a shared machine drifts over minutes, so every
    # variant sees the same load (a variant-by-variant loop skewed medians by up to 70 %); the
    # order rotates per seed, so no variant always runs after the same one (whose memory
    # traffic sets the cache state it starts from).
    order = list(variants.items())
    replays = max(1, args.replays)
    # per variant and repeat: CPU times, sample identities, floor timings, sources, regions
    rec = {
        label: [
            {"c": [], "ident": [], "floor": [], "src": [], "regions": [], "where": []}
            for _ in range(replays)
        ]
        for label in variants
    }
    for rep, (i, (seed, sc)) in (
        (rep, item) for rep in range(replays) for item in enumerate(seeds)
    ):
        r = i % len(order) if order else 0
        for label, factory in order[r:] + order[:r]:
            ctrl = factory()
            rr = rec[label][rep]
            record = {"floor": rr["floor"], "ident": rr["ident"]} if replays > 1 else None
            hits: list[int] = []
            times, cpu = _timed(ctrl, hits, record)
            rollout(gym.make("TruckRollover-v0", scenario=sc), ctrl, seed=seed)
            rr["c"] += cpu
            rr["where"] += [(seed, s) for s in range(len(cpu))]
            if isinstance(ctrl, TruckEMPC):
                rr["src"] += ctrl.sources
                rr["regions"] += ctrl.regions
            if rep:
                continue  # the per-variant report below is the first repeat's
            a = acc[label]
            a["gc"] += [len(a["t"]) + i for i in hits]
            a["t"] += times
            a["c"] += cpu
            if isinstance(ctrl, TruckEMPC):
                a["qp"] += ctrl.fallbacks
                a["outside"] += getattr(ctrl, "outside", 0)
                a["n"] += len(ctrl.regions)
                a["src"] += getattr(ctrl, "sources", [])
                a["steps"] += ctrl.law.walk_steps
                a["misses"] += ctrl.law.walk_misses
                if hasattr(ctrl.law, "stage_counts"):
                    stages[label] = stages[label] + ctrl.law.stage_counts
    for label, a in acc.items():
        c = np.asarray(a["c"]) * 1e3
        extra = f"cpu {np.percentile(c, 50):.4f} / {np.percentile(c, 99):.4f} / {c.max():.4f}"
        if a["gc"]:
            quiet = np.delete(c, a["gc"])
            extra += f" ({len(a['gc'])} solves with a GC pause; max without {quiet.max():.4f})"
        if a["n"]:
            w = np.asarray(a["steps"]) if a["steps"] else np.zeros(1)
            extra += (
                f"; QP answers {a['qp']}/{a['n']} ({100 * a['qp'] / a['n']:.2f} %; outside"
                f" every stored region {a['outside']}); walk misses {a['misses']}; facets"
                f" crossed p50 {np.percentile(w, 50):.0f} p99 {np.percentile(w, 99):.0f} max"
                f" {w.max():.0f}"
            )
            if len(a["src"]) == c.size:
                slow = np.argsort(-c)[: max(1, c.size // 100)]
                src = np.asarray(a["src"])
                located = int(np.sum(src[slow] == ExplicitLaw.LOCATED))
                extra += f"; slowest 1 %: {located} located, {slow.size - located} QP"
                hit = src == ExplicitLaw.LOCATED
                extra += f"; CPU max located {c[hit].max():.4f}" if hit.any() else ""
                extra += f", QP answers {c[~hit].max():.4f}" if (~hit).any() else ""
            if stages[label].any():
                extra += "; found by walk / candidates / top / none " + "/".join(
                    map(str, stages[label])
                )
        _row(label, np.asarray(a["t"]) * 1e3, extra)
    if replays > 1:
        _replay_report(rec)


def _replay_report(rec: dict) -> None:
    """The ``--replays`` report: per variant the raw CPU p50 / p99 / max over every sample of
    every repeat (machine jitter included), then the same of the per-sample minimum over the
    repeats (the cost the code needs), by answer source for ``empc``, and the fixed
    workload's raw and per-sample-minimum figures from the same loops (the timing floor)."""
    print(
        "\nper sample over --replays repeats of the same closed loops (thread CPU ms, "
        "p50 / p99 / max)"
    )
    q = lambda t: f"{np.percentile(t, 50):.4f} / {np.percentile(t, 99):.4f} / {t.max():.4f}"  # noqa: E731
    floors_raw, floors_min = [], []
    for label, reps in rec.items():
        k = len(reps)
        n = {len(r["c"]) for r in reps}
        if len(n) != 1:
            print(f"  {label}: repeats differ in length {sorted(n)}: not the same samples")
            continue
        ident = [np.array(r["ident"]) for r in reps]
        same = all(np.array_equal(ident[0], x) for x in ident[1:])
        same &= all(r["src"] == reps[0]["src"] and r["regions"] == reps[0]["regions"] for r in reps)
        C = np.array([r["c"] for r in reps]) * 1e3  # (k, samples)
        cmin = C.min(axis=0)
        line = (
            f"  {label}: {C.shape[1]} samples x {k} repeats, identical (θ, region, source, "
            f"action, u_prev) in every repeat: {'yes' if same else 'NO'}\n"
            f"      raw, machine jitter included: {q(C.ravel())}; samples > 0.3 ms: "
            f"{int(np.sum(C > 0.3))} of {C.size}\n"
            f"      per-sample minimum over the {k} repeats (the code's cost): {q(cmin)}; "
            f"samples > 0.3 ms: {int(np.sum(cmin > 0.3))}"
        )
        worst = int(np.argmax(cmin))
        seed, sample = reps[0]["where"][worst]
        line += (
            f"\n      slowest per-sample minimum: seed {seed}, sample {sample} (repeats "
            + ", ".join(f"{c:.4f}" for c in C[:, worst])
            + " ms)"
        )
        src = np.asarray(reps[0]["src"])
        if src.size == cmin.size:
            names = {
                ExplicitLaw.LOCATED: "located",
                ExplicitLaw.QP_IN_REGION: "QP, in a stored region",
                ExplicitLaw.QP_OUTSIDE: "QP, outside every stored region",
                ExplicitLaw.QP_FAILED: "QP failed (implicit MPC)",
            }
            line += f", {names.get(int(src[worst]), int(src[worst]))}"
            hit = src == ExplicitLaw.LOCATED
            for name, m in (("located", hit), ("QP answers", ~hit)):
                if m.any():
                    line += f"\n        {name} ({int(m.sum())}): {q(cmin[m])}"
        print(line)
        Fl = np.array([r["floor"] for r in reps]) * 1e3
        floors_raw.append(Fl.ravel())
        floors_min.append(Fl.min(axis=0))
    if floors_raw:
        fr, fm = np.concatenate(floors_raw), np.concatenate(floors_min)
        work = _floor_replayed()
        print(
            f"  timing floor: the fixed compiled workload ({work:.1f} µs back to back), timed "
            f"right after every sample above:\n      raw {q(fr)} (> 0.3 ms: "
            f"{int(np.sum(fr > 0.3))} of {fr.size}); per-sample minimum {q(fm)}"
        )


def _floor_replayed(n: int = 2000) -> float:
    """Thread CPU µs per call of :func:`_floor_work` back to back (its cost without the loop)."""
    _floor_work(_FLOOR_M, _FLOOR_X, _FLOOR_REPS)
    c0 = time.thread_time()
    for _ in range(n):
        _floor_work(_FLOOR_M, _FLOOR_X, _FLOOR_REPS)
    return (time.thread_time() - c0) / n * 1e6


def _components(held_out: int) -> None:
    """Per-call time of the explicit law's pieces, replayed on the recorded closed-loop
    parameters of the paper scenario and ``held_out`` seeds (the kernels back to back, so their
    data stay in cache: the work itself, without the closed loop's cache misses), and the
    same replay of :meth:`ExplicitLaw.solve` by answer source."""
    from vehgym.baselines._law_qp import HotStartQP
    from vehgym.baselines._point_location import _inside, b_vector
    from vehgym.baselines.truck_empc import pack_theta

    class Recording(TruckEMPC):
        def solve_qp(self, args):
            self.thetas.append(pack_theta(args))
            return super().solve_qp(args)

        def reset(self, env):
            super().reset(env)
            self.thetas = []

    runs = []
    for seed, sc in [(0, "paper")] + [(1000 + i, "random") for i in range(held_out)]:
        c = Recording()
        rollout(gym.make("TruckRollover-v0", scenario=sc), c, seed=seed)
        runs.append((c.law, np.array(c.thetas)))
    tc = time.thread_time

    def per_call(f, n=200) -> float:
        f()
        t0 = tc()
        for _ in range(n):
            f()
        return (tc() - t0) / n * 1e6

    law, T = runs[0]
    a, th = law.arrays, T[200]
    j = law.locate_scan(th)
    b, z = np.empty(law._w0.size), np.empty(law.qp.H.shape[0])
    lc = (law._Wcols, law._Wc, law._w0, b)
    ins = (th, b, j, law._G, a["Z"], a["z0"], a["act_ptr"], a["Lam"], a["lam0"], a["dsc"])
    print("explicit law pieces, replayed (thread CPU µs per call):")
    print(
        f"  b(θ) = Wθ + w0 (dense over W's {law._Wcols.size} nonzero columns): "
        f"{per_call(lambda: b_vector(th, *lc), 5000):.2f}"
    )
    print(
        "  one region test (θ inside):                         "
        f"{per_call(lambda: _inside(*ins, a['psc'], law.tol, z), 5000):.2f}"
    )
    qp = law.qp
    hq = HotStartQP(qp.H, qp.F, qp.f0, qp.G)
    bb = qp.W @ th + qp.w0
    _, lam, _ = hq.solve(th, bb, np.zeros(0, dtype=np.int64))
    act = np.flatnonzero(lam)
    cold = per_call(lambda: hq.solve(th, bb, np.zeros(0, dtype=np.int64)))
    it_cold = hq.iterations
    warm = per_call(lambda: hq.solve(th, bb, act))
    print(
        f"  hot-started QP, cold ({it_cold} iterations): {cold:.1f}; from the optimal active "
        f"set ({hq.iterations}): {warm:.1f}"
    )
    ts: dict[int, list[float]] = {}
    for law, T in runs:
        w = law.fresh()
        w.max_list_tests = TruckEMPC.LIST_TESTS
        for th in T:
            t0 = tc()
            _, _, src = w.solve(th)
            ts.setdefault(src, []).append(tc() - t0)
    names = {0: "located", 1: "QP, stored region", 2: "QP, outside every region"}
    allt = np.concatenate([np.asarray(v) for v in ts.values()]) * 1e3
    print(
        "  ExplicitLaw.solve replayed, ms p50 / p99 / max: "
        f"{np.percentile(allt, 50):.4f} / {np.percentile(allt, 99):.4f} / {allt.max():.4f}"
    )
    for src, v in sorted(ts.items()):
        t = np.asarray(v) * 1e3
        print(
            f"    {names.get(src, src)} ({t.size}): {np.percentile(t, 50):.4f} / "
            f"{np.percentile(t, 99):.4f} / {t.max():.4f}"
        )


def _scan(ctrl: TruckEMPC) -> TruckEMPC:
    """``empc`` with the exhaustive scan point location (unbounded; for comparison)."""
    inner = ctrl.reset

    def reset(env):
        inner(env)
        if ctrl.law is not None:
            ctrl.law.method = "scan"

    ctrl.reset = reset
    return ctrl


def _python_path(ctrl: TruckMPC) -> TruckMPC:
    """``empc`` / ``mpc`` on the Python path (numpy calls per sample) instead of the fused
    kernels."""
    ctrl.FUSED = False
    return ctrl


def _python_miss(ctrl: TruckEMPC) -> TruckEMPC:
    """``empc`` fused, but a miss's glue around DAQP in Python (ExplicitLaw.solve_missed)."""
    ctrl.COMPILED_MISS = False
    return ctrl


def _lists(ctrl: TruckEMPC, n: int) -> TruckEMPC:
    """``empc`` with at most ``n`` candidate/top-list region tests after a failed walk."""
    ctrl.LIST_TESTS = n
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
        code = _git_show(rev, "vehgym/baselines/explicit_mpc.py")
        try:  # that revision's compiled point location, if it had one
            loc = _git_show(rev, "vehgym/baselines/_point_location.py")
        except subprocess.CalledProcessError:
            loc = ""
        if loc:
            (src.parent / "point_location_before.py").write_text(loc)
            lname = "vehgym.baselines._before_point_location"
            lspec = importlib.util.spec_from_file_location(
                lname, src.parent / "point_location_before.py"
            )
            assert lspec is not None and lspec.loader is not None
            lmod = importlib.util.module_from_spec(lspec)
            sys.modules[lname] = lmod
            lspec.loader.exec_module(lmod)
            code = code.replace("from ._point_location import", f"from {lname} import")
        src.write_text(code)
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
            cls = _BEFORE["module"].ExplicitLaw
            kw = {}
            if "transitions" in inspect.signature(cls).parameters:
                kw["transitions"] = [tuple(t) for t in data.get("transitions", [])]
            law = cls(ctrl.law.qp, sets, data["counts"], n_out=3, **kw)
            # compile its kernels now (this copy is not in numba's cache): no JIT in the timings
            warm = law.fresh()
            for th in (np.zeros(ctrl.law.qp.F.shape[1]), np.ones(ctrl.law.qp.F.shape[1])):
                warm.evaluate(th)
                warm.method = "scan"
            _BEFORE[v] = law
        old = _BEFORE[v].fresh()
        old.max_list_tests = 0  # TruckEMPC.LIST_TESTS before the fused kernel (ab26da9)
        # a revision whose law answers misses itself (solve) runs as it did; older ones get
        # their miss path wrapped (_OldLaw); either way the Python path (not an ExplicitLaw)
        ctrl.law = old if hasattr(old, "solve") else _OldLaw(old)

    ctrl.reset = reset
    return ctrl


class _OldLaw:
    """An old revision's ExplicitLaw behind today's ``solve``, with that revision's miss path
    (a cold DAQP solve of the law's mpQP, then :meth:`anchor` on its active set)."""

    def __init__(self, law) -> None:
        self._law = law

    def __getattr__(self, name):
        return getattr(self._law, name)

    def __setattr__(self, name, value):
        if name == "_law":
            object.__setattr__(self, name, value)
        elif name != "max_list_tests":  # (no such setting then)
            setattr(self._law, name, value)

    def solve(self, theta):
        du, j = self._law.evaluate(theta)
        if j >= 0:
            return du, j, ExplicitLaw.LOCATED
        z, flag = solve_exact(self._law.qp, theta)
        if flag <= 0:
            return None, -1, ExplicitLaw.QP_FAILED
        self._law.anchor(theta, active_set_of(self._law.qp, theta, z))
        return z[:3], -1, ExplicitLaw.QP_OUTSIDE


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

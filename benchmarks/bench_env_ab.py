#!/usr/bin/env python
"""Same-run A/B of env speed: the working tree (or ``--after REV``) against ``--before REV``.

    python benchmarks/bench_env_ab.py --before 3046a79 [--after REV] [--envs ID ...]
        [--modes single native] [--n 64] [--rounds 3] [--check]

Each revision is checked out with ``git worktree add --detach`` into a temporary directory (the
working tree itself is used as is, uncommitted edits included, when ``--after`` is not given).
Every measurement runs in a fresh subprocess with ``PYTHONPATH`` set to that tree, so each side
imports its own ``vehgym`` and its own numba kernels; the two sides alternate (A B, then B A, ...)
for ``--rounds`` rounds so that both see the same machine load, and each side's best is
reported with the ratio after / before.  Before timing, every tree's kernels are compiled once in
an untimed subprocess (the numba disk cache of a fresh checkout is empty).

What is timed (``scenario="random"`` unless ``--kwargs`` says otherwise; rendering off; random
actions from a seeded ``action_space``, pre-drawn so the sampler is not timed):

* ``single``: ``gym.make(id)`` (the wrappers a user gets), ``--warmup`` steps first, then the
  best of ``--repeats`` blocks of ``--steps`` steps, resetting at the end of each episode;
* ``native`` / ``sync``: ``gym.make_vec(id, N, vectorization_mode="vector_entry_point"`` /
  ``"sync")``, env-steps/s (N × steps/s), warm-up, best of ``--repeats`` blocks.

Rates are per second of process CPU time by default (``--clock cpu``: less sensitive to other
jobs on a shared machine than wall time; it counts every thread, so numba's ``prange`` threads
count against the native batch from 256 rows); ``--clock wall`` gives wall-clock rates.

``--check`` also dumps the single envs' outputs (observations, rewards, flags, every info value)
of ``--check-seeds`` seeded random-action episodes, with resets, from each side and compares them
bit for bit (a speed change must not change any output).

Not a test: timings depend on the machine and its load; the ratio within one run is the figure.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
ALL_ENVS = ("TruckRollover-v0", "WheelSlip-v0", "LateralTracking-v0", "Platoon-v0")


# --------------------------------------------------------------------------- worker side
def _clock(name: str) -> Any:
    return time.process_time if name == "cpu" else time.perf_counter


def _time_single(
    env_id: str, kwargs: dict, steps: int, warmup: int, repeats: int, clock: str
) -> float:
    import gymnasium as gym

    import vehgym  # noqa: F401  (registers the ids)

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    acts = [env.action_space.sample() for _ in range(2000)]
    na = len(acts)
    for i in range(warmup):
        _, _, te, tr, _ = env.step(acts[i % na])
        if te or tr:
            env.reset()
    now = _clock(clock)
    best = 0.0
    for _ in range(repeats):
        t0 = now()
        for i in range(steps):
            _, _, te, tr, _ = env.step(acts[i % na])
            if te or tr:
                env.reset()
        best = max(best, steps / (now() - t0))
    env.close()
    return best


def _time_vector(
    env_id: str, kwargs: dict, mode: str, n: int, steps: int, warmup: int, repeats: int, clock: str
) -> float:
    import gymnasium as gym

    import vehgym  # noqa: F401

    mode_name = "vector_entry_point" if mode == "native" else mode
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode_name, **kwargs)
    venv.reset(seed=0)
    venv.action_space.seed(0)
    acts = [venv.action_space.sample() for _ in range(64)]
    for i in range(warmup):
        venv.step(acts[i % len(acts)])
    now = _clock(clock)
    best = 0.0
    for _ in range(repeats):
        t0 = now()
        for i in range(steps):
            venv.step(acts[i % len(acts)])
        best = max(best, steps * n / (now() - t0))
    venv.close()
    return best


def _dump(env_id: str, kwargs: dict, seeds: int, steps: int, path: str) -> None:
    """Seeded single-env outputs (with resets) as one flat float64 stream per key, to ``path``."""
    import gymnasium as gym
    import numpy as np

    import vehgym  # noqa: F401

    out: dict[str, list[Any]] = {}

    def put(key: str, v: Any) -> None:
        out.setdefault(key, []).append(np.asarray(v, dtype=np.float64).ravel())

    for s in range(seeds):
        env = gym.make(env_id, **kwargs)
        obs, info = env.reset(seed=s)
        env.action_space.seed(s)
        put("obs", obs)
        for k in sorted(info):
            put(f"reset_info/{k}", info[k])
        for _ in range(steps):
            obs, r, te, tr, info = env.step(env.action_space.sample())
            put("obs", obs)
            put("reward", r)
            put("flags", [te, tr])
            for k in sorted(info):
                put(f"info/{k}", info[k])
            if te or tr:
                obs, info = env.reset()
                put("obs", obs)
                for k in sorted(info):
                    put(f"reset_info/{k}", info[k])
        env.close()
    np.savez(path, **{k: np.concatenate(v) for k, v in out.items()})


def _worker(args: argparse.Namespace) -> None:
    kwargs = json.loads(args.kwargs)
    if args.task == "dump":
        _dump(args.env, kwargs, args.check_seeds, args.check_steps, args.out)
        return
    if args.task == "single":
        rate = _time_single(args.env, kwargs, args.steps, args.warmup, args.repeats, args.clock)
    else:
        steps = max(1, args.steps // args.n)
        warm = max(3, args.warmup // args.n)
        rate = _time_vector(
            args.env, kwargs, args.task, args.n, steps, warm, args.repeats, args.clock
        )
    print(json.dumps({"rate": rate}))


# --------------------------------------------------------------------------- parent side
def _checkout(rev: str, tmp: Path, tag: str) -> Path:
    dest = tmp / tag
    subprocess.run(
        ["git", "-C", str(REPO), "worktree", "add", "--detach", "--quiet", str(dest), rev],
        check=True,
    )
    return dest


def _run(tree: Path, argv: list[str], env_extra: dict[str, str]) -> str:
    env = dict(os.environ, PYTHONPATH=str(tree), **env_extra)
    r = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--worker", *argv],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        raise RuntimeError(f"worker failed in {tree}: {' '.join(argv)}\n{r.stderr[-3000:]}")
    return r.stdout


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--before", default=None, help="revision A (git rev)")
    ap.add_argument("--after", default=None, help="revision B (default: the working tree)")
    ap.add_argument("--envs", nargs="*", default=list(ALL_ENVS))
    ap.add_argument("--modes", nargs="*", default=["single", "native"],
                    choices=["single", "native", "sync"])  # fmt: skip
    ap.add_argument("--n", type=int, default=64, help="sub-envs for native / sync")
    ap.add_argument("--steps", type=int, default=20000, help="env-steps per timed block")
    ap.add_argument("--warmup", type=int, default=2000, help="env-steps before timing")
    ap.add_argument("--repeats", type=int, default=3, help="timed blocks per subprocess (best)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating subprocess rounds")
    ap.add_argument("--kwargs", default='{"scenario": "random"}', help="env kwargs (JSON)")
    ap.add_argument("--clock", default="cpu", choices=["cpu", "wall"],
                    help="cpu: process CPU time (less sensitive to other jobs; the default), "
                    "wall: perf_counter")  # fmt: skip
    ap.add_argument("--threads", default=None, help="NUMBA_NUM_THREADS for the workers")
    ap.add_argument("--check", action="store_true", help="compare seeded outputs bit for bit")
    ap.add_argument("--check-seeds", type=int, default=10)
    ap.add_argument("--check-steps", type=int, default=300, help="steps per seeded run")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    # worker-only arguments
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--task", default="single", help=argparse.SUPPRESS)
    ap.add_argument("--env", default="", help=argparse.SUPPRESS)
    ap.add_argument("--out", default="", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        _worker(args)
        return 0
    if args.before is None:
        ap.error("--before REV is required")

    env_extra = {} if args.threads is None else {"NUMBA_NUM_THREADS": str(args.threads)}
    failed = False
    tmp = Path(tempfile.mkdtemp(prefix="vehgym_ab_"))
    trees: dict[str, Path] = {}
    try:
        trees["before"] = _checkout(args.before, tmp, "before")
        trees["after"] = REPO if args.after is None else _checkout(args.after, tmp, "after")
        labels = {"before": args.before, "after": args.after or "working tree"}
        common = ["--kwargs", args.kwargs, "--n", str(args.n), "--clock", args.clock]
        # compile every kernel once per tree (untimed): a fresh checkout has no numba cache
        for tree in trees.values():
            for eid in args.envs:
                for mode in args.modes:
                    _run(tree, ["--task", mode, "--env", eid, "--steps", "200", "--warmup", "50",
                                "--repeats", "1", *common], env_extra)  # fmt: skip
        results: dict[str, Any] = {"before": labels["before"], "after": labels["after"]}
        print(f"A = {labels['before']}, B = {labels['after']}; best of {args.rounds} rounds x "
              f"{args.repeats} blocks; native/sync N = {args.n}; {args.clock} clock")  # fmt: skip
        print(f"{'env':22s} {'mode':8s} {'A':>12s} {'B':>12s} {'B/A':>7s}   rounds A | B")
        for eid in args.envs:
            for mode in args.modes:
                rates: dict[str, list[float]] = {"before": [], "after": []}
                for k in range(args.rounds):
                    order = ("before", "after") if k % 2 == 0 else ("after", "before")
                    for side in order:
                        out = _run(trees[side], ["--task", mode, "--env", eid, "--steps",
                                                 str(args.steps), "--warmup", str(args.warmup),
                                                 "--repeats", str(args.repeats), *common],
                                   env_extra)  # fmt: skip
                        rates[side].append(json.loads(out.strip().splitlines()[-1])["rate"])
                a, b = max(rates["before"]), max(rates["after"])
                results.setdefault("rates", {}).setdefault(eid, {})[mode] = rates
                rounds = (
                    " ".join(f"{x:,.0f}" for x in rates["before"])
                    + " | "
                    + " ".join(f"{x:,.0f}" for x in rates["after"])
                )
                print(f"{eid:22s} {mode:8s} {a:12,.0f} {b:12,.0f} {b / a:7.3f}   {rounds}",
                      flush=True)  # fmt: skip
        if args.check:
            import numpy as np

            print(f"\nbit-for-bit check: {args.check_seeds} seeds x {args.check_steps} steps")
            for eid in args.envs:
                dumps = {}
                for side, tree in trees.items():
                    path = str(tmp / f"{side}_{eid}.npz")
                    _run(tree, ["--task", "dump", "--env", eid, "--check-seeds",
                                str(args.check_seeds), "--check-steps", str(args.check_steps),
                                "--out", path, "--kwargs", args.kwargs], env_extra)  # fmt: skip
                    dumps[side] = dict(np.load(path))
                a, b = dumps["before"], dumps["after"]
                diff = sorted(set(a) ^ set(b))
                diff += [k for k in sorted(set(a) & set(b))
                         if a[k].shape != b[k].shape
                         or not np.array_equal(a[k], b[k], equal_nan=True)]  # fmt: skip
                n_values = sum(v.size for v in a.values())
                verdict = "identical" if not diff else f"DIFFER in {diff[:8]}"
                print(f"{eid:22s} {n_values:,} values: {verdict}")
                results.setdefault("check", {})[eid] = diff
                failed = failed or bool(diff)
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(results, indent=2))
    finally:
        for tree in trees.values():
            if tree != REPO:
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force",
                                str(tree)], check=False)  # fmt: skip
        shutil.rmtree(tmp, ignore_errors=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark (not a test): LateralTracking-v0 guarantee controllers and set computation.

* Per-step time (p50/p99) of ``mpc`` (tube), ``mpc-nominal``, ``empc`` and the safety filter
  (around a uniformly random policy) in closed loop with the env on the paper S-curve and on a
  30 s ``random-clothoid`` road: the controllers' own ``stats()`` (time inside ``predict``,
  observation checks included).
* Set computation time and size: the guarantee design (LQ gain, mismatch sampling, tube,
  Gilbert–Tan terminal set, filter set) for the tube and the nominal design at 75 km/h and, for
  the tube design, at other speeds (whether the set is non-empty there).

Run (BLAS single-threaded, as the MPC recommends)::

    OPENBLAS_NUM_THREADS=1 nice -n 10 python benchmarks/bench_lateral_controllers.py [--quick]

Prints a table and writes ``results/bench_lateral_controllers.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import vehgym  # noqa: F401  (registers the env ids)
from vehgym.baselines import make
from vehgym.baselines.lateral_guarantee import GuaranteeDesign, design_sets
from vehgym.models.lateral_params import PAPER_DT, PAPER_SPEED, LateralConstraints, LateralParams
from vehgym.safety import FilteredPolicy


class _Random:
    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.rng.uniform(-1, 1, size=(1,)).astype(np.float32), state


def closed_loop(policy_name: str, scenario: str, seed: int = 1000) -> dict[str, float]:
    env = gym.make("LateralTracking-v0", scenario=scenario)
    obs, _ = env.reset(seed=seed)
    if policy_name == "random+filter":
        pol = FilteredPolicy(_Random(seed), name=policy_name)
        pol.reset(env)
    else:
        pol = make(policy_name, env)
    viol, done = 0, False
    t0 = time.perf_counter()
    steps = 0
    while not done:
        a, _ = pol.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        done = term or trunc
        steps += 1
        viol += int(info["constraint_violated"]) + int(info["delta_rate_violated"])
    wall = time.perf_counter() - t0
    st = pol.stats()
    out = {"steps": steps, "violations": viol, "wall_s": wall}
    for k in (
        "time_ms_p50",
        "time_ms_p99",
        "filter_ms_p50",
        "filter_ms_p99",
        "filter_intervention_rate",
        "coverage",
        "infeasible_steps",
    ):
        if k in st:
            out[k] = st[k]
    return out


def set_build(v_x: float, tube: bool) -> dict[str, float]:
    p = LateralParams()
    c = LateralConstraints.from_params(p, v_x)
    t0 = time.perf_counter()
    try:
        s = design_sets(p, c, v_x, PAPER_DT, GuaranteeDesign(tube=tube), record_volume=False)
    except Exception as exc:  # an empty mismatch region etc.: report, do not crash the table
        return {"v_x": v_x, "tube": tube, "error": repr(exc)}
    return {
        "v_x": v_x,
        "tube": tube,
        "build_s": time.perf_counter() - t0,
        "mismatch_s": s.mismatch_time_s,
        "k_star": s.k_star,
        "terminal_facets": s.terminal.n_facets,
        "filter_facets": s.filter_set.n_facets,
        "empty": s.empty,
        "chebyshev_radius": float(s.terminal.chebyshev()[1]) if not s.empty else float("nan"),
        "eps_yaw_rate": float(s.eps[3]),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="paper scenario and 75 km/h only")
    ap.add_argument("--out", type=Path, default=Path("results/bench_lateral_controllers.json"))
    args = ap.parse_args(argv)
    res: dict[str, list] = {"closed_loop": [], "sets": []}
    scenarios = ["paper"] if args.quick else ["paper", "random-clothoid"]
    for sc in scenarios:
        for name in ("mpc", "mpc-nominal", "empc", "random+filter"):
            r = {"policy": name, "scenario": sc, **closed_loop(name, sc)}
            res["closed_loop"].append(r)
            print(
                f"{name:14s} {sc:16s} steps {r['steps']:5d} viol {r['violations']:3d}  "
                + "  ".join(
                    f"{k} {r[k]:.4g}"
                    for k in r
                    if k.endswith(("p50", "p99", "rate", "coverage", "infeasible_steps"))
                )
            )
    speeds = [PAPER_SPEED] if args.quick else [PAPER_SPEED, 15.0, 25.0, 30.0]
    for v in speeds:
        for tube in (True, False) if v == PAPER_SPEED else (True,):
            r = set_build(v, tube)
            res["sets"].append(r)
            print(
                "sets "
                + ", ".join(
                    f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()
                )
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

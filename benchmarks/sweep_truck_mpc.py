#!/usr/bin/env python
"""Design sweep for the truck MPC (Table 2 of the paper is lost): sample time, prediction horizon,
control horizon and LTR weight, each varied around the default with the others held.

    python benchmarks/sweep_truck_mpc.py [--seeds 5]

For each design: failures, peak |LTR|, final max |Y − Y_ref| and QP solve time p50 over the
paper scenario and ``--seeds`` randomized scenarios (seeds 2000+).
"""

from __future__ import annotations

import argparse
import dataclasses

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import vehgym  # noqa: F401
from vehgym.baselines.truck_mpc import TruckMPC, TruckMPCDesign
from vehgym.evaluation import rollout


def score(design: TruckMPCDesign, seeds: int) -> dict[str, float]:
    rows = []
    for scenario, seed in [("paper", 0)] + [("random", 2000 + s) for s in range(seeds)]:
        ctrl = TruckMPC(design)
        ep = rollout(gym.make("TruckRollover-v0", scenario=scenario), ctrl, seed=seed)
        st = ctrl.stats()
        rows.append(
            (
                ep.metrics["failure"],
                ep.metrics["ltr_peak"],
                ep.metrics["final_max_error_m"],
                st.get("qp_solve_ms_p50", np.nan),
                scenario == "paper",
            )
        )
    a = np.array(rows, float)
    paper = a[a[:, 4] == 1][0]
    return {
        "failures": a[:, 0].sum(),
        "paper_ltr_peak": paper[1],
        "paper_final_err": paper[2],
        "mean_ltr_peak": a[:, 1].mean(),
        "mean_final_err": a[:, 2].mean(),
        "solve_ms_p50": np.median(a[:, 3]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    base = TruckMPCDesign()
    variants = [("default", base)]
    for Ts in (0.02, 0.06):
        variants.append((f"Ts={Ts}", dataclasses.replace(base, Ts=Ts, Hp=int(round(1.52 / Ts)))))
    for horizon in (0.6, 1.0, 2.0):
        variants.append(
            (f"Hp={horizon}s", dataclasses.replace(base, Hp=int(round(horizon / base.Ts))))
        )
    for Hc in (2, 8):
        variants.append((f"Hc={Hc}", dataclasses.replace(base, Hc=Hc)))
    for q in (1.0, 100.0):
        variants.append((f"q_ltr={q:g}", dataclasses.replace(base, q_ltr=q)))
    variants.append(("no preview", dataclasses.replace(base, preview=False)))
    variants.append(("delta_r<=10deg", dataclasses.replace(base, delta_r_max_deg=10.0)))
    print(
        f"{'design':16s} {'fail':>5s} {'paper LTR':>10s} {'paper err m':>12s} {'mean LTR':>9s} {'mean err m':>11s} {'solve ms':>9s}"
    )
    for name, d in tqdm(variants, desc="designs", leave=False):
        s = score(d, args.seeds)
        tqdm.write(
            f"{name:16s} {s['failures']:5.0f} {s['paper_ltr_peak']:10.3f} {s['paper_final_err']:12.3f} "
            f"{s['mean_ltr_peak']:9.3f} {s['mean_final_err']:11.3f} {s['solve_ms_p50']:9.3f}"
        )


if __name__ == "__main__":
    main()

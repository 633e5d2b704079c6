#!/usr/bin/env python
"""evaluate.py serial vs --backend ray on the same sweep, timed in one run (README "Scale-out on Ray").

Runs ``evaluate.py <sweep> --no-plots --quiet`` twice as subprocesses, serial then
``--backend ray --num-cpus N``, into scratch folders; prints both wall times (the Ray one
includes starting the local instance, and its episode phase alone from ``ray_report.json``), the
ratio, and whether the two ``episodes.csv`` agree bit for bit (timing columns aside).

    python benchmarks/bench_ray_evaluate.py                       # TruckRollover-v0 + WheelSlip-v0, 20 seeds
    python benchmarks/bench_ray_evaluate.py --env WheelSlip-v0 --seeds 5 --num-cpus 2
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TIMING = ("controller_ms_p50", "controller_ms_p99")


def _run(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _rows(folder: Path, env_id: str) -> list[dict]:
    with open(folder / env_id / "episodes.csv") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--env", action="append", help="env ids (default TruckRollover-v0, WheelSlip-v0)"
    )
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--num-cpus", type=int, default=2)
    p.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    a = p.parse_args(argv)
    envs = a.env or ["TruckRollover-v0", "WheelSlip-v0"]
    sweep = [x for e in envs for x in ("--env", e)] + ["--seeds", str(a.seeds), "--no-plots"]
    sweep += ["--quiet"]
    with tempfile.TemporaryDirectory() as tmp:
        s_out, r_out = Path(tmp) / "serial", Path(tmp) / "ray"
        base = [sys.executable, "evaluate.py", *sweep]
        serial = _run([*base, "--out", str(s_out)])
        print(f"serial: {serial:.1f} s", flush=True)
        ray = _run([*base, "--backend", "ray", "--num-cpus", str(a.num_cpus), "--out", str(r_out)])
        episodes = sum(
            json.loads((r_out / e / "ray_report.json").read_text())["episodes"] for e in envs
        )
        ray_tasks = sum(
            json.loads((r_out / e / "ray_report.json").read_text())["wall_s"] for e in envs
        )
        same = all(_rows(s_out, e) == _rows(r_out, e) for e in envs)
    res = {
        "envs": envs,
        "seeds": a.seeds,
        "episodes": episodes,
        "num_cpus": a.num_cpus,
        "serial_s": round(serial, 1),
        "ray_s": round(ray, 1),
        "ray_episode_phase_s": round(ray_tasks, 1),
        "speedup": round(serial / ray, 2),
        "identical": same,
    }
    print(
        f"{episodes} episodes ({', '.join(envs)}; {a.seeds} seeds): serial {serial:.1f} s, "
        f"ray ({a.num_cpus} CPUs) {ray:.1f} s (episode phase {ray_tasks:.1f} s): "
        f"speed-up {serial / ray:.2f}x; episodes identical: {same}"
    )
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""Merge serial ``train.py --seed k`` runs into a Ray Tune seed sweep's table, then pick and ship.

A sweep over seeds 0-4 need not retrain seeds that already exist: train the missing seeds with
``train.py --backend ray --seeds 3,4`` and score the earlier serial runs (same config) here on
the sweep's own held-out seeds, through the same :func:`vehgym.tune_sweep.heldout_eval`.  The
merged table has one row per seed (the Tune trials as they are, a ``serial-s<k>`` row per
earlier run, with the train.py command that produced it), the median / worst over seeds
(:func:`~vehgym.tune_sweep.summarize_trials`) and the winner by the sweep's rule (lowest held-out
failure rate, then highest held-out mean return, :func:`~vehgym.tune_sweep.select_winner`).
``--ship`` writes the winner to ``agents/<EnvId>/`` with the table in ``<algo>.json``, as
``train.py --backend ray --ship`` does.

Example (Platoon-v0: seeds 0-2 trained serially, 3-4 by the sweep)::

    python benchmarks/merge_seed_runs.py --env Platoon-v0 --algo ppo \\
        --sweep runs/Platoon-v0/ppo_sweep_<date> \\
        --run 0=agents/Platoon-v0 --run 1=/tmp/plat/seeds/s1/Platoon-v0 \\
        --run 2=/tmp/plat/seeds/s2/Platoon-v0 --ship
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from vehgym.tune_sweep import (  # noqa: E402
    _ship,
    heldout_eval,
    print_table,
    select_winner,
    summarize_trials,
)


def _serial_row(seed: int, folder: Path, algo: str, heldout: list[int]) -> dict:
    """One earlier serial run, scored on the sweep's held-out seeds."""
    rec = json.loads((folder / f"{algo}.json").read_text())
    if int(rec["seed"]) != seed:
        raise SystemExit(f"--run {seed}={folder}: that run was trained with seed {rec['seed']}")
    scores = heldout_eval(rec["env_id"], folder / f"{algo}.zip", rec["env_kwargs"], heldout)
    return {
        "trial_id": f"serial-s{seed}",
        "seed": seed,
        "hyperparams": {},
        **scores,
        "timesteps": rec["timesteps"],
        "train_wall_s": rec["wall_time_s"],
        "paper_return": rec["final_eval"]["return"],
        "stage": "final",
        "error": None,
        "command": rec["command"],
        "checkpoint": str(folder),
    }


def table_from_rows(folder: Path) -> dict:
    """The merged table rebuilt from its committed per-seed files ``folder/seed<k>.json`` (each
    ``{"row": the table row with its held-out and named-scenario scores, "train_record": that
    seed's train.py record}``): the rows, the median / worst over seeds and the winner by the
    sweep's rule (docs/sweeps/Platoon-v0_ppo_20261215/ holds Platoon-v0's, whose models and
    Ray folder are not kept)."""
    files = sorted(Path(folder).glob("seed*.json"), key=lambda f: int(f.stem[4:]))
    if not files:
        raise SystemExit(f"{folder}: no seed<k>.json files")
    rows, records = [], {}
    for f in files:
        data = json.loads(f.read_text())
        row, rec = data["row"], data["train_record"]
        if int(rec["seed"]) != int(row["seed"]) or f.stem != f"seed{row['seed']}":
            raise SystemExit(f"{f}: the row and the training record are of different seeds")
        rows.append(row)
        records[int(row["seed"])] = rec
    win = select_winner(rows)
    return {
        "trials": rows,
        "summary": summarize_trials(rows),
        "winner": None if win is None else win["trial_id"],
        "train_records": records,
    }


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--from-rows"] and len(argv) == 2:  # rebuild a committed table, print it
        t = table_from_rows(Path(argv[1]))
        print_table(t["trials"], t["summary"], t["winner"])
        print(f"winner: {t['winner']}")
        return 0
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="--from-rows DIR (alone): rebuild and print a table from DIR/seed<k>.json",
    )
    p.add_argument("--env", required=True)
    p.add_argument("--algo", required=True)
    p.add_argument("--sweep", type=Path, required=True, help="a train.py --backend ray folder")
    p.add_argument(
        "--run",
        action="append",
        default=[],
        metavar="SEED=FOLDER",
        help="an earlier serial run: the folder with <algo>.zip and <algo>.json",
    )
    p.add_argument("--ship", action="store_true", help="write the winner to agents/<EnvId>/")
    args = p.parse_args(argv)

    table = json.loads((args.sweep / "sweep.json").read_text())
    if (table["env_id"], table["algo"]) != (args.env, args.algo):
        raise SystemExit(f"{args.sweep} is a {table['env_id']} {table['algo']} sweep")
    heldout = table["heldout"]["seeds"]
    rows = list(table["trials"])
    for r in rows:
        r.setdefault("command", table["command"])
    for item in args.run:
        seed_s, _, folder = item.partition("=")
        seed = int(seed_s)
        if any(r["seed"] == seed for r in rows):
            raise SystemExit(f"--run {item}: seed {seed} is already in the table")
        rows.append(_serial_row(seed, Path(folder).resolve(), args.algo, heldout))
    rows.sort(key=lambda r: r["seed"])
    summary = summarize_trials(rows)
    win = select_winner(rows)
    if win is None:
        raise SystemExit("no finished run")
    command = "python " + " ".join(shlex.quote(a) for a in ["benchmarks/merge_seed_runs.py", *argv])
    merged = {
        **table,
        "command": command,
        "seeds": sorted(r["seed"] for r in rows),
        "sources": {str(r["seed"]): r["command"] for r in rows},
        "trials": rows,
        "summary": summary,
        "winner": win["trial_id"],
    }
    print(f"== {args.env} {args.algo}: {len(rows)} seeds, held-out {heldout[0]}-{heldout[-1]} ==")
    print_table(rows, summary, merged["winner"])
    print(f"winner: {win['trial_id']} (seed {win['seed']})")
    (args.sweep / "merged.json").write_text(json.dumps(merged, indent=2, default=str) + "\n")
    if args.ship:
        dest = ROOT / "agents" / args.env
        with tempfile.TemporaryDirectory() as tmp:  # the winner may be the shipped folder itself
            src = Path(tmp)
            for f in Path(win["checkpoint"]).iterdir():
                if f.name.startswith(args.algo):
                    shutil.copy2(f, src / f.name)
            _ship(src, dest, args.algo, merged, win)
            rec = json.loads((dest / f"{args.algo}.json").read_text())
            rec["sweep"]["sources"] = merged["sources"]
            (dest / f"{args.algo}.json").write_text(json.dumps(rec, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

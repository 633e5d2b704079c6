#!/usr/bin/env python
"""Score a finished sweep's trials on evaluate.py's named scenarios, re-pick the winner, ship.

Sweeps run before the winner rule had named scenarios (vehgym.tune_sweep: fewest failed named
scenarios, then lowest held-out failure rate, then highest held-out mean return) chose on the
held-out seeds alone: TruckRollover-v0's PPO winner (seed 2) rolls the truck over in
evaluate.py's ``dbc`` row.  This script loads every finished trial's model, runs
:func:`vehgym.tune_sweep.named_eval` on it (and, with ``--heldout``, :func:`heldout_eval` on the
table's held-out seeds again), picks the winner by :func:`select_winner` and writes the table
beside the input (``<name>_named.json`` / ``.csv``).  ``--ship`` writes the winner to
``agents/<EnvId>/`` as ``train.py --backend ray --ship`` does, the sweep's own command kept as
the record's ``command`` and this one as ``sweep.reselected_by``.

Examples::

    python benchmarks/reselect_sweep.py --table runs/TruckRollover-v0/ppo_sweep_<date>/sweep.json
    python benchmarks/reselect_sweep.py --table runs/Platoon-v0/ppo_sweep_<date>/merged.json \\
        --model 0=/tmp/seed0/Platoon-v0 --ship

A trial's model is the folder in its ``checkpoint`` entry (``--model SEED=FOLDER`` points
elsewhere, e.g. where a shipped model was overwritten since); the folder's ``<algo>.json`` must
be a run of that seed.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import shlex
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from vehgym.tune_sweep import (  # noqa: E402
    SELECTION,
    _ship,
    heldout_eval,
    named_eval,
    print_table,
    score_of,
    select_winner,
    summarize_trials,
    write_table,
)


def _model_folder(row: dict[str, Any], algo: str, override: dict[int, Path]) -> Path:
    folder = override.get(int(row["seed"]), Path(str(row.get("checkpoint"))))
    rec_path = folder / f"{algo}.json"
    if not (folder / f"{algo}.zip").exists() or not rec_path.exists():
        raise SystemExit(
            f"trial {row['trial_id']} (seed {row['seed']}): no {algo}.zip + {algo}.json in "
            f"{folder}; give --model {row['seed']}=FOLDER"
        )
    if int(json.loads(rec_path.read_text())["seed"]) != int(row["seed"]):
        raise SystemExit(
            f"trial {row['trial_id']}: {rec_path} is a run of another seed; give --model "
            f"{row['seed']}=FOLDER"
        )
    return folder


def rescore(
    table: dict[str, Any], override: dict[int, Path], heldout: bool
) -> list[dict[str, Any]]:
    """The table's rows, every finished one scored on the named scenarios (and held-out seeds)."""
    algo, env_id = table["algo"], table["env_id"]
    rows = []
    for row in table["trials"]:
        row = dict(row)
        if row.get("stage") == "final":
            folder = _model_folder(row, algo, override)
            kw = json.loads((folder / f"{algo}.json").read_text())["env_kwargs"]
            if heldout:
                row.update(
                    heldout_eval(env_id, folder / f"{algo}.zip", kw, table["heldout"]["seeds"])
                )
            row.update(named_eval(env_id, folder / f"{algo}.zip", kw))
            row["score"] = score_of(row)
            row["checkpoint"] = str(folder)
            print(
                f"seed {row['seed']}: held-out {row['heldout_return_mean']:.4g} "
                f"(failure {row['heldout_failure_rate']:g}), named failed {row['named_failed']}",
                flush=True,
            )
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--table", type=Path, required=True, help="a sweep.json or merged.json")
    p.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="SEED=FOLDER",
        help="the folder with <algo>.zip and <algo>.json of that seed's trial",
    )
    p.add_argument("--heldout", action="store_true", help="re-score the held-out seeds too")
    p.add_argument("--ship", action="store_true", help="write the winner to agents/<EnvId>/")
    args = p.parse_args(argv)

    table = json.loads(args.table.read_text())
    override = {}
    for item in args.model:
        seed_s, _, folder = item.partition("=")
        override[int(seed_s)] = Path(folder).resolve()
    rows = rescore(table, override, args.heldout)
    win = select_winner(rows)
    if win is None:
        raise SystemExit("no finished trial")
    command = "python " + " ".join(shlex.quote(a) for a in ["benchmarks/reselect_sweep.py", *argv])
    out = {
        **table,
        "trials": rows,
        "summary": summarize_trials(rows),
        "selection": SELECTION,
        "winner": win["trial_id"],
        "reselected": {
            "command": command,
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "previous_winner": table.get("winner"),
            "previous_selection": table.get("selection"),
            "heldout_rescored": args.heldout,
        },
    }
    print(f"== {table['env_id']} {table['algo']}: {len(rows)} trials ==")
    print_table(rows, out["summary"], out["winner"])
    print(f"winner: {win['trial_id']} (seed {win['seed']}); before: {table.get('winner')}")
    stem = args.table.with_name(args.table.stem + "_named")
    write_table(stem, out, rows)
    print(f"wrote {stem.with_suffix('.json')} and .csv")
    if args.ship:
        algo = table["algo"]
        dest = ROOT / "agents" / table["env_id"]
        before = dest / f"{algo}.json"
        # notes the record's sweep table carried beyond _ship's fields (Platoon-v0's per-seed
        # sources, WheelSlip-v0's scores on the earlier plant) stay with it
        extra = json.loads(before.read_text()).get("sweep", {}) if before.exists() else {}
        with tempfile.TemporaryDirectory() as tmp:  # the winner may be the shipped folder itself
            src = Path(tmp)
            for f in Path(win["checkpoint"]).iterdir():
                if f.name.startswith(algo):
                    shutil.copy2(f, src / f.name)
            _ship(src, dest, algo, out, win)
        rec = json.loads((dest / f"{algo}.json").read_text())
        for k, v in extra.items():
            rec["sweep"].setdefault(k, v)
        rec["sweep"]["reselected_by"] = command
        if "sources" in table:
            rec["sweep"]["sources"] = table["sources"]
        (dest / f"{algo}.json").write_text(json.dumps(rec, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

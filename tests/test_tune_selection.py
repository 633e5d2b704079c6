"""The sweep's winner rule with evaluate.py's named scenarios (issue 14, vehgym.tune_sweep).

A trial is ranked first by how many of its env's named evaluate.py scenarios (seed 0: paper,
TruckRollover-v0's dbc, ...) it fails, then by its held-out failure rate, then by its held-out
mean return.  The ranking is checked on hand-made rows (the expected winners are worked out
here from the rule's text, not from the code), and :func:`named_eval` is checked against what
evaluate.py itself reports for the same model and scenarios.
"""

from __future__ import annotations

import csv
import importlib.util
import math
from pathlib import Path

import pytest

from vehgym.named_scenarios import PAPER_SCENARIOS, named_scenarios
from vehgym.tune_sweep import (
    FAILURE_WEIGHT,
    rank_key,
    score_of,
    select_winner,
    summarize_trials,
)

ROOT = Path(__file__).resolve().parent.parent


def _row(tid: str, named: int | None, rate: float, mean: float, stage: str = "final") -> dict:
    row = {
        "trial_id": tid,
        "seed": int(tid[1:]) if tid[1:].isdigit() else 0,
        "stage": stage,
        "heldout_failure_rate": rate,
        "heldout_return_mean": mean,
        "heldout_return_worst": mean - 10.0,
    }
    if named is not None:
        row["named_failures"] = named
    return row


def test_named_failures_rank_before_heldout_failures_and_return():
    rows = [
        _row("t0", named=1, rate=0.0, mean=-1.0),  # best held-out numbers, fails a named one
        _row("t1", named=0, rate=0.10, mean=-100.0),
        _row("t2", named=0, rate=0.10, mean=-50.0),
        _row("t3", named=0, rate=0.05, mean=-500.0),
        _row("t4", named=0, rate=0.0, mean=9.0, stage="training"),  # unfinished: never wins
    ]
    assert select_winner(rows)["trial_id"] == "t3"  # no named failure, lowest failure rate
    assert select_winner(rows[:3])["trial_id"] == "t2"  # same rate: the higher return
    assert select_winner(rows[:1])["trial_id"] == "t0"  # the only finished trial
    assert select_winner([rows[4]]) is None
    assert select_winner([]) is None
    # more named failures rank lower whatever the rest
    assert select_winner([_row("a", 2, 0.0, 0.0), _row("b", 1, 0.5, -1e3)])["trial_id"] == "b"


def test_a_row_never_scored_on_named_scenarios_ranks_after_scored_ones():
    old = _row("old", named=None, rate=0.0, mean=0.0)
    new = _row("new", named=0, rate=0.2, mean=-80.0)
    assert select_winner([old, new])["trial_id"] == "new"
    assert rank_key(old)[0] == math.inf
    # and a row that fails a named scenario still beats an unscored one
    assert select_winner([old, _row("bad", 1, 0.0, -5.0)])["trial_id"] == "bad"


def test_truck_ppo_sweep_rows_pick_seed_4_not_seed_2():
    """TruckRollover-v0's 5-seed PPO sweep (docs/sweeps/TruckRollover-v0_ppo_sweep_20261215*):
    seed 2 had the best held-out mean but rolls over in evaluate.py's dbc row; of the seeds that
    pass paper and dbc, seed 4 (-30.85) beats seed 0 (-37.18)."""
    rows = [
        _row("s0", 0, 0.0, -37.18),
        _row("s1", 1, 0.0, -24.13),
        _row("s2", 1, 0.0, -21.52),
        _row("s3", 1, 0.0, -39.77),
        _row("s4", 0, 0.0, -30.85),
    ]
    assert select_winner(rows)["trial_id"] == "s4"
    # the old rule (held-out only) would have taken seed 2
    assert (
        min(rows, key=lambda r: (r["heldout_failure_rate"], -r["heldout_return_mean"]))["trial_id"]
        == "s2"
    )
    s = summarize_trials(rows)
    assert s["median"]["named_failures"] == 1 and s["worst"]["named_failures"] == 1
    assert s["worst"]["heldout_return_mean"] == -39.77


def test_tune_score_orders_trials_as_the_rule_does():
    """Optuna maximizes score_of: its order must agree with the rule on rows whose returns are
    anywhere in these envs' range (|return| < 1e4)."""
    rows = [
        _row("a", 0, 0.0, -9_000.0),
        _row("b", 0, 0.05, -1.0),  # one failure in 20 seeds
        _row("c", 0, 1.0, 0.0),  # fails every held-out seed
        _row("d", 1, 0.0, 0.0),  # one named failure
        _row("e", 2, 0.0, 0.0),
    ]
    by_score = sorted(rows, key=score_of, reverse=True)
    assert [r["trial_id"] for r in by_score] == [r["trial_id"] for r in sorted(rows, key=rank_key)]
    assert score_of(rows[1]) == pytest.approx(-1.0 - 0.05 * FAILURE_WEIGHT)


def test_named_scenarios_are_evaluate_py_s():
    assert [s.label for s in named_scenarios("TruckRollover-v0")] == ["paper", "dbc"]
    dbc = named_scenarios("TruckRollover-v0")[1]
    assert dbc.env_kwargs == {"nominal_params": {"mu": 0.35}}  # spec: the paper manoeuvre at 0.35
    assert [s.label for s in named_scenarios("WheelSlip-v0")] == ["paper"]
    assert [s.label for s in named_scenarios("Platoon-v0")] == [
        label for label, _, _ in PAPER_SCENARIOS["Platoon-v0"]
    ]


def _load(name: str, file: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / file)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_named_eval_matches_evaluate_py_rows(tmp_path):
    """named_eval of the shipped truck agent gives the paper and dbc rows evaluate.py writes for
    it (return and failure per scenario, seed 0)."""
    pytest.importorskip("stable_baselines3")
    from vehgym.agents import AGENTS_DIR
    from vehgym.tune_sweep import named_eval

    env_id = "TruckRollover-v0"
    ev = _load("vehgym_evaluate_script_named", "evaluate.py")
    argv = ["--env", env_id, "--policies", "sb3-ppo", "--seeds", "0", "--no-plots", "--quiet"]
    assert ev.main([*argv, "--out", str(tmp_path)]) == 0
    with open(tmp_path / env_id / "episodes.csv") as f:
        rows = {r["scenario"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"paper", "dbc"}
    got = named_eval(env_id, AGENTS_DIR / env_id / "ppo.zip", {"scenario": "random"})
    assert set(got["named"]) == {"paper", "dbc"}
    for label, r in rows.items():
        assert got["named"][label]["return"] == pytest.approx(float(r["return"]), rel=1e-12)
        assert got["named"][label]["failure"] == float(r["failure"])
    assert got["named_failures"] == sum(float(r["failure"]) > 0 for r in rows.values())
    # dbc is a different road from paper: the two returns differ
    assert got["named"]["paper"]["return"] != got["named"]["dbc"]["return"]


def test_reselect_sweep_scores_the_trials_models_and_refuses_a_stale_folder(tmp_path):
    """benchmarks/reselect_sweep.py on a one-trial table pointing at the shipped WheelSlip-v0
    model: the trial gets the named results the shipped record holds, the winner is written
    beside the table; a folder whose record is of another seed is refused."""
    import json

    pytest.importorskip("stable_baselines3")
    from vehgym.agents import AGENTS_DIR

    rs = _load("vehgym_reselect_sweep", "benchmarks/reselect_sweep.py")
    env_id = "WheelSlip-v0"
    rec = json.loads((AGENTS_DIR / env_id / "ppo.json").read_text())
    row = {
        "trial_id": "t1",
        "seed": rec["seed"],
        "stage": "final",
        "checkpoint": str(AGENTS_DIR / env_id),
        **{k: rec["heldout_eval"][k] for k in ("heldout_return_mean", "heldout_failure_rate")},
        "heldout_return_worst": rec["heldout_eval"]["heldout_return_worst"],
    }
    table = {
        "env_id": env_id,
        "algo": "ppo",
        "heldout": rec["sweep"]["heldout"],
        "trials": [row, {"trial_id": "t9", "seed": 9, "stage": "training"}],
        "winner": "t9",
    }
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps(table))
    assert rs.main(["--table", str(path)]) == 0
    out = json.loads((tmp_path / "sweep_named.json").read_text())
    assert out["winner"] == "t1" and out["reselected"]["previous_winner"] == "t9"
    assert out["trials"][0]["named"] == rec["named_eval"]["named"]
    assert out["trials"][1]["stage"] == "training" and "named" not in out["trials"][1]
    # a row whose folder holds another seed's run
    table["trials"] = [{**row, "seed": rec["seed"] + 1}]
    path.write_text(json.dumps(table))
    with pytest.raises(SystemExit, match="another seed"):
        rs.main(["--table", str(path)])


def test_table_rows_name_the_seed_of_a_trial_that_never_started():
    """A stopped seed sweep lists its unstarted trials (no config, no metrics) with the grid's
    seed, from Tune's trial numbering, so the printed table and sweep.json say which seeds are
    missing."""
    from types import SimpleNamespace

    from vehgym.tune_sweep import _rows

    base = "/x/tune/_trial_f6097_0000{i}_{i}_seed={s}_2026-12-15_07-55-57"
    started = SimpleNamespace(
        metrics={"trial_id": "f6097_00000", "stage": "training"},
        config={"seed": 10},
        path=base.format(i=0, s=10),
        error=None,
        checkpoint=None,
    )
    unstarted = SimpleNamespace(
        metrics={}, config={}, path=base.format(i=2, s=30), error=None, checkpoint=None
    )
    rows = _rows([unstarted, started], {}, seeds=[10, 20, 30])
    assert [(r["trial_id"], r["seed"], r["stage"]) for r in rows] == [
        ("f6097_00000", 10, "training"),
        ("f6097_00002", 30, "not started"),
    ]
    # with a search space the trial number says nothing about the seed
    assert _rows([unstarted], {"gamma": ("uniform", [0.9, 0.99])}, [10, 20, 30])[0]["seed"] is None

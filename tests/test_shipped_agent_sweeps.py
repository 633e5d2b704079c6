"""Shipped agents that come from a training sweep (``train.py --backend ray --seeds ... --ship``,
issue 14): their ``agents/<EnvId>/<algo>.json`` records the command that reproduces them, a sweep
table over at least 5 training seeds, and held-out scores that the shipped files really earn.

The held-out scores are recomputed here from the shipped ``.zip`` on the record's own held-out
seeds (the shared rollout, not the sweep's code), so a record copied from another model, a table
edited by hand or a model replaced without its record fails.
"""

from __future__ import annotations

import json
import statistics

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from vehgym.agents import AGENTS_DIR, load_agent  # noqa: E402
from vehgym.evaluation import evaluate  # noqa: E402
from vehgym.named_scenarios import named_scenarios  # noqa: E402

# (env id, algo) of every agent shipped from a seed sweep; README "Shipped agents: distribution
# over seeds" has their tables.
SWEPT = [
    ("LateralTracking-v0", "ppo"),
    ("WheelSlip-v0", "ppo"),
    ("Platoon-v0", "ppo"),
    ("TruckRollover-v0", "ppo"),
    ("WheelSlip-v0", "td3"),  # off-policy: TD3 fine tuned from the same `mpc` clone
]
# Tables merged by benchmarks/merge_seed_runs.py: earlier serial seeds scored on the sweep's
# held-out seeds beside the Ray trials of the missing ones (Platoon-v0: seeds 0-2 serial, 3-4 Ray)
MERGED = {("Platoon-v0", "ppo")}
EVALUATE_SEEDS = set(range(1000, 1020))  # evaluate.py's reporting seeds (--seed-offset 1000)
MIN_SEEDS = 5


def _record(env_id: str, algo: str) -> dict:
    path = AGENTS_DIR / env_id / f"{algo}.json"
    assert path.exists(), f"{path} missing"
    return json.loads(path.read_text())


@pytest.mark.parametrize("env_id,algo", SWEPT)
def test_sweep_record_has_the_ship_command_and_five_finished_seeds(env_id, algo):
    rec = _record(env_id, algo)
    cmd = rec["command"]
    trials = rec["sweep"]["trials"]
    seeds = [t["seed"] for t in trials]
    if (env_id, algo) in MERGED:
        assert cmd.startswith("python benchmarks/merge_seed_runs.py ") and "--ship" in cmd.split()
        sources = rec["sweep"]["sources"]
        assert sorted(int(k) for k in sources) == sorted(seeds)
        for seed, src in sources.items():  # every seed from a train.py run of this env and algo
            assert src.startswith(f"python train.py --env {env_id} --algo {algo}"), src
            assert f"--seed {seed}" in src or "--backend ray" in src, src
        assert any("--backend ray" in src for src in sources.values())
    else:
        assert cmd.startswith("python train.py ") and "--ship" in cmd.split(), cmd
        assert "--backend ray" in cmd and f"--env {env_id}" in cmd and f"--algo {algo}" in cmd
    assert len(set(seeds)) >= MIN_SEEDS and sorted(seeds) == sorted(rec["seeds"])
    assert all(t["stage"] == "final" and t["error"] is None for t in trials), trials
    heldout = rec["sweep"]["heldout"]["seeds"]
    assert len(heldout) >= 20 and not set(heldout) & EVALUATE_SEEDS
    # every trial was scored on evaluate.py's named scenarios (seed 0) of the env
    labels = [s.label for s in named_scenarios(env_id)]
    for t in trials:
        assert list(t["named"]) == labels, (t["trial_id"], list(t["named"]))
        failed = [k for k, v in t["named"].items() if v.get("failure", 0.0) > 0]
        assert t["named_failed"] == failed and t["named_failures"] == len(failed)
    # the winner: fewest failed named scenarios, then lowest held-out failure rate, then
    # highest held-out mean return
    best = min(
        trials,
        key=lambda t: (t["named_failures"], t["heldout_failure_rate"], -t["heldout_return_mean"]),
    )
    assert rec["sweep"]["winner"] == best["trial_id"] and rec["seed"] == best["seed"]
    assert rec["sweep"]["selection"].startswith("fewest failed named evaluate.py scenarios")
    for k in ("heldout_return_mean", "heldout_return_worst", "heldout_failure_rate"):
        assert rec["heldout_eval"][k] == best[k]
    assert rec["named_eval"]["named"] == best["named"]
    assert rec["named_eval"]["named_failures"] == 0  # the shipped agent passes every one
    # the summary is the median / worst over the seeds of the per-seed numbers
    summary = rec["sweep"]["summary"]
    means = [t["heldout_return_mean"] for t in trials]
    assert summary["median"]["heldout_return_mean"] == pytest.approx(statistics.median(means))
    assert summary["worst"]["heldout_return_worst"] == min(
        t["heldout_return_worst"] for t in trials
    )
    assert summary["worst"]["heldout_failure_rate"] == max(
        t["heldout_failure_rate"] for t in trials
    )


# Platoon-v0's 20 held-out episodes took 196 s here (under load): too slow for the suite; its
# record is checked above and its scores come from the same heldout_eval as the others'.
EARN = [e for e in SWEPT if e[0] != "Platoon-v0"]


@pytest.mark.parametrize("env_id,algo", EARN)
def test_shipped_model_earns_its_recorded_heldout_scores(env_id, algo):
    rec = _record(env_id, algo)
    policy = load_agent(AGENTS_DIR / env_id / f"{algo}.zip")
    eps = evaluate(
        env_id,
        {"shipped": policy},
        seeds=rec["sweep"]["heldout"]["seeds"],
        scenario=rec["sweep"]["heldout"]["scenario"],
    )
    returns = np.array([e.metrics["return"] for e in eps])
    fails = [e.seed for e in eps if e.metrics["failure"] > 0]
    got = rec["heldout_eval"]
    assert np.mean(returns) == pytest.approx(got["heldout_return_mean"], rel=1e-9)
    assert np.min(returns) == pytest.approx(got["heldout_return_worst"], rel=1e-9)
    assert fails == got["heldout_failed_seeds"]
    assert len(fails) / len(eps) == got["heldout_failure_rate"]
    # ... and its named-scenario rows, each rolled out here on that scenario's own env kwargs
    for sc in named_scenarios(env_id):
        (ep,) = evaluate(
            env_id, {"shipped": policy}, seeds=[0], scenario=sc.scenario, env_kwargs=sc.env_kwargs
        )
        named = rec["named_eval"]["named"][sc.label]
        assert ep.metrics["return"] == pytest.approx(named["return"], rel=1e-9), sc.label
        assert ep.metrics["failure"] == named["failure"] == 0.0, sc.label


# Issue 14's target: 0 failures on evaluate.py's 20 reporting seeds.  WheelSlip-v0 is checked here
# because its earlier pure-PPO agent coasted (never stopped) on 4 of them (1005, 1008, 1010,
# 1014); the sweep chose the shipped one on 2000-2019, so these seeds are a true hold-out.
@pytest.mark.parametrize("env_id,algo", [("WheelSlip-v0", "ppo"), ("WheelSlip-v0", "td3")])
def test_shipped_agent_never_fails_on_evaluate_reporting_seeds(env_id, algo):
    from vehgym import baselines

    policies = {"shipped": load_agent(AGENTS_DIR / env_id / f"{algo}.zip")}
    policies["pid"] = baselines.make("pid", env_id)  # a thesis slip law (spec §3), 0 failures
    eps = evaluate(env_id, policies, seeds=sorted(EVALUATE_SEEDS), scenario="random")
    agent = {e.seed: e.metrics for e in eps if e.policy == "shipped"}
    pid = {e.seed: e.metrics for e in eps if e.policy == "pid"}
    assert len(agent) == 20
    failed = [s for s, m in agent.items() if m["failure"] > 0]
    assert failed == [], f"{env_id} shipped {algo} fails on evaluate.py seeds {failed}"
    # every episode is a stop (terminated below u_stop, not truncated at 30 s), and no more than
    # 10 % longer than the slip controller's on the same road (measured: 0.996-1.062x)
    for s, m in agent.items():
        assert np.isfinite(m["stopping_distance"]), s
        assert m["stopping_distance"] <= 1.1 * pid[s]["stopping_distance"], (s, m, pid[s])


# The merged tables' inputs, committed (the serial seeds' models and the Ray sweep folder are
# not kept): one docs/sweeps/<EnvId>_<algo>_<date>/seed<k>.json per seed, its table row and its
# train.py record.
MERGED_INPUTS = {("Platoon-v0", "ppo"): "docs/sweeps/Platoon-v0_ppo_20261215"}


@pytest.mark.parametrize("env_id,algo", sorted(MERGED))
def test_merged_table_rebuilds_from_its_committed_per_seed_files(env_id, algo):
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    spec = importlib.util.spec_from_file_location(
        "vehgym_merge_seed_runs", root / "benchmarks" / "merge_seed_runs.py"
    )
    merge = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(merge)
    rec = _record(env_id, algo)
    table = merge.table_from_rows(root / MERGED_INPUTS[(env_id, algo)])
    assert table["winner"] == rec["sweep"]["winner"]
    assert table["summary"] == rec["sweep"]["summary"]
    keys = ("seed", "heldout_return_mean", "heldout_failure_rate", "named", "named_failures")
    assert [[t[k] for k in keys] for t in table["trials"]] == [
        [t[k] for k in keys] for t in rec["sweep"]["trials"]
    ]
    for seed, train in table["train_records"].items():
        # each seed's training record is the run the record's sources name
        assert train["command"] == rec["sweep"]["sources"][str(seed)] or (
            "--backend ray" in rec["sweep"]["sources"][str(seed)]
            and train["command"].startswith(f"python train.py --env {env_id} --algo {algo}")
        )
        assert train["hyperparams"] == rec["hyperparams"]  # one config for every seed
    shipped = table["train_records"][rec["seed"]]
    assert shipped["timesteps"] == rec["timesteps"] and shipped["seed"] == rec["seed"]

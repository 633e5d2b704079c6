"""Scale-out on Ray (issue 14): evaluate.py / train.py --backend ray.

One local Ray instance (2 CPUs) is shared by the module.  What is checked: a Ray sweep gives the
serial episodes bit for bit (every metric but the wall-clock controller timings, and every
trajectory sample); a worker killed mid-sweep loses no episode and the retry is reported; an
episode that keeps killing its worker is reported as lost (evaluate.py exit code 1, listed); a
2-trial Tune run writes its checkpoints and its table; bad sweep arguments exit with code 2;
the serial paths never import Ray.
"""

from __future__ import annotations

import csv
import functools
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("optuna")
pytest.importorskip("stable_baselines3")

from vehgym import ray_backend  # noqa: E402
from vehgym.episodes import TIMING_METRICS, EpisodeTask, run_episode, run_serial, tasks_for  # noqa: E402
from vehgym.tune_sweep import (  # noqa: E402
    SELECTION,
    SweepError,
    _yaml_value,
    load_search_space,
    parse_seeds,
    score_of,
    select_winner,
)

ROOT = Path(__file__).resolve().parent.parent


def _load(name: str, file: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / file)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


evaluate_script = _load("vehgym_evaluate_script_ray", "evaluate.py")
train_script = _load("vehgym_train_script_ray", "train.py")

# WheelSlip-v0 reference controllers: ~0.1 s an episode
ENV = "WheelSlip-v0"
# agents/WheelSlip-v0/ppo.yml clones `mpc` on 50 000 steps first (~1 min); these tests check the
# sweep machinery, so they clone the cheap `pid` on 256 steps
QUICK_PRETRAIN = "pretrain=dict(controller='pid', steps=256, epochs=1)"
POLICIES = ["pid", "onoff-abs"]
SEEDS = [1000, 1001, 1002]


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance for the module; the fault functions below are shipped to the
    workers by value (the workers cannot import this test module)."""
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        logging_level="ERROR",
        runtime_env=ray_backend.runtime_env(None),
    )
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        yield ray
    finally:
        ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
        ray.shutdown()


def _sweep() -> list[EpisodeTask]:
    """2 policies x 2 scenarios x 3 seeds."""
    return tasks_for(ENV, POLICIES, SEEDS, "random") + tasks_for(ENV, POLICIES, SEEDS, "mu-jump")


def _same_episode(a, b) -> None:
    assert (a.policy, a.scenario, a.seed) == (b.policy, b.scenario, b.seed)
    assert a.metrics.keys() == b.metrics.keys()
    for k in a.metrics:
        if k in TIMING_METRICS:
            continue
        x, y = a.metrics[k], b.metrics[k]
        assert x == y or (math.isnan(x) and math.isnan(y)), (a.policy, a.seed, k, x, y)
    assert a.trajectory.keys() == b.trajectory.keys()
    for k in a.trajectory:
        if k != "controller_time_s":
            np.testing.assert_array_equal(a.trajectory[k], b.trajectory[k], err_msg=k)


@pytest.fixture(scope="module")
def serial_episodes():
    return run_serial(_sweep())


# ----------------------------------------------------------------------------- evaluation
def test_ray_sweep_is_bit_identical_to_serial(local_ray, serial_episodes):
    run = ray_backend.run_tasks(_sweep(), max_retries=1)
    assert run.ok and not run.retried and len(run.episodes) == 12
    for a, b in zip(serial_episodes, run.episodes, strict=True):
        _same_episode(a, b)
    # not one result copied: the 6 randomized episodes differ (mu-jump is one fixed road,
    # the same for every seed), and the two policies differ on it
    assert len({ep.metrics["return"] for ep in run.episodes[:6]}) == 6
    assert len({ep.metrics["return"] for ep in run.episodes[6:]}) == 2
    assert sum(run.where.values()) == 12


def _die_once(marker: Path, victim: EpisodeTask, task: EpisodeTask, cache):
    """Kill this worker process (SIGKILL, as the OOM killer does) the first time ``victim``
    runs; the marker file is written first, so the retry runs the episode."""
    if task == victim and not marker.exists():
        marker.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return run_episode(task, cache)


def _always_die(victim: EpisodeTask, task: EpisodeTask, cache):
    if task == victim:
        os.kill(os.getpid(), signal.SIGKILL)
    return run_episode(task, cache)


def test_killed_worker_loses_no_episode_and_the_retry_is_reported(
    local_ray, serial_episodes, tmp_path
):
    tasks = _sweep()
    victim = tasks[4]
    marker = tmp_path / "killed"
    run = ray_backend.run_tasks(
        tasks, fn=functools.partial(_die_once, marker, victim), max_retries=2
    )
    assert marker.exists()  # the worker really died once
    assert run.ok and all(ep is not None for ep in run.episodes)
    assert run.retried == [(victim, 2)]
    for a, b in zip(serial_episodes, run.episodes, strict=True):
        _same_episode(a, b)
    assert any(victim.describe() in line and "attempt 2" in line for line in run.report())


def test_an_episode_lost_for_good_is_listed_and_evaluate_exits_1(
    local_ray, tmp_path, monkeypatch, capsys
):
    victim = EpisodeTask(ENV, "pid", "random", 1001)
    monkeypatch.setattr(
        ray_backend,
        "run_tasks",
        functools.partial(ray_backend.run_tasks, fn=functools.partial(_always_die, victim)),
    )
    out = tmp_path / "out"
    argv = ["--env", ENV, "--policies", "pid", "--seeds", "3", "--no-plots", "--quiet"]
    rc = evaluate_script.main([*argv, "--backend", "ray", "--max-retries", "1", "--out", str(out)])
    assert rc == 1
    err = capsys.readouterr().err
    assert "1 episode(s) lost" in err and "pid / random / seed 1001" in err
    report = json.loads((out / ENV / "ray_report.json").read_text())
    assert [(f["policy"], f["seed"]) for f in report["failed"]] == [("pid", 1001)]
    assert "WorkerCrashedError" in report["failed"][0]["error"]
    seeds = [r["seed"] for r in csv.DictReader(open(out / ENV / "episodes.csv"))]
    assert seeds == ["0", "1000", "1002"]  # the lost episode is not in the tables


def test_evaluate_cli_ray_writes_the_serial_tables(local_ray, tmp_path):
    argv = ["--env", ENV, "--policies", ",".join(POLICIES), "--seeds", "3", "--no-plots"]
    argv += ["--quiet"]
    assert evaluate_script.main([*argv, "--out", str(tmp_path / "s")]) == 0
    assert evaluate_script.main([*argv, "--backend", "ray", "--out", str(tmp_path / "r")]) == 0
    rows = {}
    for tag in ("s", "r"):
        with open(tmp_path / tag / ENV / "episodes.csv") as f:
            rows[tag] = list(csv.DictReader(f))
    assert len(rows["s"]) == 2 * (1 + 3)  # paper (seed 0) + 3 randomized seeds per policy
    assert [list(r) for r in rows["s"]] == [list(r) for r in rows["r"]]
    for a, b in zip(rows["s"], rows["r"], strict=True):
        assert {k: v for k, v in a.items() if k not in TIMING_METRICS} == {
            k: v for k, v in b.items() if k not in TIMING_METRICS
        }
    summaries = [json.loads((tmp_path / t / ENV / "summary.json").read_text()) for t in "sr"]
    skip = {m for t in TIMING_METRICS for m in (t, t + "_ci95")}
    for a, b in zip(*summaries, strict=True):
        assert {k: v for k, v in a.items() if k not in skip} == {
            k: v for k, v in b.items() if k not in skip
        }
    report = json.loads((tmp_path / "r" / ENV / "ray_report.json").read_text())
    assert report["episodes"] == 8 and report["failed"] == [] and report["retried"] == []


# ----------------------------------------------------------------------------- training
def test_two_trial_tune_run_writes_checkpoints_table_and_ships_the_winner(local_ray, tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "agents"
    argv = ["--env", ENV, "--algo", "ppo", "--backend", "ray", "--seeds", "0-1"]
    argv += ["--timesteps", "256", "--n-envs", "1", "--checkpoint-freq", "128"]
    argv += ["--eval-freq", "0", "--heldout-seeds", "2000-2001", "--no-progress"]
    argv += ["--run-dir", str(runs), "--out", str(out)]
    argv += ["--hyperparams", "n_steps=64", "batch_size=64", "n_epochs=1", QUICK_PRETRAIN]
    assert train_script.main(argv) == 0
    (sweep_dir,) = (runs / ENV).glob("ppo_sweep_*")
    table = json.loads((sweep_dir / "sweep.json").read_text())
    trials = table["trials"]
    assert sorted(t["seed"] for t in trials) == [0, 1]
    for t in trials:
        assert t["stage"] == "final" and t["error"] is None and t["timesteps"] == 256
        assert 0.0 <= t["heldout_failure_rate"] <= 1.0
        assert t["heldout_return_worst"] <= t["heldout_return_mean"]
        # scored on evaluate.py's named scenarios of the env (WheelSlip-v0: paper, seed 0)
        assert list(t["named"]) == ["paper"] and set(t["named"]["paper"]) == {"return", "failure"}
        assert t["named_failures"] == len(t["named_failed"]) == (t["named"]["paper"]["failure"] > 0)
        assert t["score"] == pytest.approx(score_of(t))
        # checkpoints at 128 and 256 steps while training, then the scored final one
        ckpts = sorted(Path(t["checkpoint"]).parent.glob("checkpoint_*"))
        assert len(ckpts) == 3
        assert (ckpts[0] / "ppo.zip").exists() and (ckpts[0] / "ppo_vecnormalize.pkl").exists()
        assert (ckpts[-1] / "heldout.json").exists()
    means = [t["heldout_return_mean"] for t in trials]
    assert table["summary"]["median"]["heldout_return_mean"] == pytest.approx(np.median(means))
    assert table["summary"]["worst"]["heldout_return_mean"] == min(means)
    assert table["winner"] == select_winner(trials)["trial_id"]
    assert table["selection"] == SELECTION
    with open(sweep_dir / "sweep.csv") as f:
        assert len(list(csv.DictReader(f))) == 2
    shipped = json.loads((out / ENV / "ppo.json").read_text())
    assert "--backend ray" in shipped["command"] and shipped["seeds"] == [0, 1]
    assert len(shipped["sweep"]["trials"]) == 2 and shipped["machine"]["threads"] == 1
    win = next(t for t in trials if t["trial_id"] == table["winner"])
    assert shipped["named_eval"]["named"] == win["named"]
    assert shipped["trial_command"].startswith("python train.py --env WheelSlip-v0")
    assert (out / ENV / "ppo.zip").read_bytes() == (sweep_dir / "winner" / "ppo.zip").read_bytes()
    # --resume on the finished experiment: nothing is trained again, the same table comes back
    assert train_script.main([*argv, "--resume", str(sweep_dir)]) == 0
    again = json.loads((sweep_dir / "sweep.json").read_text())
    assert [(t["trial_id"], t["heldout_return_mean"]) for t in again["trials"]] == [
        (t["trial_id"], t["heldout_return_mean"]) for t in trials
    ]


def test_train_resumes_a_checkpoint_to_the_same_total_steps(tmp_path):
    """The hook a restored Tune trial uses: train(resume=folder) continues the saved model."""
    base = ["--env", ENV, "--algo", "ppo", "--n-envs", "1", "--eval-freq", "0"]
    base += ["--checkpoint-freq", "0", "--no-progress", "--hyperparams", "n_steps=128"]
    base += ["batch_size=64", "n_epochs=1", QUICK_PRETRAIN, "--run-dir", str(tmp_path / "runs")]
    first = [*base, "--timesteps", "128", "--out", str(tmp_path / "a")]
    model, _ = train_script.train(train_script.parse_args(first), first)
    assert model.num_timesteps == 128
    second = [*base, "--timesteps", "384", "--out", str(tmp_path / "b")]
    model, record = train_script.train(
        train_script.parse_args(second), second, resume=tmp_path / "a" / ENV
    )
    assert model.num_timesteps == 384 and record["timesteps"] == 384


# ----------------------------------------------------------------------------- arguments
@pytest.mark.parametrize(
    ("spec", "seeds"),
    [("0-4", [0, 1, 2, 3, 4]), ("3", [3]), ("0,3,7", [0, 3, 7]), (" 0-2, 10 ", [0, 1, 2, 10])],
)
def test_parse_seeds(spec, seeds):
    assert parse_seeds(spec) == seeds


@pytest.mark.parametrize(
    ("spec", "why"),
    [("", "empty"), ("4-0", "low-high"), ("a-b", "not a seed"), ("0-2,2", "more than once")],
)
def test_parse_seeds_rejects(spec, why):
    with pytest.raises(SweepError, match=why):
        parse_seeds(spec)


def test_search_space_file(tmp_path):
    good = tmp_path / "ok.yml"
    good.write_text("learning_rate: {loguniform: [1.0e-5, 1.0e-3]}\nn_epochs: {int: [2, 8]}\n")
    assert load_search_space(good, "ppo") == {
        "learning_rate": ("loguniform", [1e-5, 1e-3]),
        "n_epochs": ("int", [2, 8]),
    }
    for text, why in [
        ("learning_rat: {uniform: [0.1, 0.2]}", "not a PPO argument"),
        ("gamma: {normal: [0.9, 0.1]}", "unknown distribution"),
        ("gamma: {uniform: [0.99, 0.9]}", "low < high"),
        ("learning_rate: {loguniform: [0, 1.0e-3]}", "low > 0"),
    ]:
        bad = tmp_path / "bad.yml"
        bad.write_text(text)
        with pytest.raises(SweepError, match=why):
            load_search_space(bad, "ppo")


@pytest.mark.parametrize("v", [1e-05, 3e-4, 0.99, 256, True, "dict(net_arch=[64, 64])"])
def test_hyperparameter_values_survive_the_command_line(v):
    import yaml

    back = yaml.safe_load(_yaml_value(v))
    assert back == v and type(back) is type(v)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--backend", "ray", "--seeds", "4-0"], "--seeds: '4-0': a range runs low-high"),
        (["--backend", "ray", "--seeds", "zero"], "--seeds: 'zero' is not a seed"),
        (["--backend", "ray", "--heldout-seeds", "1010-1030"], "evaluate.py's reporting seeds"),
        (["--backend", "ray", "--num-samples", "4"], "--num-samples needs --search"),
        (["--seeds", "0-4"], "--seeds need --backend ray"),
    ],
)
def test_bad_sweep_arguments_exit_2(extra, message, capsys):
    with pytest.raises(SystemExit) as e:
        train_script.parse_args(["--env", ENV, "--algo", "ppo", *extra])
    assert e.value.code == 2
    assert message in capsys.readouterr().err


def test_bad_seeds_from_the_command_line_exit_2():
    p = subprocess.run(
        [sys.executable, "train.py", "--env", ENV, "--algo", "ppo", "--backend", "ray"]
        + ["--seeds", "0-x"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2
    assert "train.py: error: --seeds: '0-x' is not a seed or a range" in p.stderr


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--num-cpus", "2"], "--num-cpus needs --backend ray"),
        (["--backend", "ray", "--num-cpus", "0"], "--num-cpus must be >= 1"),
        (["--backend", "ray", "--address", "auto", "--num-cpus", "2"], "sizes a local Ray"),
    ],
)
def test_bad_evaluate_backend_arguments_exit_2(extra, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        evaluate_script._parse(["--env", ENV, "--out", str(tmp_path), *extra])
    assert e.value.code == 2
    assert message in capsys.readouterr().err


def test_serial_paths_never_import_ray(tmp_path):
    """evaluate.py and train.py without --backend ray: neither Ray nor Optuna gets imported;
    and a controller episode (what a Ray worker of a controller sweep runs) does not import
    stable-baselines3 / torch (make_policy looks up shipped agents, "sb3-<algo>", only for
    such names)."""
    code = f"""
import sys
sys.path.insert(0, {str(ROOT)!r})
from vehgym.episodes import EpisodeTask, run_episode
assert run_episode(EpisodeTask("WheelSlip-v0", "pid", "random", 1000)).metrics["failure"] == 0
print("TORCH", sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "stable_baselines3")))
import importlib.util
def load(name, file):
    spec = importlib.util.spec_from_file_location(name, {str(ROOT)!r} + "/" + file)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
ev = load("ev", "evaluate.py")
assert ev.main(["--env", "WheelSlip-v0", "--policies", "pid", "--seeds", "1", "--no-plots",
                "--quiet", "--out", {str(tmp_path / "ev")!r}]) == 0
tr = load("tr", "train.py")
assert tr.main(["--env", "WheelSlip-v0", "--algo", "ppo", "--timesteps", "64", "--n-envs", "1",
                "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress",
                "--run-dir", {str(tmp_path / "runs")!r}, "--hyperparams", "n_steps=64",
                "batch_size=64", "n_epochs=1", {QUICK_PRETRAIN!r}]) == 0
print("LOADED", sorted(m for m in sys.modules if m.split(".")[0] in ("ray", "optuna")))
"""
    p = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert "LOADED []" in p.stdout and "TORCH []" in p.stdout


def test_backend_ray_without_ray_installed_says_how_to_install(monkeypatch, capsys, tmp_path):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a)
    )
    for parse, argv in (
        (evaluate_script._parse, ["--env", ENV, "--out", str(tmp_path), "--backend", "ray"]),
        (train_script.parse_args, ["--env", ENV, "--algo", "ppo", "--backend", "ray"]),
    ):
        with pytest.raises(SystemExit) as e:
            parse(argv)
        assert e.value.code == 2
        assert 'pip install -e ".[ray]"' in capsys.readouterr().err

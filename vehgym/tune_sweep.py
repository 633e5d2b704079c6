"""Training sweeps on Ray Tune: ``train.py --backend ray``.

Each Tune trial is one call of train.py's own :func:`train` (the function a serial
``train.py`` run calls), with the trial's seed and, with ``--search``, the hyperparameters
Optuna's TPE sampler proposed.  A trial:

1. trains (1 CPU, torch on 1 thread), reporting a Tune checkpoint (model + VecNormalize
   statistics) every ``--checkpoint-freq`` env steps;
2. scores the final model on the held-out randomized-scenario seeds (default 2000–2019: never
   evaluate.py's reporting seeds 1000–1019, nor the training envs' seeds, which are
   ``seed + i`` for env i) through the shared :func:`vehgym.evaluation.evaluate`
   (:func:`heldout_eval`), and on evaluate.py's named scenarios of the env at seed 0
   (:func:`named_eval`: ``paper``, TruckRollover-v0's ``dbc``, Platoon-v0's string and
   braking scenarios; vehgym.named_scenarios);
3. reports the score with its final checkpoint (model, statistics, ``<algo>.json`` record,
   ``heldout.json``).

The winner (:func:`select_winner`) is the finished trial with the fewest failed named
scenarios, then the lowest held-out failure rate, then the highest held-out mean return: an
agent that rolls the truck over in evaluate.py's ``dbc`` row is not shipped however well it
does on the random seeds.  Tune's scalar objective (what Optuna maximizes) is ``score = mean
return − 10⁶ × failure rate − 10⁷ × named failures``: lexicographic in practice (one failure in
20 seeds costs 5·10⁴, more than any return difference of these envs; a failed named scenario
costs more than a failure rate of 1).  Intermediate reports carry ``score = NaN`` (no held-out
evaluation mid-training).

``--resume DIR`` restores the Tune experiment in ``DIR/tune`` (``Tuner.restore``): finished
trials are kept; an unfinished one restarts from its last checkpoint (train() continues the
saved model to the same total step count; SAC/TD3 restart with an empty replay buffer).

Outputs: ``<run-dir>/<EnvId>/<algo>_sweep_<date>/`` holds ``tune/`` (the experiment and its
checkpoints), ``trials/<trial id>/`` (each trial's train() output), ``sweep.json`` and
``sweep.csv`` (the table: per trial seed, hyperparameters, held-out mean return, worst return,
failure rate; median and worst over trials) and ``winner/``.  ``--ship`` (or ``--out``) also
writes the winner as ``<algo>.zip`` (+ ``<algo>_vecnormalize.pkl``) and ``<algo>.json`` with its
config, the sweep command, the seeds and the sweep table.

Ray is imported inside the functions that use it; parsing (:func:`parse_seeds`,
:func:`load_search_space`) needs only PyYAML.
"""

from __future__ import annotations

import csv
import datetime as _dt
import importlib.util
import json
import math
import shlex
import shutil
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = [
    "SweepError",
    "parse_seeds",
    "load_search_space",
    "heldout_eval",
    "named_eval",
    "run_sweep",
    "select_winner",
    "write_table",
    "rank_key",
    "score_of",
    "summarize_trials",
    "FAILURE_WEIGHT",
    "NAMED_FAILURE_WEIGHT",
    "SELECTION",
]

REPO_ROOT = Path(__file__).resolve().parent.parent
#: score = mean return - FAILURE_WEIGHT * failure rate (see the module docstring)
FAILURE_WEIGHT = 1e6
#: ... - NAMED_FAILURE_WEIGHT * failed named scenarios: one outweighs any held-out failure rate
NAMED_FAILURE_WEIGHT = 10 * FAILURE_WEIGHT
#: the winner rule, as recorded in sweep.json and <algo>.json
SELECTION = (
    "fewest failed named evaluate.py scenarios (seed 0), then lowest held-out failure rate, "
    "then highest held-out mean return"
)
_KINDS = ("loguniform", "uniform", "int", "logint", "choice")
_MAX_SEEDS = 10_000


class SweepError(ValueError):
    """A bad sweep argument or search-space entry (train.py reports it, exit code 2)."""


# ----------------------------------------------------------------------------- parsing
def parse_seeds(spec: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,3,7"``; ``"0-2,10"``; seeds >= 0, no repeats."""
    text = str(spec).strip()
    if not text:
        raise SweepError("empty; give seeds as 0-4, 0,3,7 or 0-2,10")
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo_s, dash, hi_s = part.partition("-")
        try:
            lo = int(lo_s)
            hi = int(hi_s) if dash else lo
        except ValueError:
            raise SweepError(
                f"{part!r} is not a seed or a range (give seeds as 0-4, 0,3,7 or 0-2,10)"
            ) from None
        if lo < 0:
            raise SweepError(f"{part!r}: seeds must be >= 0")
        if hi < lo:
            raise SweepError(f"{part!r}: a range runs low-high")
        if len(seeds) + hi - lo + 1 > _MAX_SEEDS:
            raise SweepError(f"more than {_MAX_SEEDS} seeds")
        seeds.extend(range(lo, hi + 1))
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise SweepError(f"seeds {repeated} are listed more than once")
    return seeds


def load_search_space(path: Path, algo: str) -> dict[str, tuple[str, list]]:
    """A YAML mapping ``hyperparameter -> {kind: values}``, checked.

    Kinds: ``loguniform: [lo, hi]`` and ``uniform: [lo, hi]`` (floats), ``int: [lo, hi]`` and
    ``logint: [lo, hi]`` (integers, both ends included), ``choice: [v1, v2, ...]``.  Names must
    be constructor arguments of the SB3 algorithm.
    """
    import inspect

    import yaml

    path = Path(path)
    if not path.is_file():
        raise SweepError("no such file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise SweepError(f"not valid YAML ({e})") from None
    if not isinstance(data, dict) or not data:
        raise SweepError("must be a non-empty mapping hyperparameter -> {kind: values}")
    import stable_baselines3 as sb3

    cls = getattr(sb3, algo.upper())
    valid = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    space: dict[str, tuple[str, list]] = {}
    for name, entry in data.items():
        if name not in valid:
            raise SweepError(f"{name!r} is not a {algo.upper()} argument; valid: {sorted(valid)}")
        if not isinstance(entry, dict) or len(entry) != 1:
            raise SweepError(
                f"{name}: give one distribution, e.g. {{loguniform: [1.0e-5, 1.0e-3]}}"
            )
        kind, values = next(iter(entry.items()))
        if kind not in _KINDS:
            raise SweepError(f"{name}: unknown distribution {kind!r}; known: {list(_KINDS)}")
        if not isinstance(values, list) or not values:
            raise SweepError(f"{name}: {kind} needs a list of values")
        if kind != "choice":
            if len(values) != 2 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in values
            ):
                raise SweepError(f"{name}: {kind} needs [low, high] numbers, got {values}")
            lo, hi = values
            if not lo < hi:
                raise SweepError(f"{name}: {kind} needs low < high, got {values}")
            if kind in ("loguniform", "logint") and lo <= 0:
                raise SweepError(f"{name}: {kind} needs low > 0, got {values}")
            if kind in ("int", "logint") and not (
                float(lo).is_integer() and float(hi).is_integer()
            ):
                raise SweepError(f"{name}: {kind} needs integer ends, got {values}")
        space[name] = (kind, list(values))
    return space


def _yaml_value(v: Any) -> str:
    """``v`` as text that train.py's ``--hyperparams KEY=VALUE`` (PyYAML) reads back as ``v``
    (PyYAML reads ``1e-05`` as a string: it needs ``1.0e-05``)."""
    import yaml

    candidates = [repr(v), json.dumps(v, default=str)]
    if isinstance(v, float):
        mant, e, exp = repr(v).partition("e")
        if e and "." not in mant:
            candidates.insert(0, f"{mant}.0e{exp}")
    for text in candidates:
        try:
            if yaml.safe_load(text) == v:
                return text
        except yaml.YAMLError:
            continue
    raise SweepError(f"cannot pass {v!r} to train.py --hyperparams")


class DefineByRun:
    """Optuna define-by-run space: the sampled hyperparameters, and trial i's seed
    ``seeds[i mod len(seeds)]`` (a constant, not searched: a seed is not a hyperparameter).
    A class, not a closure: Tune pickles the searcher into the experiment (``--resume``)."""

    def __init__(self, space: dict[str, tuple[str, list]], seeds: list[int]) -> None:
        self.space, self.seeds = dict(space), list(seeds)

    def __call__(self, trial: Any) -> dict[str, Any]:
        for name, (kind, vals) in self.space.items():
            if kind == "loguniform":
                trial.suggest_float(name, vals[0], vals[1], log=True)
            elif kind == "uniform":
                trial.suggest_float(name, vals[0], vals[1])
            elif kind in ("int", "logint"):
                trial.suggest_int(name, int(vals[0]), int(vals[1]), log=kind == "logint")
            else:
                trial.suggest_categorical(name, vals)
        return {"seed": self.seeds[trial.number % len(self.seeds)]}


# ----------------------------------------------------------------------------- one trial
def _train_module() -> Any:
    """train.py (the script beside vehgym/), loaded once per worker process."""
    name = "vehgym_train_script"
    mod = sys.modules.get(name)
    if mod is None:
        spec = importlib.util.spec_from_file_location(name, REPO_ROOT / "train.py")
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot load {REPO_ROOT / 'train.py'}")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return mod


def trial_argv(
    base: dict[str, Any], seed: int, overrides: dict[str, Any], trial_dir: Path
) -> list[str]:
    """The train.py command line of one trial (recorded in its ``<algo>.json``: running it
    serially reproduces the trial's training)."""
    a = ["--env", base["env"], "--algo", base["algo"], "--seed", str(seed)]
    a += ["--scenario", base["scenario"], "--vec-env", base["vec_env"]]
    if base["timesteps"] is not None:
        a += ["--timesteps", str(base["timesteps"])]
    if base["n_envs"] is not None:
        a += ["--n-envs", str(base["n_envs"])]
    if base["conf"] is not None:
        a += ["--conf", str(base["conf"])]
    a += ["--eval-freq", str(base["eval_freq"]), "--checkpoint-freq", "0"]
    a += ["--verbose", str(base["verbose"]), "--no-progress"]
    a += ["--out", str(trial_dir / "model"), "--run-dir", str(trial_dir / "runs")]
    if base["env_kwargs"]:
        a += ["--env-kwargs", *base["env_kwargs"]]
    hp = list(base["hyperparams"]) + [f"{k}={_yaml_value(v)}" for k, v in overrides.items()]
    if hp:
        a += ["--hyperparams", *hp]
    return a


def heldout_eval(
    env_id: str, model_path: Path, env_kwargs: dict[str, Any], seeds: list[int]
) -> dict[str, Any]:
    """Score a saved model on the randomized scenario's held-out ``seeds`` (shared metrics)."""
    from vehgym.agents import load_agent
    from vehgym.episodes import single_threaded
    from vehgym.evaluation import evaluate

    kw = {k: v for k, v in env_kwargs.items() if k != "scenario"}
    with single_threaded():
        policy = load_agent(model_path)
        eps = evaluate(env_id, {"trial": policy}, seeds=seeds, scenario="random", env_kwargs=kw)
    returns = [e.metrics["return"] for e in eps]
    fails = [e.metrics["failure"] for e in eps]
    rate = float(sum(fails) / len(fails))
    mean = float(sum(returns) / len(returns))
    return {
        "heldout_return_mean": mean,
        "heldout_return_worst": float(min(returns)),
        "heldout_failure_rate": rate,
        "heldout_failed_seeds": [e.seed for e in eps if e.metrics["failure"] > 0],
        "score": mean - FAILURE_WEIGHT * rate,
    }


def named_eval(env_id: str, model_path: Path, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Score a saved model on evaluate.py's named scenarios of ``env_id`` (seed 0, each with its
    own env kwargs over the training ones; vehgym.named_scenarios).  A scenario the model cannot
    act on (another observation or action size: Platoon-v0's N = 10 and formation scenarios for
    an N = 6 agent) is listed as not applicable, as evaluate.py leaves it out of its rows.

    Returns ``named`` (label -> ``{"return", "failure"}`` or ``{"skipped": why}``),
    ``named_failures`` (how many applicable scenarios failed) and ``named_failed`` (their
    labels)."""
    import gymnasium as gym

    from vehgym.agents import load_agent
    from vehgym.episodes import single_threaded
    from vehgym.evaluation import rollout
    from vehgym.named_scenarios import acts_on, named_scenarios

    base = {k: v for k, v in env_kwargs.items() if k != "scenario"}
    named: dict[str, dict[str, Any]] = {}
    with single_threaded():
        policy = load_agent(model_path)
        for sc in named_scenarios(env_id):
            env = gym.make(env_id, scenario=sc.scenario, **{**base, **sc.env_kwargs})
            try:
                env.reset(seed=0)
                if not acts_on(policy, env):
                    named[sc.label] = {"skipped": "the model's spaces do not fit this scenario"}
                    continue
                ep = rollout(env, policy, seed=0, policy_name="trial")
            finally:
                env.close()
            named[sc.label] = {
                "return": float(ep.metrics["return"]),
                "failure": float(ep.metrics["failure"]),
            }
    failed = [k for k, v in named.items() if v.get("failure", 0.0) > 0]
    return {"named": named, "named_failures": len(failed), "named_failed": failed}


def _checkpoint_callback(every: int, algo: str) -> Any:
    from ray import tune
    from stable_baselines3.common.callbacks import BaseCallback

    class TuneCheckpoint(BaseCallback):
        """Every ``every`` env steps: model + VecNormalize statistics as a Tune checkpoint."""

        def _on_training_start(self) -> None:
            self._last = self.num_timesteps

        def _on_step(self) -> bool:
            if every > 0 and self.num_timesteps - self._last >= every:
                self._last = self.num_timesteps
                with tempfile.TemporaryDirectory() as d:
                    self.model.save(Path(d) / f"{algo}.zip")
                    vn = self.model.get_vec_normalize_env()
                    if vn is not None:
                        vn.save(str(Path(d) / f"{algo}_vecnormalize.pkl"))
                    tune.report(
                        {"score": math.nan, "timesteps": self.num_timesteps, "stage": "training"},
                        checkpoint=tune.Checkpoint.from_directory(d),
                    )
            return True

    return TuneCheckpoint()


def _trial(config: dict[str, Any], base: dict[str, Any]) -> None:
    """One Tune trial: train() with the trial's seed and hyperparameters, then the held-out
    score; resumes from the trial's last checkpoint after ``Tuner.restore``."""
    from ray import tune

    train_mod = _train_module()
    ctx = tune.get_context()
    trial_id = ctx.get_trial_id()
    trial_dir = Path(base["sweep_dir"]) / "trials" / trial_id
    trial_dir.mkdir(parents=True, exist_ok=True)
    seed = int(config["seed"])
    overrides = {k: config[k] for k in base["space"] if k in config}
    argv = trial_argv(base, seed, overrides, trial_dir)
    algo, env_id = base["algo"], base["env"]
    common = {"trial_id": trial_id, "seed": seed}

    resume = None
    ckpt = tune.get_checkpoint()
    if ckpt is not None:
        restored = trial_dir / "restored"
        shutil.rmtree(restored, ignore_errors=True)
        ckpt.to_directory(str(restored))
        if (restored / "heldout.json").exists():  # finished before the interruption
            tune.report(
                json.loads((restored / "heldout.json").read_text()),
                checkpoint=tune.Checkpoint.from_directory(str(restored)),
            )
            return
        resume = restored

    args = train_mod.parse_args(argv)
    _, record = train_mod.train(
        args,
        argv,
        extra_callbacks=[_checkpoint_callback(base["checkpoint_freq"], algo)],
        resume=resume,
    )
    out_dir = trial_dir / "model" / env_id
    scores = heldout_eval(env_id, out_dir / f"{algo}.zip", record["env_kwargs"], base["heldout"])
    named = named_eval(env_id, out_dir / f"{algo}.zip", record["env_kwargs"])
    scores["score"] = score_of({**scores, **named})
    final = {
        **common,
        **scores,
        **named,
        "hyperparams": {k: overrides[k] for k in sorted(overrides)},
        "timesteps": record["timesteps"],
        "train_wall_s": record["wall_time_s"],
        "paper_return": record["final_eval"]["return"],
        "stage": "final",
        "resumed_from_checkpoint": resume is not None,
    }
    (out_dir / "heldout.json").write_text(json.dumps(final, indent=2) + "\n")
    tune.report(final, checkpoint=tune.Checkpoint.from_directory(str(out_dir)))


# ----------------------------------------------------------------------------- the sweep
def score_of(row: dict[str, Any]) -> float:
    """Tune's scalar objective of a scored trial (the module docstring): held-out mean return
    - FAILURE_WEIGHT x held-out failure rate - NAMED_FAILURE_WEIGHT x failed named scenarios."""
    return (
        float(row["heldout_return_mean"])
        - FAILURE_WEIGHT * float(row["heldout_failure_rate"])
        - NAMED_FAILURE_WEIGHT * float(row["named_failures"])
    )


def rank_key(row: dict[str, Any]) -> tuple[float, float, float]:
    """The winner rule's sort key (smallest wins): failed named scenarios (a row never scored
    on them, from before the rule, ranks after every scored one), held-out failure rate,
    minus the held-out mean return."""
    n = row.get("named_failures")
    return (
        math.inf if n is None else float(n),
        float(row["heldout_failure_rate"]),
        -float(row["heldout_return_mean"]),
    )


def select_winner(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The finished trial first by :func:`rank_key` (:data:`SELECTION`); ``None`` if none
    finished."""
    done = [r for r in rows if r.get("stage") == "final"]
    if not done:
        return None
    return min(done, key=rank_key)


def summarize_trials(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Median and worst over the finished trials of the held-out mean return, worst return and
    failure rate (worst: lowest returns, highest failure rate), and of the failed named
    scenarios where every finished trial was scored on them."""
    done = [r for r in rows if r.get("stage") == "final"]
    if not done:
        return {}
    keys = ("heldout_return_mean", "heldout_return_worst", "heldout_failure_rate")
    med = {k: float(statistics.median(r[k] for r in done)) for k in keys}
    worst = {
        "heldout_return_mean": min(r["heldout_return_mean"] for r in done),
        "heldout_return_worst": min(r["heldout_return_worst"] for r in done),
        "heldout_failure_rate": max(r["heldout_failure_rate"] for r in done),
    }
    if all(r.get("named_failures") is not None for r in done):
        med["named_failures"] = float(statistics.median(r["named_failures"] for r in done))
        worst["named_failures"] = max(r["named_failures"] for r in done)
    return {"median": med, "worst": worst, "trials": {"finished": len(done), "all": len(rows)}}


_COLUMNS = (
    "trial_id",
    "seed",
    "hyperparams",
    "heldout_return_mean",
    "heldout_return_worst",
    "heldout_failure_rate",
    "named_failures",
    "named_failed",
    "timesteps",
    "train_wall_s",
    "stage",
    "error",
)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.4g}"
    if isinstance(v, dict):
        return ",".join(f"{k}={_fmt(x)}" for k, x in v.items()) or "-"
    if isinstance(v, list):
        return ",".join(str(x) for x in v) or "-"
    return "-" if v is None else str(v)


def print_table(rows: list[dict[str, Any]], summary: dict[str, Any], winner: str | None) -> None:
    head = ["", *_COLUMNS[:-2]]
    cells = [
        ["*" if r.get("trial_id") == winner else "", *(_fmt(r.get(c)) for c in _COLUMNS[:-2])]
        for r in rows
    ]
    for name in ("median", "worst"):
        if name in summary:
            s = summary[name]
            cells.append([name, "", "", "", *(_fmt(s.get(k)) for k in _COLUMNS[3:7]), "", "", ""])
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(head)]
    print("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
    for c in cells:
        print("  ".join(x.ljust(w) for x, w in zip(c, widths, strict=True)))
    for r in rows:
        if r.get("error"):
            print(f"trial {r.get('trial_id')} (seed {r.get('seed')}) failed: {r['error']}")


def _rows(
    results: Any, space: dict[str, Any], seeds: list[int] | None = None
) -> list[dict[str, Any]]:
    """One table row per Tune result.  A trial that never started has no config in its result:
    its seed is then the grid's ``seeds[i]`` for trial ``<experiment>_<i>`` (seed sweeps
    without a search space, where Tune numbers the trials in grid order)."""
    rows = []
    for res in results:
        m = dict(res.metrics or {})
        cfg = dict(res.config or {})
        name = Path(str(res.path)).name  # _trial_<experiment>_<i>_<i>_seed=<s>_<date>
        seed = cfg.get("seed")
        if seed is None and not space and seeds:
            parts = name.split("_")
            if len(parts) > 3 and parts[1] == "trial" and parts[3].isdigit():
                i = int(parts[3])
                seed = seeds[i] if i < len(seeds) else None
        row = {
            "trial_id": m.get("trial_id") or "_".join(name.split("_")[2:4]) or name,
            "seed": seed,
            "hyperparams": {k: cfg[k] for k in sorted(space) if k in cfg},
            "stage": m.get("stage", "not started"),
            "error": None
            if res.error is None
            else f"{type(res.error).__name__}: {res.error}".splitlines()[0],
            "checkpoint": None if res.checkpoint is None else str(res.checkpoint.path),
        }
        for k in (
            "heldout_return_mean",
            "heldout_return_worst",
            "heldout_failure_rate",
            "heldout_failed_seeds",
            "named",
            "named_failures",
            "named_failed",
            "score",
            "timesteps",
            "train_wall_s",
            "paper_return",
            "resumed_from_checkpoint",
        ):
            row[k] = m.get(k)
        rows.append(row)
    rows.sort(key=lambda r: (r["seed"] if r["seed"] is not None else -1, str(r["trial_id"])))
    return rows


def write_table(stem: Path, table: dict[str, Any], rows: list[dict[str, Any]]) -> None:
    """Write a sweep table as ``<stem>.json`` (the whole record) and ``<stem>.csv`` (one row per
    trial, the table's columns; list-valued cells as text)."""
    stem.with_suffix(".json").write_text(json.dumps(table, indent=2, default=str) + "\n")
    with open(stem.with_suffix(".csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(_COLUMNS)
        for r in rows:
            w.writerow(
                [
                    _fmt(r.get(c)) if c in ("hyperparams", "named_failed") else r.get(c)
                    for c in _COLUMNS
                ]
            )


def run_sweep(args: Any, argv: list[str]) -> int:
    """``train.py --backend ray``: run (or resume) the sweep, write its table, ship the winner.
    Returns the exit code (0; 1 if no trial finished)."""
    from ray import tune

    from vehgym import ray_backend

    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    if args.resume is not None:
        sweep_dir = Path(args.resume).resolve()
        saved = json.loads((sweep_dir / "sweep_args.json").read_text())
        if (saved["env"], saved["algo"]) != (args.env, args.algo):
            raise SystemExit(
                f"train.py: error: --resume {args.resume} is a {saved['env']} {saved['algo']} "
                f"sweep, not {args.env} {args.algo}"
            )
        base = saved
    else:
        sweep_dir = (Path(args.run_dir) / args.env / f"{args.algo}_sweep_{stamp}").resolve()
        sweep_dir.mkdir(parents=True, exist_ok=True)
        base = {
            "env": args.env,
            "algo": args.algo,
            "scenario": args.scenario,
            "vec_env": args.vec_env,
            "timesteps": args.timesteps,
            "n_envs": args.n_envs,
            "conf": None if args.conf is None else str(Path(args.conf).resolve()),
            "eval_freq": args.eval_freq,
            "checkpoint_freq": args.checkpoint_freq,
            "verbose": args.verbose,
            "env_kwargs": list(args.env_kwargs),
            "hyperparams": list(args.hyperparams),
            "heldout": list(args.heldout_list),
            "seeds": list(args.seed_list),
            "space": {k: list(v) for k, v in (args.space or {}).items()},
            "num_samples": args.num_samples,
            "search_seed": args.search_seed,
            "sweep_dir": str(sweep_dir),
        }
        (sweep_dir / "sweep_args.json").write_text(json.dumps(base, indent=2) + "\n")
    space = {k: (v[0], v[1]) for k, v in base["space"].items()}
    seeds = base["seeds"]

    try:
        ray_backend.init(args.address, args.num_cpus)
    except ConnectionError as e:  # no cluster at --address
        print(f"train.py: error: --address {args.address}: {e}", file=sys.stderr)
        return 2
    trainable = tune.with_resources(tune.with_parameters(_trial, base=base), {"cpu": 1})
    storage = str(sweep_dir)
    if args.resume is not None:
        tuner = tune.Tuner.restore(
            str(sweep_dir / "tune"), trainable, resume_unfinished=True, resume_errored=True
        )
    else:
        run_config = tune.RunConfig(
            name="tune",
            storage_path=storage,
            failure_config=tune.FailureConfig(max_failures=1),  # a dead worker: once more
            verbose=0 if args.no_progress else 1,
        )
        if space:
            from ray.tune.search.optuna import OptunaSearch

            searcher = OptunaSearch(
                DefineByRun(space, seeds), metric="score", mode="max", seed=base["search_seed"]
            )
            tune_config = tune.TuneConfig(
                search_alg=searcher,
                num_samples=base["num_samples"] or len(seeds),
            )
            tuner = tune.Tuner(trainable, tune_config=tune_config, run_config=run_config)
        else:
            tuner = tune.Tuner(
                trainable,
                param_space={"seed": tune.grid_search(seeds)},
                tune_config=tune.TuneConfig(metric="score", mode="max"),
                run_config=run_config,
            )
    results = tuner.fit()

    rows = _rows(results, space, seeds)
    summary = summarize_trials(rows)
    win = select_winner(rows)
    command = "python " + " ".join(shlex.quote(a) for a in ["train.py", *argv])
    table = {
        "env_id": base["env"],
        "algo": base["algo"],
        "command": command,
        "seeds": seeds,
        "heldout": {"scenario": "random", "seeds": base["heldout"]},
        "selection": SELECTION,
        "search_space": base["space"] or None,
        "search": "optuna TPE (ray.tune.search.optuna.OptunaSearch)" if space else None,
        "trials": rows,
        "summary": summary,
        "winner": None if win is None else win["trial_id"],
        "sweep_dir": str(sweep_dir),
    }
    write_table(sweep_dir / "sweep", table, rows)
    print(
        f"\n== {base['env']} {base['algo']}: {len(rows)} trials, held-out seeds "
        f"{base['heldout'][0]}-{base['heldout'][-1]} ({len(base['heldout'])}) =="
    )
    print_table(rows, summary, table["winner"])
    unfinished = [r for r in rows if r.get("stage") != "final"]
    if unfinished:
        again: list[str] = []
        skip = False
        for a in argv:  # the same command without an earlier --resume DIR
            if skip or a.startswith("--resume="):
                skip = False
                continue
            if a == "--resume":
                skip = True
                continue
            again.append(a)
        print(
            f"{len(unfinished)} trial(s) unfinished; continue them from their last checkpoint "
            "with:\n  python "
            + " ".join(shlex.quote(a) for a in ["train.py", *again, "--resume", str(sweep_dir)]),
            file=sys.stderr,
        )
    if win is None:
        print(f"train.py: no trial finished; see {sweep_dir}", file=sys.stderr)
        return 1
    winner_dir = sweep_dir / "winner"
    shutil.rmtree(winner_dir, ignore_errors=True)
    shutil.copytree(win["checkpoint"], winner_dir)
    print(f"winner: trial {win['trial_id']} (seed {win['seed']}) -> {winner_dir}")
    if args.out is not None:
        _ship(winner_dir, Path(args.out) / base["env"], base["algo"], table, win)
    else:
        print(f"(sweep results in {sweep_dir}; agents/ unchanged; --ship writes the winner there)")
    return 0


def _ship(src: Path, dest: Path, algo: str, table: dict[str, Any], win: dict[str, Any]) -> None:
    """Copy the winner's model (+ statistics) to ``dest`` and write ``<algo>.json``: the winner's
    training record, the sweep command, the seeds and the sweep table."""
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src / f"{algo}.zip", dest / f"{algo}.zip")
    norm = src / f"{algo}_vecnormalize.pkl"
    if norm.exists():
        shutil.copy2(norm, dest / f"{algo}_vecnormalize.pkl")
    elif (dest / f"{algo}_vecnormalize.pkl").exists():
        (dest / f"{algo}_vecnormalize.pkl").unlink()  # stale statistics of another model
    record = json.loads((src / f"{algo}.json").read_text())
    record["trial_command"] = record.get("command")
    record["command"] = table["command"]
    record["seeds"] = table["seeds"]
    record["heldout_eval"] = {
        k: win[k]
        for k in (
            "heldout_return_mean",
            "heldout_return_worst",
            "heldout_failure_rate",
            "heldout_failed_seeds",
        )
    }
    record["named_eval"] = {k: win.get(k) for k in ("named", "named_failures", "named_failed")}
    record["sweep"] = {
        k: table[k]
        for k in (
            "heldout",
            "selection",
            "search",
            "search_space",
            "summary",
            "winner",
            "sweep_dir",
        )
    }
    record["sweep"]["trials"] = [
        {
            k: r.get(k)
            for k in (
                "trial_id",
                "seed",
                "hyperparams",
                "heldout_return_mean",
                "heldout_return_worst",
                "heldout_failure_rate",
                "heldout_failed_seeds",
                "named",
                "named_failures",
                "named_failed",
                "timesteps",
                "stage",
                "error",
            )
        }
        for r in table["trials"]
    ]
    (dest / f"{algo}.json").write_text(json.dumps(record, indent=2, default=str) + "\n")
    print(f"shipped {dest / f'{algo}.zip'} (+ {algo}.json with the sweep table)")

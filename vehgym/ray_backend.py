"""Ray backend for evaluation sweeps: one Ray task per episode, gathered as results arrive.

``evaluate.py --backend ray`` sends each :class:`~vehgym.episodes.EpisodeTask` (env id, env
kwargs, scenario, policy name, seed) as a Ray task that calls the same
:func:`~vehgym.episodes.run_episode` the serial backend calls, so the episodes are the serial
ones (same seeds, same metrics; only the wall-clock ``controller_ms_*`` timings differ, as they
do between two serial runs).  Each task needs 1 CPU; a worker process keeps its envs and
policies between tasks (:class:`~vehgym.episodes.EpisodeCache`), as the serial loop does.

Faults: a task whose worker process dies (killed, out of memory, node lost) is resubmitted by
Ray up to ``max_retries`` times (Ray task retries); :func:`run_tasks` reports every episode that
needed a retry, and every episode that still failed (its worker died ``max_retries + 1`` times,
or the episode raised) instead of dropping it.  Exceptions raised by an episode are not retried:
they are deterministic for a given seed.

Needs the ``ray`` extra (``pip install "vehgym[ray]"``); nothing else in vehgym imports Ray.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vehgym.episodes import EpisodeCache, EpisodeTask, run_episode
from vehgym.evaluation import Episode

__all__ = ["require_ray", "init", "run_tasks", "RayRun", "REPO_ROOT"]

#: The checkout that holds vehgym/ and agents/ (shipped to cluster nodes as the working dir).
REPO_ROOT = Path(__file__).resolve().parent.parent
#: Not shipped to cluster nodes: version control, run outputs, caches.
_EXCLUDES = [
    ".git",
    "runs",
    "results",
    "logs",
    "mutants",
    ".venv*",
    "**/__pycache__",
    "*.pyc",
    ".mypy_cache",
    ".ruff_cache",
    ".pytest_cache",
    ".hypothesis",
]


def require_ray() -> Any:
    """Import Ray, or fail with the install command."""
    try:
        import ray
    except ImportError as e:
        raise ImportError(
            'the Ray backend needs the ray extra: pip install -e ".[ray]" (ray[tune], optuna)'
        ) from e
    return ray


def runtime_env(address: str | None) -> dict[str, Any]:
    """Worker environment: vehgym importable, BLAS/torch on one thread per task.

    A local instance runs the workers on this machine, so the checkout goes on their
    ``PYTHONPATH``.  On a cluster (``address`` given) the checkout (code and ``agents/``, a few
    MB) is uploaded as Ray's ``working_dir`` when vehgym runs from one; an installed vehgym must
    then be installed on every node too.
    """
    env: dict[str, Any] = {"env_vars": {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}}
    is_checkout = (REPO_ROOT / "pyproject.toml").exists() and (REPO_ROOT / "agents").is_dir()
    if address is None:
        path = os.environ.get("PYTHONPATH", "")
        env["env_vars"]["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), path) if p)
    elif is_checkout:
        env["working_dir"] = str(REPO_ROOT)
        env["excludes"] = list(_EXCLUDES)
    return env


def init(address: str | None = None, num_cpus: int | None = None) -> None:
    """Start a local Ray instance (``num_cpus``, default all) or connect to ``address``
    (``"auto"``: the cluster ``ray start`` set up on this machine; ``HOST:PORT``: its head).
    A no-op when Ray is already initialized (a test's shared instance, or a user's own)."""
    ray = require_ray()
    if ray.is_initialized():
        return
    common: dict[str, Any] = {
        "log_to_driver": False,  # worker stdout/stderr stay in the session logs
        "logging_level": "WARNING",
        "runtime_env": runtime_env(address),
    }
    if address is None:
        # "local": always a fresh instance, even where RAY_ADDRESS or a `ray start` cluster
        # exists (those need --address auto, so a default run never lands on a shared cluster)
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, **common)
    else:
        ray.init(address=address, **common)


_WORKER_CACHE: EpisodeCache | None = None


def _attempt_number() -> int | None:
    """Which try of this task runs (0 first); from Ray's core worker (no public API in 2.x)."""
    try:
        from ray._private.worker import global_worker

        return int(global_worker.core_worker.get_current_task_attempt_number())  # type: ignore[attr-defined]
    except Exception:  # a Ray without it: retries are then reported as unknown
        return None


def _execute(fn: Callable[[EpisodeTask, EpisodeCache], Episode], task: EpisodeTask) -> tuple:
    """Body of one Ray task: the episode, which attempt produced it, and where it ran."""
    global _WORKER_CACHE
    if _WORKER_CACHE is None:
        _WORKER_CACHE = EpisodeCache(max_groups=16)
    attempt = _attempt_number()
    ep = fn(task, _WORKER_CACHE)
    if "torch" in sys.modules:  # SB3 agents: one thread per task (the task holds one CPU)
        sys.modules["torch"].set_num_threads(1)
    return ep, attempt, f"{socket.gethostname()}:{os.getpid()}"


@dataclass
class RayRun:
    """What :func:`run_tasks` gathered: ``episodes[i]`` is ``tasks[i]``'s episode (``None`` if
    it failed for good), ``retried`` the episodes that needed more than one attempt, ``failed``
    the ones that never completed, with the reason."""

    tasks: list[EpisodeTask]
    episodes: list[Episode | None]
    retried: list[tuple[EpisodeTask, int]] = field(default_factory=list)  # (task, attempts)
    failed: list[tuple[EpisodeTask, str]] = field(default_factory=list)  # (task, why)
    where: dict[str, int] = field(default_factory=dict)  # host:pid -> episodes run there
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed

    def report(self) -> list[str]:
        """Readable lines: retries (recovered) and failures (lost), one per episode."""
        lines = [
            f"retried: {t.describe()} (completed on attempt {n} after its worker died)"
            for t, n in self.retried
        ]
        lines += [f"FAILED: {t.describe()}: {why}" for t, why in self.failed]
        return lines


def run_tasks(
    tasks: Sequence[EpisodeTask],
    *,
    fn: Callable[[EpisodeTask, EpisodeCache], Episode] = run_episode,
    max_retries: int = 3,
    progress: bool = False,
    desc: str = "episodes",
) -> RayRun:
    """Run every task as a Ray task (1 CPU each) on the initialized Ray instance (see
    :func:`init`); a progress bar advances as results arrive.  ``fn`` is the per-episode
    function (:func:`~vehgym.episodes.run_episode`; tests pass one that kills its worker)."""
    ray = require_ray()
    from tqdm.auto import tqdm

    if not ray.is_initialized():
        init()
    t0 = time.perf_counter()
    remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_execute)
    fn_ref = ray.put(fn)
    refs = [remote.remote(fn_ref, t) for t in tasks]
    index = {ref: i for i, ref in enumerate(refs)}
    run = RayRun(list(tasks), [None] * len(tasks))
    failed: dict[int, str] = {}
    retried: dict[int, int] = {}
    pending = list(refs)
    with tqdm(total=len(refs), desc=desc, disable=not progress, leave=False) as bar:
        while pending:
            done, pending = ray.wait(pending, num_returns=min(len(pending), 32), timeout=1.0)
            for ref in done:
                i = index[ref]
                try:
                    ep, attempt, where = ray.get(ref)
                except ray.exceptions.RayError as e:
                    why = str(e).strip().splitlines()
                    failed[i] = f"{type(e).__name__}: {why[0] if why else ''}"
                else:
                    run.episodes[i] = ep
                    run.where[where] = run.where.get(where, 0) + 1
                    if attempt:
                        retried[i] = attempt + 1
                bar.update()
    run.failed = [(run.tasks[i], failed[i]) for i in sorted(failed)]
    run.retried = [(run.tasks[i], retried[i]) for i in sorted(retried)]
    run.wall_s = time.perf_counter() - t0
    return run

"""One evaluation episode as plain data, and the one function that runs it.

An :class:`EpisodeTask` names everything an episode needs (env id, env kwargs, scenario, policy
name, seed); :func:`run_episode` builds the env and the policy from those names and rolls it out
through :func:`vehgym.evaluation.rollout`.  The serial backend (:func:`run_serial`) and the Ray
backend (:mod:`vehgym.ray_backend`) both call :func:`run_episode`, so a sweep gives the same
episodes, seed for seed, whichever runs it (only the wall-clock ``controller_ms_*`` timings
differ from run to run, as they do between two serial runs).

Policies are resolved by name (:func:`make_policy`): a registered reference controller
(:mod:`vehgym.baselines`), a shipped agent ``sb3-<algo>`` (``agents/<EnvId>/<algo>.zip``), or
``<name>+filter`` (that policy behind the invariant-set safety filter of :mod:`vehgym.safety`).
A name is all a remote worker needs, so a task is small and picklable.

Threads: an episode runs with BLAS/OpenMP and torch on one thread
(:func:`single_threaded`).  Some results depend on the thread count (measured: the Platoon-v0
``flocking-stable`` formation episode's return is -136.46 with 2-thread OpenBLAS and -139.53
with 1, the chaotic formation amplifying a rounding difference in the gain design), and a Ray
task runs on one CPU; pinning both backends to one thread makes an episode a function of its
task alone, on any machine.

This module never imports Ray.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from vehgym.evaluation import Episode, rollout

__all__ = [
    "EpisodeTask",
    "EpisodeCache",
    "make_policy",
    "run_episode",
    "run_serial",
    "tasks_for",
    "TIMING_METRICS",
    "single_threaded",
]

#: Metrics measured with the wall clock (controller compute time): they differ between any two
#: runs, serial or not; every other metric is a function of (env, policy, scenario, seed).
TIMING_METRICS = ("controller_ms_p50", "controller_ms_p99")


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """BLAS/OpenMP (threadpoolctl) and torch (if loaded) on one thread inside the block."""
    from threadpoolctl import threadpool_limits

    torch = sys.modules.get("torch")
    before = torch.get_num_threads() if torch is not None else None
    try:
        with threadpool_limits(limits=1):
            if torch is not None:
                torch.set_num_threads(1)
            yield
    finally:
        if torch is not None and before is not None:
            torch.set_num_threads(before)


@dataclass(frozen=True)
class EpisodeTask:
    """Everything one episode needs, as names and numbers (picklable, sent to Ray workers).

    ``label`` replaces the episode's scenario name in the tables (evaluate.py runs e.g. the
    Platoon-v0 ``string`` scenario with ``tau=0.5`` as ``string-tau0.5``); ``None`` keeps the
    scenario's own name.
    """

    env_id: str
    policy: str
    scenario: str
    seed: int | None
    env_kwargs: dict[str, Any] = field(default_factory=dict, hash=False)
    label: str | None = None

    def group(self) -> tuple[str, str, str, str]:
        """Episodes of one group share one env and one policy instance (as evaluate() does)."""
        kw = json.dumps(self.env_kwargs, sort_keys=True, default=repr)
        return (self.env_id, self.scenario, kw, self.policy)

    def describe(self) -> str:
        """``policy / scenario / seed N`` as printed in reports."""
        return f"{self.env_id} {self.policy} / {self.label or self.scenario} / seed {self.seed}"


def make_policy(env_id: str, name: str) -> Any:
    """The policy called ``name`` for ``env_id`` (controller, shipped agent or ``X+filter``)."""
    from vehgym import baselines
    from vehgym.agents import shipped_agents

    if name.endswith("+filter"):
        from vehgym.safety import FilteredPolicy

        return FilteredPolicy(make_policy(env_id, name[: -len("+filter")]), name=name)
    # a controller first: shipped agents are named "sb3-<algo>" (vehgym.agents), and looking
    # them up imports stable-baselines3 and torch (~2 s in every fresh Ray worker)
    if not name.startswith("sb3-") and name in baselines.available(env_id):
        return baselines.make(name, env_id)
    agents = shipped_agents(env_id)
    if name in agents:
        return agents[name]()
    known = sorted({*baselines.available(env_id), *agents})
    raise ValueError(f"unknown policy {name!r} for {env_id}; available: {known}")


class EpisodeCache:
    """Env and policy instances per task group, reused across the group's seeds.

    A Ray worker keeps one for its lifetime (bounded: the least recently used group is closed
    beyond ``max_groups``); the serial backend uses one per sweep.  Reuse is safe because every
    episode starts with ``env.reset(seed=...)`` and ``policy.reset(env)``.
    """

    def __init__(self, max_groups: int | None = None) -> None:
        self.max_groups = max_groups
        self._items: OrderedDict[tuple, tuple[Any, Any]] = OrderedDict()

    def put_policy(self, task: EpisodeTask, policy: Any) -> None:
        """Use an already built ``policy`` for ``task``'s group (the env is still made here);
        build it inside :func:`single_threaded`, as :func:`run_episode` builds its own."""
        self._items[task.group()] = (None, policy)

    def get(self, task: EpisodeTask) -> tuple[Any, Any]:
        import gymnasium as gym

        import vehgym  # noqa: F401  (registers the env ids in a fresh worker process)

        key = task.group()
        env, policy = self._items.pop(key, (None, None))
        if policy is None:
            policy = make_policy(task.env_id, task.policy)
        if env is None:
            env = gym.make(task.env_id, scenario=task.scenario, **task.env_kwargs)
        self._items[key] = (env, policy)  # most recently used last
        while self.max_groups is not None and len(self._items) > self.max_groups:
            _, (old_env, _) = self._items.popitem(last=False)
            if old_env is not None:
                old_env.close()
        return env, policy

    def close(self) -> None:
        for env, _ in self._items.values():
            if env is not None:
                env.close()
        self._items.clear()


def run_episode(task: EpisodeTask, cache: EpisodeCache | None = None) -> Episode:
    """Roll out ``task`` (fresh env and policy unless ``cache`` holds its group)."""
    own = cache is None
    cache = EpisodeCache() if cache is None else cache
    try:
        with single_threaded():  # policy construction too (gain designs run BLAS)
            env, policy = cache.get(task)
            ep = rollout(env, policy, seed=task.seed, policy_name=task.policy)
    finally:
        if own:
            cache.close()
    if task.label is not None:
        ep.scenario = task.label
    return ep


def run_serial(
    tasks: Sequence[EpisodeTask],
    *,
    progress: bool = False,
    desc: str = "episodes",
    cache: EpisodeCache | None = None,
    fn: Callable[[EpisodeTask, EpisodeCache], Episode] = run_episode,
) -> list[Episode]:
    """Run ``tasks`` one after the other in this process; episodes in task order."""
    from tqdm.auto import tqdm

    own = cache is None
    cache = EpisodeCache() if cache is None else cache
    out = []
    try:
        for task in tqdm(tasks, desc=desc, disable=not progress, leave=False):
            out.append(fn(task, cache))
    finally:
        if own:
            cache.close()
    return out


def tasks_for(
    env_id: str,
    policies: Iterable[str],
    seeds: Iterable[int | None],
    scenario: str,
    env_kwargs: dict[str, Any] | None = None,
    label: str | None = None,
) -> list[EpisodeTask]:
    """Every policy × every seed, policy-major (the order :func:`vehgym.evaluation.evaluate` uses)."""
    seeds = list(seeds)
    return [
        EpisodeTask(env_id, name, scenario, seed, dict(env_kwargs or {}), label)
        for name in policies
        for seed in seeds
    ]

"""Natively batched vector envs: one array computation steps every sub-env.

An env that supports native batching implements a :class:`BatchCore`: the whole plant,
observation, reward, termination and ``info`` of ``n`` sub-envs as arrays with the sub-env on
axis 0.  :class:`BatchedVectorEnv` turns a core into a Gymnasium 1.x
:class:`~gymnasium.vector.VectorEnv` with Gymnasium's semantics:

* **Seeding**: ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (``SyncVectorEnv``'s
  convention), a list of seeds gives one each; every later draw of sub-env ``i`` (its scenarios
  at autoreset included) continues that sub-env's own stream, exactly as ``N`` single envs
  seeded ``s + i`` would.
* **Autoreset** (``metadata["autoreset_mode"]``): ``NEXT_STEP`` (Gymnasium's default: the step
  after a sub-env ends resets it, ignoring its action, with reward 0 and no termination),
  ``SAME_STEP`` (reset at once; ``info["final_obs"]`` / ``info["final_info"]`` hold the last
  observation and info), ``DISABLED`` (the caller resets with ``options={"reset_mask": mask}``).
* **info**: Gymnasium's vector convention, each key an array over sub-envs with a boolean mask
  ``info["_key"]`` saying which sub-envs report it this step.

No Python loop over sub-envs runs in :meth:`BatchedVectorEnv.step`; only resets of the sub-envs
that ended loop (a scenario draw per sub-env, as each has its own generator).

:class:`RowEnvBatch` is the core every vehgym env uses: its single env steps through a compiled
kernel over *rows* (one row per sub-env; the single env is one row), so the batch keeps one
single env per sub-env for what only happens at a reset (argument validation, the scenario draw
from that sub-env's generator, the initial observation and info), and steps all active rows
through the same kernel.  Each single env's own one-row table is a *view* of its row of the
batch's table, so its reset writes the new episode straight into the batch (a copy of the row
only when the reset grows a table: a longer road or signal grid than any before).  A subclass
says only what is env-specific: which env, its row table, its info keys, and the kernel call.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from itertools import chain
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

__all__ = [
    "BatchCore",
    "BatchedVectorEnv",
    "RowEnvBatch",
    "RowTable",
    "check_batch_actions",
    "check_batch_size",
    "non_finite_error",
    "step_buffers",
]


class BatchCore(Protocol):
    """What an env provides for native batching (all arrays have the sub-env on axis 0)."""

    env_id: str
    num_envs: int
    single_observation_space: gym.Space[Any]
    single_action_space: gym.Space[Any]
    #: info keys a freshly reset sub-env reports (a subset of the keys after a step)
    reset_info_keys: tuple[str, ...]

    def reset_rows(
        self, rows: np.ndarray, seeds: Sequence[int | None], options: dict | None
    ) -> None:
        """Start a new episode in sub-envs ``rows``: ``seeds[j]`` reseeds row ``rows[j]``'s own
        generator (``None``: continue its stream, as a single env's ``reset()`` does)."""
        ...

    def step_rows(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        """Advance sub-envs ``rows`` by one control step with their ``actions`` (already checked
        to be finite, shape ``(len(rows), *action_shape)``, not clipped: the core clips and
        counts, as the single env does); returns (reward, terminated,
        truncated), each of shape ``(len(rows),)``."""
        ...

    def observations(self) -> np.ndarray:
        """Observation of every sub-env, ``(num_envs, *obs_shape)`` float32."""
        ...

    def infos(self) -> dict[str, np.ndarray]:
        """Every info entry of every sub-env as an array over sub-envs."""
        ...

    # Optional: ``info_masks() -> dict[str, np.ndarray]``, for entries that only some sub-envs
    # report at a step (e.g. WheelSlip's stopping distance, at the step that stops), a boolean
    # array saying which.


def check_batch_size(env_id: str, num_envs: Any, max_episode_steps: Any) -> None:
    """Refuse a sub-env count that is not an int >= 1 and a time limit that is neither None nor
    an int >= 1 (``gym.make_vec`` passes the registered ``max_episode_steps``)."""
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise ValueError(f"{env_id}: num_envs must be an int >= 1, got {num_envs!r}")
    if max_episode_steps is not None and (
        not isinstance(max_episode_steps, int) or max_episode_steps < 1
    ):
        raise ValueError(
            f"{env_id}: max_episode_steps must be an int >= 1 or None, got {max_episode_steps!r}"
        )


def non_finite_error(
    env_id: str, row: int, n_rows: int, t: float, state: np.ndarray | None = None
) -> FloatingPointError:
    """The error a step kernel's caller raises when row ``row``'s plant state became
    non-finite at time ``t`` s (the sub-env is named in a batch of more than one)."""
    where = f" in sub-env {row}" if n_rows > 1 else ""
    tail = f": {state}" if state is not None else ""
    return FloatingPointError(
        f"{env_id}: plant state became non-finite at t = {t:.3f} s{where}{tail}"
    )


def step_buffers(
    m: int,
    n_obs: int,
    n_info: int,
    reuse: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, ...]:
    """Output arrays of a step kernel over ``m`` rows: observations (float32), info columns,
    rewards, terminated, truncated.  ``reuse``: (info columns, rewards, terminated, truncated)
    arrays to return instead of fresh ones (a single env's own, which it hands out only as
    copies); the observations are always a fresh array, as a caller may keep them."""
    obs = np.empty((m, n_obs), dtype=np.float32)
    if reuse is not None:
        return (obs, *reuse)
    return (
        obs,
        np.empty((m, n_info)),
        np.empty(m),
        np.empty(m, dtype=np.bool_),
        np.empty(m, dtype=np.bool_),
    )


def check_batch_actions(env_id: str, actions: Any, n: int, shape: tuple[int, ...]) -> np.ndarray:
    """``actions`` as a float64 ``(n, *shape)`` array, *not* clipped: the step kernels clip to
    [-1, 1] themselves and count the clipped entries (``info["action_clipped"]``), as the single
    envs do.

    Raises ``ValueError`` naming the env and the offending sub-envs on a wrong shape or on a
    NaN/inf entry (the single envs' contract, batched).
    """
    a = np.asarray(actions, dtype=np.float64)
    if a.shape != (n, *shape):
        raise ValueError(
            f"{env_id} (vector, {n} envs): actions must have shape {(n, *shape)}, got {a.shape}"
        )
    bad = ~np.isfinite(a).reshape(n, -1).all(axis=1)
    if bad.any():
        raise ValueError(
            f"{env_id} (vector): non-finite action in sub-envs {np.flatnonzero(bad).tolist()}: "
            f"{a[bad].tolist()}"
        )
    return a


class RowTable(Protocol):
    """Per-sub-env arrays of an env's step kernel (sub-env on axis 0)."""

    K: np.ndarray  # (n,) int64: steps since the row's reset (the time limit reads it)

    def copy_row(self, i: int, other: Any, j: int = 0) -> None:
        """Copy row ``j`` of ``other`` (a table of the same kind) into row ``i``."""
        ...


class RowEnvBatch:
    """:class:`BatchCore` over an env whose step is a compiled kernel over rows (module doc).

    The single env must keep its state in a one-row table ``env._rows`` (a :class:`RowTable`
    whose per-row arrays are attributes with the row on axis 0), so that ``env.reset()`` on a
    view of the batch's row (or followed by ``copy_row``) starts a sub-env exactly as that
    single env starts.  Subclasses set ``env_id`` and ``env_cls`` and implement :meth:`_make_rows`,
    :meth:`_info_keys` and :meth:`_kernel`; they may set ``terminal_info_keys`` (entries a
    sub-env reports only at the step that terminates it) and extend :meth:`_make_env`.

    ``max_episode_steps`` (``gym.make_vec`` passes the registered one) truncates each sub-env
    after that many steps, as ``gym.make``'s ``TimeLimit`` does for the single env (also at a
    step that terminates); all sub-envs get the same ``env_kwargs``.
    """

    env_id: str = ""
    #: the single env class; each sub-env is one, and its ``_step_cfg`` is the kernel's config
    env_cls: type = type(None)
    #: info entries reported only at the step that terminates a sub-env
    terminal_info_keys: tuple[str, ...] = ()

    def __init__(
        self, num_envs: int, max_episode_steps: int | None = None, **env_kwargs: Any
    ) -> None:
        check_batch_size(self.env_id, num_envs, max_episode_steps)
        self._time_limit = max_episode_steps
        self.num_envs = n = num_envs
        self._envs = [self._make_env(**env_kwargs) for _ in range(n)]
        e = self._envs[0]
        self.single_observation_space = e.observation_space
        self.single_action_space = e.action_space
        self.info_keys: tuple[str, ...] = self._info_keys(e)
        self.reset_info_keys: tuple[str, ...] = tuple(
            k for k in self.info_keys if k not in self.terminal_info_keys
        )
        self._rows = self._make_rows(e, n)
        self._link_rows()
        self._obs = np.zeros((n, *(e.observation_space.shape or ())), dtype=np.float32)
        # info columns, transposed (key, sub-env): each key's array is one contiguous row
        self._info_t = np.full((len(self.info_keys), n), np.nan)
        self._ended = np.zeros(n, dtype=bool)  # rows whose last step terminated

    # ------------------------------------------------------------------ env-specific
    def _make_env(self, **env_kwargs: Any) -> Any:
        """A single env (validates ``env_kwargs``; its ``_rows`` is a one-row table); its
        ``_step_cfg`` becomes the batch's kernel config ``_cfg`` (all sub-envs share the
        kwargs, so any one's config serves)."""
        env = self.env_cls(**env_kwargs)
        self._cfg = env._step_cfg
        return env

    def _make_rows(self, env: Any, n: int) -> Any:
        """An ``n``-row table of the kind ``env._rows`` is."""
        raise NotImplementedError

    def _info_keys(self, env: Any) -> tuple[str, ...]:
        """The kernel's info columns, in order."""
        raise NotImplementedError

    def _kernel(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        """One step of ``rows`` (int64) with finite, unclipped ``actions``: (observations
        (len(rows), n_obs) float32, info columns (len(rows), n_info), rewards, terminated,
        truncated)."""
        raise NotImplementedError

    def _reset_env(self, env: Any, seed: int | None, options: dict | None) -> tuple[Any, Any]:
        """Start a new episode in sub-env ``env``: ``env.reset(seed=seed, options=options)``'s
        (observation, info).  An env whose :meth:`_reset_info_column` reads the single env's
        own info columns may skip building the info dict (return ``None`` for it)."""
        return env.reset(seed=seed, options=options)

    # ------------------------------------------------------------------ BatchCore
    def _reset_info_column(self, env: Any, info: dict[str, Any]) -> Any:
        """The info columns (in :attr:`info_keys` order) of sub-env ``env`` just reset, whose
        reset returned ``info`` (NaN for a key it does not report).  Envs whose single env keeps
        its reset info as the kernel's column array return that array (no dict lookups)."""
        return [info.get(k, np.nan) for k in self.info_keys]

    def _link_rows(self) -> None:
        """Make each sub-env's single-env table ``env._rows`` a one-row *view* of the batch's
        row table: a sub-env's reset then writes its new episode straight into the batch (the
        per-reset ``copy_row`` was 5-10 % of a reset), and the single env's state properties
        read the batch's current state.  Called again whenever the batch's arrays are
        replaced (a reset with a longer road or signal grid than any before grows them)."""
        table, n = self._rows, self.num_envs
        for k, v in list(vars(table).items()):
            if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == n and v.base is not None:
                setattr(table, k, v.copy())  # own the memory, so a row view's .base is it
        names = tuple(
            k
            for k, v in vars(table).items()
            if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == n
        )
        self._row_fields = names
        for i, env in enumerate(self._envs):
            view = copy.copy(table)
            for k in names:
                setattr(view, k, getattr(table, k)[i : i + 1])
            env._rows = view

    def _linked(self, env: Any) -> bool:
        """Whether ``env._rows`` is still all views of the batch's table (a single env's reset
        replaces an array of its table when it grows it; a copied vector env has lost the
        views)."""
        d, td = vars(env._rows), vars(self._rows)
        return all(d[k].base is td[k] for k in self._row_fields)

    def reset_rows(
        self, rows: np.ndarray, seeds: Sequence[int | None], options: dict | None
    ) -> None:
        info_t, obs_t, envs = self._info_t, self._obs, self._envs
        for i, seed in zip(np.asarray(rows).tolist(), seeds, strict=True):
            env = envs[i]
            obs, info = self._reset_env(env, seed, options)  # into the batch's row i
            if not self._linked(env):
                # its reset grew its one-row table: copy the row in (the batch grows its
                # table as the single env did), then view the new arrays again.  The copy
                # reads a snapshot: the fields still viewed alias the rows it writes.
                own = copy.copy(env._rows)
                for k in self._row_fields:
                    setattr(own, k, getattr(own, k).copy())
                self._rows.copy_row(i, own, 0)
                self._link_rows()
            obs_t[i] = obs
            info_t[:, i] = self._reset_info_column(env, info)
        self._ended[rows] = False

    def step_rows(self, actions: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
        obs, info, reward, terminated, truncated = self._kernel(
            actions, rows.astype(np.int64, copy=False)
        )
        if self._time_limit is not None:
            # gym.make's TimeLimit: truncated once the episode has this many steps, whether or
            # not the step also terminated (the env's own scenario-end truncation is in-kernel)
            truncated |= self._rows.K[rows] >= self._time_limit
        if len(rows) == self.num_envs:  # every sub-env stepped (rows = 0..n-1): no fancy index
            self._obs[...] = obs
            self._info_t[...] = info.T
            self._ended[...] = terminated
        else:
            self._obs[rows] = obs
            self._info_t[:, rows] = info.T
            self._ended[rows] = terminated
        return reward, terminated, truncated

    def observations(self) -> np.ndarray:
        return self._obs.copy()

    def infos(self) -> dict[str, np.ndarray]:
        # one copy; each key a contiguous row of it (iterating the 2-D array makes the row
        # views in C, not in a Python loop over the ~40-80 keys)
        return dict(zip(self.info_keys, self._info_t.copy(), strict=True))

    def info_masks(self) -> dict[str, np.ndarray]:
        """Terminal entries exist only for the sub-envs that terminated at this step."""
        return {k: self._ended.copy() for k in self.terminal_info_keys}

    #: Methods of the sub-envs' single envs that must not be called through :meth:`call`:
    #: those envs only start episodes (their rows are copied into the batch at a reset), so
    #: stepping or resetting them directly would leave the batch's rows behind.
    NOT_CALLABLE = ("step", "reset", "render", "close")

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """``name(*args, **kwargs)`` on every sub-env's single env (an attribute's value if it
        is not callable), as ``SyncVectorEnv.call``; what it changes takes effect at each
        sub-env's next reset (e.g. Platoon-v0's ``set_difficulty``)."""
        if name in self.NOT_CALLABLE:
            raise ValueError(
                f"{self.env_id} (vector): call({name!r}) is not supported on the native vector "
                f"env; use the vector env's own {name}()"
            )
        out = []
        for env in self._envs:
            f = getattr(env, name)
            out.append(f(*args, **kwargs) if callable(f) else f)
        return tuple(out)

    def set_attr(self, name: str, values: Any) -> None:
        """Set attribute ``name`` of every sub-env's single env (a list/tuple: one value each),
        as ``SyncVectorEnv.set_attr``."""
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(
                f"{self.env_id} (vector): {len(values)} values for {self.num_envs} sub-envs"
            )
        for env, v in zip(self._envs, values, strict=True):
            setattr(env, name, v)


class BatchedVectorEnv(VectorEnv):
    """A Gymnasium ``VectorEnv`` over a :class:`BatchCore` (see the module docstring)."""

    def __init__(
        self,
        core: BatchCore,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(
                f"{core.env_id}: the native vector env does not render; use a single env "
                "(gym.make) or vectorization_mode='sync' to render"
            )
        self.core = core
        self.num_envs = core.num_envs
        mode = AutoresetMode(autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        if not isinstance(mode, AutoresetMode):
            raise ValueError(f"autoreset_mode must be an AutoresetMode, got {autoreset_mode!r}")
        self.autoreset_mode = mode
        self.metadata = {"autoreset_mode": mode}
        self.render_mode = None
        self.single_observation_space = core.single_observation_space
        self.single_action_space = core.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._all_rows = np.arange(self.num_envs, dtype=np.int64)
        self._info_masks = getattr(core, "info_masks", None)  # optional (BatchCore)
        self._started = False
        # per key tuple: (key -> column, interleaved key/_key names, columns absent at reset)
        self._layouts: dict[
            tuple[str, ...], tuple[dict[str, int], tuple[str, ...], np.ndarray]
        ] = {}

    # ------------------------------------------------------------------ helpers
    def _seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds given for {self.num_envs} sub-envs")
        return [None if s is None else int(s) for s in seeds]

    def _reset(
        self, rows: np.ndarray, options: dict | None, seeds: list[int | None] | None = None
    ) -> None:
        self.core.reset_rows(
            rows, [None] * len(rows) if seeds is None else [seeds[i] for i in rows], options
        )

    def _info_dict(self, rows_reset: np.ndarray | None = None) -> dict[str, Any]:
        values = self.core.infos()
        keys = tuple(values)
        layout = self._layouts.get(keys)
        if layout is None:  # the key order is fixed per core: built once
            index = {key: c for c, key in enumerate(keys)}
            names = tuple(chain.from_iterable((key, "_" + key) for key in keys))
            at_reset = set(self.core.reset_info_keys)
            late = np.array([c for c, key in enumerate(keys) if key not in at_reset], np.int64)
            layout = self._layouts[keys] = (index, names, late)
        index, names, late = layout
        # every mask a row of one block (one allocation per step, not one per key: Platoon-v0
        # has ~70 keys, and per-key np.ones showed in the profile)
        masks = np.ones((len(keys), self.num_envs), dtype=bool)
        partial = self._info_masks() if self._info_masks is not None else {}
        cleared = False  # whether some mask may have no True left
        for key, m in partial.items():
            c = index.get(key)
            if c is not None:
                masks[c] = m
                cleared = True
        if rows_reset is not None and rows_reset.size and late.size:
            # entries a freshly reset sub-env does not report
            masks[np.ix_(late, rows_reset)] = False
            cleared = True
        # key, _key, key2, _key2, ... as SyncVectorEnv orders them; the pairs are zipped in C
        # (a Python loop over the keys was ~1/3 of this call at 40-80 keys)
        pairs = chain.from_iterable(zip(values.values(), masks, strict=True))
        present = masks.any(axis=1) if cleared else None
        if present is None or present.all():
            return dict(zip(names, pairs, strict=True))
        # as SyncVectorEnv: a key only if some sub-env reports it
        return {
            name: v
            for name, v, keep in zip(names, pairs, np.repeat(present, 2).tolist(), strict=True)
            if keep
        }

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seeds = self._seeds(seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            rows = np.arange(self.num_envs)
        else:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {mask.shape}")
            rows = np.flatnonzero(mask)
        self._reset(rows, options or None, seeds)
        self._autoreset[rows] = False
        self._started = True
        return self.core.observations(), self._info_dict()

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError(f"{self.core.env_id} (vector): call reset() before step()")
        n = self.num_envs
        a = check_batch_actions(
            self.core.env_id, actions, n, tuple(self.single_action_space.shape or ())
        )
        mode = self.autoreset_mode
        pending = self._autoreset.any()
        if mode == AutoresetMode.DISABLED and pending:
            raise RuntimeError(
                f"{self.core.env_id} (vector, autoreset disabled): sub-envs "
                f"{np.flatnonzero(self._autoreset).tolist()} ended; reset them with "
                "reset(options={'reset_mask': mask}) before stepping"
            )
        to_reset = None
        if mode == AutoresetMode.NEXT_STEP and pending:
            to_reset = np.flatnonzero(self._autoreset)
            active = np.flatnonzero(~self._autoreset)
            reward = np.zeros(n, dtype=np.float64)
            terminated = np.zeros(n, dtype=bool)
            truncated = np.zeros(n, dtype=bool)
            if active.size:
                r, te, tr = self.core.step_rows(a[active], active)
                reward[active], terminated[active], truncated[active] = r, te, tr
            self._reset(to_reset, None)
        else:
            # every sub-env steps (the common step): the kernel's fresh output arrays are the
            # step's, without zero-filled copies and fancy indexing
            reward, terminated, truncated = self.core.step_rows(a, self._all_rows)
        done = terminated | truncated
        if mode == AutoresetMode.SAME_STEP and done.any():
            rows = np.flatnonzero(done)
            final_obs = np.full(n, None, dtype=object)
            obs_now = self.core.observations()
            for i in rows:
                final_obs[i] = obs_now[i].copy()
            final_info = self._info_dict()
            for k in list(final_info):
                if k.startswith("_"):
                    final_info[k] = final_info[k] & done
            self._reset(rows, None)
            info = self._info_dict(rows)
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        else:
            info = self._info_dict(to_reset)
        self._autoreset = done if mode != AutoresetMode.SAME_STEP else np.zeros(n, dtype=bool)
        return self.core.observations(), reward, terminated, truncated, info

    # Sub-env attributes and methods (Gymnasium's VectorEnv API, as SyncVectorEnv): forwarded
    # to the cores' single envs, which start every episode.
    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        if not hasattr(self.core, "call"):
            raise AttributeError(f"{self.core.env_id} (vector): the core has no sub-env calls")
        return self.core.call(name, *args, **kwargs)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return self.call(name)

    def set_attr(self, name: str, values: Any) -> None:
        if not hasattr(self.core, "set_attr"):
            raise AttributeError(f"{self.core.env_id} (vector): the core has no sub-env attributes")
        self.core.set_attr(name, values)

    def close_extras(self, **kwargs: Any) -> None:
        pass

"""Boundary checks shared by every vehgym env: constructor kwargs, scenarios, parameters, actions.

Every env (and every scenario / parameter dataclass) validates its inputs through these helpers,
so each class of bad input gets the same kind of answer everywhere (docs/bad-input.md):

* a number is checked for **type**, then **finiteness**, then **range**, and the message names
  the argument (``check_number`` / ``check_int``): ``"15"`` for a float is a ``ValueError``
  "must be a real number, got str '15'", never a ``TypeError`` deep inside a comparison;
* physical quantities carry a documented range (:class:`Bound`: low, high, unit, and why), kept
  in one table per dataclass and checked by :func:`check_bounds`; :func:`bounds_table` renders
  such a table as markdown for docstrings and docs;
* unknown keyword arguments / override keys are listed with the valid ones
  (:func:`reject_unknown_kwargs`);
* ``params={"mu": 0.3}``-style dict overrides become dataclass instances with every key and
  value checked (:func:`coerce_dataclass`);
* a scenario's duration is bounded and turned into the env's own step budget
  (:func:`episode_steps`), so an env ends its episode at the scenario's end (``truncated``)
  without relying on ``TimeLimit`` for memory safety;
* actions must have exactly the action space's shape and finite entries (:func:`check_action`).

All helpers raise ``ValueError`` whose message starts with ``owner`` (an env id such as
``"TruckRollover-v0"`` or a class name such as ``"TruckScenario"``).  The API is stable: new envs
call these helpers rather than writing their own checks.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "Bound",
    "bounds_table",
    "check_action",
    "check_bounds",
    "check_choice",
    "check_int",
    "check_number",
    "coerce_dataclass",
    "episode_steps",
    "MAX_EPISODE_STEPS",
    "reject_unknown_kwargs",
    "require",
]

#: Upper bound on the number of control steps one scenario may ask for (memory safety: every
#: env precomputes its signals over the scenario; 10^6 steps of a few floats is a few tens of MB).
MAX_EPISODE_STEPS = 1_000_000


def reject_unknown_kwargs(env_id: str, unknown: Mapping[str, Any], valid: Iterable[str]) -> None:
    """Raise ``ValueError`` naming the unknown keyword arguments and listing the valid ones."""
    if unknown:
        raise ValueError(
            f"{env_id}: unknown argument(s) {sorted(unknown)}; valid arguments: {sorted(valid)}"
        )


def require(env_id: str, condition: bool, message: str) -> None:
    """Raise ``ValueError`` with the env id when ``condition`` is false."""
    if not condition:
        raise ValueError(f"{env_id}: {message}")


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _fmt(x: float) -> str:
    return f"{x:g}"


def check_number(
    owner: str,
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    unit: str = "",
    low_open: bool = False,
    high_open: bool = False,
    allow_inf: bool = False,
) -> float:
    """``value`` as a float after checking type, finiteness and range, in that order.

    ``low`` / ``high`` (None: unbounded) are inclusive unless ``low_open`` / ``high_open``;
    ``allow_inf`` accepts ``+inf`` (e.g. "full authority") but never NaN.  Booleans and
    strings are refused (``True`` is not a torque, ``"15"`` is not an angle).  Raises
    ``ValueError``: ``"<owner>: <name> must be in [low, high] <unit>, got <value>"``.
    """
    if not _is_real(value):
        raise ValueError(
            f"{owner}: {name} must be a real number, got {type(value).__name__} {value!r}"
        )
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0)):
        raise ValueError(f"{owner}: {name} must be finite, got {v!r}")
    lo_ok = low is None or (v > low if low_open else v >= low)
    hi_ok = high is None or (v < high if high_open else v <= high) or (allow_inf and math.isinf(v))
    if not (lo_ok and hi_ok):
        lo_s = "-inf" if low is None else _fmt(low)
        hi_s = "inf" if high is None else _fmt(high)
        interval = f"{'(' if low_open or low is None else '['}{lo_s}, {hi_s}{')' if high_open or high is None else ']'}"
        u = f" {unit}" if unit and unit != "-" else ""
        raise ValueError(f"{owner}: {name} must be in {interval}{u}, got {value!r}")
    return v


def check_int(
    owner: str, name: str, value: Any, low: int | None = None, high: int | None = None
) -> int:
    """``value`` as an int in [low, high] (inclusive); floats such as ``5.0`` are refused too."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{owner}: {name} must be an int, got {type(value).__name__} {value!r}")
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        raise ValueError(
            f"{owner}: {name} must be an int in [{'-inf' if low is None else low}, "
            f"{'inf' if high is None else high}], got {v}"
        )
    return v


def check_choice(owner: str, name: str, value: Any, choices: Iterable[Any]) -> Any:
    """``value`` if it is one of ``choices``; ``ValueError`` listing them otherwise."""
    options = list(choices)
    try:
        ok = value in options
    except TypeError:  # unhashable / incomparable value
        ok = False
    if not ok:
        raise ValueError(f"{owner}: unknown {name} {value!r}; valid: {options}")
    return value


class Bound(NamedTuple):
    """Documented physical range of one quantity: ``low <= x <= high`` (``unit``), and ``why``.

    ``low_open`` / ``high_open`` make an end exclusive; ``allow_inf`` accepts ``+inf``.
    """

    low: float | None
    high: float | None
    unit: str
    why: str
    low_open: bool = False
    high_open: bool = False
    allow_inf: bool = False


def check_bounds(owner: str, obj: Any, bounds: Mapping[str, Bound]) -> None:
    """Check every attribute (or key, for a mapping) of ``obj`` named in ``bounds`` with
    :func:`check_number`.

    Call it from a frozen dataclass's ``__post_init__`` (``owner`` = the class name), so a
    scenario or a parameter set can never exist with an out-of-range value.
    """
    mapping = isinstance(obj, Mapping)
    for name, b in bounds.items():
        v = obj[name] if mapping else getattr(obj, name)
        # Fast path (hot in every reset's scenario draw): a finite Python float inside the range
        # is what check_number accepts unchanged; anything else takes the full check.
        if (
            type(v) is float
            and math.isfinite(v)
            and (b.low is None or (v > b.low if b.low_open else v >= b.low))
            and (b.high is None or (v < b.high if b.high_open else v <= b.high))
        ):
            continue
        check_number(
            owner,
            name,
            v,
            b.low,
            b.high,
            unit=b.unit,
            low_open=b.low_open,
            high_open=b.high_open,
            allow_inf=b.allow_inf,
        )


def bounds_table(bounds: Mapping[str, Bound]) -> str:
    """Markdown table (name | range | unit | why) of ``bounds``, for docstrings and docs."""
    rows = ["| name | range | unit | why |", "|---|---|---|---|"]
    for name, b in bounds.items():
        lo = "-inf" if b.low is None else _fmt(b.low)
        hi = "inf" if b.high is None else _fmt(b.high)
        interval = f"{'(' if b.low_open or b.low is None else '['}{lo}, {hi}{')' if b.high_open or b.high is None else ']'}"
        rows.append(f"| {name} | {interval} | {b.unit or '-'} | {b.why} |")
    return "\n".join(rows)


def episode_steps(
    owner: str, duration: float, dt: float, max_steps: int = MAX_EPISODE_STEPS
) -> int:
    """Number of control steps of a ``duration`` s scenario at period ``dt`` s (at least 1).

    The env ends its episode itself (``truncated = True``) after this many steps, so it never
    reads past the signals it precomputed for the scenario, with or without ``TimeLimit``.
    Durations above ``max_steps * dt`` are refused (memory safety).
    """
    d = check_number(owner, "duration", duration, 0.0, None, unit="s", low_open=True)
    n = int(round(d / dt))
    if n > max_steps:
        raise ValueError(
            f"{owner}: duration {d:g} s is {n} steps of {dt:g} s; at most {max_steps} steps "
            f"({max_steps * dt:g} s) are allowed"
        )
    return max(n, 1)


def check_action(env_id: str, action: Any, shape: tuple[int, ...]) -> tuple[np.ndarray, int]:
    """Validate a normalized action; returns (action clipped to [-1, 1], number of clipped entries).

    The action must be numeric with **exactly** ``shape`` (a ``(1, n)`` or ``(n, 1)`` array for
    shape ``(n,)`` is refused, not reshaped: a batch of one from a vectorized caller is a
    mistake to surface, not to guess).  NaN or inf entries raise ``ValueError`` naming the env
    and the entries.  Out-of-range values are clipped and counted, never silently.
    """
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"{env_id}: action must be a numeric array of shape {shape}, got {type(action).__name__} {action!r}"
        ) from None
    if a.shape != shape:
        raise ValueError(
            f"{env_id}: action must have shape {shape}, got shape {a.shape} "
            f"(use np.reshape(action, {shape}) if the values are right)"
        )
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.flatnonzero(bad).tolist()
        raise ValueError(
            f"{env_id}: action has non-finite entries at index {idx}: {a.ravel()[idx].tolist()}"
        )
    clipped = np.clip(a, -1.0, 1.0)
    return clipped, int(np.count_nonzero(clipped != a))


def coerce_dataclass(
    env_id: str,
    value: Any,
    cls: type,
    base: Any,
    what: str,
    bounds: Mapping[str, Bound] | None = None,
) -> Any:
    """``value`` as a ``cls`` instance: None gives ``base``, an instance is kept, a dict overrides
    fields of ``base``.

    Unknown keys are listed with the valid ones.  With ``bounds`` (a :class:`Bound` table), every
    overridden value is checked (type, finiteness, range, by name) *before* the dataclass is
    built, so a bad field is named even when it would first trip a consistency rule of
    ``__post_init__``, and the result is checked against the table too.  Invalid values raise
    ``ValueError`` naming ``env_id`` and ``what`` (e.g. ``"params"``).  Any other type raises
    ``ValueError`` saying what is accepted.
    """
    owner = f"{env_id} {what}"
    if value is None:
        result = base
    elif isinstance(value, cls):
        result = value
    elif isinstance(value, Mapping):
        valid = [f.name for f in dataclasses.fields(cls)]
        bad_keys = [k for k in value if not isinstance(k, str)]
        if bad_keys:
            raise ValueError(f"{env_id}: {what} keys must be field names (str), got {bad_keys!r}")
        reject_unknown_kwargs(owner, {k: v for k, v in value.items() if k not in valid}, valid)
        if bounds is not None:
            check_bounds(owner, value, {k: b for k, b in bounds.items() if k in value})
        try:
            result = dataclasses.replace(base, **value)
        except (ValueError, TypeError) as e:
            raise ValueError(f"{env_id}: {what}: {e}") from None
    else:
        raise ValueError(
            f"{env_id}: {what} must be a {cls.__name__}, a dict of overrides or None, got {type(value).__name__}"
        )
    if bounds is not None:
        check_bounds(owner, result, bounds)
    return result

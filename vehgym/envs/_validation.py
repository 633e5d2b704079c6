"""Boundary checks shared by every vehgym env: constructor kwargs and actions."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = ["reject_unknown_kwargs", "check_action", "require", "coerce_dataclass"]


def reject_unknown_kwargs(env_id: str, unknown: dict[str, Any], valid: Iterable[str]) -> None:
    """Raise ``ValueError`` naming the unknown keyword arguments and listing the valid ones."""
    if unknown:
        raise ValueError(
            f"{env_id}: unknown argument(s) {sorted(unknown)}; valid arguments: {sorted(valid)}"
        )


def require(env_id: str, condition: bool, message: str) -> None:
    """Raise ``ValueError`` with the env id when ``condition`` is false."""
    if not condition:
        raise ValueError(f"{env_id}: {message}")


def check_action(env_id: str, action: Any, shape: tuple[int, ...]) -> tuple[np.ndarray, int]:
    """Validate a normalized action; returns (action clipped to [-1, 1], number of clipped entries).

    NaN or inf entries raise ``ValueError`` naming the env and the entries; a wrong shape raises
    ``ValueError`` too.  Clipping is counted, never silent.
    """
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        if a.size == int(np.prod(shape)):
            a = a.reshape(shape)
        else:
            raise ValueError(f"{env_id}: action must have shape {shape}, got {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.flatnonzero(bad).tolist()
        raise ValueError(
            f"{env_id}: action has non-finite entries at index {idx}: {a.ravel()[idx].tolist()}"
        )
    clipped = np.clip(a, -1.0, 1.0)
    return clipped, int(np.count_nonzero(clipped != a))


def coerce_dataclass(env_id: str, value: Any, cls: type, base: Any, what: str) -> Any:
    """``value`` as a ``cls`` instance: None gives ``base``, an instance is kept, a dict overrides
    fields of ``base`` (unknown keys and invalid values raise ``ValueError`` naming ``env_id``)."""
    if value is None:
        return base
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        valid = [f.name for f in dataclasses.fields(cls)]
        reject_unknown_kwargs(
            f"{env_id} {what}", {k: v for k, v in value.items() if k not in valid}, valid
        )
        try:
            return dataclasses.replace(base, **value)
        except ValueError as e:
            raise ValueError(f"{env_id}: {what}: {e}") from None
    raise ValueError(
        f"{env_id}: {what} must be a {cls.__name__}, a dict of overrides or None, got {type(value).__name__}"
    )

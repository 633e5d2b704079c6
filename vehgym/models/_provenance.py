"""Dataclass helpers shared by every parameter set in ``vehgym.models``.

Each physical parameter is a dataclass field whose metadata carries its provenance (the spec
section, table or source it comes from), so documentation and the tests that audit provenance
read it from one place.
"""

from __future__ import annotations

from dataclasses import field, fields
from typing import Any

__all__ = ["documented", "field_names"]


def documented(default: Any, doc: str) -> Any:
    """A dataclass field with default ``default`` whose ``metadata["doc"]`` is its provenance."""
    return field(default=default, metadata={"doc": doc})


_FIELD_NAMES_CACHE: dict[type, tuple[str, ...]] = {}


def field_names(cls: type) -> tuple[str, ...]:
    """Field names of dataclass ``cls`` in order (cached: ``dataclasses.fields`` showed in the
    profile of every reset, which rebuilds the parameters)."""
    names = _FIELD_NAMES_CACHE.get(cls)
    if names is None:
        names = _FIELD_NAMES_CACHE[cls] = tuple(f.name for f in fields(cls))
    return names

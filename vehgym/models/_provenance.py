"""Dataclass helpers shared by every parameter set in ``vehgym.models``.

Each physical parameter is a dataclass field whose metadata carries its provenance (the spec
section, table or source it comes from), so documentation and the tests that audit provenance
read it from one place.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field, fields
from typing import Any

__all__ = ["documented", "field_names", "replaced"]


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


_PLAIN_CACHE: dict[type, bool] = {}


def replaced(obj: Any, changes: dict[str, Any]) -> Any:
    """``dataclasses.replace(obj, **changes)`` for a parameter dataclass, cheaper: the copy gets
    ``obj``'s field values with ``changes`` applied, then its ``__post_init__`` (the validation)
    runs, which is all ``replace`` does for a class whose fields are plain ``init`` fields.
    ``dataclasses.replace`` rebuilds the keyword arguments of every field and calls the frozen
    ``__init__`` (one ``object.__setattr__`` per field): about half of the cost of each env
    reset's parameter copies (12.4 -> 8.6 µs for a platoon vehicle, 18.0 -> 10.8 µs for the
    truck).  Classes with other fields (``init=False``, ``InitVar``, no
    ``__post_init__``) and changes that are not field names take ``dataclasses.replace``."""
    cls = type(obj)
    plain = _PLAIN_CACHE.get(cls)
    if plain is None:
        plain = _PLAIN_CACHE[cls] = (
            dataclasses.is_dataclass(cls)
            and hasattr(cls, "__post_init__")
            and not hasattr(cls, "__slots__")
            and all(f.init for f in fields(cls))
            and len(fields(cls)) == len(cls.__dataclass_fields__)  # no InitVar / ClassVar
        )
    names = field_names(cls)
    if not plain or not set(changes) <= set(names):
        return dataclasses.replace(obj, **changes)
    new = object.__new__(cls)
    d = obj.__dict__
    values = {n: d[n] for n in names}
    values.update(changes)
    new.__dict__.update(values)
    new.__post_init__()
    return new

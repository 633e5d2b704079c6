"""On-disk cache of an explicit law's computed regions (``.npz`` in the user's cache dir).

The stored law (``vehgym/baselines/data/*.json``) holds only active sets; turning them into
regions is linear algebra per region (~1 ms each, seconds per law) that every fresh process
would repeat.  This cache keeps the result, keyed by a hash of everything it depends on: the
law's key (the QP's fingerprint), the active sets, counts and transitions, the tolerance and
:data:`FORMAT` (bumped whenever the region arrays' meaning changes).

Where: ``$VEHGYM_CACHE_DIR`` if set (an empty value turns the cache off), else
``$XDG_CACHE_HOME/vehgym`` or ``~/.cache/vehgym``.  Safety: a file is written to a temporary
name and renamed into place (no reader sees half a file); a file that does not load (truncated,
corrupted: the ``.npz`` zip members carry CRC-32 checks), holds another key or fails the
caller's check is ignored and rewritten; writing an entry removes the same law's entries under
older keys (one entry per law); an unwritable cache dir only costs the rebuild.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["cache_dir", "law_cache_key", "load_or_build", "FORMAT"]

FORMAT = "1"


def cache_dir() -> Path | None:
    """The cache directory, or None when ``VEHGYM_CACHE_DIR`` is set empty (cache off)."""
    env = os.environ.get("VEHGYM_CACHE_DIR")
    if env is not None:
        return Path(env).expanduser() if env else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vehgym"


def law_cache_key(law_key: str, payload: object) -> str:
    """Hash of the law key, the JSON-serialisable ``payload`` (sets, counts, ...) and FORMAT."""
    h = hashlib.sha256()
    h.update(f"{FORMAT}|{law_key}|".encode())
    h.update(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode())
    return h.hexdigest()[:24]


def _read(path: Path, key: str) -> dict[str, np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            if "cache_key" not in data.files or str(data["cache_key"]) != key:
                return None
            return {k: np.ascontiguousarray(data[k]) for k in data.files if k != "cache_key"}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None


def _write(path: Path, key: str, arrays: dict[str, np.ndarray]) -> bool:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                # (numpy's stub matches **arrays against allow_pickle: bool)
                np.savez(f, cache_key=np.array(key), **arrays)  # type: ignore[arg-type]
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        # entries of the same law under an older key (a rebuilt law, a changed design) would
        # never be read again: remove them, so the cache holds one entry per law
        stem = path.name.rsplit("-", 1)[0]
        for old in path.parent.glob(f"{stem}-*.npz"):
            if old != path and old.name.rsplit("-", 1)[0] == stem:
                old.unlink(missing_ok=True)
        return True
    except OSError:
        return False


def load_or_build(
    name: str,
    key: str,
    build: Callable[[], dict[str, np.ndarray]],
    check: Callable[[dict[str, np.ndarray]], bool],
) -> tuple[dict[str, np.ndarray], str]:
    """The arrays cached under ``name``-``key``, or ``build()`` (then stored).

    ``check(arrays)`` validates a loaded file (shapes, a spot recomputation); returns the arrays
    and where they came from: "disk", "built" (and stored) or "built (not stored)"."""
    root = cache_dir()
    path = root / f"{name}-{key}.npz" if root is not None else None
    if path is not None and path.exists():
        arrays = _read(path, key)
        if arrays is not None:
            try:
                ok = check(arrays)
            except (KeyError, IndexError, ValueError):
                ok = False
            if ok:
                return arrays, "disk"
    arrays = build()
    if path is not None and _write(path, key, arrays):
        return arrays, "built"
    return arrays, "built (not stored)"

"""Scalar random draws for the scenario samplers, bit-identical to NumPy's and cheaper per call.

Every sub-env reset of a vector env draws its scenario from that sub-env's own generator, one
scalar at a time (the number of draws can depend on the values, e.g. a random road's dwell
times), and NumPy's scalar ``Generator.uniform`` / ``Generator.choice`` cost ~1.5 / ~8 µs per
call in argument handling alone, ~30 % of a ``LateralTracking-v0`` reset.  These helpers make
the *same* draws from the same stream position:

* :func:`uniform` ``(rng, low, high)`` is ``float(rng.uniform(low, high))``: NumPy computes
  ``low + (high - low) * next_double`` (``random_uniform`` in its distributions library) and
  ``rng.random()`` is that ``next_double``.  Whether the compiled library fused the multiply-add
  (an FMA would round once, Python rounds twice) is a property of the NumPy build, so it is
  checked once at import on fixed seeds; where the two differ, :func:`uniform` falls back to
  ``rng.uniform`` itself.
* :func:`pick` ``(rng, options)`` is ``rng.choice(options)`` for a short tuple (uniform,
  with replacement, no ``p``): NumPy's ``choice`` draws the index as
  ``rng.integers(0, len(options), dtype=np.int64)``.  Also checked at import.

``tests/test_reset_path.py::test_fast_draws_match_numpy`` compares both against NumPy on
their own seeds, stream positions included.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np

__all__ = ["pick", "uniform"]

_T = TypeVar("_T")


def _numpy_uniform(rng: np.random.Generator, low: float, high: float) -> float:
    return float(rng.uniform(low, high))


def _python_uniform(rng: np.random.Generator, low: float, high: float) -> float:
    return low + (high - low) * rng.random()


def _numpy_pick(rng: np.random.Generator, options: tuple[_T, ...]) -> _T:
    return options[int(rng.choice(len(options)))]


def _index_pick(rng: np.random.Generator, options: tuple[_T, ...]) -> _T:
    return options[int(rng.integers(0, len(options), dtype=np.int64))]


def _same_stream() -> tuple[bool, bool]:
    """(uniform agrees, pick agrees) with NumPy on this build, values and stream positions."""
    ranges = ((-0.0025, 0.0025), (2.0, 8.0), (0.5, 1.0), (12.0, 18.0), (-1e4, 1e4), (0.0, 1.0))
    a, b = np.random.default_rng(20261215), np.random.default_rng(20261215)
    ok_u = all(
        float(a.uniform(lo, hi)) == _python_uniform(b, lo, hi)
        for _ in range(64)
        for lo, hi in ranges
    )
    ok_u = ok_u and a.bit_generator.state == b.bit_generator.state
    c, d = np.random.default_rng(7), np.random.default_rng(7)
    ok_p = all(
        c.choice(opts) == _index_pick(d, opts)
        for _ in range(64)
        for opts in ((-1.0, 1.0), (0, 1, 2), ("a", "b", "c", "d", "e"))
    )
    ok_p = ok_p and c.bit_generator.state == d.bit_generator.state
    return ok_u, ok_p


_OK_UNIFORM, _OK_PICK = _same_stream()
#: ``float(rng.uniform(low, high))`` (s); module doc
uniform = _python_uniform if _OK_UNIFORM else _numpy_uniform
#: ``rng.choice(options)`` for a tuple; module doc
pick = _index_pick if _OK_PICK else _numpy_pick

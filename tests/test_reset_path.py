"""The cheaper reset path (issue 11) against independent references: NumPy's own generator for
the scenario draws, plain-Python sums for the road tables, ``dataclasses.replace`` for the
parameter copies.  Each would fail if the faster code drew, summed or copied differently."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vehgym.envs import _draws
from vehgym.models._provenance import replaced
from vehgym.models.platoon_params import PlatoonVehicleParams
from vehgym.models.road_path import RoadPath
from vehgym.models.truck_params import TruckParams


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_fast_draws_match_numpy(seed):
    # the fast paths are the ones in use on this build (the import-time check passed)
    assert _draws.uniform is _draws._python_uniform and _draws.pick is _draws._index_pick
    ref, fast = np.random.default_rng(seed), np.random.default_rng(seed)
    ranges = [(-0.0025, 0.0025), (2.0, 8.0), (0.0, 1.0), (-1e4, 1e4), (3.0, 3.0 + 1e-12)]
    for k in range(400):
        lo, hi = ranges[k % len(ranges)]
        a, b = float(ref.uniform(lo, hi)), _draws.uniform(fast, lo, hi)
        assert a == b and type(b) is float
        if k % 3 == 0:  # interleaved with choices, as the truck's scenario draw does
            opts = (-1.0, 1.0) if k % 2 else ("x", "y", "z")
            assert ref.choice(opts) == _draws.pick(fast, opts)
        if k % 7 == 0:  # and with array draws, which stay NumPy's
            assert np.array_equal(ref.uniform(-1, 1, 3), fast.uniform(-1, 1, 3))
    assert ref.bit_generator.state == fast.bit_generator.state


def _reference_tables(segs):
    s, s0 = 0.0, [0.0]
    for L, _, _ in segs:
        s += L
        s0.append(s)
    k = [k0 for _, k0, _ in segs] + [segs[-1][2]]
    dk = [(k1 - k0) / L for L, k0, k1 in segs] + [0.0]
    return s0, k, dk


def test_road_path_tables_equal_the_per_segment_sums():
    rng = np.random.default_rng(3)
    for m in (1, 2, 13, 40):
        segs = tuple(
            (float(rng.uniform(0.1, 200.0)), float(rng.uniform(-0.01, 0.01)), float(g))
            for g in rng.uniform(-0.01, 0.01, m)
        )
        path = RoadPath(segs)
        assert path.segments == segs
        for got, want in zip(path.kernel_arrays, _reference_tables(segs), strict=True):
            assert got.flags.c_contiguous and got.tolist() == want  # bit for bit
    # piecewise-constant arcs: lengths are the break differences, curvature held
    b, v = [0.0, 2.5, 7.0, 7.25], [0.0, 1e-3, -2e-3, 5e-4]
    path = RoadPath.piecewise_constant(b, v, 9.0)
    assert path.segments == ((2.5, 0.0, 0.0), (4.5, 1e-3, 1e-3), (0.25, -2e-3, -2e-3),
                             (1.75, 5e-4, 5e-4))  # fmt: skip


def test_piecewise_constant_builds_the_same_path_as_the_constructor():
    """``piecewise_constant`` builds its path without the constructor's tuple → array round
    trip (``RoadPath._from_array``); the object is the one ``RoadPath(segments)`` makes: equal
    fields and hash, the default pose, the same kernel arrays bit for bit, still frozen."""
    import dataclasses

    rng = np.random.default_rng(11)
    for m in (1, 2, 9, 30):
        b = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 150.0, m - 1))])
        v = rng.uniform(-0.01, 0.01, m)
        path = RoadPath.piecewise_constant(b, v, float(b[-1] + rng.uniform(1.0, 50.0)))
        ref = RoadPath(path.segments)
        assert path == ref and hash(path) == hash(ref) and repr(path) == repr(ref)
        assert (path.x0, path.y0, path.theta0) == (ref.x0, ref.y0, ref.theta0) == (0.0, 0.0, 0.0)
        for got, want in zip(path.kernel_arrays, ref.kernel_arrays, strict=True):
            assert got.flags.c_contiguous and got.tolist() == want.tolist()
        with pytest.raises(dataclasses.FrozenInstanceError):
            path.x0 = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("segments", "message"),
    [
        (((10.0, 0.0, 0.0), (5.0, 0.0)), "segment must be"),
        (((10.0, 0.0, 0.0), (0.0, 0.0, 0.0)), "length > 0"),
        (((10.0, math.nan, 0.0),), "finite values"),
        (((10.0, 0.0, math.inf),), "finite values"),
        (((10.0, "x", 0.0),), "could not convert"),
        ((), "at least one segment"),
    ],
)
def test_road_path_still_refuses_bad_segments(segments, message):
    with pytest.raises(ValueError, match=message):
        RoadPath(segments)


@pytest.mark.parametrize(
    ("breaks", "values", "length", "message"),
    [
        ([0.0, 5.0, 5.0], [0.0, 1.0, 2.0], 10.0, "increase strictly"),
        ([0.0, 5.0, 4.0], [0.0, 1.0, 2.0], 10.0, "increase strictly"),
        ([1.0, 5.0], [0.0, 1.0], 10.0, "start at 0"),
        ([0.0, 5.0], [0.0], 10.0, "match values"),
        ([0.0, 5.0], [0.0, 1.0], 5.0, "must exceed the last break"),
        ([0.0, 5.0], [0.0, math.nan], 9.0, "finite values"),
    ],
)
def test_piecewise_constant_still_refuses_bad_breaks(breaks, values, length, message):
    with pytest.raises(ValueError, match=message):
        RoadPath.piecewise_constant(breaks, values, length)


@pytest.mark.parametrize(
    ("base", "changes"),
    [
        (TruckParams(), {"mu": 0.83}),
        (TruckParams(), {"m_s": 9000.0, "m": 11000.0, "h": 1.2}),
        (PlatoonVehicleParams(), {"tau": 0.37, "mu": 0.61}),
    ],
)
def test_replaced_equals_dataclasses_replace(base, changes):
    got, want = replaced(base, changes), dataclasses.replace(base, **changes)
    assert got == want and type(got) is type(want)
    assert got.to_array().tobytes() == want.to_array().tobytes()
    assert base.replace(**changes) == want  # the classes' replace goes this way


@pytest.mark.parametrize(
    ("base", "changes"),
    [(TruckParams(), {"mu": -1.0}), (TruckParams(), {"m_s": 1e9}),
     (PlatoonVehicleParams(), {"tau": math.nan}), (PlatoonVehicleParams(), {"u_min": 1.0})],
)  # fmt: skip
def test_replaced_still_validates(base, changes):
    with pytest.raises(ValueError):
        base.replace(**changes)
    with pytest.raises(ValueError, match="unknown"):
        base.replace(not_a_parameter=1.0)


def _rollout(venv, actions):
    out = []
    for a in actions:
        obs, rew, term, trunc, _ = venv.step(a)
        out.append((obs.copy(), rew.copy(), term.copy(), trunc.copy()))
    return out


def test_sub_env_tables_are_views_of_the_batch_and_a_copy_keeps_its_own():
    """Each sub-env's single env resets straight into the batch's row (its table is a view of
    it); a deep copy of the vector env has lost the views and must still reset its own rows.
    Reference: the same vector env without the copy, and a single env with the sub-env's seed."""
    import copy

    import gymnasium as gym

    import vehgym  # noqa: F401

    kw = {"scenario": "random", "max_episode_steps": 15}  # ~4 autoresets per sub-env below
    venv = gym.make_vec("LateralTracking-v0", 3, vectorization_mode="vector_entry_point", **kw)
    venv.reset(seed=5)
    core = venv.unwrapped.core
    twin = copy.deepcopy(venv)  # before any step: both must now evolve identically
    actions = np.random.default_rng(1).uniform(-1, 1, (60, 3, 1))
    ref, got = _rollout(venv, actions), _rollout(twin, actions)
    for a, b in zip(ref, got, strict=True):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y)
    # the original's sub-envs read the batch's live rows: state = the batch's X, SEG tables
    for j, env in enumerate(core._envs):
        assert np.shares_memory(env._rows.X, core._rows.X)
        assert np.array_equal(env.unwrapped.state, core._rows.X[j])
    # and sub-env 1 is the single env seeded 6: its 60 steps with the same actions (the
    # vector env's time limit and autoresets, NEXT_STEP) end on the same observation
    single = gym.make("LateralTracking-v0", **kw)
    obs, _ = single.reset(seed=6)
    done = False
    for a in actions[:, 1]:
        if done:
            obs, _ = single.reset()
            done = False
            continue
        obs, _, te, tr, _ = single.step(a)
        done = te or tr
    assert np.array_equal(obs, ref[-1][0][1])


def test_lateral_rows_start_writes_the_row_and_grows_the_road_table():
    """``LateralRows.start`` (one compiled call, ``_start_row``) stores exactly the values it is
    given in row ``i`` only, grows the road table for a longer road, and refuses a state,
    parameter vector or road of the wrong length instead of writing past the row."""
    from vehgym.envs.lateral_step import LateralRows
    from vehgym.models import lateral as lm

    rng = np.random.default_rng(2)
    rows = LateralRows.zeros(3, segments=2)
    for v in vars(rows).values():
        v[...] = rng.uniform(1, 9, v.shape) if v.dtype == float else rng.integers(1, 9, v.shape)
    before = {k: v.copy() for k, v in vars(rows).items()}
    x0, p = rng.normal(size=lm.N_STATES), rng.normal(size=lm.N_PARAMS)
    road = tuple(rng.normal(size=5) for _ in range(3))
    rows.start(1, x0, p, road, True, 1200, 900)
    assert rows.SEG_S.shape == (3, 5)
    for i in (0, 2):  # the other rows keep their values (road tables padded with zeros)
        for k, v in vars(rows).items():
            old = before[k][i]
            assert v[i].tolist() == (old.tolist() + [0.0] * (v.shape[1] - old.shape[0])
                                     if k.startswith("SEG_") else old.tolist())  # fmt: skip
    for name, arr in zip(("SEG_S", "SEG_K", "SEG_DK"), road, strict=True):
        assert getattr(rows, name)[1].tolist() == arr.tolist()
    assert rows.X[1].tolist() == x0.tolist() and rows.P[1].tolist() == p.tolist()
    assert (rows.SEGN[1], rows.U[1], rows.OUTSIDE[1], rows.K[1]) == (5, 0.0, 1.0, 0)
    assert (rows.MAX_STEPS[1], rows.TRUNC_STEPS[1], rows.CLIPPED[1]) == (1200, 900, 0)
    short = tuple(a[:3] for a in road)
    rows.start(2, x0, p, short, False, 5, 5)  # a shorter road: the row's first 3 entries
    assert rows.SEGN[2] == 3 and rows.road(2)[0].tolist() == road[0][:3].tolist()
    for bad in ((x0[:5], p, road), (x0, p[:-1], road), (x0, p, (road[0], road[1][:4], road[2]))):
        with pytest.raises(ValueError, match="mismatch|different lengths"):
            rows.start(0, *bad, False, 5, 5)


def test_lateral_episode_length_follows_the_scenario_duration():
    """The step count is recounted whenever a reset's scenario lasts differently (it is cached
    for equal durations): 20 s ``step`` and 30 s ``paper`` roads in turn."""
    import gymnasium as gym

    env = gym.make("LateralTracking-v0", scenario="paper").unwrapped
    for spec, want in (("step", 800), ("paper", 1200), ("step", 800), ("random", 1200)):
        env.reset(seed=0, options={"scenario": spec})
        assert env.max_steps == want and env._rows.MAX_STEPS[0] == want

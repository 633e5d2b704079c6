"""On-disk cache of explicit-law regions: round trip, and safe against damaged or stale files."""

import gymnasium as gym
import numpy as np
import pytest

from vehgym.baselines._law_cache import cache_dir
from vehgym.baselines.explicit_mpc import ExplicitLaw
from vehgym.baselines.truck_empc import (
    TruckEMPC,
    law_key,
    law_path_for,
    pack_theta,
    parametric_qp,
)
from vehgym.baselines.truck_mpc import TruckMPC


@pytest.fixture(scope="module")
def small():
    """The 15 m/s law's QP and its 40 most visited active sets (a small law: fast to build)."""
    env = gym.make("TruckRollover-v0")
    obs, _ = env.reset(seed=0)
    ctrl = TruckEMPC()
    TruckMPC.reset(ctrl, env)
    qp = parametric_qp(ctrl)
    key = law_key(qp)
    sets, counts, meta = ExplicitLaw.load_active_sets(law_path_for(15.0), key, True)
    keep = [t for t in meta["transitions"] if t[0] < 40 and t[1] < 40]
    rng = np.random.default_rng(0)
    # the paper scenario's parameter at rest, its state and previous input perturbed: some
    # inside the stored regions, some not
    rest = pack_theta(ctrl.qp_arguments(obs))
    thetas = rest + 0.3 * rng.normal(size=(200, rest.size)) * (np.arange(rest.size) < 9)
    return qp, key, sets[:40], counts[:40], keep, thetas


def _law(small, **kw):
    qp, key, sets, counts, moves, _ = small
    return ExplicitLaw.cached("test_law", key, qp, sets, counts, n_out=3, transitions=moves, **kw)


def _only_file(tmp_path):
    files = list(tmp_path.glob("test_law-*.npz"))
    assert len(files) == 1, files
    return files[0]


def test_round_trip_gives_the_same_law(small, tmp_path, monkeypatch):
    monkeypatch.setenv("VEHGYM_CACHE_DIR", str(tmp_path))
    assert cache_dir() == tmp_path
    built, src1 = _law(small)
    disk, src2 = _law(small)
    assert (src1, src2) == ("built", "disk")
    assert set(built.arrays) == set(disk.arrays)
    for k in built.arrays:
        assert np.array_equal(built.arrays[k], disk.arrays[k]), k
    thetas = small[5]
    answers = [(built.locate_scan(th), disk.locate_scan(th)) for th in thetas]
    assert all(a == b for a, b in answers)
    assert 0 < sum(a >= 0 for a, _ in answers) < len(answers)
    # other sets (a rebuilt law): another key, whose entry replaces the old one; another law's
    # entry stays
    first = _only_file(tmp_path)
    qp, key, sets, counts, moves, _ = small
    ExplicitLaw.cached("test_law_other", key, qp, sets[:20], counts[:20], n_out=3)
    _, src3 = ExplicitLaw.cached("test_law", key, qp, sets[:30], counts[:30], n_out=3)
    assert src3 == "built" and _only_file(tmp_path) != first
    assert len(list(tmp_path.glob("test_law_other-*.npz"))) == 1


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty"])
def test_a_damaged_file_is_rebuilt_and_replaced(small, tmp_path, monkeypatch, damage):
    monkeypatch.setenv("VEHGYM_CACHE_DIR", str(tmp_path))
    good, _ = _law(small)
    f = _only_file(tmp_path)
    data = f.read_bytes()
    f.write_bytes(
        {"garbage": b"\x00not a zip" * 100, "truncated": data[: len(data) // 2], "empty": b""}[
            damage
        ]
    )
    law, src = _law(small)
    assert src == "built"
    assert np.array_equal(law.arrays["Z"], good.arrays["Z"])
    assert _law(small)[1] == "disk"  # the damaged file was replaced by a good one


def test_a_stale_file_with_the_right_name_is_rebuilt(small, tmp_path, monkeypatch):
    """A file under the right name whose regions differ (e.g. written by other code) fails the
    spot recomputation; one with another key inside is ignored."""
    monkeypatch.setenv("VEHGYM_CACHE_DIR", str(tmp_path))
    good, _ = _law(small)
    f = _only_file(tmp_path)
    with np.load(f) as d:
        arrays = {k: d[k].copy() for k in d.files}
    arrays["Z"][0] *= 1.001
    np.savez(f.with_suffix(""), **arrays)  # np.savez adds .npz
    law, src = _law(small)
    assert src == "built" and np.array_equal(law.arrays["Z"], good.arrays["Z"])
    arrays = {k: v for k, v in arrays.items()}
    arrays["Z"] = good.arrays["Z"]
    arrays["cache_key"] = np.array("another key")
    np.savez(f.with_suffix(""), **arrays)
    assert _law(small)[1] == "built"


def test_cache_off_or_unwritable_only_costs_the_rebuild(small, tmp_path, monkeypatch):
    monkeypatch.setenv("VEHGYM_CACHE_DIR", "")
    assert cache_dir() is None
    assert _law(small)[1] == "built (not stored)"
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("VEHGYM_CACHE_DIR", str(blocker / "sub"))
    law, src = _law(small)
    assert src == "built (not stored)" and law.n_regions > 0

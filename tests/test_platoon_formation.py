"""Platoon-v0 ``"formation"`` scenario with the paper's Controllers I (``flocking-stable``) and
II (``flocking``): planner + tracking MPC on the nonlinear plant (specs/platoon-formation.md §6,
§7).  One shared 30 s rollout per controller (module fixture).

What the paper reports and what this reproduces (Table 2; measured with seed 0, see README
"Formation (flocking + tracking MPC)"):

| metric | paper I | here I | paper II | here II |
|---|---|---|---|---|
| CT (s) | 14 | 11.0 | ≈ 12 | 8.35 |
| AMSTE (m/s) | 0.4 | 0.30 | 2 | 0.40 |
| MVS (m) | ≈ 6 | 6.47 | 5.5 | 6.75 |
| DS | stable | stable (max 0.81 γ_max) | unstable | unstable (A, C, D: 1.26, 1.54, 1.40 γ_max) |

Reproduced: both converge (23 m/s, 10 m, one lane, no collision); II leaves the yaw-rate
boundary for exactly the lane changers while I stays inside; I is slower than II (Table 2's
ordering) and tracks speed more accurately; CT_I, AMSTE_I and MVS_I are near the paper's.

Gaps, explained:

* **AMSTE_II is 0.40, not 2 m/s.**  The planner is closed on the measured speed every step
  (spec §2.4: v := v_x), so v_x* − v_x is one step of planned minus achieved acceleration,
  T·|ζ1 − a|; the paper's 2 m/s needs a reference that runs away from the vehicle (a planner
  integrating its own ξ of Eq. 12 with only X, Y, θ fed back, Fig. 3 signal II, or its 10-DOF
  plant's actuator saturation, spec §4.5), which the spec's recommended closure excludes.
* **CT_II is 8.35 s, not ≈ 12 s.**  Controller II's gains are not in the paper (spec §4.4
  [GUESS]); ours were calibrated only to leave the yaw boundary for A, C and D.  The gap
  between the controllers (2.65 s here, ≈ 2 s in the paper) has the paper's sign.
* **MVS_II (6.75 m) > MVS_I (6.47 m)** (the paper has 5.5 < 6): the initial layout (Fig. 5)
  is lost; with the spec's placeholder the minimum spacing comes from B (25 m/s) closing on
  the front vehicle A (18 m/s) in the first 1.5 s, which both controllers brake for alike.
* CT itself is not defined by the paper: the spec §7 [GUESS] criterion (spacing errors
  < 0.5 m, lane offsets < 0.2 m, speed errors < 0.3 m/s from then on) is used.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vehgym  # noqa: F401  (registers the env ids)
from vehgym.baselines import available, make
from vehgym.baselines.flocking import formation_metrics, yaw_rate_bound
from vehgym.baselines.platoon_formation import rollout_formation

LANE_CHANGERS = [0, 2, 3]  # A, C, D (spec §6)
PAPER = {  # Table 2 (spec §7): CT s, AMSTE m/s, MVS m
    "flocking-stable": {"CT": 14.0, "AMSTE": 0.4, "MVS": 6.0},
    "flocking": {"CT": 12.0, "AMSTE": 2.0, "MVS": 5.5},
}


@pytest.fixture(scope="module")
def runs():
    out = {}
    for name in ("flocking", "flocking-stable"):
        env = gym.make("Platoon-v0", scenario="formation")
        env.reset(seed=0)
        ctrl = make(name, env)
        r = rollout_formation(env, ctrl, seed=0)
        m = formation_metrics(r.t, r.X, r.Y, r.v, r.yaw, r.v_ref)
        out[name] = (r, m)
        env.close()
    return out


def test_registered_for_platoon():
    names = available("Platoon-v0")
    assert "flocking" in names and "flocking-stable" in names


@pytest.mark.parametrize("name", ["flocking", "flocking-stable"])
def test_formation_converges_without_collision(runs, name):
    r, m = runs[name]
    assert not r.collided and not r.terminated
    assert r.t[-1] == pytest.approx(30.0)  # truncated at the scenario's end
    assert np.abs(r.v[-1] - 23.0).max() < 0.05
    assert np.abs(r.Y[-1]).max() < 0.05  # every vehicle in the target lane (Y = 0)
    assert m["final_spacing_err_max"] < 0.1  # 10 m centre to centre
    assert np.all(np.diff(np.sort(r.X[-1])) == pytest.approx(10.0, abs=0.1))
    assert m["MVS"] > 2.0  # the paper's L_c
    # the env's own footprint check: no overlap at any step
    assert min(info["min_gap_episode"] for info in r.infos) > 0.0
    assert m["CT"] < 25.0


def test_controller_II_leaves_the_yaw_boundary_and_I_stays_inside(runs):
    ratio = {}
    for name, (r, _) in runs.items():
        ratio[name] = (np.abs(r.yaw) / yaw_rate_bound(r.v)).max(axis=0)
        # the env's independent bookkeeping agrees on the peak
        env_peak = max(info["yaw_rate_ratio_max"] for info in r.infos)
        assert env_peak == pytest.approx(ratio[name].max(), rel=0.02)
    assert np.all(ratio["flocking"][LANE_CHANGERS] > 1.1)  # "unstable" (paper Fig. 9)
    assert np.all(ratio["flocking-stable"] < 1.0)  # "stable"
    assert max(info["yaw_rate_violations"] for info in runs["flocking-stable"][0].infos) == 0


def test_table2_against_the_paper(runs):
    """Orderings of Table 2 and Controller I's values near the paper's (gaps: module doc)."""
    mI, mII = runs["flocking-stable"][1], runs["flocking"][1]
    assert mI["CT"] > mII["CT"]  # I "has a slightly longer convergence time"
    assert mI["AMSTE"] < mII["AMSTE"]  # I tracks speed more accurately
    assert abs(mI["CT"] - PAPER["flocking-stable"]["CT"]) < 4.0
    assert abs(mI["AMSTE"] - PAPER["flocking-stable"]["AMSTE"]) < 0.15
    assert abs(mI["MVS"] - PAPER["flocking-stable"]["MVS"]) < 1.0
    assert abs(mII["MVS"] - PAPER["flocking"]["MVS"]) < 1.5
    assert mII["CT"] <= PAPER["flocking"]["CT"]
    # Controller I's references respect the per-step speed window (Eq. 26, ±0.339 m/s)
    r = runs["flocking-stable"][0]
    assert np.abs(r.v_ref[1:] - r.v[:-1]).max() <= 6.79 * 0.05 + 1e-6


def test_controller_reports_its_work(runs):
    st = runs["flocking-stable"][0].controller_stats
    assert st["calls"] == 600 and st["mpc_fallbacks"] == 0
    assert st["gain_optimizations"] > 0
    assert runs["flocking"][0].controller_stats.get("gain_optimizations", 0) == 0


def test_rejects_string_scenarios():
    env = gym.make("Platoon-v0", scenario="string")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="formation"):
        make("flocking", env)
    env.close()

"""Roads of LateralTracking-v0: RoadPath geometry, scenarios, and the highway-env lane adapter,
against closed-form geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from vehgym.envs.lateral_roads import (
    PAPER_GAMMA_S,
    clothoid_scenario,
    from_highway_env_lane,
    make_scenario,
    paper_scenario,
    random_scenario,
)
from vehgym.models.lateral_params import PAPER_SPEED
from vehgym.models.road_path import RoadPath


def test_arc_geometry_is_a_circle() -> None:
    R = 250.0
    path = RoadPath(((0.5 * math.pi * R, 1 / R, 1 / R),))  # a quarter circle, left turn
    smp = path.sample(ds=0.5)
    assert smp["x"][-1] == pytest.approx(R, abs=1e-9)
    assert smp["y"][-1] == pytest.approx(R, abs=1e-9)
    assert smp["heading"][-1] == pytest.approx(0.5 * math.pi)
    np.testing.assert_allclose(np.hypot(smp["x"], smp["y"] - R), R, atol=1e-9)


def test_clothoid_heading_and_position() -> None:
    """Clothoid γ = c s: θ = c s²/2 and x(s) = ∫cos(c σ²/2) dσ (Fresnel), checked by quad."""
    c = 1e-4
    L = 120.0
    path = RoadPath(((L, 0.0, c * L),))
    assert float(path.heading(L)) == pytest.approx(0.5 * c * L * L)
    x_ref = quad(lambda s: math.cos(0.5 * c * s * s), 0, L, epsabs=1e-13)[0]
    y_ref = quad(lambda s: math.sin(0.5 * c * s * s), 0, L, epsabs=1e-13)[0]
    smp = path.sample(ds=0.5)
    assert smp["x"][-1] == pytest.approx(x_ref, abs=1e-9)
    assert smp["y"][-1] == pytest.approx(y_ref, abs=1e-9)
    np.testing.assert_allclose(path.curvature([0.0, 60.0, L]), [0.0, 60 * c, L * c])


def test_curvature_held_beyond_the_end_and_mean_curvature() -> None:
    path = RoadPath.piecewise_constant([0.0, 10.0], [0.0, 0.002], 30.0)
    assert float(path.curvature(1e4)) == 0.002
    # interval [5, 15]: half straight, half 0.002 → mean 0.001
    assert path.mean_curvature(5.0, 10.0, 1)[0] == pytest.approx(0.001)
    np.testing.assert_allclose(path.mean_curvature(0.0, 5.0, 4), [0, 0, 0.002, 0.002])


def test_paper_scenario_is_the_spec_s_curve() -> None:
    sc = paper_scenario(PAPER_SPEED)
    t = np.array([0.0, 1.99, 2.01, 9.99, 10.01, 17.99, 18.01, 30.0])
    np.testing.assert_allclose(
        sc.curvature(t * PAPER_SPEED), np.array([0, 0, 1, 1, -1, -1, 0, 0]) * PAPER_GAMMA_S
    )
    assert sc.duration == 30.0 and sc.max_abs_curvature() == PAPER_GAMMA_S
    # the road turns left by +γ_s · 8 s · v_x and back: net heading change zero
    assert float(sc.path.heading(30 * PAPER_SPEED)) == pytest.approx(0.0, abs=1e-12)


def test_clothoid_scenario_has_bounded_curvature_rate() -> None:
    sc = clothoid_scenario(PAPER_SPEED)
    smp = sc.path.sample(ds=0.25)
    rate = np.abs(np.diff(smp["curvature"]) / np.diff(smp["s"]))
    assert rate.max() == pytest.approx(2 * PAPER_GAMMA_S / PAPER_SPEED, rel=1e-6)
    assert sc.max_abs_curvature() == pytest.approx(PAPER_GAMMA_S)


def test_random_scenarios_are_seeded_and_bounded() -> None:
    a = random_scenario(np.random.default_rng(5), PAPER_SPEED, 0.0025)
    b = random_scenario(np.random.default_rng(5), PAPER_SPEED, 0.0025)
    c = random_scenario(np.random.default_rng(6), PAPER_SPEED, 0.0025)
    assert a == b and a != c
    assert a.max_abs_curvature() <= 0.0025 and not a.outside_guarantee
    big = random_scenario(np.random.default_rng(5), PAPER_SPEED, 0.0025, curvature_scale=3.0)
    assert big.outside_guarantee and 0.0025 < big.max_abs_curvature() <= 0.0075
    with pytest.raises(ValueError, match="unknown LateralTracking scenario"):
        make_scenario("moon", np.random.default_rng(0), PAPER_SPEED, 0.0025)


def test_bad_paths_raise() -> None:
    with pytest.raises(ValueError, match="length > 0"):
        RoadPath(((0.0, 0.0, 0.0),))
    with pytest.raises(ValueError, match="at least one"):
        RoadPath(())
    with pytest.raises(ValueError, match="breaks"):
        RoadPath.piecewise_constant([1.0, 2.0], [0.0, 0.0], 10.0)


# ---------------------------------------------------------------------- highway-env adapter
lane_mod = pytest.importorskip("highway_env.road.lane")


def test_highway_env_straight_lane() -> None:
    lane = lane_mod.StraightLane([0.0, 0.0], [300.0, 400.0])
    sc = from_highway_env_lane(lane)
    assert sc.path.length == pytest.approx(500.0, rel=1e-10)
    assert sc.max_abs_curvature() < 1e-9
    assert float(sc.path.heading(0.0)) == pytest.approx(math.atan2(400, 300))
    smp = sc.path.sample()
    assert smp["x"][-1] == pytest.approx(300.0, abs=1e-6)
    assert smp["y"][-1] == pytest.approx(400.0, abs=1e-6)


@pytest.mark.parametrize("clockwise", [True, False])
def test_highway_env_circular_lane(clockwise: bool) -> None:
    R = 200.0
    start, end = (0.0, 1.0) if clockwise else (1.0, 0.0)
    lane = lane_mod.CircularLane([10.0, -5.0], R, start, end, clockwise=clockwise)
    sc = from_highway_env_lane(lane)
    assert sc.path.length == pytest.approx(R * 1.0, rel=1e-9)
    # highway-env's "clockwise" is counter-clockwise in its (x, y) frame read right-handed
    sign = 1.0 if clockwise else -1.0
    np.testing.assert_allclose(sc.curvature(np.linspace(1, 199, 50)), sign / R, rtol=1e-6)
    # end point on the circle where the lane says it is
    smp = sc.path.sample()
    p_end = lane.position(lane.length, 0.0)
    assert smp["x"][-1] == pytest.approx(p_end[0], abs=1e-5)
    assert smp["y"][-1] == pytest.approx(p_end[1], abs=1e-5)


def test_highway_env_sine_lane_uses_true_arc_length() -> None:
    """SineLane is parametrised by the chord x: its arc length and curvature in s must match
    y = A sin(ω x + φ) computed by quadrature."""
    A, w, phi, L = 2.0, 2 * math.pi / 100.0, 0.3, 300.0
    lane = lane_mod.SineLane([0.0, 0.0], [L, 0.0], A, w, phi)
    sc = from_highway_env_lane(lane)

    def ds_dx(x: float) -> float:
        return math.hypot(1.0, A * w * math.cos(w * x + phi))

    s_true = quad(ds_dx, 0, L, epsabs=1e-12, limit=200)[0]
    assert sc.path.length == pytest.approx(s_true, rel=1e-9)
    assert sc.path.length > L * 1.003  # the chord length would be 0.4 % short
    for x in np.linspace(5.0, L - 5.0, 25):
        s = quad(ds_dx, 0, x, epsabs=1e-12, limit=200)[0]
        yp = A * w * math.cos(w * x + phi)
        ypp = -A * w * w * math.sin(w * x + phi)
        kappa = ypp / (1 + yp * yp) ** 1.5
        # the path is piecewise linear in s at 0.5 m: interpolation error <= h²/8 max|γ''|,
        # γ'' ≈ A ω⁴ up to the (1 + y'²) factors: 2x margin (measured worst 1.0e-6 vs 1.9e-6)
        assert float(sc.curvature(s)) == pytest.approx(kappa, abs=2 * 0.5**2 / 8 * A * w**4)


def test_highway_env_lane_runs_in_the_env() -> None:
    import gymnasium as gym

    lane = lane_mod.CircularLane([0.0, 0.0], 500.0, 0.0, 1.0)
    sc = from_highway_env_lane(lane, duration=10.0)
    env = gym.make("LateralTracking-v0", scenario=sc)
    _, info = env.reset(seed=0)
    assert info["gamma"] == pytest.approx(1 / 500.0, rel=1e-6)
    assert env.unwrapped.max_steps == 400

"""Surface-adaptive ABS (issue 13): friction-curve estimator and the ``abs-*`` controllers.

Expected values come from outside the code under test: the Burckhardt closed forms and the
Table 2.1 peaks of specs/wheel-slip.md §2.3, the plant's own right-hand side (for the friction
measurements), the analytic ideal / locked-wheel stopping bounds the env reports, and the
thesis laws' distances on the same stops.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import vehgym  # noqa: F401
from vehgym import baselines
from vehgym.baselines.friction_estimation import (
    FrictionCurveEstimator,
    burckhardt_peak,
    mu_from_accel,
    mu_from_wheel_torque,
)
from vehgym.baselines.wheel_slip_abs import ABSConfig, ABSExactCancellationController
from vehgym.baselines.wheel_slip_bounds import optimal_stop, stopping_distance_lower_bound
from vehgym.envs.wheel_slip_scenarios import WheelSlipScenario, surface_params
from vehgym.models import burckhardt as bk
from vehgym.models import wheel_slip as wsm

ENV_ID = "WheelSlip-v0"
SURFACES = ("dry-asphalt", "wet-asphalt", "cobblestone", "snow")
THESIS = ("exact-cancellation", "adaptive", "onoff-abs", "pid", "mpc")
ADAPTIVE = ("abs-pid", "abs-adaptive", "abs-mpc", "abs-exact-cancellation")
BEST = "abs"  # alias of abs-exact-cancellation
SNOW_DRY = WheelSlipScenario(
    name="snow-dry", surfaces=("snow", "dry-asphalt"), switch_distances=(30.0,)
)


def run(controller: str, seed: int = 0, **kw):
    """One deterministic episode; returns (final info, controller, per-step surface index).

    The final info also carries ``terminated``, the ``scenario`` and the applied
    ``commands`` (N m per period)."""
    env = gym.make(ENV_ID, **kw)
    ctrl = baselines.make(controller, env)
    obs, info = env.reset(seed=seed)
    ctrl.reset(env)
    seg = [0]
    cmds = []
    done = False
    while not done:
        a, _ = ctrl.predict(obs)
        obs, _, te, tr, info = env.step(a)
        seg.append(int(info["surface_index"]))
        cmds.append(info["brake_torque_cmd"])
        done = te or tr
    info = dict(info, terminated=te, scenario=env.unwrapped.scenario, commands=cmds)
    env.close()
    return info, ctrl, np.array(seg[:-1])


# ------------------------------------------------------------------------ estimator


@pytest.mark.parametrize(
    "name, peak",
    [("dry_asphalt", 0.1700), ("wet_asphalt", 0.1307), ("cobblestone", 0.3995), ("snow", 0.0605)],
)
def test_burckhardt_peak_matches_spec_table(name, peak):
    p = bk.SURFACES[name]
    assert burckhardt_peak(p.c1, p.c2, p.c3) == pytest.approx(peak, abs=5e-4)  # spec §2.3


def test_burckhardt_peak_edge_cases():
    assert burckhardt_peak(1.0, 10.0, 0.0, 0.02, 0.6) == 0.6  # never decreases
    assert burckhardt_peak(0.01, 10.0, 1.0, 0.02, 0.6) == 0.02  # never rises


def test_friction_measurements_invert_the_plant():
    """μ from the deceleration and from the wheel torque balance equal the plant's μ(λ)."""
    p = wsm.QuarterCarParams(actuator=wsm.IDEAL_ACTUATOR)
    surf = bk.COBBLESTONE
    u, lam, T = 15.0, 0.2, 400.0
    x = np.array([u, u * (1 - lam) / p.R_e, T, 0.0])
    du, dw = wsm.quarter_car_deriv(x, T, p, surf)[:2]
    mu_true = float(bk.mu(lam, surf))
    assert mu_from_accel(du, p.g) == pytest.approx(mu_true, rel=1e-12)
    assert mu_from_wheel_torque(T, dw, p.I_w, p.R_e, p.F_z) == pytest.approx(mu_true, rel=1e-12)


@pytest.mark.parametrize("name", list(bk.SURFACES))
def test_estimator_identifies_each_surface_from_a_slip_sweep(name):
    """Noise-free samples over λ ∈ [0, 0.6]: the estimated peak reaches 99 % of μ_max."""
    surf = bk.SURFACES[name]
    est = FrictionCurveEstimator()
    for lam in np.linspace(0.0, 0.6, 61):
        est.update(lam, float(bk.mu(lam, surf)))
    assert est.confident
    assert float(bk.mu(est.peak_slip, surf)) >= 0.99 * surf.mu_max
    assert est.peak_slip == pytest.approx(surf.lambda_star, abs=0.025)


def test_estimator_not_confident_from_the_rising_branch_alone():
    """Cobblestone seen only up to λ = 0.1 (its peak is 0.40): no confident estimate."""
    est = FrictionCurveEstimator()
    for lam in np.linspace(0.0, 0.1, 30):
        est.update(lam, float(bk.mu(lam, bk.COBBLESTONE)))
    assert not est.confident
    assert est.rising_seen


def test_estimator_detects_a_change_and_reidentifies():
    """Dry sweep, then snow sweeps: a reset is detected and the snow peak is found."""
    est = FrictionCurveEstimator()
    for lam in np.linspace(0.0, 0.4, 40):
        est.update(lam, float(bk.mu(lam, bk.DRY_ASPHALT)))
    assert est.confident and est.resets == 0
    for lam in np.concatenate([np.linspace(0.3, 0.01, 30), np.linspace(0.01, 0.2, 30)]):
        est.update(lam, float(bk.mu(lam, bk.SNOW)))
    assert est.resets >= 1
    assert est.confident
    assert float(bk.mu(est.peak_slip, bk.SNOW)) >= 0.99 * bk.SNOW.mu_max


# ------------------------------------------------------------------------ emergency stops


@pytest.fixture(scope="module")
def stops():
    """Every controller on every surface and on mu-jump (emergency stop, 20 m/s, lagged)."""
    out = {}
    for c in ("open-loop", *THESIS, *ADAPTIVE):
        for s in SURFACES:
            out[c, s] = run(c, surface=s)[0]
        out[c, "mu-jump"] = run(c, scenario="mu-jump")[0]
    return out


@pytest.mark.parametrize("surface", ["dry-asphalt", "wet-asphalt", "snow"])
def test_best_adaptive_within_5_percent_of_ideal(stops, surface):
    assert stops["abs-exact-cancellation", surface]["distance_ratio"] <= 1.05


def test_best_adaptive_within_10_percent_on_mu_jump(stops):
    assert stops["abs-exact-cancellation", "mu-jump"]["distance_ratio"] <= 1.10


def _oracle(surface: str, v0: float = 20.0) -> dict:
    """Exact cancellation told the *true* surface (nominal_surface) and its true peak as
    target (target_slip): a known-surface reference, not a controller that could ship."""
    lam_star = surface_params(surface).lambda_star
    return run(
        "exact-cancellation", surface=surface, v0=v0, nominal_surface=surface, target_slip=lam_star
    )[0]


@pytest.fixture(scope="module")
def lower_bounds():
    """Proved lower bounds on the stopping distance (any controller, default actuator)."""
    return {s: stopping_distance_lower_bound(surface_params(s)) for s in SURFACES}


@pytest.mark.parametrize("surface", SURFACES)
def test_lower_bound_is_below_every_stop(stops, lower_bounds, surface):
    """The bound holds for every controller on the env (and the known-surface reference),
    and it is tight: the known-surface reference is within 0.15 % of it (measured 0.001-0.13 %)."""
    lb = lower_bounds[surface]
    assert lb.ideal == pytest.approx(
        stops["abs-exact-cancellation", surface]["ideal_distance"], rel=1e-12
    )
    for c in ("open-loop", *THESIS, *ADAPTIVE):
        assert stops[c, surface]["stopping_distance"] >= lb.distance, c
    ref = _oracle(surface)["stopping_distance"]
    assert lb.distance <= ref <= lb.distance * 1.0015


def test_lower_bound_follows_the_actuator():
    """Without lag or rate limit the bound is the ideal distance up to the slip build-up
    (measured 0.6 %); a slower rate limit only raises it; lag alone (the spec's optional actuator,
    spec §8.1) costs much less than the env's 15 kN m/s rate limit."""
    cob = surface_params("cobblestone")

    def bound(**act) -> float:
        p = wsm.QuarterCarParams(actuator=wsm.BrakeActuatorParams(**act))
        return stopping_distance_lower_bound(cob, params=p).ratio

    ideal = bound(tau=0.0, rate_max=math.inf)
    assert 1.0 < ideal < 1.01
    lag_only = bound(rate_max=math.inf)
    default = bound()
    slower = bound(rate_max=7500.0)
    assert ideal < lag_only < 1.03 < default < slower


def test_cobblestone_five_percent_is_provably_out_of_reach(stops, lower_bounds):
    """Issue 13 asks for 1.05 on cobblestone.  With the env's default actuator (20 ms lag and
    the 15 kN m/s rate limit, a placeholder not in the thesis) no torque signal at all gets
    below the proved bound, measured 1.0504; the best adaptive controller (abs-mpc, measured
    1.0544) is within 0.5 % of it, and far from the thesis laws' 1.40-1.81."""
    lb = lower_bounds["cobblestone"]
    assert lb.ratio > 1.05
    best = min(stops[c, "cobblestone"]["stopping_distance"] for c in ADAPTIVE)
    assert best <= lb.distance * 1.005
    assert stops["abs-exact-cancellation", "cobblestone"]["stopping_distance"] <= lb.distance * 1.01


def test_optimal_stop_is_the_env_distance_between_the_bound_and_the_reference():
    """Direct shooting on the env's plant (8 m/s on cobblestone, a short stop), started from
    the known-surface reference's commands: the env replays the optimised commands to the
    solver's distance, which lies between the proved bound and the reference."""
    cob = surface_params("cobblestone")
    ref = _oracle("cobblestone", v0=8.0)
    opt = optimal_stop(cob, v0=8.0, initial=np.array(ref["commands"]), maxiter=25)
    env = gym.make(ENV_ID, surface="cobblestone", v0=8.0)
    env.reset(seed=0)
    done, k = False, 0
    while not done:
        c = opt.commands[k] if k < len(opt.commands) else 0.0
        _, _, te, tr, info = env.step(env.unwrapped.torque_to_action(c))
        done, k = te or tr, k + 1
    env.close()
    assert te and info["stopping_distance"] == pytest.approx(
        opt.distance, rel=1e-5
    )  # float32 actions
    lb = stopping_distance_lower_bound(cob, v0=8.0)
    assert lb.distance < opt.distance <= ref["stopping_distance"] * (1.0 + 1e-9)


@pytest.mark.parametrize("case", [*SURFACES, "mu-jump"])
def test_within_5_percent_everywhere_with_the_spec_actuator(case):
    """With the spec's own optional actuator (spec §8.1: 20 ms lag, 3000 N m, no rate limit)
    the issue's targets hold on every surface, cobblestone included (measured: 1.019 / 1.010 /
    1.033 / 1.007, μ-jump 1.041)."""
    act = wsm.BrakeActuatorParams(rate_max=math.inf)
    kw = {"surface": case} if case in SURFACES else {"scenario": case}
    info = run(BEST, actuator=act, **kw)[0]
    assert info["terminated"] and info["lock_time"] == 0.0
    assert info["distance_ratio"] <= (1.05 if case in SURFACES else 1.10)


@pytest.mark.parametrize("case", [*SURFACES, "mu-jump"])
def test_no_adaptive_controller_stops_longer_than_a_locked_wheel(stops, case):
    for c in ADAPTIVE:
        info = stops[c, case]
        assert info["terminated"] and info["lock_time"] == 0.0
        assert info["stopping_distance"] < info["locked_distance"], c
        assert info["stopping_distance"] < stops["open-loop", case]["stopping_distance"], c


@pytest.mark.parametrize("case", [*SURFACES, "mu-jump"])
def test_adaptive_never_worse_than_its_thesis_law(stops, case):
    """The fallback's promise, end to end: each abs-* variant stops no longer than the
    fixed-target law it wraps.  Exception (measured, README): abs-pid on mu-jump stops 0.9 %
    longer than pid (the PI law tracks the moving target with overshoot after each change)."""
    for c in ("pid", "adaptive", "mpc", "exact-cancellation"):
        if (c, case) == ("pid", "mu-jump"):
            ratio = (
                stops["abs-pid", case]["stopping_distance"]
                / stops["pid", case]["stopping_distance"]
            )
            assert ratio <= 1.02
            continue
        assert (
            stops["abs-" + c, case]["stopping_distance"] <= stops[c, case]["stopping_distance"]
        ), c


def test_thesis_laws_exceed_the_locked_wheel_only_on_cobblestone(stops):
    """Documented limitation of the thesis's fixed λ_d = 0.1 (issue 13): longer than a
    locked wheel on cobblestone (peak 0.40), shorter everywhere else."""
    for c in ("adaptive", "onoff-abs", "pid", "mpc"):
        info = stops[c, "cobblestone"]
        assert info["stopping_distance"] > info["locked_distance"], c
    for c in THESIS:
        for case in ("dry-asphalt", "wet-asphalt", "snow", "mu-jump"):
            info = stops[c, case]
            assert info["stopping_distance"] < info["locked_distance"], (c, case)


# ------------------------------------------------------------------------ surface change


def _convergence_times(info, ctrl, seg) -> list[float]:
    """Seconds after each surface change until the estimated peak slip gets ≥ 99 % of the new
    road's peak friction and keeps it while on that road."""
    sc = info["scenario"]
    peak = np.array(ctrl.trace["peak_slip"])[:, 0]
    out = []
    for i in range(1, len(sc.surfaces)):
        surf = surface_params(sc.surfaces[i])
        idx = np.flatnonzero(seg == i)
        ok = bk.mu(peak[idx], surf) >= 0.99 * surf.mu_max
        bad = np.flatnonzero(~ok)
        k = 0 if bad.size == 0 else int(bad[-1]) + 1
        out.append(k * 0.01 if k < idx.size else math.inf)
    return out


def test_estimate_converges_after_mu_jump():
    """Measured 0.11 s (dry → wet) and 0.17 s (wet → snow); bound with 2x+ margin."""
    info, ctrl, seg = run(BEST, scenario="mu-jump")
    t_wet, t_snow = _convergence_times(info, ctrl, seg)
    assert t_wet <= 0.25
    assert t_snow <= 0.4
    assert ctrl.stats()["friction_resets"] >= 2


def test_estimate_converges_after_snow_to_dry():
    """Measured 0.08 s; bound 0.2 s."""
    info, ctrl, seg = run(BEST, scenario=SNOW_DRY)
    (t_dry,) = _convergence_times(info, ctrl, seg)
    assert t_dry <= 0.2
    assert info["stopping_distance"] < info["locked_distance"]


# ------------------------------------------------------------------------ noise, family, half car


@pytest.mark.parametrize("case", [*SURFACES, "mu-jump"])
def test_within_10_percent_with_accelerometer_noise(case):
    """0.3 m/s² white noise on the observed deceleration (env kwarg accel_noise, seeded),
    seeds 0-4: every seed within 1.10 (measured worst 1.065, cobblestone; μ-jump 1.088)."""
    kw = {"surface": case} if case in SURFACES else {"scenario": case}
    r = np.array([run(BEST, seed=s, accel_noise=0.3, **kw)[0]["distance_ratio"] for s in range(5)])
    assert r.max() <= 1.10


FAMILY = range(1000, 1020)  # held-out seeds (training uses its own)
FAMILY_ABS = ("abs-pid", "abs-adaptive", "abs-exact-cancellation")


@pytest.fixture(scope="module")
def family():
    """The randomized family: open loop, the thesis laws and the abs-* variants (abs-mpc, ten
    times slower per step, is left to benchmarks/wheel_slip_stopping_table.py)."""
    names = ("open-loop", "exact-cancellation", "adaptive", "pid", "onoff-abs", *FAMILY_ABS)
    return {(c, s): run(c, seed=s, scenario="random")[0] for c in names for s in FAMILY}


def test_random_family_no_failures_and_better_than_thesis_laws(family):
    """20 held-out seeds: no lock, every episode stops, mean ratio below each thesis law's
    (measured: abs 1.120, thesis 1.19-1.30)."""
    for c in FAMILY_ABS:
        for s in FAMILY:
            info = family[c, s]
            assert info["terminated"] and info["lock_time"] == 0.0, (c, s)

    def mean(c):
        return np.mean([family[c, s]["distance_ratio"] for s in FAMILY])

    for c in ("exact-cancellation", "adaptive", "pid", "onoff-abs"):
        assert mean("abs-exact-cancellation") < mean(c), c


def test_random_family_never_longer_than_the_open_loop_stop(family):
    """Issue 13 safe fallback: no abs-* episode stops longer than the driver's open-loop
    (locking) brake.  Seed 1005 (snow, cobblestone from 13.5 m, slow driver ramp) was the
    exception before the dither + slope test (1.33x the open-loop stop)."""
    for c in FAMILY_ABS:
        for s in FAMILY:
            d, ol = family[c, s]["stopping_distance"], family["open-loop", s]["stopping_distance"]
            assert d < ol, (c, s, d / ol)


def test_seed_1005_reidentifies_cobblestone_after_snow():
    """At the snow peak slip (≈ 0.05) the change to cobblestone leaves the friction unchanged
    and only the slip moves; the dither shows the rising slope, the slope test restarts the
    estimator, and the ABS finds the flat top of the cobblestone curve (spec §2.3: peak 0.40).
    Measured: 0.98x the open-loop stop, final estimate 0.32 (98.4 % of μ_max); the same seed
    without the dither stops 1.33x the open-loop stop."""
    info, ctrl, _ = run(BEST, seed=1005, scenario="random")
    assert info["scenario"].surfaces == ("snow", "cobblestone")
    ol = run("open-loop", seed=1005, scenario="random")[0]
    assert info["stopping_distance"] < ol["stopping_distance"]
    cob = surface_params("cobblestone")
    assert float(bk.mu(ctrl.stats()["peak_slip_est"], cob)) >= 0.98 * cob.mu_max
    assert ctrl.stats()["friction_resets"] >= 1
    no_dither = ABSExactCancellationController(abs_config=ABSConfig(dither_abs=0.0))
    env = gym.make(ENV_ID, scenario="random")
    obs, _ = env.reset(seed=1005)
    no_dither.reset(env)
    done = False
    while not done:
        a, _ = no_dither.predict(obs)
        obs, _, te, tr, ref = env.step(a)
        done = te or tr
    assert ref["stopping_distance"] > ol["stopping_distance"]  # the failure this fixes


@pytest.mark.parametrize("surface", SURFACES)
def test_half_car_adaptive_beats_locked_and_thesis(surface):
    info = run(BEST, surface=surface, model="half-car")[0]
    ref = run("exact-cancellation", surface=surface, model="half-car")[0]
    assert info["terminated"] and info["lock_time"] == 0.0
    assert info["stopping_distance"] < info["locked_distance"]
    assert info["stopping_distance"] <= ref["stopping_distance"]
    assert info["distance_ratio"] <= 1.07


def test_half_car_front_and_rear_on_different_roads():
    """Half car across surface changes (front and rear on different roads for 2.15 m at each
    change, per-wheel estimators on torque-balance samples).  μ-jump: shorter than the PI and
    the exact-cancellation thesis laws (measured 1.114 vs 1.127 / 1.170).  Snow → dry: the
    change hides at the held snow slip as on seed 1005; measured 1.023 (1.304 without the
    dither)."""
    jump = run(BEST, scenario="mu-jump", model="half-car")[0]
    for c in ("pid", "exact-cancellation"):
        ref = run(c, scenario="mu-jump", model="half-car")[0]
        assert jump["stopping_distance"] < ref["stopping_distance"], c
    snow_dry = run(BEST, scenario=SNOW_DRY, model="half-car")[0]
    for info in (jump, snow_dry):
        assert info["terminated"] and info["lock_time"] == 0.0
        assert info["stopping_distance"] < info["locked_distance"]
    assert jump["distance_ratio"] <= 1.13
    assert snow_dry["distance_ratio"] <= 1.05


# ------------------------------------------------------------------------ contracts


def test_abs_ignores_the_nominal_surface_and_exposes_its_trace():
    """The estimate comes from the observation only: the assumed road changes nothing."""
    a, ca, _ = run(BEST, surface="wet-asphalt")
    b, cb, _ = run(BEST, surface="wet-asphalt", nominal_surface="snow")
    assert a["stopping_distance"] == b["stopping_distance"]
    assert ca.trace["peak_slip"] == cb.trace["peak_slip"]
    n = len(ca.trace["t"])
    assert n == ca.stats()["calls"] and len(ca.trace["target"]) == n
    assert ca.stats()["peak_slip_est"] == pytest.approx(0.1307, rel=0.15)


def test_accel_noise_kwarg():
    with pytest.raises(ValueError, match="accel_noise"):
        gym.make(ENV_ID, accel_noise=-0.1)
    with pytest.raises(ValueError, match="accel_noise"):
        gym.make(ENV_ID, accel_noise=float("nan"))
    i_acc = vehgym.envs.wheel_slip.OBS_INDEX["accel"]

    def obs_run(noise, seed):
        env = gym.make(ENV_ID, accel_noise=noise)
        obs, _ = env.reset(seed=seed)
        out = []
        for _ in range(20):
            obs, _, _, _, info = env.step(np.array([0.0], np.float32))
            out.append((obs[i_acc], info["accel"]))
        return np.array(out)

    clean, noisy, again = obs_run(0.0, 3), obs_run(0.5, 3), obs_run(0.5, 3)
    np.testing.assert_array_equal(noisy, again)  # seeded
    np.testing.assert_allclose(noisy[:, 1], clean[:, 1])  # info keeps the true value
    d = noisy[:, 0] - clean[:, 0]
    assert 0.2 < np.std(d) < 1.0 and np.all(clean[:, 0] == clean[:, 1].astype(np.float32))


def test_peak_estimate_figure(tmp_path):
    from vehgym.plots.wheel_slip import figure_peak_estimates

    out = figure_peak_estimates(tmp_path / "peaks.png")
    assert (tmp_path / "peaks.png").stat().st_size > 10_000
    # final estimates against the last road's true peak (spec §2.3): within the flat top
    for name, surf in (
        ("cobblestone", "cobblestone"),
        ("mu-jump", "snow"),
        ("dry-asphalt", "dry-asphalt"),
    ):
        sp = surface_params(surf)
        assert float(bk.mu(out[f"{name}_final_peak_est"], sp)) >= 0.99 * sp.mu_max

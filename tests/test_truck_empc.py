"""Explicit MPC of TruckRollover-v0: exact where it answers, counted fallback elsewhere."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from vehgym.baselines.explicit_mpc import ExplicitLaw, active_set_of, solve_exact
from vehgym.baselines.truck_empc import (
    EMPC_DESIGN,
    EMPC_PAPER_DESIGN,
    TruckEMPC,
    make_empc_paper,
    pack_theta,
)
from vehgym.baselines.truck_mpc import TruckMPC
from vehgym.evaluation import rollout


class Recording(TruckEMPC):
    def solve_qp(self, args):
        self.thetas.append(pack_theta(args))
        return super().solve_qp(args)

    def reset(self, env):
        super().reset(env)
        self.thetas = []


@pytest.fixture(scope="module")
def paper():
    env = gym.make("TruckRollover-v0")
    empc = Recording()
    ep_e = rollout(env, empc, seed=0, policy_name="empc")
    ep_i = rollout(gym.make("TruckRollover-v0"), TruckMPC(EMPC_DESIGN), seed=0, policy_name="mpc")
    return empc, ep_e, ep_i


def test_paper_scenario_explicit_equals_implicit_and_is_safe(paper):
    empc, ep_e, ep_i = paper
    m, tr = ep_e.metrics, ep_e.trajectory
    # every paper parameter lies in a stored region (the scan finds all, below); the walk finds
    # all but the first step's (no anchor) and a few multi-constraint crossings, where the
    # hot-started QP names the region (measured: 4 of 375 without list tests, 0 with 8)
    st = empc.stats()
    assert st["outside"] == 0 and st["fallbacks"] <= 6 and st["walk_misses"] <= 10
    assert m["failure"] == 0 and np.all(tr["side_lifted"] == 0) and m["ltr_peak"] < 0.8
    assert np.max(np.abs(tr["y"][tr["t"] >= 12.0] - 10.0)) < 0.5
    assert np.all(np.abs(tr["yaw_rate"]) <= tr["yaw_rate_limit"])
    for key in ("y", "ltr", "yaw_rate", "delta_r"):
        assert np.max(np.abs(tr[key] - ep_i.trajectory[key])) < 1e-8, key


@pytest.mark.filterwarnings("ignore::vehgym.baselines.truck_empc.SpeedBandWarning")
def test_law_matches_exact_qp_wherever_it_answers(paper):
    empc, _, _ = paper
    law = empc.law.fresh()
    law.method = "scan"  # coverage of the stored regions (the walk is tested below)
    rng = np.random.default_rng(0)
    closed_loop = np.array(empc.thetas)
    # held-out randomized scenarios (seeds the law was not built on)
    held_out = []
    for seed in (1000, 1001):
        c = Recording(EMPC_DESIGN)  # the 15 m/s law on other speeds: a hard coverage test
        c.law = law
        rollout(gym.make("TruckRollover-v0", scenario="random"), c, seed=seed)
        held_out.append(np.array(c.thetas))
    held_out = np.vstack(held_out)
    # points in the parameter box spanned by the closed-loop parameters
    lo, hi = held_out.min(axis=0), held_out.max(axis=0)
    box = rng.uniform(lo, hi, size=(1000, lo.size))
    nu, Hp = 3, EMPC_DESIGN.Hp
    b = 6 + nu + 2 * Hp
    box[:, b:] = held_out[rng.integers(0, len(held_out), 1000)][:, b:]  # consistent input bounds
    near = held_out[rng.integers(0, len(held_out), 1000)] + rng.normal(
        size=(1000, lo.size)
    ) * 0.02 * (hi - lo)
    near[:, b:] = held_out[rng.integers(0, len(held_out), 1000)][:, b:]
    coverage, answered_n = {}, {}
    for name, pts in (
        ("paper closed loop", closed_loop),
        ("held-out closed loop", held_out),
        ("box", box),
        ("near", near),
    ):
        answered, worst = 0, 0.0
        for th in pts:
            du, j = law.evaluate(th)
            if j < 0:
                continue
            answered += 1
            z, flag = solve_exact(law.qp, th)
            assert flag > 0
            worst = max(worst, float(np.max(np.abs(du - z[:nu]))))
        coverage[name] = answered / len(pts)
        answered_n[name] = answered
        assert worst <= 1e-6, (name, worst)
    assert coverage["paper closed loop"] == 1.0
    # measured 2026-12-14: held-out 0.977, near 0.921, box 0.158 (the box spans far more than
    # the closed loop visits); the bounds leave a margin and make the exactness check above
    # run on at least 100 answered points of every set.
    assert coverage["held-out closed loop"] >= 0.9
    assert coverage["near"] >= 0.8
    assert min(answered_n.values()) >= 100, answered_n


def test_outside_the_regions_the_fallback_answers_and_is_counted(paper):
    """With 3 regions many solves have no region: the fallback (DAQP on the law's mpQP) answers,
    is counted, and the closed loop is the implicit MPC's."""
    empc, _, ep_i = paper
    few = Recording()
    env = gym.make("TruckRollover-v0")
    env.reset(seed=0)
    few.reset(env)
    few.law = ExplicitLaw(empc.law.qp, empc.law.active_sets[:3], empc.law.counts[:3], n_out=3)
    ep = rollout(env, few, seed=0, policy_name="few")
    s = few.stats()
    assert s["fallbacks"] > 0.2 * s["solves"] and s["coverage"] < 1.0  # measured 112 / 375
    assert ep.metrics["failure"] == 0  # the implicit fallback keeps it safe
    for key in ("y", "ltr", "delta_r"):
        assert np.max(np.abs(ep.trajectory[key] - ep_i.trajectory[key])) < 1e-8, key


def test_a_changed_design_has_no_stored_law():
    env = gym.make("TruckRollover-v0")
    env.reset(seed=0)
    ctrl = TruckEMPC(dataclasses.replace(EMPC_DESIGN, q_y=2.0))
    # The file exists but holds the law of another design: say so, and how to build one.
    with pytest.raises(ValueError, match="built for another design.*build_law"):
        ctrl.reset(env)


def test_speed_scheduled_law_follows_the_scenario_speed():
    """Seed 1017 (v0 = 16.9 m/s) rolls the printed 15 m/s design over; the 16.5 m/s law keeps it
    upright (the offset-free design survives it at either speed)."""
    env = gym.make("TruckRollover-v0", scenario="random")
    ctrl = TruckEMPC()
    ep = rollout(env, ctrl, seed=1017, policy_name="empc")
    assert ctrl.design.v_design == 16.5
    assert ep.metrics["failure"] == 0 and ctrl.stats()["coverage"] > 0.9
    # the printed design (no estimator, raw step): the 15 m/s model rolls over, its 16.5 m/s law not
    fixed = rollout(
        gym.make("TruckRollover-v0", scenario="random"), TruckMPC(EMPC_PAPER_DESIGN), seed=1017
    )
    assert fixed.metrics["rollover"] == 1.0
    paper_law = make_empc_paper()
    ep = rollout(gym.make("TruckRollover-v0", scenario="random"), paper_law, seed=1017)
    assert paper_law.design.v_design == 16.5 and ep.metrics["failure"] == 0


def test_bounded_point_location_agrees_with_the_scan_and_is_bounded(paper):
    """The bounded point location (walk, candidate lists, top list) returns the same input as
    the exhaustive scan wherever both answer, on the paper closed loop in order, and never
    tests more regions than its bound."""
    empc, _, _ = paper
    law, scan = empc.law.fresh(), empc.law.fresh()
    law.max_list_tests = 4 * law.K_CANDIDATES + law.K_TOP  # every list (empc itself: none)
    scan.method = "scan"
    both = 0
    for th in empc.thetas:
        dw, jw = law.evaluate(th)
        ds, js = scan.evaluate(th)
        if jw < 0 and js >= 0:  # not found: the controller anchors on the QP's active set
            z, flag = solve_exact(law.qp, th)
            law.anchor(th, active_set_of(law.qp, th, z))
        if jw >= 0 and js >= 0:
            both += 1
            assert np.max(np.abs(dw - ds)) <= 1e-9
    assert both >= 0.99 * len(empc.thetas)
    assert max(law.walk_steps) <= law.max_walk
    a = law.arrays
    assert np.diff(a["cand_start"]).max() <= law.K_CANDIDATES and a["top"].size <= law.K_TOP
    # the stages: nearly every answer is the walk's
    walk, cand, top, miss = law.stage_counts
    assert walk >= 0.95 * len(empc.thetas) and miss <= 1


def test_factored_regions_equal_the_textbook_inequalities(paper):
    """Membership by the factored form (z(θ), λ(θ) per region and the shared G, W) equals the
    critical region written out as H θ <= k from the KKT conditions (Bemporad et al. 2002,
    computed here independently) on closed-loop points and their perturbations."""
    empc, _, _ = paper
    law = empc.law.fresh()
    qp = law.qp
    Hinv = np.linalg.inv(qp.H)
    rng = np.random.default_rng(3)
    thetas = np.array(empc.thetas)
    pts = np.vstack([thetas, thetas + rng.normal(size=thetas.shape) * 0.01 * thetas.std(axis=0)])
    checked = agree_in = 0
    for j in sorted({law.index[law.active_sets[r]] for r in range(0, law.n_regions, 97)} | {0}):
        A = np.asarray(law.active_sets[j])
        I = np.setdiff1d(np.arange(qp.G.shape[0]), A)
        GA = qp.G[A]
        S = GA @ Hinv @ GA.T
        Lam = -np.linalg.solve(S, qp.W[A] + GA @ Hinv @ qp.F)
        lam0 = -np.linalg.solve(S, qp.w0[A] + GA @ Hinv @ qp.f0)
        Z = -Hinv @ (qp.F + GA.T @ Lam)
        z0 = -Hinv @ (qp.f0 + GA.T @ lam0)
        H = np.vstack([qp.G[I] @ Z - qp.W[I], -Lam])
        k = np.concatenate([qp.w0[I] - qp.G[I] @ z0, lam0])
        scale = np.maximum(np.abs(H).max(axis=1), 1e-12)
        for th in pts:
            viol = (H @ th - k) / scale
            textbook = bool(np.all(viol <= law.tol))
            if np.min(np.abs(viol - law.tol)) < 1e-6:
                continue  # on a facet to rounding: either answer is right
            _, b = qp.at(th)
            from vehgym.baselines._point_location import _inside

            a = law.arrays
            factored = _inside(
                th,
                b,
                j,
                law._G,
                a["Z"],
                a["z0"],
                a["act_ptr"],
                a["Lam"],
                a["lam0"],
                a["dsc"],
                a["psc"],
                law.tol,
                np.empty(qp.H.shape[0]),
            )
            assert factored == textbook, (j, viol.max())
            checked += 1
            agree_in += textbook
        # and the affine law is the KKT one
        assert np.allclose(law.arrays["Z"][j], Z, atol=1e-9 * np.abs(Z).max())
    assert checked > 1000 and agree_in > 50  # both sides of the regions were exercised


def test_laws_are_built_once_per_process():
    env = gym.make("TruckRollover-v0")
    env.reset(seed=0)
    a, b = TruckEMPC(), TruckEMPC()
    a.reset(env)
    b.reset(env)
    assert a.law is not b.law  # own point-location state ...
    assert a.law.arrays["Z"] is b.law.arrays["Z"]  # ... over the same regions


def _exact(qp, th):
    """Independent reference: a cold DAQP solve at a 1e-12 primal tolerance."""
    import daqp

    f, w = qp.at(th)
    x, _, flag, _ = daqp.solve(
        qp.H, f, qp.G, w, np.full(w.size, -1e30), np.zeros(w.size, np.int32), primal_tol=1e-12
    )
    assert flag > 0
    return x


@pytest.fixture(scope="module")
def holed(paper):
    """The 15 m/s law with every second region the paper closed loop visits removed: the loop
    leaves the stored regions often (the QP path) and re-enters them (the walk)."""
    empc, _, _ = paper
    visited = sorted({j for j in empc.regions if j >= 0})
    drop = set(visited[1::2])
    sets = [a for i, a in enumerate(empc.law.active_sets) if i not in drop]
    return ExplicitLaw(empc.law.qp, sets, n_out=3), np.array(empc.thetas)


def test_solve_answers_every_parameter_exactly_and_names_the_region(holed):
    """ExplicitLaw.solve: a stored region where the bounded location finds one, else the law's
    mpQP by hot-started DAQP, whose optimal active set names the stored region θ is in (or
    none).  Every answer equals an independent tight DAQP solve; the QP's region verdict
    agrees with the exhaustive scan; the same holds with the scan location and with no list
    tests at all (the walk, then the QP)."""
    law0, thetas = holed
    qp = law0.qp
    refs = [_exact(qp, th)[:3] for th in thetas]
    for method, lists in (("bounded", 8), ("bounded", 0), ("scan", 8)):
        law = law0.fresh()
        law.method, law.max_list_tests = method, lists
        sources = np.zeros(4, dtype=int)
        for th, ref in zip(thetas, refs, strict=True):
            du, j, source = law.solve(th)
            sources[source] += 1
            assert du is not None
            # located: the region's affine map (exact up to the 1e-8 membership tolerance);
            # the QP: exact to rounding
            tol = 1e-6 if source == ExplicitLaw.LOCATED else 1e-9
            assert np.max(np.abs(du - ref)) <= tol, (method, lists, source)
            if source == ExplicitLaw.QP_OUTSIDE:
                assert law0.locate_scan(th) < 0  # θ really is in no stored region
            elif source == ExplicitLaw.QP_IN_REGION:
                a = law0.arrays
                assert np.max(np.abs(a["Z"][j, :3] @ th + a["z0"][j, :3] - du)) <= 1e-6
        # measured: bounded/8 158 located, 15 QP in a region, 202 outside every region
        assert sources[ExplicitLaw.QP_OUTSIDE] >= 100 and sources[ExplicitLaw.LOCATED] >= 100
        if method == "bounded":
            assert sources[ExplicitLaw.QP_IN_REGION] >= 5
        if lists == 0:
            assert law.stage_counts[1] == law.stage_counts[2] == 0  # no list test was made


def _weakened(solve):
    """A DAQP answer with its smallest nonzero multiplier set to 0 (a weakly active row: the
    region is then found by the residual test only)."""

    def _solve(*a, **k):
        x, lam, flag = solve(*a, **k)
        nz = np.flatnonzero(lam)
        if nz.size >= 2:
            lam = lam.copy()
            lam[nz[np.argmin(np.abs(lam[nz]))]] = 0.0
        return x, lam, flag

    return _solve


@pytest.mark.parametrize("variant", ["plain", "colliding", "weak"])
def test_compiled_miss_glue_takes_the_python_decisions(holed, variant):
    """ExplicitLaw.solve_missed_into (a QP answer's glue compiled: f = Fθ + f0, the working
    set, the optimal active set's region by hash lookup, the residual test, the anchor, the
    extra candidates) answers as solve_missed does and leaves the same point-location state,
    step by step over the holed law's closed loop (200+ answers outside every stored region);
    with keys that make every hash collide the verified lookup still finds the same regions;
    with a weakly active row (a zeroed multiplier) both find the region by the residual."""
    from vehgym.baselines import _point_location as _pl
    from vehgym.baselines._law_miss import SetTables

    law0, thetas = holed
    base = np.array([0.1, -0.2, 0.3])
    out = np.empty(3)
    for lists in (8, 0):
        py, cc = law0.fresh(), law0.fresh()
        py.max_list_tests = cc.max_list_tests = lists
        if variant == "colliding":  # keys 0 / 1: at most two distinct hashes for ~1000 sets
            m = law0.qp.G.shape[0]
            a = law0.arrays
            cc._sets = SetTables(a["act_ptr"], a["act_idx"], m, keys=np.arange(m) % 2)
        if variant == "weak":
            py._hot.solve = _weakened(py._hot.solve)
            cc._hot.solve_prepared = _weakened(cc._hot.solve_prepared)
        misses = np.zeros(4, dtype=int)
        for th in thetas:
            th = np.ascontiguousarray(th, dtype=np.float64)
            du, j, source = py.solve(th)
            jc = cc._locate(th)
            if jc >= 0:
                assert (jc, source) == (j, ExplicitLaw.LOCATED)
                cc._ist[_pl.I_QPLAST] = 0  # what a hit does in solve and the fused kernel
            else:
                assert source != ExplicitLaw.LOCATED
                jc, sc = cc.solve_missed_into(th, base, out)
                assert (jc, sc) == (j, source)
                assert np.max(np.abs(out - (base + du))) <= 1e-12
                misses[source] += 1
            assert np.array_equal(py._ist, cc._ist)  # anchor, extras, counts
        # measured: 202 outside / 15 in a region (weak: 49 / 168, the residual names them)
        outside, inside = misses[ExplicitLaw.QP_OUTSIDE], misses[ExplicitLaw.QP_IN_REGION]
        assert outside >= (100 if variant != "weak" else 20) and inside >= 5
        if variant == "weak":
            assert inside >= 100


def test_hot_start_from_the_optimal_active_set_needs_one_pivot(holed):
    """DAQP's sense flags really seed the working set: started from the optimal active set the
    solve takes at most one iteration where a cold start takes one per active constraint."""
    from vehgym.baselines._law_qp import HotStartQP

    law, thetas = holed
    qp = law.qp
    hq = HotStartQP(qp.H, qp.F, qp.f0, qp.G)
    checked = 0
    for k in range(0, len(thetas) - 180, 20):
        th, other = thetas[k], thetas[k + 180]
        b = qp.W @ th + qp.w0
        z, lam, flag = hq.solve(th, b, np.zeros(0, dtype=np.int64))
        cold = hq.iterations
        act = np.flatnonzero(lam)
        # leave the workspace on another parameter's working set, then seed θ's optimal one
        _, lam_o, _ = hq.solve(other, qp.W @ other + qp.w0, np.zeros(0, dtype=np.int64))
        if act.size < 3 or set(np.flatnonzero(lam_o)) == set(act):
            continue
        assert flag > 0 and cold >= act.size
        z2, _, flag2 = hq.solve(th, b, act)
        assert flag2 > 0 and hq.iterations <= 1
        assert np.max(np.abs(z2 - z)) <= 1e-12
        checked += 1
    assert checked >= 5


def test_a_law_without_regions_answers_by_the_qp_alone(holed):
    """No stored region at all: every answer is the hot-started QP's, exact, counted outside."""
    law0, thetas = holed
    empty = ExplicitLaw(law0.qp, [], n_out=3).fresh()
    for th in thetas[::40]:
        du, j, source = empty.solve(th)
        assert j == -1 and source == ExplicitLaw.QP_OUTSIDE
        assert np.max(np.abs(du - _exact(law0.qp, th)[:3])) <= 1e-9


def _inputs(ctrl, env, seed):
    """Closed loop of ``ctrl``: the MPC input u (float64) after every sample, and the episode."""
    us = []
    inner = ctrl._solve

    def _solve(obs):
        a = inner(obs)
        us.append(np.array(ctrl._u_prev, float))
        return a

    ctrl._solve = _solve
    ep = rollout(env, ctrl, seed=seed)
    return np.array(us), ep


@pytest.mark.parametrize(
    "name, seed, kwargs",
    [
        ("empc", 0, {}),
        ("empc", 1012, {"scenario": "random"}),  # 9 of 375 solves outside every region
        ("empc", 1001, {"scenario": "random", "param_randomization": 0.2, "sensor_noise": 1.0}),
        ("empc-paper", 1001, {"scenario": "random"}),  # no estimator: 13 outside
    ],
)
def test_the_fused_kernel_equals_the_python_path(paper, name, seed, kwargs):
    """One compiled call per sample (_truck_empc_kernel) gives the Python path's closed loop:
    the same float32 actions, the MPC inputs within 1e-12 (the Kalman products are summed in
    another order than numpy's BLAS), the same regions and answer sources, misses included;
    on the paper scenario it equals the implicit offset-free MPC."""
    from vehgym.baselines import make

    runs = {}
    for fused in (True, False):
        ctrl = make(name, "TruckRollover-v0")
        ctrl.FUSED = fused
        u, ep = _inputs(ctrl, gym.make("TruckRollover-v0", **kwargs), seed)
        assert (ctrl._fz is not None) == fused
        runs[fused] = (u, ep, ctrl)
    (uf, epf, cf), (up, epp, cp) = runs[True], runs[False]
    assert uf.shape == up.shape and np.max(np.abs(uf - up)) <= 1e-12
    for j in range(3):
        key = f"action_{j}"
        assert np.array_equal(epf.trajectory[key], epp.trajectory[key]), key
    assert cf.regions == cp.regions and cf.sources == cp.sources
    assert cf.fallbacks == cp.fallbacks and cf.outside == cp.outside
    assert cf.law.stage_counts == cp.law.stage_counts
    assert np.array_equal(cf.law._ist, cp.law._ist)  # the same point-location state
    if seed == 0:  # the list tests answered (the first step: the top list)
        assert cf.law.stage_counts[1] + cf.law.stage_counts[2] > 0
    else:
        assert cf.fallbacks > 0  # the miss path (the QP, then the compiled action) ran
    if name == "empc" and seed == 0:
        _, _, ep_i = paper
        for key in ("y", "ltr", "yaw_rate", "delta_r"):
            assert np.max(np.abs(epf.trajectory[key] - ep_i.trajectory[key])) < 1e-8, key


def test_signal_table_rows_equal_the_per_step_previews():
    """The fused kernel's scenario table (built once per episode, vectorized) holds exactly what
    TruckMPC.qp_arguments computes at each sample (ramped lane change and steer included)."""
    from vehgym.baselines._truck_empc_kernel import signal_table
    from vehgym.envs.truck_scenarios import TruckScenario

    sc = TruckScenario(lane_change_ramp=1.3, steer_ramp=0.37, steer_onset=1.9)
    dt, Ts, Hp = 0.02, 0.04, 38
    ks = np.arange(0, 752, 2)
    tab = signal_table(sc, dt, Ts, Hp, ks, True)
    for row, k in zip(tab, ks, strict=True):
        t = k * dt
        assert row[0] == float(sc.y_ref(t)) and row[1] == float(sc.delta_f(t))
        assert np.array_equal(row[2 : 2 + Hp], sc.y_ref(t + Ts * np.arange(1, Hp + 1)))
        assert np.array_equal(row[2 + Hp :], sc.delta_f(t + Ts * np.arange(Hp)))
    still = signal_table(sc, dt, Ts, Hp, ks[:3], False)
    assert np.array_equal(still[2, 2 : 2 + Hp], np.full(Hp, sc.y_ref(4 * dt)))

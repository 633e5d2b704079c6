"""Polytope machinery, the Gilbert–Tan recursion, and the LateralTracking-v0 terminal sets.

Expected values come from outside the code: closed forms (boxes, scalar systems), the MRPI
definition evaluated directly on sample points, and the spec's independently computed set data
(specs/lateral-tracking.md §8.3: nominal O with input rows has 52 irredundant rows and the
bounding box [0.2, 0.4, 0.0406, 0.144, 0.0241]; with the literal curvature disturbance it is
non-empty only up to 0.00047 1/m).
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from vehgym.baselines.lateral_guarantee import GuaranteeDesign, design_sets, paper_sets
from vehgym.control import (
    Polytope,
    Zonotope,
    admissible_set,
    check_robust_invariance,
    max_robust_invariant_set,
)
from vehgym.models.lateral_params import PAPER_DT, PAPER_SPEED, LateralConstraints, LateralParams

# ------------------------------------------------------------------------------------------
# polytope basics against closed forms
# ------------------------------------------------------------------------------------------


def test_box_chebyshev_volume_vertices_and_redundancy():
    lo, hi = np.array([-1.0, -2.0, 0.0]), np.array([3.0, 2.0, 0.5])
    P = Polytope.box(lo, hi)
    c, r = P.chebyshev()
    assert r == pytest.approx(0.25)  # half the thinnest side
    assert P.volume() == pytest.approx(4.0 * 4.0 * 0.5)
    V = P.vertices()
    assert V.shape == (8, 3)
    assert {tuple(v) for v in np.round(V, 12)} == set(itertools.product(*zip(lo, hi, strict=True)))
    # redundant rows (a looser copy, a combination implied by the box) are removed
    extra = P.add_rows(np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]), np.array([5.0, 5.0]))
    for method in ("highs", "cdd"):
        R = extra.remove_redundancy(method=method)
        assert R.n_facets == 6, method
    # a cutting row is kept; x1 + x2 <= 1 also makes x1 <= 3 and x2 <= 2 redundant
    cut = P.add_rows(np.array([[1.0, 1.0, 0.0]]), np.array([3.0])).remove_redundancy()
    assert cut.n_facets == 7
    cut = P.add_rows(np.array([[1.0, 1.0, 0.0]]), np.array([1.0])).remove_redundancy()
    assert cut.n_facets == 5


def test_pontryagin_minkowski_projection_closed_forms():
    P = Polytope.box([-1.0, -1.0], [1.0, 1.0])
    W = Zonotope.box([-0.25, -0.5], [0.25, 0.5])
    D = P.pontryagin_difference(W)
    assert D.volume() == pytest.approx(1.5 * 1.0)
    S = P.minkowski_sum(W)
    assert S.volume() == pytest.approx(2.5 * 3.0)
    # projection of a 3-D box is the 2-D box of the kept coordinates
    B3 = Polytope.box([-1.0, -2.0, -3.0], [1.0, 2.0, 3.0])
    proj = B3.project([0, 2])
    assert proj.volume() == pytest.approx(2.0 * 6.0)
    # zonotope support = support of its vertex hull
    Z = Zonotope([0.1, -0.2], [[1.0, 0.5], [0.0, 0.3]])
    d = np.array([[0.3, -1.0], [1.0, 2.0]])
    assert np.allclose(Z.support(d), (Z.vertices() @ d.T).max(axis=0))
    assert Polytope.box([-2, -2], [2, 2]).contains_polytope(P)
    assert not P.contains_polytope(Polytope.box([-2, -2], [2, 2]))
    assert Polytope(np.array([[1.0], [-1.0]]), np.array([-1.0, -1.0])).is_empty()


# ------------------------------------------------------------------------------------------
# Gilbert–Tan against analytic cases and the MRPI definition
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("a", [0.8, -0.8])
def test_scalar_decoupled_mrpi_closed_form(a):
    """x+ = diag(a, a/2) x + w, |x_i| <= 1, |w_i| <= w̄_i: O = X iff w̄_i <= 1 - |a_i|, else empty."""
    A = np.diag([a, a / 2])
    X = Polytope.box([-1, -1], [1, 1])
    ok = max_robust_invariant_set(A, X, Zonotope.box([-0.15, -0.5], [0.15, 0.5]))
    assert ok.converged and not ok.empty
    assert ok.set.volume() == pytest.approx(4.0)
    bad = max_robust_invariant_set(A, X, Zonotope.box([-0.25, -0.1], [0.25, 0.1]))
    assert bad.empty


def _in_mrpi_by_definition(x, A, H, h, G, horizon=200):
    """Direct definition: H A^k x + sum_{j<k} |H A^j G|_1 <= h for all k (box disturbance G ξ)."""
    M = np.eye(A.shape[0])
    acc = np.zeros(H.shape[0])
    for _ in range(horizon):
        if np.any(H @ M @ x + acc > h):
            return False
        acc = acc + np.abs(H @ M @ G).sum(axis=1)
        M = A @ M
    return True


def test_coupled_2d_mrpi_matches_definition_on_samples():
    th = 0.6
    A = 0.95 * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    H = np.array([[1.0, 0.3], [-1.0, -0.3], [0.0, 1.0], [0.0, -1.0]])
    h = np.array([1.0, 1.0, 0.8, 0.8])
    G = np.diag([0.02, 0.01])
    res = max_robust_invariant_set(A, Polytope(H, h), Zonotope(np.zeros(2), G))
    assert res.converged and not res.empty and res.k_star > 3  # rotation: not the box itself
    ok, worst = check_robust_invariance(res.set, A, Zonotope(np.zeros(2), G))
    assert ok, worst
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1.5, 1.5, size=(400, 2))
    O = res.set.normalized()
    margin = O.max_violation(pts)
    far = np.abs(margin) > 1e-6
    mine = margin <= 0
    truth = np.array([_in_mrpi_by_definition(x, A, H, h, G) for x in pts])
    assert np.array_equal(mine[far], truth[far])
    assert truth.sum() > 50 and (~truth).sum() > 50


# ------------------------------------------------------------------------------------------
# the paper's sets (spec §8.3)
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lin():
    from vehgym.baselines.lateral_lqr import paper_lqr

    K, P, model = paper_lqr()
    c = LateralConstraints.from_params(LateralParams(), PAPER_SPEED)
    X = Polytope.box(-c.x_max, c.x_max)
    U = Polytope.box([-c.u_max], [c.u_max])
    return model, K, admissible_set(X, K, U)


def test_nominal_lq_mrpi_matches_spec(lin):
    model, K, Y = lin
    res = max_robust_invariant_set(model.A + model.B @ K, Y)
    assert res.converged and not res.empty
    assert res.set.n_facets == 52  # spec §8.3 table, "W = {0}, state + input rows"
    bbox = res.set.support(np.eye(5))
    assert np.allclose(bbox, [0.2, 0.4, 0.0406, 0.144, 0.0241], atol=6e-5)


def test_literal_curvature_disturbance_empties_the_set(lin):
    """Spec §8.3: with W = E_d·[−γ̄, γ̄] (γ in 1/m) O is empty beyond 0.00047 1/m."""
    model, K, Y = lin
    W = Zonotope.segment(model.E[:, 0], 0.0005)
    assert max_robust_invariant_set(model.A + model.B @ K, Y, W).empty


# ------------------------------------------------------------------------------------------
# the guarantee's terminal sets
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=[True, False], ids=["tube", "nominal"])
def sets(request):
    return paper_sets(GuaranteeDesign(tube=request.param))


def test_terminal_set_robustly_invariant_lp(sets):
    assert sets.converged and not sets.empty
    ok, worst = check_robust_invariance(sets.terminal, sets.A_cl, sets.terminal_disturbance)
    assert ok, worst


def test_terminal_set_invariant_by_vertex_map(sets):
    """Independent of the LP check: map every vertex under A_K and every extreme disturbance."""
    V = sets.terminal.vertices()
    assert V.shape[0] > 30
    Wv = sets.terminal_disturbance.vertices()
    nxt = (V @ sets.A_cl.T)[:, None, :] + Wv[None, :, :]
    viol = sets.terminal.max_violation(nxt.reshape(-1, 5))
    assert viol.max() <= 1e-8


def test_terminal_set_inside_state_and_input_constraints(sets):
    """O + x̄γ ⊆ X (tightened by the tube) for every |γ| <= γ_max, and K O ⊆ U."""
    V = sets.terminal.vertices()
    x_lim = sets.stage_y_max[-1]
    for g in (-sets.gamma_max, 0.0, sets.gamma_max):
        Y = (V + sets.xbar * g) @ sets.C_out.T
        fin = np.isfinite(x_lim)
        assert np.all(np.abs(Y[:, fin]) <= x_lim[fin] + 1e-9)
        assert np.all(np.abs(Y[:, :5]) <= sets.y_max[:5] + 1e-12)
    assert np.all(np.abs(V @ sets.K[0]) <= sets.stage_u_max[-1] + 1e-9)
    assert sets.stage_u_max[-1] <= sets.u_max


def test_tube_tightening_grows_with_the_horizon_and_is_positive():
    s = paper_sets(GuaranteeDesign(tube=True))
    assert np.all(s.eps[:4] > 0) and s.eps[4] == 0.0
    fin = np.isfinite(s.y_max)
    margins = s.y_max[fin] - s.stage_y_max[:, fin]
    assert np.all(np.diff(margins, axis=0) >= -1e-15)
    assert np.all(margins[0] >= 0) and np.all(margins[-1] > 0)  # δ has no mismatch at k = 1
    assert np.all(np.diff(s.stage_u_max) <= 1e-15)


def test_stored_sets_match_recomputation_and_key_tracks_the_design():
    stored = paper_sets(GuaranteeDesign(tube=False))
    fresh = design_sets(
        LateralParams(),
        LateralConstraints.from_params(LateralParams(), PAPER_SPEED),
        PAPER_SPEED,
        PAPER_DT,
        GuaranteeDesign(tube=False),
        record_volume=False,
    )
    assert fresh.key == stored.key
    assert fresh.terminal.n_facets == stored.terminal.n_facets
    a = stored.terminal.remove_redundancy(method="cdd")
    b = fresh.terminal.remove_redundancy(method="cdd")
    assert abs(a.volume() - b.volume()) <= 1e-9 * a.volume()
    other = dataclasses.replace(GuaranteeDesign(tube=False), curvature_rate_max=4e-5)
    assert design_sets.__module__  # keys differ when any design field differs
    from vehgym.baselines.lateral_guarantee import _design_key

    c = LateralConstraints.from_params(LateralParams(), PAPER_SPEED)
    assert _design_key(other, LateralParams(), c, PAPER_SPEED, PAPER_DT) != stored.key
    c90 = LateralConstraints.from_params(LateralParams(), 25.0)
    assert _design_key(GuaranteeDesign(tube=False), LateralParams(), c90, 25.0, PAPER_DT) != (
        stored.key
    )

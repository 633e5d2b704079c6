"""Pieces the step kernels were rewritten for speed (issue 11, per-row kernels), each against an
independent reference: the truck's analytic wheel Jacobian against finite differences of its
own right-hand side, and the platoon's road order against numpy's stable argsort; the lateral
kernel's reused scratch and output arrays (issue 11 follow-up) against fresh ones."""

import numpy as np
import pytest

from vehgym.envs._platoon_kernel import _order_along_road
from vehgym.models import truck as tm
from vehgym.models.truck_params import TruckParams

_P = TruckParams().to_array()
_RW = TruckParams().r_w


def _wheel_rates(x, u, d):
    dx, aux, jac = np.empty(12), np.empty(tm.N_AUX), np.empty(4)
    tm._deriv_core(x, u, d, _P, dx, aux, jac, False)
    return dx


def _state(vx, omegas, vy=0.0, r=0.0, phi=0.0):
    x = np.zeros(12)
    x[0], x[1], x[5], x[6] = vx, vy, r, phi
    x[8:12] = omegas
    return x


# (state, input, disturbance): free rolling, braking near lock-up, driven rear wheels spinning
# faster than the truck (κ's |r_w ω| branch), a hard turn on the friction ellipse, and a roll
# that lifts the left wheels (their Jacobian is the bearing friction alone).
CASES = {
    "rolling": (_state(20.0, np.full(4, 20.0 / _RW)), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]),
    "braking": (
        _state(20.0, [20.0 / _RW, 20.0 / _RW, 17.0 / _RW, 15.5 / _RW]),
        [0.0, 6000.0, 9000.0],
        [0.0, 0.0, 0.0, 0.0],
    ),
    "spinning": (
        _state(10.0, [10.0 / _RW, 10.0 / _RW, 10.6 / _RW, 10.9 / _RW]),
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 14.0],
    ),
    "ellipse": (
        _state(22.0, [22.0 / _RW, 22.0 / _RW, 19.0 / _RW, 18.0 / _RW], vy=-1.2, r=0.25),
        [0.02, 4000.0, 4000.0],
        [0.08, 0.0, 0.0, 0.0],
    ),
    "lifted": (
        _state(20.0, np.full(4, 20.0 / _RW), phi=0.3),
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_truck_wheel_jacobian_matches_finite_differences(case):
    """∂ω̇_i/∂ω_i from the shared Magic-Formula slope (with the friction ellipse and the slip
    ratio's branch) equals the central difference of the RHS; asking for it changes nothing
    else the RHS returns."""
    x, u, d = (np.asarray(a, dtype=float) for a in CASES[case])
    dx, aux, jac = np.empty(12), np.empty(tm.N_AUX), np.empty(4)
    tm._deriv_core(x, u, d, _P, dx, aux, jac, True)
    dx0, aux0 = np.empty(12), np.empty(tm.N_AUX)
    tm._deriv_core(x, u, d, _P, dx0, aux0, dx0, False)
    np.testing.assert_array_equal(dx, dx0)
    np.testing.assert_array_equal(aux, aux0)
    if case == "lifted":
        assert aux[0] == 0.0 and aux[2] == 0.0
        p = TruckParams()
        assert jac[0] == jac[2] == pytest.approx(-p.b_w / p.J_w, rel=1e-12)
    if case == "ellipse":  # the case must reach the ellipse on a braked wheel
        fx, fy, fz = aux[6], aux[10], aux[2]
        assert np.hypot(fx, fy) == pytest.approx(TruckParams().mu * fz, rel=1e-9)
    for i in range(4):
        e = 1e-6 * abs(x[8 + i])
        xp, xm = x.copy(), x.copy()
        xp[8 + i] += e
        xm[8 + i] -= e
        fd = (_wheel_rates(xp, u, d)[8 + i] - _wheel_rates(xm, u, d)[8 + i]) / (2 * e)
        assert jac[i] == pytest.approx(fd, rel=2e-5, abs=1e-6), (case, i)


def _outputs_under_scratch_fills(s, cfg, step_rows, actions, probe):
    """Every step's outputs and state of ``actions`` (steps, rows, n_act) from the row table
    ``s``'s current state, once per value the config's scratch is filled with before each step
    (0, NaN, 1e300; the table restored in between).  ``probe(s, step)`` runs around each step
    (``step`` is None before it) and returns a count the caller asserts on (paths exercised).
    Returns (one output list per fill, the probes' total)."""
    saved = {k: v.copy() for k, v in vars(s).items() if isinstance(v, np.ndarray)}
    rows = np.arange(actions.shape[1], dtype=np.int64)
    results, hits = [], 0
    for fill in (0.0, np.nan, 1e300):
        for k, v in saved.items():
            getattr(s, k)[...] = v
        out = []
        for a in actions:
            hits += probe(s, None)
            cfg.scratch[...] = fill
            out += [b.copy() for b in step_rows(s, a, rows, cfg, "test")] + [s.X.copy()]
            hits += probe(s, out)
        results.append(out)
    return results, hits


@pytest.mark.parametrize("integrator", ["etdrk4", "rk4"])
def test_truck_step_kernel_never_reads_its_scratch_before_writing_it(integrator):
    """The serial truck step kernel takes its integrator block, derivative and info extras from
    the config (``TruckStepConfig.scratch``, reused by every call and row): its results are the
    same whatever the scratch held before, NaN included, with brakes switching on and off (the
    exponential integrator's shortened, redone sub-steps) and clipped actions."""
    import gymnasium as gym

    from vehgym.envs.truck_step import step_rows

    n = 12
    venv = gym.make_vec(
        "TruckRollover-v0",
        n,
        vectorization_mode="vector_entry_point",
        scenario="random",
        integrator=integrator,
    )
    venv.reset(seed=3)
    core = venv.unwrapped.core
    s, cfg = core._rows, core._cfg
    actions = np.random.default_rng(9).uniform(-1.0, 1.0, (60, n, 3))
    actions[:, ::3] *= 1.5  # some clipped

    def braked(s, step):
        return 0 if step is None else int(np.sum(s.U[:, 1:] > 0.0))

    results, n_braked = _outputs_under_scratch_fills(s, cfg, step_rows, actions, braked)
    assert n_braked > 0
    assert all(np.isfinite(b).all() for b in results[0])  # no NaN leaked in the first place
    for other in results[1:]:
        for a, b in zip(results[0], other, strict=True):
            np.testing.assert_array_equal(a, b)
    venv.close()


def test_truck_single_env_step_outputs_are_not_overwritten_by_the_next_step():
    """The single truck env reuses its kernel's info / reward / flag arrays between steps; what
    a step returned (observation, reward, flags, info dict) must not change as the env steps
    on, up to a termination."""
    import gymnasium as gym

    env = gym.make("TruckRollover-v0", scenario="random")
    env.reset(seed=1)
    obs, rew, term, trunc, info = env.step(np.array([0.7, 0.2, 0.0], dtype=np.float32))
    kept = (obs.copy(), rew, term, trunc, dict(info))
    ended = False
    for _ in range(400):
        *_, t1, t2, _i = env.step(np.array([1.0, 1.0, 0.0], dtype=np.float32))
        if t1 or t2:
            ended = True
            break
    assert ended  # the later steps wrote other flags into the reused arrays
    np.testing.assert_array_equal(obs, kept[0])
    assert (rew, term, trunc) == kept[1:4] and not (term or trunc)
    assert info == kept[4] and all(type(v) is float for v in info.values())


def test_platoon_road_order_is_numpys_stable_argsort():
    """The insertion sort equals ``np.argsort(-x, kind="mergesort")``: random positions, ties
    (kept in index order), ±0, ±inf and NaN (last), 1 to 33 vehicles."""
    rng = np.random.default_rng(0)
    for t in range(400):
        n = int(rng.integers(1, 34))
        x = np.zeros((n, 7))
        kind = t % 4
        if kind == 0:
            x[:, 0] = rng.normal(size=n)
        elif kind == 1:
            x[:, 0] = rng.integers(0, 3, n).astype(float)
        elif kind == 2:  # a platoon in road order with jitter
            x[:, 0] = -10.0 * np.arange(n) + rng.normal(0, 3, n)
        else:
            x[:, 0] = rng.choice([0.0, -0.0, 1.0, np.nan, np.inf, -np.inf], n)
        want = np.argsort(-x[:, 0], kind="mergesort")
        np.testing.assert_array_equal(_order_along_road(x), want)


def test_lateral_magic_formula_skips_the_inner_atan_only_where_it_drops_out():
    """At E = 0 the compiled axle force takes the short form; it equals the full formula
    −D sin(C atan(Bα − E(Bα − atan Bα))) evaluated in Python, bit for bit, and at E ≠ 0 the
    full one is still used."""
    import math

    from vehgym.models.lateral import _mf

    B, C, D = 8.5, 1.3, 7000.0
    for E in (0.0, -1.5, 0.6):
        for alpha in np.concatenate([np.linspace(-0.6, 0.6, 241), [0.0, -0.0, 1e-300]]):
            ba = B * float(alpha)
            want = -D * math.sin(C * math.atan(ba - E * (ba - math.atan(ba))))
            assert _mf(float(alpha), B, C, E, D) == want, (E, alpha)


def _lateral_batch(n):
    import gymnasium as gym

    venv = gym.make_vec(
        "LateralTracking-v0", n, vectorization_mode="vector_entry_point", scenario="random"
    )
    venv.reset(seed=3)
    rng = np.random.default_rng(5)
    for _ in range(40):  # away from the start, some rows near their curvature breakpoints
        venv.step(rng.uniform(-1.0, 1.0, (n, 1)))
    return venv


def test_lateral_step_kernel_never_reads_its_scratch_before_writing_it():
    """The serial step kernel takes its plant / observation scratch from the config
    (``LateralStepConfig.scratch``, reused by every call): its results are the same whatever
    the scratch held before, NaN included, so no row sees another row's or call's leftovers."""
    from vehgym.envs.lateral_step import step_rows

    n = 12
    venv = _lateral_batch(n)
    core = venv.unwrapped.core
    s, cfg = core._rows, core._cfg
    actions = np.random.default_rng(9).uniform(-0.3, 0.3, (60, n, 1))
    actions[:, ::3] *= 5.0  # some clipped
    seg_before: list = []

    def crossed(s, step):  # 60 steps: some rows cross a curvature breakpoint (split sub-step)
        seg = [np.searchsorted(s.road(i)[0], s.X[i, 5], "right") for i in range(n)]
        if step is None:
            seg_before[:] = seg
            return 0
        return sum(x != y for x, y in zip(seg_before, seg, strict=True))

    results, n_crossed = _outputs_under_scratch_fills(s, cfg, step_rows, actions, crossed)
    assert n_crossed >= 3  # the breakpoint path (its saved state x0) was exercised
    for other in results[1:]:
        for a, b in zip(results[0], other, strict=True):
            np.testing.assert_array_equal(a, b)


def test_lateral_single_env_step_outputs_are_not_overwritten_by_the_next_step():
    """The single env reuses its kernel's info / reward / flag arrays between steps; what a step
    returned (observation, reward, flags, info dict) must not change when the env steps on."""
    import gymnasium as gym

    env = gym.make("LateralTracking-v0", scenario="random")
    env.reset(seed=1)
    obs, rew, term, trunc, info = env.step(np.array([0.7], dtype=np.float32))
    kept = (obs.copy(), rew, term, trunc, dict(info))
    for a in (-1.0, 0.3, 2.0):
        env.step(np.array([a], dtype=np.float32))
    np.testing.assert_array_equal(obs, kept[0])
    assert (rew, term, trunc) == kept[1:4]
    assert info == kept[4] and all(type(v) is float for v in info.values())


def test_refcount_option_only_where_numba_knows_it():
    """``NO_REFCOUNT`` passes numba's private ``_nrt`` only where the CPU target options know
    it, so a numba without it still compiles the kernels (with reference counting)."""
    from numba.core.cpu import CPUTargetOptions

    from vehgym.models._jit import NO_REFCOUNT, refcount_off_options

    class WithoutNrt:
        pass

    assert refcount_off_options(WithoutNrt) == {}
    assert refcount_off_options(CPUTargetOptions) == {"_nrt": False}
    assert NO_REFCOUNT == {"_nrt": False}  # this numba has it: the kernels run without refcounts

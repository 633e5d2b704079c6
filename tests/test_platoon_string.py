"""String stability on Platoon-v0 (specs/platoon-string.md §2.3, §3): Example 19.2 reproduced
with Table 19.2's gains, the error-propagation transfer functions, the spacing policies, and a
hard-braking leader."""

import gymnasium as gym
import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

import vehgym  # noqa: F401
from vehgym import baselines
from vehgym.baselines.platoon_string import (
    SHLADOVER_GAINS,
    PDSpacingController,
    ShladoverController,
    shladover_gains,
)


def _run(ctrl, scenario="string", **kw):
    env = gym.make("Platoon-v0", scenario=scenario, **kw)
    obs, _ = env.reset(seed=0)
    ctrl.reset(env)
    u = env.unwrapped
    keys = [f"spacing_error_{k}" for k in range(1, u.n_vehicles)]
    errs, infos = [], []
    term = trunc = False
    while not (term or trunc):
        a, _ = ctrl.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        errs.append([info[k] for k in keys])
        infos.append(info)
    return np.array(errs), infos, term


@pytest.fixture(scope="module")
def runs():
    return {
        "base": _run(ShladoverController("base"), tau=0.1),
        "alt": _run(ShladoverController("alt"), tau=0.5),
        "base_tau05": _run(ShladoverController("base"), tau=0.5),
        "pd": _run(PDSpacingController(), tau=0.1),
    }


def _peaks(run):
    return np.abs(run[0]).max(axis=0)


def test_table_19_2_base_gains_tau01_below_0p3_and_shrinking(runs):
    peaks = _peaks(runs["base"])
    # spec §2.3.6 [DERIVED]: 0.269 / 0.243 / 0.219 / 0.200 / 0.185 m; text: "less than 0.3 m"
    assert np.all(peaks < 0.3)
    assert np.all(np.diff(peaks) < 0)
    np.testing.assert_allclose(peaks, [0.269, 0.243, 0.219, 0.200, 0.185], atol=0.003)
    assert not runs["base"][2]
    # the errors die out by 10 s (Fig. 19.9e)
    assert np.max(np.abs(runs["base"][0][-1])) < 0.01


def test_table_19_2_alternative_gains_tau05_at_most_0p056(runs):
    peaks = _peaks(runs["alt"])
    np.testing.assert_allclose(peaks, [0.056, 0.050, 0.040, 0.034, 0.030], atol=0.003)
    assert peaks.max() <= 0.057 and np.all(np.diff(peaks) < 0)


def _exact_linear_peaks(tau, gains, t_end=10.0):
    """Independent reference: the textbook's linear 5-vehicle model (spec §2.3.6), solve_ivp."""
    cx, cve, cv, ca, caf = gains

    def lead(t):
        return 0.5 * min(t, 2.0) ** 2 + 2.0 * max(t - 2.0, 0.0), min(t, 2.0), float(t < 2.0)

    def f(t, s):
        xl, vl, al = lead(t)
        s = s.reshape(5, 3)
        d = np.empty((5, 3))
        for i in range(5):
            xp, vp, ap = (xl, vl, al) if i == 0 else s[i - 1]
            x, v, a = s[i]
            u = cx * (xp - x) + cv * (vl - v) + cve * (vp - v) + ca * (ap - a) + caf * (al - a)
            d[i] = (v, a, (u - a) / tau)
        return d.ravel()

    t = np.linspace(0, t_end, 5001)
    sol = solve_ivp(f, (0, t_end), np.zeros(15), t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.01)
    x = sol.y.reshape(5, 3, -1)[:, 0]
    xl = np.array([lead(tt)[0] for tt in t])
    pred = np.vstack([xl[None], x[:4]])
    return np.abs(pred - x).max(axis=1)


def test_base_gains_with_tau05_grow_along_the_string(runs):
    peaks = _peaks(runs["base_tau05"])
    assert np.all(np.diff(peaks) > 0)
    exact = _exact_linear_peaks(0.5, SHLADOVER_GAINS["base"])
    # spec §2.3.6 reports 0.38, 0.41, 0.43, 0.47, 0.64 m from a 1 ms Euler run; the exact
    # continuous solution gives 0.382, 0.413, 0.431, 0.472, 0.710 m.  The string is unstable, so
    # the tail amplifies small differences: the env's 10 ms sampling adds phase lag there.
    np.testing.assert_allclose(exact[:4], [0.38, 0.41, 0.43, 0.47], atol=0.006)
    np.testing.assert_allclose(peaks[:3], exact[:3], rtol=0.02)
    assert peaks[-1] > 0.6
    # still oscillating at t = 10 s
    assert np.max(np.abs(runs["base_tau05"][0][-1])) > 0.05


def _hinf(num, den):
    w = np.logspace(-3, 2, 200001)
    _, h = signal.freqs(num, den, worN=w)
    k = np.argmax(np.abs(h))
    return float(np.abs(h[k])), float(w[k])


def test_error_propagation_transfer_function_norms():
    """Spec §2.3.7: G = (CA s² + CVE s + CX)/(τ s³ + (1+CA+CAF) s² + (CVE+CV) s + CX)."""

    def G(tau, g):
        cx, cve, cv, ca, caf = g
        return list(np.trim_zeros([ca, cve, cx], "f")), [tau, 1 + ca + caf, cve + cv, cx]

    norm, w = _hinf(*G(0.5, SHLADOVER_GAINS["base"]))
    assert norm == pytest.approx(1.83, abs=0.01) and w == pytest.approx(2.29, abs=0.02)
    for tau, key in ((0.1, "base"), (0.5, "alt")):
        norm, _ = _hinf(*G(tau, SHLADOVER_GAINS[key]))
        assert norm == pytest.approx(1.0, abs=1e-3)
        # nonnegative impulse response (Swaroop-Hedrick criterion g(t) >= 0, spec §3.2)
        _, g = signal.impulse(G(tau, SHLADOVER_GAINS[key]), T=np.linspace(0, 20, 4001))
        assert g.min() > -1e-3
    # constant-spacing PD without communication (spec §3.2): |G| > 1 below sqrt(2 kp)
    kp, kd = PDSpacingController().kp, PDSpacingController().kd
    norm, w = _hinf([kd, kp], [0.1, 1.0, kd, kp])
    assert norm > 1.05 and 0 < w < np.sqrt(2 * kp)
    # spec §3.2 example: kp = kd = 1 (ideal actuation) -> 1.468 at 0.856 rad/s
    norm, w = _hinf([1.0, 1.0], [1.0, 1.0, 1.0])
    assert norm == pytest.approx(1.468, abs=0.002) and w == pytest.approx(0.856, abs=0.005)


def test_auto_gains_are_table_19_2_columns_and_place_the_poles():
    assert shladover_gains(0.1) == pytest.approx(SHLADOVER_GAINS["base"])
    assert shladover_gains(0.5) == pytest.approx(SHLADOVER_GAINS["alt"])
    for tau in (0.1, 0.25, 0.5):
        cx, cve, cv, ca, caf = shladover_gains(tau)
        poles = np.sort(np.roots([tau, 1 + ca + caf, cve + cv, cx]).real)
        np.testing.assert_allclose(poles, [-4, -3, -3], atol=1e-4)
    env = gym.make("Platoon-v0", tau=0.5)
    env.reset(seed=0)
    assert baselines.make("shladover", env).gains == pytest.approx(SHLADOVER_GAINS["alt"])


def test_pd_constant_spacing_errors_grow_along_the_string(runs):
    peaks = _peaks(runs["pd"])
    assert np.all(np.diff(peaks) > 0)
    assert peaks[-1] > 1.5 * peaks[0]


def test_time_gap_policy_is_string_stable_without_communication():
    errs, _, term = _run(baselines.make("time-gap", "Platoon-v0"), "string-timegap")
    peaks = np.abs(errs).max(axis=0)
    assert not term and np.all(np.diff(peaks) < 0)


@pytest.fixture(scope="module")
def braking():
    out = {}
    for name, scen in (("mpc", "brake"), ("time-gap", "brake-timegap"), ("pd-spacing", "brake")):
        out[name] = _run(baselines.make(name, "Platoon-v0"), scen)
    return out


def test_hard_braking_to_standstill_n10(braking):
    for name in ("mpc", "time-gap"):
        errs, infos, term = braking[name]
        assert not term, name
        assert infos[-1]["collision"] == 0.0 and infos[-1]["min_gap_episode"] > 0.25, name
        assert (
            len(infos[0])
            and sum(1 for k in infos[0] if k.startswith("spacing_error_") and k[-1].isdigit()) == 9
        )
        # everyone ends (nearly) at rest behind the stopped leader (time-gap creeps at λ = 0.5 1/s)
        assert max(infos[-1][f"speed_{i}"] for i in range(10)) < 1.0, name
    # constant-spacing PD without communication: the string amplifies the braking and the
    # followers collide (reported in the README); the env terminates on the collision
    _, infos, term = braking["pd-spacing"]
    assert term and infos[-1]["collision"] == 1.0


def test_textbook_figure_is_written_with_its_peaks(tmp_path):
    from vehgym.plots.platoon import STRING_CASES, string_figures

    res = string_figures(tmp_path, cases=STRING_CASES[:1])
    name = STRING_CASES[0][0]
    assert (tmp_path / name).stat().st_size > 20_000
    np.testing.assert_allclose(
        res[name]["spacing_peak"], [0.269, 0.243, 0.219, 0.200, 0.185], atol=0.003
    )
    # spec §2.3.6: velocity-difference peaks 0.254, 0.173, 0.140, 0.120, 0.105 m/s
    np.testing.assert_allclose(
        res[name]["dv_peak"], [0.254, 0.173, 0.140, 0.120, 0.105], atol=0.004
    )

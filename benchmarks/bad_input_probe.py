#!/usr/bin/env python
"""Probe vehgym with classes of bad input and count the ones answered clearly.

Each case is a call that must fail with the documented exception type (``ValueError`` for a bad
value, ``RuntimeError`` for a call out of order, ``SystemExit(2)`` for a CLI) and a message
naming what is wrong (a token such as the argument's name).  A case is **clear** when both
hold; anything else (another exception type, a silent success, a message without the token)
is printed.  The cases are built from the envs' documented range tables (``Bound``), so a new
range is probed automatically.  tests/test_bad_input.py runs every case; this script prints the
table of docs/bad-input.md::

    python benchmarks/bad_input_probe.py            # table + any unclear case
    python benchmarks/bad_input_probe.py --markdown # the table only
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


@dataclass(frozen=True)
class Case:
    """One bad input: ``call()`` must raise ``expected`` with ``token`` in its message."""

    kind: str  # the class of bad input (a row of the table)
    what: str  # this case, for the report
    call: Callable[[], object]
    expected: type[BaseException]
    token: str


#: What the user gets, per class (the table's third column).
ANSWERS = {
    "number of the wrong type": "`ValueError` naming the argument: must be a real number / an int, got str '15'",
    "non-finite number": "`ValueError` naming the argument: must be finite",
    "number outside its documented range": "`ValueError` naming the argument and the range with its unit",
    "unknown argument or key": "`ValueError` listing the unknown keys and the valid ones",
    "unknown name (scenario, surface, model, ...)": "`ValueError` listing the valid names",
    "scenario field": "`ValueError` naming the scenario field and its range (`SCENARIO_BOUNDS`)",
    "physical parameter override": "`ValueError` naming `params.<field>` and its range (`PARAM_BOUNDS`), or the consistency rule",
    "override that would not reach the plant": "`ValueError` saying where the value comes from (truck `params.mu`: the scenario)",
    "integrator settings that cannot be integrated": "`ValueError` with the bound (truck `max_substep`) or the needed `n_substeps`",
    "bad action": "`ValueError` naming the env: wrong shape (exact shape required) or the non-finite entries",
    "call out of order": "`RuntimeError` saying which call must come first",
    "controller fed a bad observation": "`ValueError` naming the controller, the env and the bad entries by name",
    "controller misuse": "`ValueError` / `RuntimeError` naming what was expected",
    "evaluate.py bad argument": "one `evaluate.py: error:` line, exit code 2, before any episode",
    "train.py bad argument": "one `train.py: error:` line naming the argument, exit code 2, before training",
}


def _make(env_id: str, **kw):
    import gymnasium as gym

    import vehgym  # noqa: F401

    return lambda: gym.make(env_id, **kw)


def _bad_types(integer: bool) -> list:
    bad: list = ["1", [1.0], True, None, 1 + 2j]
    if integer:
        bad.append(5.0)
    return bad


def _range_violations(low, high, low_open, high_open) -> Iterator[float]:
    if low is not None:
        yield low if low_open else low - max(1.0, abs(low)) * 0.5
    if high is not None:
        yield high if high_open else high + max(1.0, abs(high)) * 0.5


# Numeric constructor arguments: name -> (low, high, low_open, high_open, integer).
TRUCK_NUMBERS = {
    "dt": (0.001, 0.2, False, False, False),
    "preview_horizon": (0.0, 5.0, True, False, False),
    "preview_points": (1, 50, False, False, True),
    "delta_r_max_deg": (0.0, 30.0, True, False, False),
    "brake_torque_max": (0.0, 1e5, False, False, False),
    "param_randomization": (0.0, 0.5, False, True, False),
    "rollover_lift_time": (0.0, 15.0, False, False, False),
    "max_lateral_error": (0.0, 100.0, True, False, False),
    "max_substep": (1e-4, 4e-3, False, False, False),  # the default etdrk4's range (rk4: 1e-3)
}
WHEEL_NUMBERS = {
    "dt": (1e-3, 0.1, False, False, False),
    "n_substeps": (1, 1000, False, False, True),
    "u_stop": (0.5, 10.0, False, False, False),
    "slip_weight": (0.0, 1e6, False, False, False),
    "distance_weight": (0.0, 1e6, False, False, False),
    "slip_scale": (0.0, 1.0, True, False, False),
    "v0": (2.0, 50.0, True, False, False),
    "target_slip": (0.0, 1.0, True, True, False),
}


def cases() -> list[Case]:
    """Every probe case (cheap: constructors, one step, parse_args)."""
    out: list[Case] = []
    add = out.append
    envs = {"TruckRollover-v0": TRUCK_NUMBERS, "WheelSlip-v0": WHEEL_NUMBERS}
    for env_id, numbers in envs.items():
        for name, (lo, hi, lo_open, hi_open, integer) in numbers.items():
            for v in _bad_types(integer):
                if v is None and name in ("v0", "target_slip", "max_substep", "n_substeps"):
                    continue  # None is the documented "no override" / "the integrator's default"
                add(
                    Case(
                        "number of the wrong type",
                        f"{env_id} {name}={v!r}",
                        _make(env_id, **{name: v}),
                        ValueError,
                        name,
                    )
                )
            for v in (math.nan, math.inf, -math.inf):
                add(
                    Case(
                        "non-finite number",
                        f"{env_id} {name}={v!r}",
                        _make(env_id, **{name: v}),
                        ValueError,
                        name,
                    )
                )
            for v in _range_violations(lo, hi, lo_open, hi_open):
                v = int(v) if integer else v
                add(
                    Case(
                        "number outside its documented range",
                        f"{env_id} {name}={v!r}",
                        _make(env_id, **{name: v}),
                        ValueError,
                        name,
                    )
                )
        add(
            Case(
                "unknown argument or key",
                f"{env_id} bogus=1",
                _make(env_id, bogus=1),
                ValueError,
                "bogus",
            )
        )
        for what in ("params", "nominal_params"):
            add(
                Case(
                    "unknown argument or key",
                    f"{env_id} {what}={{'bogus': 1}}",
                    _make(env_id, **{what: {"bogus": 1.0}}),
                    ValueError,
                    "bogus",
                )
            )
            add(
                Case(
                    "unknown argument or key",
                    f"{env_id} {what}=42",
                    _make(env_id, **{what: 42}),
                    ValueError,
                    what,
                )
            )

        def reset_opt(env_id=env_id):
            e = _make(env_id)()
            e.reset(seed=0, options={"bogus": 1})

        add(
            Case(
                "unknown argument or key",
                f"{env_id} reset(options={{'bogus': 1}})",
                reset_opt,
                ValueError,
                "bogus",
            )
        )
        for bad in ("moon", 3, None):
            add(
                Case(
                    "unknown name (scenario, surface, model, ...)",
                    f"{env_id} scenario={bad!r}",
                    _make(env_id, scenario=bad),
                    ValueError,
                    "scenario",
                )
            )
        add(
            Case(
                "unknown name (scenario, surface, model, ...)",
                f"{env_id} render_mode='video'",
                _make(env_id, render_mode="video"),
                ValueError,
                "render_mode",
            )
        )
    add(
        Case(
            "unknown argument or key",
            "TruckRollover-v0 cost={'bogus': 1}",
            _make("TruckRollover-v0", cost={"bogus": 1.0}),
            ValueError,
            "bogus",
        )
    )
    for kw, token in (
        ({"surface": "ice"}, "ice"),
        ({"nominal_surface": "lava"}, "lava"),
        ({"model": "bus"}, "bus"),
        ({"actuator": "hydraulic"}, "hydraulic"),
        ({"actuator": 3}, "actuator"),
        ({"integrator": "euler"}, "integrator"),
    ):
        add(
            Case(
                "unknown name (scenario, surface, model, ...)",
                f"WheelSlip-v0 {kw}",
                _make("WheelSlip-v0", **kw),
                ValueError,
                token,
            )
        )

    out += _scenario_cases()
    out += _param_cases()
    out += _action_and_order_cases()
    out += _controller_cases()
    out += _cli_cases()
    return out


def _scenario_cases() -> list[Case]:
    from vehgym.envs.truck_scenarios import SCENARIO_BOUNDS as TB
    from vehgym.envs.truck_scenarios import TruckScenario
    from vehgym.envs.wheel_slip_scenarios import SCENARIO_BOUNDS as WB
    from vehgym.envs.wheel_slip_scenarios import WheelSlipScenario

    out = []
    for cls, bounds in ((TruckScenario, TB), (WheelSlipScenario, WB)):
        for name, b in bounds.items():
            bad = [
                "7",
                math.nan,
                -math.inf,
                *_range_violations(b.low, b.high, b.low_open, b.high_open),
            ]
            if not b.allow_inf:
                bad.append(math.inf)
            for v in bad:
                out.append(
                    Case(
                        "scenario field",
                        f"{cls.__name__}({name}={v!r})",
                        lambda cls=cls, name=name, v=v: cls(**{name: v}),
                        ValueError,
                        name,
                    )
                )
    # onsets after the end, bad road descriptions
    out.append(
        Case(
            "scenario field",
            "TruckScenario(wind_onset=20, duration=15)",
            lambda: TruckScenario(wind_onset=20.0),
            ValueError,
            "wind_onset",
        )
    )
    for kw, token in (
        ({"surfaces": ("tarmac",)}, "tarmac"),
        ({"surfaces": ()}, "surface"),
        ({"surfaces": ("snow", "dry-asphalt"), "switch_distances": ()}, "switch"),
        ({"surfaces": ("snow", "dry-asphalt"), "switch_distances": ("5",)}, "switch_distances"),
        (
            {"surfaces": ("snow", "dry-asphalt"), "switch_distances": (math.nan,)},
            "switch_distances",
        ),
        ({"switch_distances": 5.0}, "switch_distances"),
    ):
        out.append(
            Case(
                "scenario field",
                f"WheelSlipScenario({kw})",
                lambda kw=kw: WheelSlipScenario(**kw),
                ValueError,
                token,
            )
        )
    # the reproductions: a meaningless speed, a 373 GiB horizon
    for kw in ({"v0": 1e6}, {"v0": 100.0}, {"duration": 1e9}, {"wind_speed": 1e5}):
        out.append(
            Case(
                "scenario field",
                f"TruckScenario({kw})",
                lambda kw=kw: TruckScenario(**kw),
                ValueError,
                next(iter(kw)),
            )
        )
    return out


def _param_cases() -> list[Case]:
    from vehgym.envs.truck_rollover import PARAM_BOUNDS
    from vehgym.envs.wheel_slip import (
        ACTUATOR_BOUNDS,
        HALF_CAR_PARAM_BOUNDS,
        QUARTER_CAR_PARAM_BOUNDS,
    )

    out = []
    for name, b in PARAM_BOUNDS.items():
        what = "params" if name != "mu" else "nominal_params"
        for v in _range_violations(b.low, b.high, b.low_open, b.high_open):
            out.append(
                Case(
                    "physical parameter override",
                    f"TruckRollover-v0 {what}={{{name!r}: {v:g}}}",
                    _make("TruckRollover-v0", **{what: {name: v}}),
                    ValueError,
                    name,
                )
            )
        out.append(
            Case(
                "number of the wrong type",
                f"TruckRollover-v0 {what}={{{name!r}: '1'}}",
                _make("TruckRollover-v0", **{what: {name: "1"}}),
                ValueError,
                name,
            )
        )
    for model, bounds in (
        ("quarter-car", QUARTER_CAR_PARAM_BOUNDS),
        ("half-car", HALF_CAR_PARAM_BOUNDS),
    ):
        for name, b in bounds.items():
            for v in _range_violations(b.low, b.high, b.low_open, b.high_open):
                out.append(
                    Case(
                        "physical parameter override",
                        f"WheelSlip-v0 {model} params={{{name!r}: {v:g}}}",
                        _make("WheelSlip-v0", model=model, params={name: v}),
                        ValueError,
                        name,
                    )
                )
    from vehgym.models.wheel_slip import BrakeActuatorParams

    for name, b in ACTUATOR_BOUNDS.items():
        for v in _range_violations(b.low, b.high, b.low_open, b.high_open):
            out.append(
                Case(
                    "physical parameter override",
                    f"WheelSlip-v0 actuator {name}={v:g}",
                    lambda name=name, v=v: _make(
                        "WheelSlip-v0", actuator=BrakeActuatorParams(**{name: v})
                    )(),
                    ValueError,
                    name,
                )
            )
    out += [
        Case(
            "physical parameter override",
            "TruckRollover-v0 params={'J_w': 1e-9}",
            _make("TruckRollover-v0", params={"J_w": 1e-9}),
            ValueError,
            "J_w",
        ),
        Case(
            "physical parameter override",
            "TruckRollover-v0 params={'m_s': 30000} (> m)",
            _make("TruckRollover-v0", params={"m_s": 30000.0}),
            ValueError,
            "mass",
        ),
        Case(
            "physical parameter override",
            "WheelSlip-v0 half-car h=1.0 (wheel lift)",
            _make("WheelSlip-v0", model="half-car", params={"h": 1.0}),
            ValueError,
            "h",
        ),
        Case(
            "override that would not reach the plant",
            "TruckRollover-v0 params={'mu': 0.3}",
            _make("TruckRollover-v0", params={"mu": 0.3}),
            ValueError,
            "scenario",
        ),
        Case(
            "integrator settings that cannot be integrated",
            "TruckRollover-v0 max_substep=1e-8",
            _make("TruckRollover-v0", max_substep=1e-8),
            ValueError,
            "max_substep",
        ),
        Case(
            "integrator settings that cannot be integrated",
            "WheelSlip-v0 integrator='rk4' n_substeps=1",
            _make("WheelSlip-v0", integrator="rk4", n_substeps=1),
            ValueError,
            "n_substeps >=",
        ),
        Case(
            "integrator settings that cannot be integrated",
            "WheelSlip-v0 integrator='rk4' params={'I_w': 0.3}",
            _make("WheelSlip-v0", integrator="rk4", params={"I_w": 0.3}),
            ValueError,
            "n_substeps >=",
        ),
        Case(
            "integrator settings that cannot be integrated",
            "WheelSlip-v0 integrator='rk4' half-car n_substeps=5",
            _make("WheelSlip-v0", integrator="rk4", model="half-car", n_substeps=5),
            ValueError,
            "n_substeps >=",
        ),
    ]
    return out


def _action_and_order_cases() -> list[Case]:
    out = []
    for env_id, n in (("TruckRollover-v0", 3), ("WheelSlip-v0", 1)):
        bad_actions = [
            ("NaN entry", np.r_[np.nan, np.zeros(n - 1)], "non-finite"),
            ("inf entry", np.r_[np.zeros(n - 1), np.inf], "non-finite"),
            ("shape (1, n)", np.zeros((1, n)), "shape"),
            ("shape (n, 1)", np.zeros((n, 1)), "shape"),
            ("scalar", 0.0, "shape"),
            ("too long", np.zeros(n + 1), "shape"),
            ("string", "go", "numeric"),
            ("None", None, "shape"),
        ]
        for what, a, token in bad_actions:

            def step(env_id=env_id, a=a):
                e = _make(env_id)()
                e.reset(seed=0)
                e.step(a)

            out.append(Case("bad action", f"{env_id} step({what})", step, ValueError, token))

        def before_reset(env_id=env_id, n=n):
            _make(env_id)().unwrapped.step(np.zeros(n))

        def after_end(env_id=env_id, n=n):
            from vehgym.envs.truck_scenarios import TruckScenario
            from vehgym.envs.wheel_slip_scenarios import WheelSlipScenario

            sc = (
                TruckScenario(duration=0.1, lane_change_time=0.0, wind_onset=0.0, steer_onset=0.0)
                if n == 3
                else WheelSlipScenario(duration=0.05)
            )
            e = _make(env_id, scenario=sc)().unwrapped
            e.reset(seed=0)
            done = False
            while not done:
                _, _, te, tr, _ = e.step(np.zeros(n))
                done = te or tr
            e.step(np.zeros(n))

        def render_before_reset(env_id=env_id):
            _make(env_id, render_mode="rgb_array")().unwrapped.render()

        out += [
            Case(
                "call out of order",
                f"{env_id} step() before reset()",
                before_reset,
                RuntimeError,
                "reset",
            ),
            Case(
                "call out of order",
                f"{env_id} step() after the episode ended",
                after_end,
                RuntimeError,
                "reset",
            ),
            Case(
                "call out of order",
                f"{env_id} render() before reset()",
                render_before_reset,
                RuntimeError,
                "reset",
            ),
        ]
    return out


_BOUND: dict = {}


def _controller_cases() -> list[Case]:
    from vehgym import baselines

    out = []
    for env_id in ("TruckRollover-v0", "WheelSlip-v0"):
        other = "WheelSlip-v0" if env_id == "TruckRollover-v0" else "TruckRollover-v0"
        for name in baselines.available(env_id):

            def bound(env_id=env_id, name=name):
                # One bound controller per (env, name): a refused predict leaves it unchanged.
                key = (env_id, name)
                if key not in _BOUND:
                    env = _make(env_id)()
                    obs, _ = env.reset(seed=0)
                    _BOUND[key] = (env, baselines.make(name, env), obs)
                return _BOUND[key]

            def nan_obs(bound=bound):
                env, c, obs = bound()
                obs = obs.copy()
                obs[0] = np.nan
                c.predict(obs)

            def inf_obs(bound=bound):
                env, c, obs = bound()
                obs = obs.copy()
                obs[-1] = np.inf
                c.predict(obs)

            def short_obs(bound=bound):
                env, c, obs = bound()
                c.predict(obs[:-1])

            def batch_obs(bound=bound):
                env, c, obs = bound()
                c.predict(obs[None, :])

            def str_obs(bound=bound):
                env, c, obs = bound()
                c.predict("obs")

            for what, f, token in (
                ("NaN entry", nan_obs, "non-finite"),
                ("inf entry", inf_obs, "non-finite"),
                ("too short", short_obs, "shape"),
                ("a batch of one", batch_obs, "shape"),
                ("a string", str_obs, "numeric"),
            ):
                out.append(
                    Case(
                        "controller fed a bad observation",
                        f"{env_id} {name}: {what}",
                        f,
                        ValueError,
                        token,
                    )
                )

            def predict_before_reset(env_id=env_id, name=name):
                c = baselines.make(name, env_id)
                c.predict(np.zeros(_make(env_id)().observation_space.shape))

            def wrong_env(env_id=env_id, other=other, name=name):
                c = baselines.make(name, env_id)
                e = _make(other)()
                e.reset(seed=0)
                c.reset(e)

            def make_none(name=name):
                baselines.make(name, None)

            out += [
                Case(
                    "controller misuse",
                    f"{env_id} {name}: predict() before reset()",
                    predict_before_reset,
                    RuntimeError,
                    "reset",
                ),
                Case(
                    "controller misuse",
                    f"{env_id} {name}: reset(an {other} env)",
                    wrong_env,
                    ValueError,
                    env_id,
                ),
                Case(
                    "controller misuse",
                    f"make({name!r}, None)",
                    make_none,
                    ValueError,
                    "Gymnasium env",
                ),
            ]
    from vehgym.envs.truck_rollover import TruckRolloverEnv

    def mpc_bound_before_reset():
        env = _make("TruckRollover-v0")()
        c = baselines.make("mpc", env)
        obs, _ = env.reset(seed=0)
        c.predict(obs)

    def raw_env_unknown_name():
        baselines.make("magic", TruckRolloverEnv())

    def unknown_env_id():
        baselines.make("mpc", "Nope-v0")

    def empc_other_design():
        env = _make("TruckRollover-v0", nominal_params={"m": 15000.0})()
        env.reset(seed=0)
        baselines.make("empc", env)

    out += [
        Case(
            "controller misuse",
            "mpc bound before env.reset()",
            mpc_bound_before_reset,
            RuntimeError,
            "after env.reset()",
        ),
        Case(
            "controller misuse",
            "make('magic', TruckRolloverEnv())",
            raw_env_unknown_name,
            ValueError,
            "TruckRollover-v0",
        ),
        Case("controller misuse", "make('mpc', 'Nope-v0')", unknown_env_id, ValueError, "Nope-v0"),
        Case(
            "controller misuse",
            "empc with other nominal_params",
            empc_other_design,
            ValueError,
            "another design",
        ),
    ]
    return out


def _cli(module, argv: list[str]) -> None:
    """Run a CLI's argument stage; re-raise its SystemExit with the message it printed."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            if module.__name__ == "train":
                module.parse_args(argv)
            else:
                module._parse(argv)
        except SystemExit as e:
            raise SystemExit(f"code {e.code}: {err.getvalue().strip()}") from None


def _cli_cases() -> list[Case]:
    import evaluate
    import train

    out = []
    for argv, token in (
        (["--policies", ""], "--policies"),
        (["--policies", "pid,"], "--policies"),
        (["--seed-offset", "-5"], "--seed-offset"),
        (["--seeds", "-1"], "--seeds"),
        (["--seeds", "x"], "--seeds"),
        (["--env", "Nope-v0"], "--env"),
        (["--policies", "magic"], "magic"),
        (["--env", "TruckRollover-v0", "--policies", "pid"], "pid"),
        (["--out", "/proc/forbidden"], "--out"),
    ):
        out.append(
            Case(
                "evaluate.py bad argument",
                "evaluate.py " + " ".join(argv),
                lambda argv=argv: _cli(evaluate, argv),
                SystemExit,
                token,
            )
        )
    base = ["--env", "TruckRollover-v0", "--algo", "ppo"]
    for extra, token in (
        (["--scenario", "nope"], "--scenario"),
        (["--env-kwargs", "bogus=1"], "--env-kwargs"),
        (["--env-kwargs", "dt=abc"], "dt"),
        (["--env-kwargs", "novalue"], "--env-kwargs"),
        (["--hyperparams", "n_steps=abc"], "n_steps"),
        (["--hyperparams", "n_steps=12.5"], "n_steps"),
        (["--hyperparams", "bogus_key=1"], "bogus_key"),
        (["--hyperparams", "policy_kwargs=dict(net_arch=[64"], "--hyperparams"),
        (["--out", "/proc/forbidden"], "--out"),
        (["--out", str(ROOT / "agents")], "--ship"),
        (["--timesteps", "0"], "--timesteps"),
        (["--eval-freq", "-1"], "--eval-freq"),
        (["--conf", "/nonexistent.yml"], "--conf"),
    ):
        out.append(
            Case(
                "train.py bad argument",
                "train.py ... " + " ".join(extra),
                lambda extra=extra: _cli(train, base + extra),
                SystemExit,
                token,
            )
        )
    out.append(
        Case(
            "train.py bad argument",
            "train.py --env Nope-v0",
            lambda: _cli(train, ["--env", "Nope-v0", "--algo", "ppo"]),
            SystemExit,
            "--env",
        )
    )
    return out


def run_case(case: Case) -> tuple[bool, str]:
    """(clear?, what happened)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            case.call()
        except BaseException as e:  # noqa: BLE001 - classifying every outcome is the point
            msg = str(e)
            if not isinstance(e, case.expected):
                return False, f"{type(e).__name__}: {msg[:200]}"
            if isinstance(e, SystemExit) and not msg.startswith("code 2: "):
                return False, f"SystemExit({msg[:200]})"
            if case.token not in msg:
                return False, f"message lacks {case.token!r}: {msg[:200]}"
            return True, msg
    return False, "accepted silently"


def table(results: list[tuple[Case, bool, str]]) -> str:
    kinds = list(dict.fromkeys(c.kind for c, _, _ in results))
    rows = ["| class of bad input | what the user gets | tried | clear |", "|---|---|---|---|"]
    for k in kinds:
        rs = [r for r in results if r[0].kind == k]
        rows.append(f"| {k} | {ANSWERS.get(k, '')} | {len(rs)} | {sum(ok for _, ok, _ in rs)} |")
    n, ok = len(results), sum(r[1] for r in results)
    rows.append(f"| **all** | | **{n}** | **{ok}** |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--markdown", action="store_true", help="print the table only")
    args = ap.parse_args(argv)
    results = [(c, *run_case(c)) for c in cases()]
    print(table(results))
    if not args.markdown:
        for c, ok, msg in results:
            if not ok:
                print(f"UNCLEAR [{c.kind}] {c.what}: {msg}")
    return 0 if all(ok for _, ok, _ in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())

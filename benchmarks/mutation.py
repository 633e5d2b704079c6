#!/usr/bin/env python
"""Mutation testing of the physics, rewards, terminations, metrics and controller decisions.

Not part of CI (it takes tens of minutes).  Uses mutmut 3 (``pip install mutmut``), configured
in ``[tool.mutmut]`` of pyproject.toml, on a scratch copy of the repository:

* mutmut 3 never mutates **decorated** functions, so the ``@numba.njit`` plant kernels (the
  truck's ``_deriv``, the tire functions, ...) would be silently skipped.  The mutation run
  therefore sets ``NUMBA_DISABLE_JIT=1`` (numba's ``njit`` is then the identity) and, in the
  scratch copy only, deletes the ``@numba.njit(...)`` decorator lines of ``vehgym/models`` —
  an identical program under that flag, which mutmut can mutate.  (With JIT enabled a mutant's
  trampoline cannot be compiled by numba.)
* The test selection is the fast behaviour tests (pure-Python physics is ~100x slower than the
  compiled kernels, so closed-loop episode tests are left out); ``--tests before`` uses only the
  tests that existed before issue 15, to measure what they caught.
* Only the functions named in ``TARGETS`` are run (mutant-name globs), the decision logic the
  issue names; everything else in the files is generated but not run.

Usage::

    nice -n 10 python benchmarks/mutation.py --tests after      # ~20 min on 2 busy cores
    nice -n 10 python benchmarks/mutation.py --tests before
    python benchmarks/mutation.py --report-only                 # re-read the last run

It prints the score per module (killed + timeout over all run mutants) and writes
``<scratch>/mutation-summary.json`` and the list of survivors.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# mutant-name globs (mutmut 3 names: module.x_function__mutmut_N, module.xǁClassǁmethod__mutmut_N)
TARGETS = {
    "vehgym/models/truck.py": [
        "vehgym.models.truck.x__deriv__mutmut_*",
        "vehgym.models.truck.x__tire_set__mutmut_*",
        "vehgym.models.truck.x__rk4_inplace__mutmut_*",
        "vehgym.models.truck.x_wind_force_moment__mutmut_*",
    ],
    "vehgym/models/tires.py": ["vehgym.models.tires.*"],
    "vehgym/envs/truck_cost.py": ["vehgym.envs.truck_cost.*stage_cost*"],
    "vehgym/envs/truck_rollover.py (step)": ["vehgym.envs.truck_rollover.*TruckRolloverEnv*step*"],
    "vehgym/envs/wheel_slip.py (step)": ["vehgym.envs.wheel_slip.*WheelSlipEnv*step*"],
    "vehgym/evaluation.py": [
        "vehgym.evaluation.x_episode_metrics*",
        "vehgym.evaluation.x_mean_ci*",
        "vehgym.evaluation.x_cvar*",
        "vehgym.evaluation.x_summarize*",
    ],
    "vehgym/baselines/truck_mpc.py (brake_command)": ["vehgym.baselines.truck_mpc.*brake_command*"],
}

# Tests that run in seconds with the JIT off.  The closed-loop MPC tests (test_truck_mpc.py,
# test_dbc.py's scenario runs) take minutes per mutant in pure Python and are left out; before
# issue 15 they were the only tests calling brake_command, always below its gate (output 0).
TESTS_BEFORE = [
    "tests/test_truck_physics.py",
    "tests/test_truck_env.py",
    "tests/test_wheel_slip_env.py::test_reward_terms_and_termination_info",
    "tests/test_wheel_slip_env.py::test_action_map_and_actuator",
    "tests/test_wheel_slip_env.py::test_metric_spec_and_rollout",
]
TESTS_NEW = [
    "tests/test_truck_behaviour.py",
    "tests/test_rewards_terminations.py",
    "tests/test_evaluation_metrics.py",
    "tests/test_dbc.py::test_brake_command_gate_wheel_and_size",
    "tests/test_dbc.py::test_brake_gate_scales_with_speed_and_mu",
]

_NJIT = re.compile(r"^\s*@numba\.njit\(.*\)\s*$")


def prepare(scratch: Path, tests: list[str]) -> None:
    """Copy the repository to ``scratch`` with the njit decorators of vehgym/models removed."""
    if scratch.exists():
        shutil.rmtree(scratch)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "mutants", ".pytest_cache")
    for name in ("vehgym", "tests", "agents"):
        shutil.copytree(ROOT / name, scratch / name, ignore=ignore)
    shutil.copy(ROOT / "pyproject.toml", scratch / "pyproject.toml")
    for path in (scratch / "vehgym" / "models").glob("*.py"):
        lines = path.read_text().splitlines(keepends=True)
        path.write_text("".join(line for line in lines if not _NJIT.match(line)))
    # the test selection for this run
    text = (scratch / "pyproject.toml").read_text()
    sel = "pytest_add_cli_args_test_selection = " + json.dumps(tests)
    text = re.sub(r"^pytest_add_cli_args_test_selection = .*$", sel, text, flags=re.M)
    (scratch / "pyproject.toml").write_text(text)


def report(scratch: Path) -> dict:
    """Score per target module from mutmut's per-file metadata."""
    by_name: dict[str, int | None] = {}
    for meta in (scratch / "mutants").rglob("*.meta"):
        data = json.loads(meta.read_text())
        by_name.update(data.get("exit_code_by_key", {}))
    summary: dict[str, dict] = {}
    survivors: dict[str, list[str]] = {}
    for module, globs in TARGETS.items():
        pats = [re.compile(re.escape(g).replace(r"\*", ".*") + "$") for g in globs]
        names = [n for n in by_name if any(p.match(n) for p in pats)]
        codes = [by_name[n] for n in names]
        run = [c for c in codes if c is not None]
        # mutmut exit codes: 1 = a test failed (killed), 0 = all passed (survived),
        # -24 / 24 / 152 = timeout (counted as killed), 33/34 = no tests / skipped
        killed = sum(1 for c in run if c not in (0, 33, 34, 5))
        survived = [n for n in names if by_name[n] == 0]
        no_tests = [n for n in names if by_name[n] in (33, 5)]
        summary[module] = {
            "mutants": len(names),
            "run": len(run),
            "killed": killed,
            "survived": len(survived),
            "no_tests": len(no_tests),
            "score": killed / len(run) if run else float("nan"),
        }
        survivors[module] = survived + [n + " (no test covers it)" for n in no_tests]
    out = {"summary": summary, "survivors": survivors}
    (scratch / "mutation-summary.json").write_text(json.dumps(out, indent=2))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tests", choices=("before", "after"), default="after")
    p.add_argument("--scratch", type=Path, default=Path("/tmp/vehgym-mutation"))
    p.add_argument("--max-children", type=int, default=2)
    p.add_argument("--report-only", action="store_true")
    p.add_argument("--only", nargs="*", help="run only these TARGETS keys")
    args = p.parse_args(argv)
    scratch = args.scratch.resolve() / args.tests
    if not args.report_only:
        tests = TESTS_BEFORE + (TESTS_NEW if args.tests == "after" else [])
        tests = [t for t in tests if (ROOT / t.split("::")[0]).exists()]
        prepare(scratch, tests)
        globs = [g for k, gs in TARGETS.items() if not args.only or k in args.only for g in gs]
        env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(scratch))
        mutmut = shutil.which("mutmut") or "mutmut"
        cmd = [mutmut, "run", "--max-children", str(args.max_children), *globs]
        subprocess.run(cmd, cwd=scratch, env=env, check=False)
    out = report(scratch)
    print(f"\nmutation score per module ({args.tests}-issue-15 tests):")
    for module, s in out["summary"].items():
        print(
            f"  {module:48s} {s['killed']:4d}/{s['run']:4d} killed  "
            f"({100 * s['score']:.1f} %), {s['survived']} survived, {s['no_tests']} uncovered"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

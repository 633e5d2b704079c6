#!/usr/bin/env python
"""Mutation testing of the physics, rewards, terminations, metrics and controller decisions.

Not part of CI (it takes tens of minutes).  Uses mutmut 3 (``pip install mutmut``), configured
in ``[tool.mutmut]`` of pyproject.toml, on a scratch copy of the repository:

* mutmut 3 never mutates **decorated** functions, so the ``@numba.njit`` plant kernels (the
  truck's ``_deriv``, the tire functions, ...) would be silently skipped.  The mutation run
  therefore sets ``NUMBA_DISABLE_JIT=1`` (numba's ``njit`` is then the identity) and, in the
  scratch copy only, deletes the ``@numba.njit(...)`` decorator lines of ``vehgym`` —
  an identical program under that flag, which mutmut can mutate.  (With JIT enabled a mutant's
  trampoline cannot be compiled by numba.)
* The test selection is the fast behaviour tests (pure-Python physics is ~100x slower than the
  compiled kernels, so closed-loop episode tests are left out); ``--tests before`` uses only the
  tests that existed before issue 15, to measure what they caught.
* Only the functions named in ``TARGETS`` are mutated (the physics kernels, rewards,
  terminations, metrics and the DBC decision); the rest of each file is fenced off with
  ``# pragma: no mutate start/end`` in the scratch copy.

Usage::

    nice -n 10 python benchmarks/mutation.py --tests after --sample 5   # every 5th mutant
    nice -n 10 python benchmarks/mutation.py --tests before --sample 5
    nice -n 10 python benchmarks/mutation.py --tests after              # all ~1400 mutants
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

# Functions mutated per file (``Class.method`` for methods).  In the scratch copy every other
# function of these files is wrapped in ``# pragma: no mutate start/end`` so mutmut neither
# generates nor runs its mutants (argument validation, rendering and docs are out of scope).
TARGETS = {
    "vehgym/models/truck.py": ["_tire_set", "_deriv", "_rk4_inplace", "wind_force_moment"],
    "vehgym/models/tires.py": [
        "magic_formula",
        "magic_formula_np",
        "magic_formula_peak_slip",
        "stiffness_factor",
        "friction_ellipse",
        "combined_forces",
    ],
    "vehgym/envs/truck_cost.py": ["stage_cost_kernel", "TruckCostWeights.stage_cost"],
    # TruckRollover-v0's step (single and vector env): one compiled kernel
    "vehgym/envs/truck_step.py": ["_step_row", "_step_rows", "_describe"],
    "vehgym/envs/truck_rollover.py": ["TruckRolloverEnv.step"],
    "vehgym/envs/wheel_slip.py": ["WheelSlipEnv.step"],
    # WheelSlip-v0's step (single and vector env): one compiled kernel
    "vehgym/envs/wheel_slip_step.py": [
        "_segment",
        "_slips",
        "_observe",
        "_describe",
        "_step_row",
        "_step_rows",
    ],
    "vehgym/evaluation.py": ["episode_metrics", "mean_ci", "cvar", "summarize"],
    "vehgym/baselines/truck_mpc.py": ["TruckMPC.brake_command"],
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
    "tests/test_wheel_slip_step.py",
]

_NJIT = re.compile(r"^\s*@numba\.njit\(.*\)\s*$")


def _fence_non_targets(path: Path, keep: list[str]) -> None:
    """Wrap every function of ``path`` not named in ``keep`` in no-mutate pragmas."""
    import ast

    src = path.read_text()
    lines = src.splitlines(keepends=True)
    spans = []
    for node in ast.parse(src).body:
        items = [(node.name, node)] if isinstance(node, (ast.FunctionDef, ast.ClassDef)) else []
        if isinstance(node, ast.ClassDef):
            items = [
                (f"{node.name}.{n.name}", n)
                for n in node.body
                if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
            ]
        for name, fn in items:
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)) and name not in keep:
                start = min([fn.lineno] + [d.lineno for d in fn.decorator_list])
                spans.append((start, fn.end_lineno, " " * fn.col_offset))
    for start, end, ind in sorted(spans, reverse=True):
        # `pass` gives the end pragma a statement to lead (a trailing comment would fall in the
        # block's footer, which mutmut does not scan)
        lines.insert(end, f"{ind}# pragma: no mutate end\n{ind}pass\n")
        lines.insert(start - 1, f"{ind}# pragma: no mutate start\n")
    path.write_text("".join(lines))


def prepare(scratch: Path, tests: list[str]) -> None:
    """Copy the repository to ``scratch`` with the njit decorators of vehgym/models removed."""
    if scratch.exists():
        shutil.rmtree(scratch)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "mutants", ".pytest_cache")
    for name in ("vehgym", "tests", "agents"):
        shutil.copytree(ROOT / name, scratch / name, ignore=ignore)
    shutil.copy(ROOT / "pyproject.toml", scratch / "pyproject.toml")
    for path in (scratch / "vehgym").rglob("*.py"):
        lines = path.read_text().splitlines(keepends=True)
        path.write_text("".join(line for line in lines if not _NJIT.match(line)))
    for rel, keep in TARGETS.items():
        _fence_non_targets(scratch / rel, keep)
    # the test selection for this run
    text = (scratch / "pyproject.toml").read_text()
    sel = "pytest_add_cli_args_test_selection = " + json.dumps(tests)
    text = re.sub(r"^pytest_add_cli_args_test_selection = .*$", sel, text, flags=re.M)
    # TARGETS is the one list of mutated files: pyproject's only_mutate is rewritten from it
    only = "only_mutate = " + json.dumps(sorted(TARGETS))
    text = re.sub(r"^only_mutate = \[[^\]]*\]", only, text, flags=re.M)
    (scratch / "pyproject.toml").write_text(text)


SAMPLE_DIGITS = {1: "0123456789", 2: "02468", 5: "05", 10: "0"}


def report(scratch: Path, digits: str = "0123456789") -> dict:
    """Score per target file from mutmut's per-file metadata (exit codes per mutant), over the
    mutants whose number ends in one of ``digits`` (the sample)."""
    summary: dict[str, dict] = {}
    survivors: dict[str, list[str]] = {}
    for rel in TARGETS:
        meta = scratch / "mutants" / (rel + ".meta")
        codes = json.loads(meta.read_text()).get("exit_code_by_key", {}) if meta.exists() else {}
        codes = {n: c for n, c in codes.items() if n[-1] in digits and c is not None}
        # exit codes: 1 (a test failed) = killed; 0 = survived; timeouts (-24, 24, 152) count as
        # killed; 33 = no test covers the function; None = not run
        run = {n: c for n, c in codes.items() if c is not None and c != 33}
        killed = sorted(n for n, c in run.items() if c != 0)
        surv = sorted(n for n, c in run.items() if c == 0)
        uncovered = sorted(n for n, c in codes.items() if c == 33)
        summary[rel] = {
            "mutants": len(codes),
            "run": len(run),
            "killed": len(killed),
            "survived": len(surv),
            "uncovered": len(uncovered),
            # a mutant no selected test reaches is not killed
            "score": len(killed) / (len(run) + len(uncovered)) if codes else float("nan"),
        }
        survivors[rel] = surv + [n + " (no test covers it)" for n in uncovered]
    out = {"summary": summary, "survivors": survivors}
    (scratch / "mutation-summary.json").write_text(json.dumps(out, indent=2))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tests", choices=("before", "after"), default="after")
    p.add_argument("--scratch", type=Path, default=Path("/tmp/vehgym-mutation"))
    p.add_argument("--max-children", type=int, default=2)
    p.add_argument("--report-only", action="store_true")
    p.add_argument("mutants", nargs="*", help="mutant-name globs to run (default: all)")
    p.add_argument(
        "--sample",
        type=int,
        choices=(1, 2, 5, 10),
        default=1,
        help="run every k-th mutant of each function (its number ends in 0/5 for k = 5)",
    )
    p.add_argument("--resume", action="store_true", help="reuse the scratch copy and results")
    args = p.parse_args(argv)
    scratch = args.scratch.resolve() / args.tests
    digits = SAMPLE_DIGITS[args.sample]
    if not args.report_only:
        tests = TESTS_BEFORE + (TESTS_NEW if args.tests == "after" else [])
        tests = [t for t in tests if (ROOT / t.split("::")[0]).exists()]
        if not (args.resume and scratch.exists()):
            prepare(scratch, tests)
        env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(scratch))
        mutmut = shutil.which("mutmut") or "mutmut"
        globs = args.mutants or [f"*__mutmut_*{d}" for d in digits]
        if args.sample == 1 and not args.mutants:
            globs = []
        cmd = [mutmut, "run", "--max-children", str(args.max_children), *globs]
        subprocess.run(cmd, cwd=scratch, env=env, check=False)
    out = report(scratch, digits)
    print(f"\nmutation score per module ({args.tests}-issue-15 tests):")
    for module, s in out["summary"].items():
        print(
            f"  {module:34s} {s['killed']:4d}/{s['run'] + s['uncovered']:4d} killed  "
            f"({100 * s['score']:.1f} %), {s['survived']} survived, {s['uncovered']} uncovered"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`.ci/lint` (run by `.ci/run` before the tests) fails on a lint error, a formatting difference
and a type error, with the project's own ruff and mypy configuration.

Each case lays a one-module package beside a copy of `pyproject.toml` and `.ci/lint` in a temp
folder (so mypy type-checks a few lines, not all of vehgym) and runs the script as CI does.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CLEAN = '"""A clean module."""\n\n\ndef double(x: int) -> int:\n    return 2 * x\n'


def _run_lint(tmp_path: Path, module_source: str) -> subprocess.CompletedProcess[str]:
    (tmp_path / ".ci").mkdir()
    shutil.copy(ROOT / ".ci" / "lint", tmp_path / ".ci" / "lint")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    (tmp_path / "vehgym").mkdir()
    (tmp_path / "vehgym" / "__init__.py").write_text(module_source)
    return subprocess.run(
        ["bash", str(tmp_path / ".ci" / "lint")], capture_output=True, text=True, timeout=300
    )


def test_clean_tree_passes(tmp_path):
    res = _run_lint(tmp_path, CLEAN)
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.parametrize(
    ("source", "finding"),
    [
        ("import os\n\n" + CLEAN, "F401"),  # lint: unused import (pyflakes)
        (CLEAN.replace("2 * x", "2*x"), "would be reformatted"),  # ruff format difference
        (CLEAN + '\n\nVALUE: int = "not an int"\n', "Incompatible types"),  # mypy
    ],
    ids=["lint-error", "format-difference", "type-error"],
)
def test_each_finding_fails_ci(tmp_path, source, finding):
    res = _run_lint(tmp_path, source)
    assert res.returncode != 0
    assert finding in res.stdout + res.stderr

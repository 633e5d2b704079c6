"""Dependencies point one way (CONTRIBUTING.md "Layout rules"):
models <- envs <- baselines/control/safety <- evaluation/plots <- scripts.

Every `import`/`from ... import` in the package (module level or inside functions) is resolved to
its vehgym subpackage and checked against what that layer may import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "vehgym"

# layer -> vehgym layers it may import (besides itself)
ALLOWED: dict[str, set[str]] = {
    "models": set(),
    "envs": {"models"},
    "control": {"models"},
    "baselines": {"models", "envs", "control"},
    "safety": {"models", "envs", "control", "baselines"},
}


def _layer(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "vehgym" or len(parts) < 2:
        return None
    name = parts[1]
    return name[:-3] if name.endswith(".py") else name


def _imports(path: Path, rel: str) -> list[str]:
    """Absolute module names imported by the file at ``rel`` (relative to vehgym/)."""
    package = ["vehgym", *Path(rel).parts[:-1]]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                out.append(".".join(base + ([node.module] if node.module else [])))
            elif node.module:
                out.append(node.module)
    return out


# Offline tools that live beside what they build; each exception says why.
EXCEPTIONS: dict[tuple[str, str], str] = {
    ("baselines/truck_empc.py", "vehgym.evaluation"): (
        "the offline explicit-law builder (python -m vehgym.baselines.truck_empc build) collects "
        "closed-loop parameters with evaluation.rollout; imported inside the build function only"
    ),
}


def violations(path: Path, rel: str) -> list[str]:
    """Imports of ``path`` (at ``rel`` inside vehgym/) that break the layer rule."""
    layer = _layer("vehgym." + rel.split("/")[0])
    assert layer is not None
    return [
        m
        for m in _imports(path, rel)
        if (dep := _layer(m)) is not None
        and dep != layer
        and dep not in ALLOWED[layer]
        and (rel, m) not in EXCEPTIONS
    ]


def _modules() -> list[str]:
    return [
        str(p.relative_to(PKG))
        for p in sorted(PKG.rglob("*.py"))
        if _layer("vehgym." + p.relative_to(PKG).parts[0]) in ALLOWED
    ]


@pytest.mark.parametrize("rel", _modules())
def test_imports_point_one_way(rel):
    bad = violations(PKG / rel, rel)
    assert not bad, (
        f"{rel} imports {bad}; allowed layers: {ALLOWED[_layer('vehgym.' + rel.split('/')[0])]}"
    )


def test_a_planted_upward_import_is_found(tmp_path):
    """The check is not vacuous: models/truck.py importing baselines (relative, inside a
    function) and envs importing evaluation (absolute) are both reported."""
    planted = tmp_path / "truck.py"
    planted.write_text(
        (PKG / "models" / "truck.py").read_text()
        + "\n\ndef _planted():\n    from ..baselines import make\n\n    return make\n"
    )
    assert violations(planted, "models/truck.py") == ["vehgym.baselines"]
    env = tmp_path / "wheel_slip.py"
    env.write_text("import vehgym.evaluation\n")
    assert violations(env, "envs/wheel_slip.py") == ["vehgym.evaluation"]

"""The layering: contract imports nothing of selfcal; calib, drivers and fleet only the contract."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = {
    "contract": {"contract"},
    "calib": {"calib", "contract"},
    "drivers": {"drivers", "contract"},
    "agent": {"agent", "calib", "drivers", "contract", "fleet"},  # fleet: `selfcal fleet`
    "fleet": {"fleet", "contract"},
}


def _imports(path: Path) -> set[str]:
    """Top-level package names a module imports anywhere (also inside functions)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names & set(ALLOWED)


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_each_package_imports_only_its_layers(package: str) -> None:
    bad = {
        str(path.relative_to(ROOT)): sorted(found - ALLOWED[package])
        for path in sorted((ROOT / package).rglob("*.py"))
        if (found := _imports(path)) - ALLOWED[package]
    }
    assert not bad, f"{package} reaches past its layer: {bad}"


def test_the_walk_sees_imports_inside_functions(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from drivers.can import bus\n    import calib.solve\n")
    assert _imports(module) == {"drivers", "calib"}

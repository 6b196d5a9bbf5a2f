"""The dependency rule: the domain imports no adapter, app, simulator, transport or file format."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

DOMAIN = Path(__file__).resolve().parents[2] / "rlslam" / "domain"
FORBIDDEN = ("rlslam.adapters", "rlslam.apps", "pybullet", "zenoh", "mcap", "rerun", "gymnasium",
             "matplotlib", "PIL", "yaml", "tomllib", "gzip")  # fmt: skip


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def violations(names: set[str]) -> list[str]:
    return sorted(n for n in names if any(n == f or n.startswith(f + ".") for f in FORBIDDEN))


def test_the_rule_catches_a_forbidden_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy\nfrom rlslam.adapters.sim import robot\nimport pybullet as p\n")
    assert violations(imported_modules(bad)) == ["pybullet", "rlslam.adapters.sim"]


@pytest.mark.parametrize("path", sorted(DOMAIN.rglob("*.py")), ids=lambda p: p.name)
def test_domain_module_imports_nothing_forbidden(path: Path) -> None:
    assert violations(imported_modules(path)) == []


def test_import_rlslam_stays_light() -> None:
    code = ("import sys, rlslam, rlslam.domain.grid, rlslam.domain.slam\n"
            "heavy = [m for m in ('pybullet', 'zenoh', 'rerun', 'mcap') if m in sys.modules]\n"
            "print(','.join(heavy))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""

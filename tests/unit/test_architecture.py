"""The dependency rules of the hexagon, checked on the source (imports resolved, relative ones too).

1. The domain imports only itself, numpy, numba, msgspec, torch and the standard
   library's *pure* modules (`PURE_STDLIB`): an allowlist, so whatever is not named
   there (a new library, a file format, a new standard module) fails until someone
   decides it belongs.
2. Adapters never import apps: the tools are built on the adapters, not the reverse.

"Pure" means the module computes on values in memory. Left out on purpose: files
and folders (os, io, pathlib, shutil, tempfile), file formats and persistence (json,
csv, pickle, tomllib, gzip, zipfile, sqlite3, xml), the network (socket, ssl, http,
urllib, asyncio), other processes and signals (subprocess, multiprocessing, signal),
the clock (time, datetime), the environment and terminal (sys, platform, locale,
logging, getpass), global random numbers (random, secrets: stochastic code takes a
numpy Generator) and dynamic loading (importlib, pkgutil, ctypes). Threads
(threading, concurrent) are in: they run the domain's own code in this process,
e.g. particles on a second core.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

PURE_STDLIB = frozenset({
    "__future__", "abc", "array", "bisect", "cmath", "collections", "concurrent", "contextlib",
    "contextvars", "copy", "dataclasses", "decimal", "enum", "fractions", "functools",
    "graphlib", "hashlib", "heapq", "itertools", "math", "numbers", "operator", "queue", "re",
    "statistics", "string", "struct", "textwrap", "threading", "types", "typing", "warnings",
    "weakref",
})  # fmt: skip
DOMAIN_LIBRARIES = frozenset({"numpy", "numba", "msgspec", "torch"})


def module_name(path: Path, root: Path) -> str:
    """The dotted name of the module in `path` (a package's `__init__.py` is the package)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, root: Path) -> set[str]:
    """Every module `path` imports, relative imports resolved against its package.

    `from A import b` yields `A.b` (b may be a module or a name in A; the rules look
    at prefixes, so either works). A relative import above the top package yields
    `<beyond rlslam>`, which no rule allows.
    """
    name = module_name(path, root)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level > len(package):
                names.add("<beyond rlslam>")
                continue
            base = package[: len(package) - node.level + 1] if node.level else []
            base += node.module.split(".") if node.module else []
            names.update(".".join([*base, alias.name]) for alias in node.names)
    return names


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def domain_violations(names: set[str]) -> list[str]:
    """Imports rule 1 does not allow in the domain."""
    allowed = PURE_STDLIB | DOMAIN_LIBRARIES
    own = [n for n in names if _within(n, "rlslam.domain")]
    return sorted(n for n in names if n.split(".")[0] not in allowed and n not in own)


def adapter_violations(names: set[str]) -> list[str]:
    """Imports rule 2 does not allow in an adapter."""
    return sorted(n for n in names if _within(n, "rlslam.apps") or n == "<beyond rlslam>")


def check_tree(root: Path) -> list[str]:
    """Every broken rule under `root` (which holds `rlslam/`), as `file: import` lines.

    Raises:
        AssertionError: no domain or no adapter source was found: a rule that
            checks nothing must fail, not pass.
    """
    found: list[str] = []
    for folder, rule in (("domain", domain_violations), ("adapters", adapter_violations)):
        files = sorted((root / "rlslam" / folder).rglob("*.py"))
        assert files, f"no Python files under {root / 'rlslam' / folder}"
        for path in files:
            rel = path.relative_to(root)
            found += [f"{rel}: {bad}" for bad in rule(imported_modules(path, root))]
    return found


def test_the_repository_keeps_both_rules() -> None:
    assert check_tree(ROOT) == []


def _tree(root: Path, files: dict[str, str]) -> Path:
    base = {
        "rlslam/__init__.py": "",
        "rlslam/domain/__init__.py": "",
        "rlslam/domain/grid.py": "import math\nimport numpy as np\nfrom typing import Any\n",
        "rlslam/domain/slam/__init__.py": "from .rbpf import RBPF\n",
        "rlslam/domain/slam/rbpf.py": "from ..grid import Grid\nfrom . import motion\n",
        "rlslam/adapters/__init__.py": "",
        "rlslam/adapters/sim/robot.py": "from ...domain.grid import Grid\nimport pybullet\n",
        "rlslam/apps/cli.py": "import argparse\n",
    }
    for rel, text in (base | files).items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


def test_a_clean_tree_passes(tmp_path: Path) -> None:
    assert check_tree(_tree(tmp_path, {})) == []


@pytest.mark.parametrize(
    ("rel", "source", "found"),
    [
        ("rlslam/domain/io.py", "import json\n", "json"),
        ("rlslam/domain/io.py", "import subprocess\n", "subprocess"),
        ("rlslam/domain/io.py", "from os import path\n", "os.path"),
        ("rlslam/domain/io.py", "import time\n", "time"),
        ("rlslam/domain/io.py", "import pybullet as p\n", "pybullet"),
        ("rlslam/domain/io.py", "import rlslam\n", "rlslam"),
        ("rlslam/domain/io.py", "from rlslam.adapters import sim\n", "rlslam.adapters.sim"),
        ("rlslam/domain/slam/io.py", "from ...adapters import sim\n", "rlslam.adapters.sim"),
        ("rlslam/domain/__init__.py", "from ..apps import cli\n", "rlslam.apps.cli"),
        ("rlslam/adapters/x.py", "from rlslam.apps.cli import Parser\n", "rlslam.apps.cli.Parser"),
        ("rlslam/adapters/sim/x.py", "from ...apps import cli\n", "rlslam.apps.cli"),
        ("rlslam/adapters/sim/x.py", "import rlslam.apps\n", "rlslam.apps"),
        ("rlslam/adapters/x.py", "from ... import up\n", "<beyond rlslam>"),
    ],
)  # fmt: skip
def test_each_rule_catches_its_imports(tmp_path: Path, rel: str, source: str, found: str) -> None:
    assert check_tree(_tree(tmp_path, {rel: source})) == [f"{rel}: {found}"]


def test_relative_imports_resolve_against_their_package(tmp_path: Path) -> None:
    root = _tree(tmp_path, {"rlslam/domain/slam/own.py": "from .. import apps\n"})
    slam = root / "rlslam/domain/slam"
    assert imported_modules(slam / "rbpf.py", root) == {
        "rlslam.domain.grid.Grid",
        "rlslam.domain.slam.motion",
    }
    assert imported_modules(slam / "__init__.py", root) == {"rlslam.domain.slam.rbpf.RBPF"}
    assert imported_modules(slam / "own.py", root) == {"rlslam.domain.apps"}  # the domain's own
    assert imported_modules(root / "rlslam/adapters/sim/robot.py", root) == {
        "rlslam.domain.grid.Grid",
        "pybullet",
    }


@pytest.mark.parametrize("folder", ["domain", "adapters"])
def test_a_tree_without_sources_fails_instead_of_passing(tmp_path: Path, folder: str) -> None:
    root = _tree(tmp_path, {})
    for path in (root / "rlslam" / folder).rglob("*.py"):
        path.unlink()
    with pytest.raises(AssertionError, match=f"no Python files under .*{folder}"):
        check_tree(root)


HEAVY = ("gymnasium", "torch", "pybullet", "zenoh", "rerun", "mcap")
"""Libraries that `import rlslam` must not load (seconds each, before a tool can refuse
a bad flag)."""


def loaded_after(code: str) -> list[str]:
    """The HEAVY modules loaded after running `code` in a fresh interpreter."""
    probe = f"{code}\nimport sys\nprint(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return [m for m in out.stdout.strip().split(",") if m]


def test_import_rlslam_stays_light() -> None:
    assert loaded_after("import rlslam, rlslam.domain.grid, rlslam.domain.slam") == []


def test_every_tool_refuses_a_bad_flag_without_gymnasium_or_torch() -> None:
    """Their imports cost seconds before the one-line refusal (benchmarks/cli_refusal.py)."""
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    calls = [entry.split(":") for entry in scripts.values()]
    code = "import contextlib, io, sys\n" + "".join(
        f"from {module} import {function}\n"
        f"sys.argv = ['x', '--bogus']\n"
        f"with contextlib.redirect_stderr(io.StringIO()):\n"
        f"    try:\n        status = {function}()\n"
        f"    except SystemExit as exc:\n        status = exc.code\n"
        f"assert status == 2, {module!r}\n"
        for module, function in calls
    )
    assert len(calls) >= 8
    assert not {"gymnasium", "torch"} & set(loaded_after(code))


def test_the_probe_sees_a_heavy_import() -> None:
    """`rlslam.adapters.gym` loads Gymnasium and registers the environment id there."""
    code = "import gymnasium, rlslam.adapters.gym\nassert 'rlslam/Explore-v0' in gymnasium.registry"
    assert "gymnasium" in loaded_after(code)

"""deploy/systemd's units can start the tools they run: numba's on-disk cache needs a
writable folder, and the units' sandbox (ProtectSystem=strict, ProtectHome=yes) leaves
none but the ones they ask for."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

UNITS = Path(__file__).resolve().parents[2] / "deploy" / "systemd"
TOOLS = sorted(p for p in UNITS.glob("rlslam-*.service"))


def service(path: Path) -> dict[str, list[str]]:
    """The [Service] section's settings, each key's values in order (systemd repeats keys)."""
    settings: dict[str, list[str]] = {}
    section = None
    for line in path.read_text().splitlines():
        line = line.strip()
        if line.startswith("["):
            section = line
        elif section == "[Service]" and "=" in line and not line.startswith("#"):
            key, value = line.split("=", 1)
            settings.setdefault(key, []).append(value)
    return settings


def test_the_units_run_rlslam_tools() -> None:
    assert [p.name for p in TOOLS] == ["rlslam-agent.service", "rlslam-robot.service"]


@pytest.mark.parametrize("unit", TOOLS, ids=lambda p: p.name)
def test_a_sandboxed_unit_gives_numba_a_cache_folder_it_may_write(unit: Path) -> None:
    settings = service(unit)
    assert settings["ProtectSystem"] == ["strict"] and settings["ProtectHome"] == ["yes"]
    env = dict(v.split("=", 1) for v in settings.get("Environment", []))
    writable = [f"/var/cache/{d}" for d in settings.get("CacheDirectory", [])]
    writable += [f"/var/lib/{d}" for d in settings.get("StateDirectory", [])]
    cache = env.get("NUMBA_CACHE_DIR", "")
    assert any(cache == w or cache.startswith(w + "/") for w in writable), (cache, writable)


def test_numba_writes_the_kernels_cache_where_numba_cache_dir_says(tmp_path: Path) -> None:
    """What the units rely on: with NUMBA_CACHE_DIR set, a cached kernel is stored there
    (and nowhere near the installed package)."""
    env = os.environ | {"NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    code = "from rlslam.domain.motion import wrap_jit; wrap_jit(4.0)"
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=120)
    assert any(p.suffix == ".nbi" for p in (tmp_path / "numba").rglob("*"))

"""The tools as a user runs them: the installed console scripts in a real process.

Shared by the CLI tests, so each checks the one-line error contract the same way:
exit status 2, one line `TOOL: error: ...` on stderr, no traceback.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def run_cli(
    tool: str, *args: str | Path, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """Run the console script `tool` (from this venv) with `args`; never raises on failure."""
    return subprocess.run(
        [str(Path(sys.executable).with_name(tool)), *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        check=False,
    )


def assert_one_line_error(
    result: subprocess.CompletedProcess[str], tool: str, *fragments: str
) -> str:
    """Assert the bad-input contract and that the line holds `fragments`; returns the line."""
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"{tool}: error: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]

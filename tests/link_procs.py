"""Real processes for the Zenoh link tests: free ports, a robot process, sessions.

Every process runs under a timeout and is killed at the end of its `with` block,
so a failing test never leaves one behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

BIN = Path(sys.executable).parent
ENV = {**os.environ, "NUMBA_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def free_port() -> int:
    """A TCP port nobody listens on right now (bind to port 0, read it, close)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int, proto: str = "tcp") -> str:
    return f"{proto}/127.0.0.1:{port}"


@contextlib.contextmanager
def robot_process(*args: str, wait_s: float = 60.0) -> Iterator[subprocess.Popen[str]]:
    """`rlslam-robot ARGS`, once it says it listens; killed (and reaped) on exit."""
    proc = subprocess.Popen(
        [str(BIN / "rlslam-robot"), *args], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
        text=True, env=ENV,
    )  # fmt: skip
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()  # the robot's first line: it is serving
        deadline = time.monotonic() + wait_s
        while "listening" not in line:
            assert proc.poll() is None and time.monotonic() < deadline, f"robot died: {line}"
            line = proc.stderr.readline()
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGCONT)
            proc.kill()
        proc.wait(timeout=10)


def stop_robot(proc: subprocess.Popen[str]) -> str:
    """SIGINT the robot and return the rest of its stderr (its summary line)."""
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=10)
    return err


def agent(*args: str, timeout: float = 90.0) -> subprocess.CompletedProcess[str]:
    """`rlslam-agent ARGS` to the end (under `timeout` [s])."""
    return subprocess.run(
        [str(BIN / "rlslam-agent"), *args], capture_output=True, text=True, env=ENV,
        timeout=timeout,
    )  # fmt: skip


def agent_process(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(BIN / "rlslam-agent"), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=ENV,
    )  # fmt: skip


def report(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


def session(**conf: Any) -> Any:
    """A zenoh session for the test process itself (peer, no multicast)."""
    import zenoh

    from rlslam.adapters.zenoh.config import session_config

    return zenoh.open(session_config(**conf))

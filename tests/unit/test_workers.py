"""Worker processes: SIGINT and SIGTERM left to the parent; stopped over the pipe, at exit too."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import subprocess
import sys
import textwrap
import time

from rlslam.adapters.workers import STOP_SIGNALS, start_worker, stopper


class Owner:
    """What owns the workers (an environment pool, a learner)."""


def test_a_worker_outlives_sigint_and_sigterm_and_stops_when_told() -> None:
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=child.recv, daemon=True)  # serves one message, then ends
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    start_worker(proc)
    child.close()
    owner = Owner()
    stop = stopper(owner, [parent], [proc], "close")
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == mask  # this process's, restored
    try:
        for sig in STOP_SIGNALS:  # at once: blocked from the worker's first instruction
            os.kill(proc.pid, sig)
        time.sleep(0.5)
        assert proc.is_alive()
    finally:
        stop()
    assert proc.exitcode == 0  # it read the message and ended, not killed


def test_a_worker_is_stopped_when_its_owner_is_collected() -> None:
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=child.recv, daemon=True)
    start_worker(proc)
    stopper(Owner(), [parent], [proc], "close")  # the owner is dropped at once
    assert proc.exitcode == 0


def test_workers_their_owner_never_stopped_end_at_its_exit() -> None:
    """multiprocessing stops daemon workers at exit with SIGTERM, which they ignore,
    then waits for them: the stopper runs first."""
    script = textwrap.dedent("""
        import multiprocessing as mp
        from rlslam.adapters.workers import start_worker, stopper

        class Owner:
            pass

        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=child.recv, daemon=True)
        start_worker(proc)
        owner = Owner()
        stop = stopper(owner, [parent], [proc], "close")
    """)
    began = time.monotonic()
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=30, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert time.monotonic() - began < 10 and done.stderr == ""

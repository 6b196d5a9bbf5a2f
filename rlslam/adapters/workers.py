"""Worker processes that leave SIGINT and SIGTERM to the process that started them.

Ctrl-C in a terminal signals the whole foreground process group, and a service
manager or a cluster scheduler stopping a job signals each of its processes
(systemd's control group, Slurm's job step). A worker that died of it would break
off the work its parent is waiting for (an environment step, a learner update),
where the parent finishes that work, stops at a consistent point and then closes
its workers (`rlslam.apps.cli.stop_requests`). So a worker started by `start_worker`
has both signals blocked from its first instruction: the signal mask is inherited
through fork and exec, so it holds before the worker's interpreter runs any code.

Such a worker ends when its parent tells it over its pipe, when the pipe closes
(the parent died), or by SIGKILL: the call `stopper` returns does the first and
then the last, once, when the owner closes its workers, when the owner is garbage
collected, or at the latest when this process exits (multiprocessing would send
the workers SIGTERM there, which they no longer heed, and wait for ever).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Sequence
from multiprocessing import resource_tracker
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from multiprocessing.util import Finalize

STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})
"""The signals a worker leaves to its parent."""
_STOP_TIMEOUT_S = 5.0
"""How long a worker told to stop may take before it is killed [s]."""


def start_worker(proc: BaseProcess) -> None:
    """Start `proc` (of the spawn context) with SIGINT and SIGTERM blocked in it for good.

    They are blocked in this thread only while the worker starts; one that comes
    meanwhile is delivered here once they are unblocked, not lost. multiprocessing's
    resource tracker, which the first spawned process starts, is started before:
    starting it unblocks both signals in the calling thread.
    """
    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        proc.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _stop(conns: Sequence[Connection], procs: Sequence[BaseProcess], message: object) -> None:
    for conn in conns:
        with contextlib.suppress(OSError):  # a worker that died has no pipe left
            conn.send(message)
    for proc in procs:
        proc.join(timeout=_STOP_TIMEOUT_S)
        if proc.is_alive():
            proc.kill()
            proc.join()


def stopper(
    owner: object, conns: Sequence[Connection], procs: Sequence[BaseProcess], message: object
) -> Callable[[], None]:
    """A call that stops the workers `procs`: `message` down each pipe of `conns`, then
    SIGKILL to any still running after 5 s. It runs once: when called, when `owner`
    is garbage collected, or at this process's exit, whichever comes first."""
    return Finalize(owner, _stop, args=(list(conns), list(procs), message), exitpriority=10)

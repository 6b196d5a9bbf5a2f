"""The learner in its own process, so its updates run on another core than the actor's.

One gradient update of the paper's network costs several environment steps of time
(ground-truth mode). `LearnerProcess` runs `Learner.update` in a worker process:
the trainer hands it a sampled batch (`update_async`) and goes on stepping the
environments; at the next update it collects the loss (`wait`) and reads the new
weights from shared memory. The worker writes the shared weights only between
receiving a batch and answering, and the trainer reads them only after `wait`, so
neither sees half an update. The weights live in two shared buffers, update u's in
buffer u mod 2: the actor can act on update u's buffer itself (`lend`, no copy of
the network per update) while the worker writes update u + 1 into the other.

The weights therefore reach the actor one update later than with the in-process
learner (the batch of update u is sampled, the actor goes on with the weights of
update u − 1 until update u + 1 is due). That lag is fixed, not a matter of timing:
a run is as deterministic as without the process, and resumes bit for bit, but it
is a different run (`LearnConfig.overlap`).

Subnormal floats are flushed inside `Learner.update` itself (`subnormals_flushed`),
so this process and the in-process learner flush alike. The worker leaves SIGINT
and SIGTERM to the trainer (`rlslam.adapters.workers`), which collects the update
under way before it checkpoints and stops.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
import torch.multiprocessing as tmp
from torch import nn

from rlslam.adapters.workers import start_worker, stopper
from rlslam.domain.policy.config import LearnConfig
from rlslam.domain.policy.learner import Learner
from rlslam.domain.policy.networks import build_network
from rlslam.domain.policy.replay import Batch


def _split(flat: torch.Tensor, like: Sequence[torch.Tensor]) -> list[torch.Tensor]:
    """Views into `flat`, one shaped like each tensor of `like`, back to back."""
    out, offset = [], 0
    for p in like:
        out.append(flat[offset : offset + p.numel()].view_as(p))
        offset += p.numel()
    return out


def _shared_batch(size: int, observation_size: int) -> tuple[torch.Tensor, ...]:
    """Shared tensors for one batch: observations, actions, rewards, next observations, dones."""
    shapes = ((size, observation_size), (size,), (size,), (size, observation_size), (size,))
    types = (torch.float32, torch.int64, torch.float32, torch.float32, torch.float32)
    return tuple(
        torch.zeros(s, dtype=t).share_memory_() for s, t in zip(shapes, types, strict=True)
    )


def _batch_view(tensors: tuple[torch.Tensor, ...]) -> Batch:
    return Batch(*(t.numpy() for t in tensors))


def _worker(config: LearnConfig, observation_size: int, seed: int, threads: int,
            cores: set[int] | None, flats: tuple[torch.Tensor, torch.Tensor],
            batch: tuple[torch.Tensor, ...], conn: Any) -> None:  # fmt: skip
    if cores:
        os.sched_setaffinity(0, cores)
    torch.set_num_threads(threads)
    learner = Learner(config, observation_size, seed)
    params = list(learner.online.parameters())
    shared = [_split(flat, params) for flat in flats]
    incoming = _batch_view(batch)

    def publish() -> None:
        """The weights after `learner.updates` updates, into that count's buffer."""
        with torch.no_grad():
            for theirs, mine in zip(shared[learner.updates % 2], params, strict=True):
                theirs.copy_(mine)

    publish()
    conn.send("ready")
    try:
        while True:
            command, arg = conn.recv()
            if command == "close":
                break
            if command == "update":
                loss = learner.update(incoming)
                publish()
                conn.send(loss)
            elif command == "state":
                conn.send(learner.state_dict())
            elif command == "load":
                try:
                    learner.load_state_dict(arg)
                except (KeyError, TypeError, ValueError, RuntimeError) as exc:
                    conn.send(("error", f"{type(exc).__name__}: {exc}"))
                    continue
                publish()
                conn.send(("ok", ""))
    except (EOFError, KeyboardInterrupt):
        pass


class LearnerProcess:
    """A `Learner` in a worker process; `online` mirrors its weights after each `wait`.

    Args:
        config: the learner's hyperparameters.
        observation_size: the network's input.
        seed: initial weights (the same as an in-process `Learner` with this seed).
        threads: torch threads of the worker.
        cores: the cores the worker runs on (`os.sched_setaffinity`); None: any.
    """

    def __init__(self, config: LearnConfig, observation_size: int, seed: int, threads: int,
                 cores: set[int] | None = None) -> None:  # fmt: skip
        self.config = config
        self.online = build_network(
            observation_size, recurrent=config.recurrent, window=config.effective_window,
            hidden=config.hidden, lstm_hidden=config.lstm_hidden, seed=seed,
        )  # fmt: skip
        self.online.requires_grad_(False)
        size = sum(p.numel() for p in self.online.parameters())
        flats = (torch.zeros(size).share_memory_(), torch.zeros(size).share_memory_())
        params = list(self.online.parameters())
        self._buffers = [_split(flat, params) for flat in flats]  # the worker writes here
        self.updates = 0
        self.lend(self.online)
        shared_batch = _shared_batch(config.batch_size, observation_size)
        self._batch = _batch_view(shared_batch)
        ctx = tmp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_worker, daemon=True,
            args=(config, observation_size, seed, threads, cores, flats, shared_batch, child),
        )  # fmt: skip
        start_worker(self._proc)
        child.close()
        self._stop_worker = stopper(self, [self._conn], [self._proc], ("close", None))
        self._pending = False
        if self._conn.recv() != "ready":
            raise RuntimeError("the learner process did not start")

    def lend(self, network: nn.Module) -> None:
        """Point `network`'s parameters (the learner's architecture) at the newest
        collected weights, without copying them: what `online` holds now.

        They stay valid until the update after the next one starts (which writes the
        same buffer), so an actor lent the weights before every update starts always
        reads a finished update; one that takes them less often must copy them.
        """
        buffer = self._buffers[self.updates % 2]
        for p, view in zip(network.parameters(), buffer, strict=True):
            p.data = view

    def update_async(self, batch: Batch) -> None:
        """Start one gradient step on `batch` (collect it with `wait`)."""
        assert not self._pending, "wait for the update under way first"
        for mine, theirs in zip(self._batch, batch, strict=True):
            np.copyto(mine, theirs)  # type: ignore[arg-type]  # shared memory: the pipe carries only the command
        self._conn.send(("update", None))
        self._pending = True
        self.updates += 1

    def wait(self) -> float | None:
        """The loss of the update under way, once done (None if none was); `online` is
        then up to date."""
        if not self._pending:
            return None
        self._pending = False
        loss = float(self._conn.recv())
        self.lend(self.online)
        return loss

    def state_dict(self) -> dict[str, object]:
        """The worker learner's `Learner.state_dict()` (after the update under way)."""
        self.wait()
        self._conn.send(("state", None))
        state: dict[str, object] = self._conn.recv()
        return state

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore `state_dict()` in the worker (and the mirror)."""
        self.wait()
        self._conn.send(("load", state))
        status, message = self._conn.recv()
        if status == "error":
            raise RuntimeError(message)
        self.updates = int(state["updates"])  # type: ignore[call-overload]
        self.lend(self.online)

    def close(self) -> None:
        """Stop the worker."""
        self._stop_worker()

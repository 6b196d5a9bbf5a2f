"""Decoding what arrives on a key: good messages into a buffer, bad payloads counted.

A payload that is not the msgpack of the key's message type (garbage, truncated, the
wrong schema, NaN where none is allowed) is dropped where it arrives: counted per key
and reason and logged (the first few per key in full, then every thousandth), so it
never reaches the domain and never raises in a Zenoh callback.
"""

from __future__ import annotations

import collections
import logging
import threading
from collections.abc import Callable
from typing import TypeVar

import msgspec

from rlslam.domain.messages import MessageError, decode

LOG = logging.getLogger("rlslam.zenoh")
_LOGGED_IN_FULL = 5
_LOG_EVERY = 1000

T = TypeVar("T", bound=msgspec.Struct)


class Rejects:
    """Counts and logs the payloads dropped on each key (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counts: collections.Counter[str] = collections.Counter()

    def reject(self, key: str, reason: str) -> None:
        """Count one dropped payload on `key`, and log it with its `reason`."""
        with self._lock:
            self.counts[key] += 1
            n = self.counts[key]
        if n <= _LOGGED_IN_FULL or n % _LOG_EVERY == 0:
            LOG.warning("dropped payload %d on %s: %s", n, key, " ".join(reason.split()))

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())

    def summary(self) -> dict[str, int]:
        """Dropped payloads per key."""
        with self._lock:
            return dict(self.counts)


def decoder(
    key: str, kind: type[T], rejects: Rejects, deliver: Callable[[T], None]
) -> Callable[[bytes], None]:
    """A payload handler for `key`: decodes as `kind`, delivers good ones, rejects the rest."""

    def handle(payload: bytes) -> None:
        try:
            message = decode(payload, kind)
        except MessageError as exc:
            rejects.reject(key, str(exc))
            return
        deliver(message)

    return handle

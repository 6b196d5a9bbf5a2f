"""Zenoh session configuration: the embedded peer-to-peer default, or a JSON5 file.

The default needs no router and sends no multicast: the robot listens on explicit
endpoints, the agent connects to them (`mode: peer`, scouting off). The link lease is
short (`LEASE_MS`) so that a frozen peer (SIGSTOP, a hung process) is declared gone,
and its liveliness token with it, within about a second instead of zenoh's 10 s.
It asks for zenoh's low-latency transport (QoS off): a put is written to the socket
by the thread that puts, not handed to a transmit thread, which takes two thread
wake-ups off each lockstep step. Messages must then fit one batch (64 KiB; a frame of
360 beams is 1.8 KB); a peer without it falls back to the ordinary transport.

A `--config FILE` (zenoh's own JSON5 format, see deploy/) replaces the default;
endpoints given on the command line are then set on top of it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
LEASE_MS = 600
"""Link lease [ms]: a silent peer is dropped after this long (keep-alives every quarter)."""


class ConfigError(ValueError):
    """A Zenoh configuration file or endpoint was rejected; the text says which."""


def session_config(
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    file: Path | None = None,
    lease_ms: int = LEASE_MS,
) -> zenoh.Config:
    """The session's configuration: `file` if given, else the embedded peer default.

    Args:
        listen: endpoints to listen on (e.g. "tcp/127.0.0.1:7447").
        connect: endpoints to connect to.
        file: a zenoh JSON5 configuration file.
        lease_ms: link lease [ms] of the embedded default (a file keeps its own).
    """
    try:
        if file is not None:
            conf = zenoh.Config.from_json5(_read_text(file))
        else:
            scouting = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
            link = {"tx": {"lease": lease_ms, "keep_alive": 4}}
            unicast = {"lowlatency": True, "qos": {"enabled": False}}
            transport = {"link": link, "unicast": unicast}
            default = {"mode": "peer", "scouting": scouting, "transport": transport}
            conf = zenoh.Config.from_json5(json.dumps(default))
    except zenoh.ZError as exc:
        where = f"{file}: " if file is not None else ""
        raise ConfigError(f"{where}bad zenoh configuration: {_message(exc)}") from exc
    for flag, endpoints in (("--listen", listen), ("--connect", connect)):
        for endpoint in endpoints:
            _check_port(flag, endpoint)
        try:
            if endpoints:
                conf.insert_json5(f"{flag[2:]}/endpoints", json.dumps(list(endpoints)))
        except zenoh.ZError as exc:
            raise ConfigError(f"{flag} {' '.join(endpoints)}: {_message(exc)}") from exc
    return conf


_PORTED = ("tcp", "udp", "tls", "quic", "ws")
"""Link protocols whose endpoints end in a port (zenoh takes a bad one, then connects to
nothing: the agent then says only that no robot was seen)."""


def _check_port(flag: str, endpoint: str) -> None:
    """ConfigError unless an IP endpoint's port is a port: 1-65535 (0 too to listen: any)."""
    protocol, slash, rest = endpoint.partition("/")
    if not slash or protocol not in _PORTED:
        return  # zenoh's own check says what is wrong with the rest
    address = rest.split("#")[0].split("?")[0]
    port = address.rpartition(":")[2] if ":" in address else ""
    low = 0 if flag == "--listen" else 1
    if not (port.isdigit() and low <= int(port) <= 65535):
        raise ConfigError(f"{flag} {endpoint}: the port must be a number from {low} to 65535")


def _read_text(file: Path) -> str:
    try:
        return file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{file}: not a zenoh JSON5 configuration (not UTF-8 text)") from None


def _message(exc: Exception) -> str:
    """Zenoh's error on one line: its message, without the Rust source locations and
    the wrapping (`Json5Err(Message { msg: "..." ... })`) around it."""
    text = " ".join(str(exc).split())
    inner = re.search(r'msg: "(?P<msg>.*?)"', text)
    text = inner["msg"] if inner else text
    return re.sub(r" at /\S+\.rs:\d+\.?", "", text)


def open_session(conf: zenoh.Config) -> zenoh.Session:
    """`zenoh.open(conf)`, with a failure (e.g. a port in use) as a one-line ConfigError."""
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        text = _message(exc)
        found = re.fullmatch(r"Unable to connect to any of \[(?P<ends>.*)\]!?", text)
        if found:  # a router or peer down, or its name unknown: say which, without Rust's words
            ends = ", ".join(re.findall(r"Single\((?P<end>[^)]*)\)", found["ends"]))
            text = f"no router or peer answered at {ends or found['ends']} (is it running there?)"
        raise ConfigError(f"cannot open a zenoh session: {text}") from exc

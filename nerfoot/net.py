"""Loopback networking helpers shared by the gateway's simulations, the site harnesses and
the benchmarks (a core module: every layer may use it)."""

from __future__ import annotations

import socket


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (free when asked: bind it soon)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port

"""`run --foxglove`: the live view serves the recorded topics over the Foxglove WebSocket on localhost."""
from __future__ import annotations

import base64
import os
import socket
import time

import pytest


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_live_view_advertises_the_recorded_topics_on_localhost():
    pytest.importorskip("foxglove", reason="foxglove-sdk (the optional 'live' extra) is not installed")
    from hrc_localizer.runtime.foxglove_live import HOST, LiveView
    assert HOST == "127.0.0.1"
    port = _free_port()
    view = LiveView(port=port)
    try:
        view.sink("/safety/scale", 1_000_000, b'{"t_ns": 1000000, "scale": 0.5, "reason": "ssm_speed_limit"}')
        with socket.create_connection((HOST, port), timeout=5) as s:
            key = base64.b64encode(os.urandom(16)).decode()
            s.sendall((f"GET / HTTP/1.1\r\nHost: {HOST}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                       f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                       "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
            data, deadline = b"", time.monotonic() + 5
            while b"/safety/scale" not in data and time.monotonic() < deadline:
                chunk = s.recv(65536)
                if not chunk:
                    break
                data += chunk
        assert data.startswith(b"HTTP/1.1 101")
        assert b"serverInfo" in data and b"advertise" in data and b"/safety/scale" in data
    finally:
        view.close()

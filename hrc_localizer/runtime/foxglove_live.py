"""`run --foxglove`: the recording's topics served live over the Foxglove WebSocket, on localhost only.

Optional: needs `foxglove-sdk`, the `live` extra (`pip install -e '.[live]'`), not a runtime dependency.
`available()` says whether it can be used and, if not, why. The view is a recorder sink: every message
written to the MCAP is logged, unchanged (same JSON bytes, same schema), to a Foxglove channel.
"""
from __future__ import annotations

import json

HOST = "127.0.0.1"  # never bind beyond the local machine
PORT = 8765


def available() -> tuple[bool, str]:
    try:
        import foxglove  # noqa: F401
    except ImportError:
        return False, ("foxglove-sdk is not installed, so there is no live view; install it with "
                       "`pip install -e '.[live]'` (optional), or open the recorded MCAP in Foxglove instead")
    return True, ""


class LiveView:
    """A Foxglove WebSocket server on HOST:PORT with one JSON channel per topic."""

    def __init__(self, host: str = HOST, port: int = PORT) -> None:
        import foxglove

        from hrc_localizer.runtime import topics as T

        self._fx = foxglove
        self._schema_for = T.schema_for
        self.host, self.port = host, port
        self._server = foxglove.start_server(host=host, port=port, name="hrc-localizer")
        self._channels: dict[str, object] = {}

    def sink(self, topic: str, log_time_ns: int, data: bytes) -> None:
        ch = self._channels.get(topic)
        if ch is None:
            name, schema = self._schema_for(topic)
            ch = self._fx.Channel(topic, schema=self._fx.Schema(name=name, encoding="jsonschema",
                                                                 data=json.dumps(schema).encode()),
                                  message_encoding="json")
            self._channels[topic] = ch
        ch.log(data, log_time=log_time_ns)

    def close(self) -> None:
        stop = getattr(self._server, "stop", None)
        if stop is not None:
            stop()

"""Records and parse errors as plain JSON-able dicts (for `decode` and for logs)."""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from firmware_io.errors import ParseErrorEvent


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, (bytes, bytearray)):
        return v.hex()
    return v


def to_dict(item: Any) -> dict[str, Any]:
    """`{"record": <class name>, field: value, ...}`; a record may define `as_dict()` to present itself."""
    if hasattr(item, "as_dict"):
        return _plain(item.as_dict())
    d = {f.name: _plain(getattr(item, f.name)) for f in dataclasses.fields(item)}
    key = "error" if isinstance(item, ParseErrorEvent) else "record"
    return {key: type(item).__name__, **d}

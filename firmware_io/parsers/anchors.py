"""Anchor naming shared by the UWB parsers: devices name anchors by their own ids (NLink node id 0..255,
DWM1001 16-bit short address in hex, TREK1000 anchor index 0..3, tag-frame anchor byte); a cell names
them as it likes. `anchor_map` (device id string -> cell anchor name) translates; unmapped ids pass
through as the device's id string, so nothing is lost for lack of configuration."""
from __future__ import annotations

from typing import Mapping


def name(device_id: str, anchor_map: Mapping[str, str] | None) -> str:
    if anchor_map:
        return anchor_map.get(device_id, device_id)
    return device_id


def device_id(anchor: str, anchor_map: Mapping[str, str] | None) -> str:
    """Inverse of `name` (for encoders)."""
    if anchor_map:
        for dev, cell in anchor_map.items():
            if cell == anchor:
                return dev
    return anchor

"""WitMotion JY901 serial protocol: parser, IMU-sample assembler and encoder.

Wire format (WitMotion manual, docs/facts.md): 11-byte frames `0x55, type, 8 payload bytes, checksum`,
checksum = low byte of the sum of the first 10 bytes. Payload is four little-endian int16 words except
for 0x50 (time, bytes) and 0x56 (two int32: pressure Pa, height cm).

| type | content                         | scaling                                    |
|------|---------------------------------|--------------------------------------------|
| 0x50 | time YY MM DD hh mm ss ms(u16)  | as is                                      |
| 0x51 | acceleration x y z, temperature | v/32768*16 g ; temperature v/100 deg C     |
| 0x52 | angular rate x y z, (voltage)   | v/32768*2000 deg/s                         |
| 0x53 | angle roll pitch yaw, (version) | v/32768*180 deg                            |
| 0x54 | magnetic field x y z, (temp)    | raw counts                                 |
| 0x56 | pressure (int32), height (int32)| Pa, cm                                     |
| 0x59 | quaternion q0 q1 q2 q3          | v/32768 (q0 is the scalar part)            |

The parser resynchronises on the 0x55 header: a candidate with an unknown type byte or a failing checksum
costs one byte and the search goes on at the next 0x55, so a frame that starts inside a corrupted one is
still found. The 8-bit sum detects every single-byte error; two errors in one frame that cancel modulo 256
(about 1 in 256 of the frames hit twice) pass, a limit of the device protocol, not of this parser.

**Assembly rule** (`Jy901Assembler`): the module sends the frames of one output instant back to back in
ascending type order (0x50, 0x51, 0x52, 0x53, 0x54, 0x56, 0x59 as enabled). Frames are collected until
either the frame of type `close_type` (default 0x59, the last type the tag enables) arrives, or a frame
arrives whose type is not above the previous one (a new instant began; this also closes instants whose
last frame was lost). An instant becomes an `ImuSample` only if its acceleration frame arrived; its
`t_ns` is the receive time of the acceleration frame. Gyro and quaternion are None when their frames were
lost; a missing quaternion is rebuilt from the 0x53 Euler angles (Z-Y-X: yaw, pitch, roll) when present.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from firmware_io.errors import ParseError, ParseErrorEvent
from firmware_io.parsers.base import ParserStats
from firmware_io.parsers.binary import BYTE_SUM, FrameScanner, Framing
from firmware_io.records import ImuSample

PROTOCOL = "jy901"
HEADER = 0x55
FRAME_LEN = 11
PAYLOAD_AT = 2    # offset of the 8 payload bytes, after header and type
CHECKSUM_AT = 10  # offset of the checksum byte: the sum covers the bytes before it

TIME, ACC, GYRO, ANGLE, MAG, PRESSURE, QUAT = 0x50, 0x51, 0x52, 0x53, 0x54, 0x56, 0x59
# Every type the WitMotion protocol defines (0x55 port status, 0x57 GPS, 0x58 ground speed, 0x5A GPS
# accuracy are accepted and passed through raw, so a stream with them enabled does not count as garbage).
KNOWN_TYPES = frozenset(range(0x50, 0x5B))
KIND = {TIME: "time", ACC: "acc", GYRO: "gyro", ANGLE: "angle", MAG: "mag", PRESSURE: "pressure", QUAT: "quat"}

STANDARD_GRAVITY_MPS2 = 9.80665  # the module reports in g; this converts to m/s^2 (and back in the encoder)
ACC_MPS2_PER_LSB = 16.0 * STANDARD_GRAVITY_MPS2 / 32768.0
GYRO_RADPS_PER_LSB = math.radians(2000.0) / 32768.0
ANGLE_DEG_PER_LSB = 180.0 / 32768.0
QUAT_PER_LSB = 1.0 / 32768.0

_INT16X4 = struct.Struct("<4h")
_INT32X2 = struct.Struct("<2i")


@dataclass(frozen=True)
class Jy901Frame:
    """One checksum-valid JY901 frame: `frame_type` (0x50..0x5A) and its 8 raw payload bytes.
    `t_ns` is the receive time of the read that completed it. Scaled values: `values()`."""

    t_ns: int
    frame_type: int
    payload: bytes

    @property
    def kind(self) -> str:
        return KIND.get(self.frame_type, f"0x{self.frame_type:02x}")

    def words(self) -> tuple[int, int, int, int]:
        """The four little-endian int16 words of the payload (raw counts)."""
        return _INT16X4.unpack(self.payload)

    def values(self) -> dict[str, object]:
        """The payload in SI-ish units, keyed with units in the names."""
        t = self.frame_type
        if t == TIME:
            p = self.payload
            return {"time": {"year": 2000 + p[0], "month": p[1], "day": p[2], "hour": p[3], "minute": p[4],
                             "second": p[5], "millisecond": p[6] | p[7] << 8}}
        if t == PRESSURE:
            pa, cm = _INT32X2.unpack(self.payload)
            return {"pressure_pa": float(pa), "height_m": cm / 100.0}
        w = _INT16X4.unpack(self.payload)
        if t == ACC:
            return {"acc_mps2": [v * ACC_MPS2_PER_LSB for v in w[:3]], "temp_c": w[3] / 100.0}
        if t == GYRO:
            return {"gyro_radps": [v * GYRO_RADPS_PER_LSB for v in w[:3]]}
        if t == ANGLE:
            return {"angle_deg": [v * ANGLE_DEG_PER_LSB for v in w[:3]]}
        if t == MAG:
            return {"mag_raw": list(w[:3])}
        if t == QUAT:
            return {"quat_wxyz": [v * QUAT_PER_LSB for v in w]}
        return {"raw_words": list(w)}

    def as_dict(self) -> dict[str, object]:
        return {"record": "Jy901Frame", "t_ns": self.t_ns, "type": f"0x{self.frame_type:02x}", "kind": self.kind,
                **self.values()}


def _checksum_detail(buf: bytearray, i: int, length: int) -> str:
    return f"type 0x{buf[i + 1]:02x}"


# the type byte is judged only once the whole fixed-size frame is buffered
FRAMING = Framing(sync=HEADER, kinds=KNOWN_TYPES, header_len=FRAME_LEN, frame_length=FRAME_LEN, checksum=BYTE_SUM,
                  checksum_detail=_checksum_detail)


class Jy901Parser(FrameScanner):
    """Incremental JY901 frame parser. `feed(data, t_ns)` returns `Jy901Frame`s and `ParseErrorEvent`s.

    At most 10 bytes (an incomplete frame) are held between calls."""

    protocol = PROTOCOL
    framing = FRAMING

    def decode(self, buf: bytearray, i: int, length: int, t_ns: int) -> list[object]:
        return [Jy901Frame(t_ns, buf[i + 1], bytes(buf[i + PAYLOAD_AT:i + CHECKSUM_AT]))]


def decode_frame(frame: bytes, t_ns: int = 0) -> Jy901Frame:
    """Decode exactly one 11-byte frame; raise `ParseError` if it is not one."""
    if len(frame) != FRAME_LEN:
        raise ParseError(f"jy901: a frame is {FRAME_LEN} bytes, got {len(frame)}")
    if frame[0] != HEADER:
        raise ParseError(f"jy901: header 0x{frame[0]:02x}, expected 0x55")
    if frame[1] not in KNOWN_TYPES:
        raise ParseError(f"jy901: unknown frame type 0x{frame[1]:02x}")
    expected = BYTE_SUM.of(frame[:CHECKSUM_AT])
    if expected != frame[CHECKSUM_AT]:
        raise ParseError(f"jy901: checksum 0x{frame[CHECKSUM_AT]:02x}, computed 0x{expected:02x}")
    return Jy901Frame(t_ns, frame[1], bytes(frame[PAYLOAD_AT:CHECKSUM_AT]))


# ---------------------------------------------------------------------------------------------- assembly


def _quat_from_euler_deg(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    r, p, y = (math.radians(a) / 2.0 for a in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


class Jy901Assembler:
    """Turns the frames of one output instant into an `ImuSample` (the rule is in the module docstring).

    `push(frame, seq=None)` returns the samples completed by that frame (zero or one). `seq` is stored in
    the sample when the frames travel inside a numbered container (the tag frame). `incomplete` counts
    instants dropped because their acceleration frame was lost.
    """

    def __init__(self, close_type: int = QUAT, source: str = "imu") -> None:
        self.close_type = close_type
        self.source = source
        self._frames: dict[int, Jy901Frame] = {}
        self._seq: int | None = None
        self._last_type = -1
        self.incomplete = 0

    def push(self, frame: Jy901Frame, seq: int | None = None) -> list[ImuSample]:
        out: list[ImuSample] = []
        if frame.frame_type <= self._last_type:
            out.extend(self._close())
        if frame.frame_type == ACC:
            self._seq = seq
        self._frames[frame.frame_type] = frame
        self._last_type = frame.frame_type
        if frame.frame_type == self.close_type:
            out.extend(self._close())
        return out

    def flush(self) -> list[ImuSample]:
        """Close the instant in progress (end of a capture)."""
        return self._close()

    def _close(self) -> list[ImuSample]:
        frames, self._frames, self._last_type = self._frames, {}, -1
        if not frames:
            return []
        acc = frames.get(ACC)
        if acc is None:
            self.incomplete += 1
            return []
        a = acc.words()
        gyro = frames.get(GYRO)
        quat = frames.get(QUAT)
        angle = frames.get(ANGLE)
        q: tuple[float, float, float, float] | None = None
        if quat is not None:
            q = tuple(v * QUAT_PER_LSB for v in quat.words())  # type: ignore[assignment]
        elif angle is not None:
            w = angle.words()
            q = _quat_from_euler_deg(*(v * ANGLE_DEG_PER_LSB for v in w[:3]))
        g = None if gyro is None else tuple(v * GYRO_RADPS_PER_LSB for v in gyro.words()[:3])
        return [ImuSample(t_ns=acc.t_ns, acc_mps2=tuple(v * ACC_MPS2_PER_LSB for v in a[:3]),  # type: ignore[arg-type]
                          gyro_radps=g, quat_wxyz=q, seq=self._seq, source=self.source)]


class Jy901ImuStream:
    """Parser + assembler: bytes in, `ImuSample`s (and parse errors) out, for the runtime."""

    protocol = PROTOCOL

    def __init__(self, close_type: int = QUAT, source: str = "imu") -> None:
        self.parser = Jy901Parser()
        self.assembler = Jy901Assembler(close_type, source)

    @property
    def stats(self) -> ParserStats:
        return self.parser.stats

    def feed(self, data: bytes, t_ns: int) -> list[ImuSample | ParseErrorEvent]:
        out: list[ImuSample | ParseErrorEvent] = []
        for item in self.parser.feed(data, t_ns):
            if isinstance(item, Jy901Frame):
                out.extend(self.assembler.push(item))
            else:
                out.append(item)
        return out


# ---------------------------------------------------------------------------------------------- encoder


def _i16(x: float) -> int:
    v = int(round(x))
    return -32768 if v < -32768 else 32767 if v > 32767 else v


def encode_frame(frame_type: int, payload: bytes) -> bytes:
    """One frame from a type and 8 payload bytes (checksum appended)."""
    if len(payload) != 8:
        raise ParseError(f"jy901: payload is 8 bytes, got {len(payload)}")
    head = bytes((HEADER, frame_type)) + payload
    return head + bytes((BYTE_SUM.of(head),))


def encode_words(frame_type: int, words: tuple[int, int, int, int] | list[int]) -> bytes:
    """One frame from four int16 words (clamped to the int16 range, as the module saturates)."""
    return encode_frame(frame_type, _INT16X4.pack(*(_i16(w) for w in words)))


def encode_pressure(pressure_pa: float, height_m: float) -> bytes:
    """A 0x56 frame: pressure rounded to integer Pa, height to integer cm."""
    return encode_frame(PRESSURE, _INT32X2.pack(int(round(pressure_pa)), int(round(height_m * 100.0))))


def encode_imu_sample(sample: ImuSample, *, temp_c: float = 25.0, with_angle: bool = False) -> bytes:
    """The frames the module sends for one instant, in its order: 0x51 acc, 0x52 gyro (if present),
    0x53 angle (optional, from the quaternion), 0x59 quaternion (if present). Values are quantised
    exactly as the module quantises them (so parse(encode(s)) equals s up to one LSB)."""
    ax, ay, az = (a / ACC_MPS2_PER_LSB for a in sample.acc_mps2)
    out = [encode_words(ACC, (ax, ay, az, temp_c * 100.0))]
    if sample.gyro_radps is not None:
        out.append(encode_words(GYRO, [g / GYRO_RADPS_PER_LSB for g in sample.gyro_radps] + [0]))
    if with_angle and sample.quat_wxyz is not None:
        w, x, y, z = sample.quat_wxyz
        roll = math.degrees(math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
        pitch = math.degrees(math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))))
        yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        out.append(encode_words(ANGLE, [a / ANGLE_DEG_PER_LSB for a in (roll, pitch, yaw)] + [0]))
    if sample.quat_wxyz is not None:
        out.append(encode_words(QUAT, [q / QUAT_PER_LSB for q in sample.quat_wxyz]))
    return b"".join(out)

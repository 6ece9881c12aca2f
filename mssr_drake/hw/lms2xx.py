"""The SICK LMS 2xx serial protocol (docs/devices.md): the codec, bytes ⇄ values, no I/O.

A telegram is ``STX(0x02) ADR LEN_L LEN_H CMD DATA… [STATUS] CRC_L CRC_H``; LEN
counts CMD + DATA (+ STATUS in the scanner's replies). There is no end byte and
no escaping, so frames are found by length and CRC: :class:`TelegramStream`
takes bytes as they come and gives back the telegrams, the lone ACK (0x06) and
NAK (0x15) bytes, and counts what it had to skip, resynchronising after garbage
or a bad CRC by dropping one byte and searching again.

The driver over a pyserial port and the LeafSystem build on this module.
"""

import dataclasses as dc
import math
from typing import NamedTuple

import numpy as np
from numba import njit
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.errors import MssrError
from mssr_drake.hw.link import ReplyWait
from mssr_drake.hw.probe import DeviceProbe, ProbeSession
from mssr_drake.lms import (
    ABOVE_MAXIMUM,
    FLAG_SHIFT,
    RANGE_MASK,
    WORD_RANGE_M,
    beam_angles,
    beam_time_offsets,
    blind_corruptions,
    decode_words,
    sweep_pitch,
)
from mssr_drake.messages import LaserScan

STX, ACK, NAK = 0x02, 0x06, 0x15
HOST_ADDRESS = 0x00
#: The longest LEN of a telegram: a reply is at most 812 bytes [SICK §4.2] (LEN 806), and a
#: 401-value scan with its real-time indices 2 more [SICK T10-16].
MAX_LENGTH = 808
#: The scanner's own address at the factory; 0 is also the broadcast address [SICK T10-11].
SCANNER_ADDRESS = 0

# Commands (the host's) and the scanner's reply codes (the request's + 0x80).
CMD_MODE, CMD_SCAN, CMD_STATUS, CMD_TYPE, CMD_VARIANT = 0x20, 0x30, 0x31, 0x3A, 0x3B
CMD_READ_CONFIG, CMD_WRITE_CONFIG = 0x74, 0x77
REPLY_POWER_ON, REPLY_REFUSED, REPLY_MEASURED = 0x90, 0x92, 0xB0
MODE_INSTALLATION, MODE_STREAM, MODE_ON_REQUEST = 0x00, 0x24, 0x25
BAUD_MODES = {9600: 0x42, 19200: 0x41, 38400: 0x40, 500000: 0x48}
#: The variants: (angle [deg], resolution [1/100 deg]) -> values per scan.
VARIANTS = {(180, 100): 181, (180, 50): 361, (100, 100): 101, (100, 50): 201, (100, 25): 401}
UNIT_CM, UNIT_MM = 0, 1


class LmsProtocolError(MssrError, ValueError):
    """Bytes that are not a valid LMS 2xx telegram, or values a telegram cannot carry."""


def crc16_listing(data: bytes) -> int:
    """The LMS 2xx CRC-16 as the listing's C code computes it, byte by byte [SICK §9]
    (the reference :func:`crc16` is tested against)."""
    data = bytes(data)
    return int(_crc_listing(np.frombuffer(data, np.uint8), 0, len(data)))


@njit(cache=True)
def _crc_listing(buf, start, stop):
    """The listing's loop over ``buf[start:stop]`` (uint8), compiled."""
    crc = np.int64(0)
    prev = np.int64(0)
    for i in range(start, stop):
        b = np.int64(buf[i])
        if crc & 0x8000:
            crc = ((crc & 0x7FFF) << 1) ^ 0x8005
        else:
            crc = (crc << 1) & 0xFFFF
        crc ^= (prev << 8) | b
        prev = b
    return crc & 0xFFFF


@njit(cache=True)
def _good_frames(buf, pos, shortest, max_length):
    """The ends of the back-to-back whole frames from ``pos`` in ``buf`` (uint8) whose CRC
    (the listing's loop, compiled) is right, up to the first that is not whole or not
    right. (A stream's frames come back to back: its feed finds them in one pass.)"""
    n = buf.size
    ends = np.empty(max(1, (n - pos) // 8), np.int64)
    k = 0
    p = pos
    while n - p >= 4 and buf[p] == 0x02:
        length = np.int64(buf[p + 2]) | (np.int64(buf[p + 3]) << 8)
        stop = p + length + 6
        if length < shortest or length > max_length or n < stop:
            break
        if _crc_listing(buf, p, stop - 2) \
                != (np.int64(buf[stop - 2]) | (np.int64(buf[stop - 1]) << 8)):
            break
        ends[k] = stop
        k += 1
        p = stop
    return ends[:k]


def _crc_table(max_length: int) -> np.ndarray:
    """``T[k, b]``: what byte ``b`` adds to the CRC when ``k`` bytes follow it.

    Each step of the listing's loop multiplies the CRC by x modulo x¹⁶ + x¹⁵ + x² + 1
    (0x8005 with the dropped top bit) and adds ``prev << 8 | b``; over GF(2) the CRC of
    ``n`` bytes is therefore Σⱼ bⱼ·(x^k + x^(k+7)) mod P with k = n − 1 − j (the x^(k+7)
    term from the byte's second use as ``prev``, absent for the last byte, k = 0). The
    table holds those products, so a CRC is one gather and one XOR reduction."""
    powers = np.zeros(max_length + 16, np.uint32)          # x^m mod P
    c = 1
    for m in range(powers.size):
        powers[m] = c
        c = (((c & 0x7FFF) << 1) ^ 0x8005) if c & 0x8000 else c << 1
    k, bit = np.arange(max_length)[:, None], np.arange(8)
    term = powers[k + bit] ^ powers[k + 7 + bit]             # (k, bit)
    term[0] = powers[bit]                                    # the last byte: no second use
    has_bit = (np.arange(256)[:, None] >> bit) & 1           # (b, bit)
    table = np.zeros((max_length, 256), np.uint32)
    for j in range(8):
        table ^= np.where(has_bit[None, :, j] == 1, term[:, j, None], 0).astype(np.uint32)
    return table.astype(np.uint16)


#: The table, flat, with a last row of zeros (for a frame's own CRC bytes, see _frame_rows).
_CRC_TABLE = np.concatenate([_crc_table(4 + MAX_LENGTH + 2).ravel(), np.zeros(256, np.uint16)])
_CRC_ROW = np.arange(4 + MAX_LENGTH + 2) * 256
_ZERO_ROW = (4 + MAX_LENGTH + 2) * 256


def crc16(data: bytes) -> int:
    """The LMS 2xx CRC-16 over ``data`` (from STX to the byte before the CRC) [SICK §9]:
    the listing's CRC, computed for all bytes at once (see :func:`_crc_table`)."""
    return _crc_of(np.frombuffer(bytes(data), np.uint8))


_CRC_ROWS: dict[int, np.ndarray] = {}


def _frame_rows(size: int) -> np.ndarray:
    """The table rows of a ``size``-byte frame's bytes: ``k`` (bytes after it up to the
    CRC) for each byte the CRC covers, the zero row for the CRC's two (cached)."""
    rows = _CRC_ROWS.get(size)
    if rows is None:
        rows = _CRC_ROWS[size] = np.concatenate([_CRC_ROW[size - 3::-1], [_ZERO_ROW] * 2])
    return rows


def _crc_of(a: np.ndarray) -> int:
    """:func:`crc16` of a uint8 array."""
    if a.size > _CRC_ROW.size:
        return crc16_listing(a.tobytes())
    if a.size == 0:
        return 0
    return int(np.bitwise_xor.reduce(_CRC_TABLE[_frame_rows(a.size + 2)[:-2] + a]))


class Telegram(NamedTuple):
    """One telegram: its address, command (reply code), data, and a reply's status byte.
    (A named tuple: the stream makes one per scan, at line rate.)"""

    address: int
    command: int
    data: bytes = b""
    status: int | None = None

    @property
    def is_reply(self) -> bool:
        return self.status is not None


def encode_telegram(command: int, data: bytes = b"", *, address: int = HOST_ADDRESS,
                    status: int | None = None) -> bytes:
    """A whole telegram with its CRC (a reply when ``status`` is given)."""
    for name, value in (("address", address), ("command", command)):
        if not 0 <= value <= 0xFF:
            raise LmsProtocolError(f"LMS telegram: {name} {value} is not a byte")
    if status is not None and not 0 <= status <= 0xFF:
        raise LmsProtocolError(f"LMS telegram: status {status} is not a byte")
    body = bytes([command]) + bytes(data) + (bytes([status]) if status is not None else b"")
    if len(body) > MAX_LENGTH:
        raise LmsProtocolError(f"LMS telegram: {len(body)} bytes is longer than {MAX_LENGTH}")
    head = bytes([STX, address, len(body) & 0xFF, len(body) >> 8]) + body
    crc = crc16(head)
    return head + bytes([crc & 0xFF, crc >> 8])


def decode_telegram(frame: bytes, *, reply: bool) -> Telegram:
    """One whole telegram (``reply``: the scanner's, with a status byte)."""
    frame = bytes(frame)
    if len(frame) < 7 - (0 if reply else 1):
        raise LmsProtocolError(f"LMS telegram: {len(frame)} bytes is too short")
    if frame[0] != STX:
        raise LmsProtocolError(f"LMS telegram: starts with 0x{frame[0]:02X}, not STX")
    length = frame[2] | (frame[3] << 8)
    if length < (2 if reply else 1) or length > MAX_LENGTH:
        raise LmsProtocolError(f"LMS telegram: length {length} out of range")
    if len(frame) != 4 + length + 2:
        raise LmsProtocolError(f"LMS telegram: {len(frame)} bytes for a length of {length}")
    crc = frame[-2] | (frame[-1] << 8)
    if crc16(frame[:-2]) != crc:
        raise LmsProtocolError(f"LMS telegram: bad CRC 0x{crc:04X} "
                               f"(computed 0x{crc16(frame[:-2]):04X})")
    body = frame[4:4 + length]
    if reply:
        return Telegram(frame[1], body[0], body[1:-1], body[-1])
    return Telegram(frame[1], body[0], body[1:])


@dc.dataclass
class StreamCounters:
    telegrams: int = 0
    acks: int = 0
    naks: int = 0
    bad_crc: int = 0
    bad_length: int = 0
    bytes_skipped: int = 0


class TelegramStream:
    """The telegrams, ACKs and NAKs in a byte stream, found by length and CRC.

    ``feed(data)`` returns what became complete: :class:`Telegram` objects and the
    strings ``"ACK"`` and ``"NAK"``. A byte that starts no valid frame is skipped
    (counted); a frame whose CRC fails loses its first byte only, so a real frame
    that began inside it is still found. It never raises on any input.
    """

    def __init__(self, *, replies: bool = True):
        self.replies = replies
        self.buffer = bytearray()
        self.counters = StreamCounters()

    def feed(self, data: bytes) -> list:
        self.buffer += data
        buf, out, c = self.buffer, [], self.counters
        shortest = 2 if self.replies else 1
        pos, size = 0, len(buf)
        while pos < size:
            b = buf[pos]
            if b == STX:
                if size - pos < 4:
                    break
                length = buf[pos + 2] | (buf[pos + 3] << 8)
                if not shortest <= length <= MAX_LENGTH:
                    c.bad_length += 1
                    c.bytes_skipped += 1
                    pos += 1
                    continue
                if size < pos + length + 6:
                    # Incomplete, or a 0x02 inside other bytes that reads as a long frame: if
                    # a whole valid frame starts later in what has come, that one is real.
                    later = self._next_valid_frame(pos + 1)
                    if later is None:
                        break
                    c.bytes_skipped += later - pos
                    pos = later
                    continue
                good = self._frames_from(pos, out)
                if good:
                    pos = good
                    continue
                c.bad_crc += 1
                c.bytes_skipped += 1
            elif b == ACK or b == NAK:
                out.append("ACK" if b == ACK else "NAK")
                c.acks += b == ACK
                c.naks += b == NAK
            else:
                c.bytes_skipped += 1
            pos += 1
        del buf[:pos]
        return out

    def _frames_from(self, pos: int, out: list) -> int:
        """The run of back-to-back whole frames from ``pos`` (a streamed scan's usual
        case), found and CRC-checked in one compiled pass (:func:`_good_frames`); each good
        one up to the first bad one is appended to ``out``. Returns where the good run
        ends (0: the frame at ``pos`` is bad)."""
        buf = self.buffer
        ends = _good_frames(np.frombuffer(buf, np.uint8), pos, 2 if self.replies else 1,
                            MAX_LENGTH).tolist()
        start = pos
        for stop in ends:
            status = stop - 3 if self.replies else stop - 2
            out.append(Telegram(buf[start + 1], buf[start + 4], bytes(buf[start + 5:status]),
                                buf[status] if self.replies else None))
            start = stop
        self.counters.telegrams += len(ends)
        return start if ends else 0

    def _next_valid_frame(self, start: int):
        """The position of the first whole, valid telegram at or after ``start``, or None."""
        buf = self.buffer
        k = buf.find(STX, start)
        while k >= 0:
            if len(buf) - k >= 4:
                length = buf[k + 2] | (buf[k + 3] << 8)
                end = k + 4 + length + 2
                if (2 if self.replies else 1) <= length <= MAX_LENGTH and end <= len(buf):
                    try:
                        decode_telegram(bytes(buf[k:end]), reply=self.replies)
                        return k
                    except LmsProtocolError:
                        pass
            k = buf.find(STX, k + 1)
        return None


# --- requests (host -> scanner)

def request_status() -> bytes:
    return encode_telegram(CMD_STATUS)


def request_type() -> bytes:
    return encode_telegram(CMD_TYPE)


def request_scan() -> bytes:
    """One scan's measured values (``30 01``)."""
    return encode_telegram(CMD_SCAN, b"\x01")


def set_mode(mode: int, password: bytes = b"") -> bytes:
    """``20 mode``: 0x24 stream, 0x25 on request, 0x00 + "SICK_LMS" installation."""
    return encode_telegram(CMD_MODE, bytes([mode]) + password)


def set_baud(baud: int) -> bytes:
    if baud not in BAUD_MODES:
        raise LmsProtocolError(f"LMS: no baud rate {baud} (one of {sorted(BAUD_MODES)})")
    return set_mode(BAUD_MODES[baud])


def set_variant(angle: int, resolution_centideg: int) -> bytes:
    """``3B angle resolution``: the field (100° or 180°) and its resolution (25/50/100)."""
    if (angle, resolution_centideg) not in VARIANTS:
        raise LmsProtocolError(f"LMS: no variant {angle}°/{resolution_centideg / 100:g}° "
                               f"(0.25° only with the 100° field)")
    return encode_telegram(CMD_VARIANT, angle.to_bytes(2, "little")
                           + resolution_centideg.to_bytes(2, "little"))


# --- measured values (B0)

class MeasuredValues(NamedTuple):
    """A B0 telegram's values: the raw words, and in mm units the ranges and flag bits.
    (A named tuple, as :class:`Telegram`.)"""

    words: np.ndarray           # (n,) uint16
    unit: int                   # UNIT_CM or UNIT_MM
    status: int | None = None
    info: int | None = None     # the info word as it came (bits 10–13: a partial scan)

    def ranges_m(self) -> np.ndarray:
        """Ranges [m]; NaN for the error codes (0x1FF7 up: no echo, dazzle, too far)."""
        ranges = WORD_RANGE_M[self.words]
        return ranges if self.unit == UNIT_MM else ranges * 10.0

    def flags(self) -> np.ndarray:
        """Bits 13–15 (field A/B/dazzle, or the reflector level 0–7); 0 on error codes."""
        return decode_words(self.words)[1]


def encode_measured_values(words, *, unit: int = UNIT_MM) -> bytes:
    """A B0 telegram's data: the info word (values, unit), then one LE word per beam."""
    words = np.asarray(words, dtype=np.int64)
    if words.ndim != 1 or not 1 <= words.size <= 0x3FF:
        raise LmsProtocolError(f"LMS B0: {words.size} values (1 to 1023)")
    if words.min() < 0 or words.max() > 0xFFFF:
        raise LmsProtocolError("LMS B0: a value is not a 16-bit word")
    if unit not in (UNIT_CM, UNIT_MM):
        raise LmsProtocolError(f"LMS B0: unit {unit} (0 cm, 1 mm)")
    info = words.size | (unit << 14)
    return info.to_bytes(2, "little") + words.astype("<u2").tobytes()


def decode_measured_values(telegram: Telegram) -> MeasuredValues:
    """The values of a B0 reply."""
    if telegram.command != REPLY_MEASURED:
        raise LmsProtocolError(f"LMS: 0x{telegram.command:02X} is not a B0 telegram")
    data = telegram.data
    if len(data) < 2:
        raise LmsProtocolError("LMS B0: no info word")
    info = data[0] | (data[1] << 8)
    count, unit = info & 0x3FF, info >> 14
    if unit not in (UNIT_CM, UNIT_MM):
        raise LmsProtocolError(f"LMS B0: unit bits {unit:02b}")
    if len(data) != 2 + 2 * count:
        raise LmsProtocolError(f"LMS B0: {len(data) - 2} bytes for {count} values")
    # (little-endian on the line: on a little-endian host a view of the telegram's bytes)
    words = np.frombuffer(data, dtype=_LE_WORD, offset=2)
    if _SWAP_WORDS:
        words = words.astype(np.uint16)
    return MeasuredValues(words, unit, telegram.status, info)


_LE_WORD = np.dtype("<u2")
_SWAP_WORDS = not _LE_WORD.isnative


def measured_values_reply(words, *, status: int = 0x10, address: int = 0x80,
                          unit: int = UNIT_MM) -> bytes:
    """The scanner's whole B0 telegram (what an emulator sends)."""
    return encode_telegram(REPLY_MEASURED, encode_measured_values(words, unit=unit),
                           address=address, status=status)

# --- the other value formats: B6, B7, BE, BF and F5, and the info word they share

#: Reply codes of the value formats beside B0: means of n scans (mode 26h), a sub-range
#: (27h), measured values with field values (29h), means of a sub-range (28h), measured
#: values with reflectivity (2Bh; LMS211/221/291) [SICK T7-13; the codes as sicktoolbox
#: SickLMS2xx.cc (B6, B7, BF) and the GearBox / PLS command tables (BE, F5) name them].
REPLY_MEAN, REPLY_SUBRANGE, REPLY_FIELDS, REPLY_MEAN_SUBRANGE = 0xB6, 0xB7, 0xBE, 0xBF
REPLY_REFLECTIVITY = 0xF5
#: What comes before the info word in each format, (field, bytes) in order [sicktoolbox
#: _parseSickScanProfileB6/B7/BF; Player sicklms200 ReadLaserData (B7); BE as B7 is this
#: project's reading, unverified: docs/devices.md]. F5 has its own layout (parts, below).
VALUE_HEADERS = {REPLY_MEASURED: (), REPLY_MEAN: (("samples", 1),),
                 REPLY_SUBRANGE: (("start", 2), ("stop", 2)),
                 REPLY_FIELDS: (("start", 2), ("stop", 2)),
                 REPLY_MEAN_SUBRANGE: (("samples", 1), ("start", 2), ("stop", 2)),
                 REPLY_REFLECTIVITY: ()}
#: The info word [SICK T7-25]: bits 0–9 the count; 11–12 the partial scan's offset in
#: quarter degrees (x.00/.25/.50/.75), 13 a partial scan; 14–15 the unit.
COUNT_MASK, PARTIAL_SHIFT, PARTIAL_FLAG, UNIT_SHIFT = 0x03FF, 11, 1 << 13, 14
#: At most this many parts (beam ranges) in one F5 telegram (sicktoolbox: "between 1 and
#: 5" partial scans for mode 2Bh; unverified in SICK).
MAX_REFLECTIVITY_RANGES = 5
#: The longest reply telegram, STX to CRC [SICK §4.2]: 812 bytes, 804 of them data (a
#: 401-value B0). An F5 of one part carries at most 199 beams (8 + 4·199 = 804).
MAX_REPLY_BYTES = 812
MAX_REPLY_DATA = MAX_REPLY_BYTES - 8


def info_word(count: int, unit: int, partial: int | None = None) -> int:
    """The info word of ``count`` values in ``unit``; ``partial``: a partial scan's offset
    (0–3 quarter degrees), None for a whole scan [SICK T7-25]."""
    if not 0 <= count <= COUNT_MASK:
        raise LmsProtocolError(f"LMS: {count} values (0 to {COUNT_MASK})")
    if unit not in (UNIT_CM, UNIT_MM):
        raise LmsProtocolError(f"LMS: unit {unit} (0 cm, 1 mm)")
    if partial is not None and partial not in (0, 1, 2, 3):
        raise LmsProtocolError(f"LMS: partial-scan offset {partial} (0 to 3 quarter degrees)")
    flags = 0 if partial is None else PARTIAL_FLAG | (partial << PARTIAL_SHIFT)
    return count | flags | (unit << UNIT_SHIFT)


class ScanReply(NamedTuple):
    """One value telegram of any format (B0, B6, B7, BE, BF, F5): the raw words (1-based
    beams ``start`` … ``stop`` of the scan for a sub-range), the unit, the info word, the
    status; ``samples``: the scans a mean is over. F5: ``words`` are all its parts'
    distances, one part after the other, ``info`` the first part's info word, and
    ``reflectivity`` the parts, ((start, stop, uint16 reflectivity), …), start … stop the
    1-based beams of the scan (:meth:`parts` pairs them with their distances)."""

    command: int
    words: np.ndarray           # (n,) uint16
    unit: int
    info: int
    status: int | None = None
    samples: int | None = None
    start: int | None = None
    stop: int | None = None
    reflectivity: tuple = ()

    @property
    def partial(self) -> int | None:
        """The partial scan's offset [quarter degrees], None for a whole scan."""
        return (self.info >> PARTIAL_SHIFT) & 3 if self.info & PARTIAL_FLAG else None

    def measured(self) -> MeasuredValues:
        """The words as :class:`MeasuredValues` (their ranges, flags, the unit check)."""
        return MeasuredValues(self.words, self.unit, self.status, self.info)

    def parts(self) -> list:
        """F5's parts as (start, stop, distance words, reflectivity), in order."""
        out, at = [], 0
        for start, stop, values in self.reflectivity:
            out.append((start, stop, self.words[at:at + len(values)], values))
            at += len(values)
        return out


def encode_scan_reply(command: int, words, *, unit: int = UNIT_MM, partial: int | None = None,
                      samples: int | None = None, start: int | None = None,
                      stop: int | None = None, reflectivity=()) -> bytes:
    """The data of a ``command`` value telegram (see :data:`VALUE_HEADERS`): its header
    fields, the info word, the words LE. F5 (see :func:`encode_reflectivity`): ``words``
    are the parts' distances one after the other, ``reflectivity`` the parts."""
    if command not in VALUE_HEADERS:
        raise LmsProtocolError(f"LMS: 0x{command:02X} is not a value format")
    words = np.asarray(words, dtype=np.int64)
    if words.ndim != 1 or (words.size and (words.min() < 0 or words.max() > 0xFFFF)):
        raise LmsProtocolError(f"LMS {command:02X}: the values are not 16-bit words")
    if command == REPLY_REFLECTIVITY:
        return encode_reflectivity(words, reflectivity, unit=unit, partial=partial)
    fields = {"samples": samples, "start": start, "stop": stop}
    head = b""
    for name, size in VALUE_HEADERS[command]:
        value = fields[name]
        if value is None or not 0 <= value < 1 << (8 * size):
            raise LmsProtocolError(f"LMS {command:02X}: {name} {value} does not fit {size} byte(s)")
        head += int(value).to_bytes(size, "little")
    if start is not None and stop is not None and (start < 1 or stop - start + 1 != words.size):
        raise LmsProtocolError(f"LMS {command:02X}: beams {start}…{stop} are not the "
                               f"{words.size} values")
    return head + info_word(words.size, unit, partial).to_bytes(2, "little") \
        + words.astype("<u2").tobytes()


def encode_reflectivity(words, parts, *, unit: int = UNIT_MM,
                        partial: int | None = None) -> bytes:
    """F5's data, as CARMEN's sick.c ``sick_process_packet_remission`` reads it: the count
    of parts k (u16), then per part its beams a, b (u16, 1-based), an info word (count
    b − a + 1, ``unit``, ``partial``) and per beam its distance word and its reflectivity
    (u16 each, interleaved). ``words``: the parts' distances, one part after the other;
    ``parts``: ((a, b, reflectivity), …). (CARMEN reads k = 1 only: the repetition of
    (a, b, info, pairs) for k > 1 is this project's guess, docs/devices.md.) At most
    :data:`MAX_REPLY_DATA` bytes, the listing's longest reply."""
    words = np.asarray(words, dtype=np.int64)
    if not 1 <= len(parts) <= MAX_REFLECTIVITY_RANGES:
        raise LmsProtocolError(f"LMS F5: {len(parts)} parts (1 to {MAX_REFLECTIVITY_RANGES})")
    chunks, at = [len(parts).to_bytes(2, "little")], 0
    for first, last, values in parts:
        values = np.asarray(values, dtype=np.int64)
        n = last - first + 1
        if not 1 <= first <= last <= 0xFFFF or values.shape != (n,) or at + n > words.size \
                or values.min() < 0 or values.max() > 0xFFFF:
            raise LmsProtocolError(f"LMS F5: a part of beams {first}…{last} with "
                                   f"{values.size} reflectivity values and "
                                   f"{max(words.size - at, 0)} distances left")
        pairs = np.empty((n, 2), "<u2")
        pairs[:, 0], pairs[:, 1] = words[at:at + n], values
        chunks += [int(first).to_bytes(2, "little"), int(last).to_bytes(2, "little"),
                   info_word(n, unit, partial).to_bytes(2, "little"), pairs.tobytes()]
        at += n
    if at != words.size:
        raise LmsProtocolError(f"LMS F5: {words.size} distances for parts of {at} beams")
    data = b"".join(chunks)
    if len(data) > MAX_REPLY_DATA:
        raise LmsProtocolError(f"LMS F5: {len(data)} data bytes, more than the "
                               f"{MAX_REPLY_DATA} of an {MAX_REPLY_BYTES}-byte reply")
    return data


def decode_scan_reply(telegram: Telegram) -> ScanReply:
    """A value telegram of any format (see :data:`VALUE_HEADERS`), checked: its length
    against the info word's count (F5: each part's), the unit bits, a sub-range's beams
    against the count. The words are a view of the telegram's bytes (vectorised)."""
    command, data = telegram.command, telegram.data
    header = VALUE_HEADERS.get(command)
    if header is None:
        raise LmsProtocolError(f"LMS: 0x{command:02X} is not a value telegram")
    if command == REPLY_REFLECTIVITY:
        return _decode_reflectivity(telegram)
    at, fields = 0, {}
    for name, size in header:
        fields[name] = int.from_bytes(data[at:at + size], "little")
        at += size
    if len(data) < at + 2:
        raise LmsProtocolError(f"LMS {command:02X}: {len(data)} bytes, no info word")
    info = data[at] | (data[at + 1] << 8)
    count, unit = info & COUNT_MASK, info >> UNIT_SHIFT
    if unit not in (UNIT_CM, UNIT_MM):
        raise LmsProtocolError(f"LMS {command:02X}: unit bits {unit:02b}")
    at += 2
    if len(data) != at + 2 * count:
        raise LmsProtocolError(f"LMS {command:02X}: {len(data) - at} bytes for {count} values")
    start, stop = fields.get("start"), fields.get("stop")
    if start is not None and (start < 1 or stop - start + 1 != count):
        raise LmsProtocolError(f"LMS {command:02X}: beams {start}…{stop} for {count} values")
    words = np.frombuffer(data, dtype="<u2", count=count, offset=at).astype(np.uint16, copy=False)
    return ScanReply(command, words, unit, info, telegram.status, fields.get("samples"),
                     start, stop)


def _decode_reflectivity(telegram: Telegram) -> ScanReply:
    """An F5 telegram (the layout of :func:`encode_reflectivity`): each part's beams
    against its info word's count, the parts' info words alike but for the count, no
    byte left over. The pairs are one strided view per part."""
    data = telegram.data
    if len(data) < 2:
        raise LmsProtocolError("LMS F5: no count of parts")
    k = data[0] | (data[1] << 8)
    if not 1 <= k <= MAX_REFLECTIVITY_RANGES:
        raise LmsProtocolError(f"LMS F5: {k} parts (1 to {MAX_REFLECTIVITY_RANGES})")
    at, infos, words, parts = 2, [], [], []
    for _ in range(k):
        if len(data) < at + 6:
            raise LmsProtocolError("LMS F5: a part's beams and info word cut short")
        first, last, info = np.frombuffer(data, "<u2", 3, at).tolist()
        count = info & COUNT_MASK
        if info >> UNIT_SHIFT not in (UNIT_CM, UNIT_MM):
            raise LmsProtocolError(f"LMS F5: unit bits {info >> UNIT_SHIFT:02b}")
        if first < 1 or count < 1 or last - first + 1 != count:
            raise LmsProtocolError(f"LMS F5: beams {first}…{last} for {count} values")
        at += 6
        if len(data) < at + 4 * count:
            raise LmsProtocolError(f"LMS F5: {len(data) - at} bytes for {count} pairs")
        pairs = np.frombuffer(data, "<u2", 2 * count, at).reshape(count, 2)
        words.append(pairs[:, 0])
        parts.append((first, last, pairs[:, 1].astype(np.uint16, copy=False)))
        infos.append(info)
        at += 4 * count
    if at != len(data):
        raise LmsProtocolError(f"LMS F5: {len(data) - at} bytes after the last part")
    if len({info & ~COUNT_MASK for info in infos}) != 1:
        raise LmsProtocolError("LMS F5: the parts' info words differ beyond their counts")
    words = (words[0] if k == 1 else np.concatenate(words)).astype(np.uint16, copy=False)
    return ScanReply(REPLY_REFLECTIVITY, words, infos[0] >> UNIT_SHIFT, infos[0],
                     telegram.status, reflectivity=tuple(parts))


def scan_reply(command: int, words, *, status: int = 0x10, address: int = 0x80,
               unit: int = UNIT_MM, **fields) -> bytes:
    """The scanner's whole value telegram of ``command`` (what an emulator sends)."""
    return encode_telegram(command, encode_scan_reply(command, words, unit=unit, **fields),
                           address=address, status=status)



class ScanCheck:
    """The host's check of each B0 frame before its ranges are used (docs/devices.md §1).

    A frame is refused whole (``refused``, by reason) when its info word, length or status
    disagree with the scanner's setting: a count that is not the variant's, a unit that is
    not ``unit`` (mm), a partial-scan bit (the driver never asks for one), or a status whose
    error bits (0–2) say error or fatal or whose bit 6 says implausible values. In a frame
    that passes, the beams that a corruption the CRC cannot see explains
    (:func:`~mssr_drake.lms.blind_corruptions`, against the previous frame too) are dropped:
    their ranges NaN, their reflector bits 0, counted in ``beams_dropped`` — their words are
    kept as they came, so the map does not take them for "no echo" (it clears only for
    that code and "above the maximum").
    """

    def __init__(self, params, *, unit: int = UNIT_MM):
        self.count = len(beam_angles(params))
        self.unit = unit
        # a lone beam's step must exceed the range noise several times over (5σ, ≥ 2.5 cm)
        self.isolation = max(0.025, 5 * params.range_noise_std)
        self.previous = None
        self.refused = {}
        self.beams_dropped = 0

    def _refuse(self, reason: str):
        self.refused[reason] = self.refused.get(reason, 0) + 1
        return None, None, reason

    def check(self, values: MeasuredValues):
        """(ranges [m], reflector levels, None) of a frame that passes, with its dropped
        beams NaN; (None, None, reason) for a frame refused whole."""
        if len(values.words) != self.count:
            return self._refuse("count")
        if values.unit != self.unit:
            return self._refuse("unit")
        if values.info is not None and values.info & 0x3C00:
            return self._refuse("partial scan")
        if values.status is not None and ((values.status & 0x07) >= 3 or values.status & 0x40):
            return self._refuse("status")
        ranges, flags = values.ranges_m(), values.flags()
        drop = blind_corruptions(values.words, isolation=self.isolation, previous=self.previous)
        self.previous = values.words
        if drop.any():
            ranges, flags = ranges.copy(), flags.copy()
            ranges[drop], flags[drop] = np.nan, 0
            self.beams_dropped += int(drop.sum())
        return ranges, flags, None

    def counters(self) -> dict:
        return {"frames_refused": dict(self.refused), "beams_dropped": self.beams_dropped}


__all__ = ["ABOVE_MAXIMUM", "FLAG_SHIFT", "RANGE_MASK", "Lms2xxDriver", "Lms2xxScanner",
           "LmsProtocolError", "MeasuredValues", "ScanCheck", "ScanReply",
           "Telegram", "TelegramStream", "crc16", "decode_measured_values", "decode_scan_reply",
           "decode_telegram", "encode_measured_values", "encode_reflectivity",
           "encode_scan_reply", "encode_telegram",
           "info_word", "measured_values_reply", "request_scan", "request_status",
           "request_type", "scan_reply", "set_baud", "set_mode", "set_variant"]


# --- the driver (host side, over a SerialLink)

#: The scanner's replies to the mode (0x20) and variant (0x3B) requests, …
REPLY_MODE, REPLY_VARIANT, REPLY_STATUS, REPLY_TYPE = 0xA0, 0xBB, 0xB1, 0xBA
REPLY_RESET, REPLY_CONFIG, REPLY_WRITE_CONFIG = 0x91, 0xF4, 0xF7
#: The installation-mode password at the factory [SICK T7-11].
PASSWORD = b"SICK_LMS"
#: Why an A0 reply says a mode was not switched [SICK T7-19 as GearBox sickdefines.h
#: MODE_SWITCH_FAIL_BAD_PASSWORD / _LMS_FAULT, Robotics Library SickLms200.cpp and ARIA
#: ArLMS2xx.cpp read it; a first reading gave 01 for both: docs/devices.md §1].
MODE_REFUSALS = {0x01: "wrong password", 0x02: "LMS fault"}
#: 77h offset 5: the measuring mode in which bits 13–15 are the reflector level (8 m / 80 m)
#: [SICK T7-122 D]; the landmarks need it.
MEASURING_REFLECTOR = 0x01
#: B1's baud codes (offset 115) [SICK T7-34 B2].
STATUS_BAUDS = {0x8001: 500000, 0x8019: 38400, 0x8033: 19200, 0x8067: 9600}
#: Wait at least this long after a NAK before sending again [SICK §4.3].
NAK_PAUSE_S = 0.03


@dc.dataclass(frozen=True)
class ScannerStatus:
    """What a B1 status reply says (the offsets of docs/devices.md §1) [SICK T7-34]."""

    version: str
    operating_mode: int
    defective: bool
    measuring_mode: int
    angle: int                  # the variant's field [deg]
    resolution: int             # the variant's resolution [1/100 deg]
    baud: int | None
    address: int
    unit: int


def decode_status(telegram: Telegram) -> ScannerStatus:
    """A B1 telegram's status block (152 bytes)."""
    d = telegram.data
    if telegram.command != REPLY_STATUS or len(d) != 152:
        raise LmsProtocolError(f"LMS: 0x{telegram.command:02X} with {len(d)} bytes is not a "
                               f"B1 status (152 bytes)")
    u16 = lambda at: d[at] | (d[at + 1] << 8)                     # noqa: E731
    return ScannerStatus(version=d[0:7].decode("ascii", "replace").strip(),
                         operating_mode=d[7], defective=d[8] > 0, measuring_mode=d[101],
                         angle=u16(106), resolution=u16(108), baud=STATUS_BAUDS.get(u16(115)),
                         address=d[119], unit=d[121])


#: The 77h/F4h configuration's length [SICK T7-122].
CONFIG_LENGTH = 34


def configured(config: bytes, *, unit: int, measuring_mode: int) -> bytes:
    """``config`` (74h's 34 bytes) with the unit (offset 6) and measuring mode (offset 5)
    set, everything else as it was [SICK T7-122]."""
    if len(config) != CONFIG_LENGTH:
        raise LmsProtocolError(f"LMS: a configuration of {len(config)} bytes (34)")
    out = bytearray(config)
    out[5], out[6] = measuring_mode, unit
    return bytes(out)


class Lms2xxDriver:
    """The LMS 2xx start-up of docs/devices.md, then the streamed scans.

    ``start()``: find the baud rate (the target rate first, as a previous run leaves it,
    then 9600, 38400, 19200, 500 000) with a status request; values on request (which also
    ends a stream and installation mode); read the type and the configuration; set the
    variant if the status shows another; if the unit is not mm or the measuring mode not
    01 (reflector levels in bits 13–15), write the configuration in installation mode
    (an EEPROM write, so only then); raise the baud rate; stream. ``poll()``: the scans
    that arrived since (``MeasuredValues``), the stream resynchronising by itself;
    ``stop()`` ends the stream and goes back to 9600 baud. A refused request (0x92)
    raises LmsProtocolError. After a NAK it waits 30 ms and sends again; a request with
    no reply is sent once more (the scanner may miss one during a revolution). Replies
    from another address than the scanner's are ignored (counted in ``foreign``).
    """

    DETECT_ORDER = (9600, 38400, 19200, 500000)

    def __init__(self, link, *, variant=(180, 100), baud: int = 38400,
                 address: int = SCANNER_ADDRESS, reply_timeout: float = 0.3,
                 mode_timeout: float = 3.0, measuring_mode: int = MEASURING_REFLECTOR):
        if variant not in VARIANTS:
            raise LmsProtocolError(f"LMS: no variant {variant}")
        if baud not in BAUD_MODES:
            raise LmsProtocolError(f"LMS: no baud rate {baud}")
        if not 0 <= address <= 0x7F:
            raise LmsProtocolError(f"LMS: address {address} (0 to 127)")
        self.link, self.variant, self.baud, self.address = link, variant, baud, address
        self.measuring_mode = measuring_mode
        # ACK within 60 ms; a mode change can take 3 s (docs/devices.md)
        self.reply_timeout, self.mode_timeout = reply_timeout, mode_timeout
        self.stream = TelegramStream(replies=True)
        self.type_string = ""
        self.status: ScannerStatus | None = None
        self.config: bytes | None = None
        self.config_writes = 0
        self.scans = 0
        self.nak = 0
        self.resent = 0
        self.foreign = 0
        # 0x90 power-on telegrams seen while streaming: the scanner restarted (at 9600, values
        # on request) and must be started again (``needs_restart``).
        self.power_on_seen = 0
        self.needs_restart = False

    @property
    def flags_are_reflector_levels(self) -> bool:
        """Whether bits 13–15 are the reflector level (measuring mode 01) or field flags."""
        mode = self.config[5] if self.config is not None else self.measuring_mode
        return mode == MEASURING_REFLECTOR       # (not started, as in a replay: as it sets)

    def _telegram(self, frame: bytes) -> bytes:
        """``frame`` (built for address 0) addressed to this scanner."""
        if self.address == frame[1]:
            return frame
        return encode_telegram(frame[4], frame[5:-2], address=self.address)

    def _request(self, frame: bytes, reply_code: int, timeout: float | None = None, *,
                 attempts: int = 2):
        """Sends ``frame``; the reply telegram with ``reply_code`` (None on a time-out).
        Other telegrams that come meanwhile (streamed scans) are dropped. The wait runs on
        the link's clock (its write and read times), so that a replay of a recorded run
        reads as often as the run did and gets the same replies (a restart mid-run)."""
        import time

        frame = self._telegram(frame)
        timeout = self.reply_timeout if timeout is None else timeout
        # Whatever is still on the line (a late or repeated answer) is not this request's.
        self.stream.feed(self.link.read_available())
        for attempt in range(attempts):
            if attempt:
                self.resent += 1
            self.link.write(frame)
            wait = ReplyWait(self.link, timeout)
            nak = False
            while not nak:
                for item in self.stream.feed(self.link.read_available(wait=0.01)):
                    if item == "NAK":
                        self.nak += 1
                        nak = True
                    elif not isinstance(item, Telegram):
                        continue
                    elif item.address != 0x80 | self.address:
                        self.foreign += 1
                    elif item.command == REPLY_REFUSED:
                        raise LmsProtocolError(f"LMS: request 0x{frame[4]:02X} refused")
                    elif item.command == reply_code:
                        return item
                if wait.over():
                    break
            if nak:
                time.sleep(NAK_PAUSE_S)      # ≥ 30 ms after a NAK [SICK §4.3]
        return None

    @property
    def rates_to_try(self) -> tuple[int, ...]:
        """The rates ``detect_baud`` tries, in order: the target first (where a previous run
        left the scanner), then :attr:`DETECT_ORDER`."""
        return tuple(dict.fromkeys((self.baud,) + self.DETECT_ORDER))

    def detect_baud(self) -> int | None:
        for baud in self.rates_to_try:
            self.link.set_baudrate(baud)
            self.link.reset_input()
            self.stream = TelegramStream(replies=True)
            reply = self._request(request_status(), REPLY_STATUS, attempts=1)
            if reply is not None:
                self.status = decode_status(reply)
                return baud
        return None

    def _required(self, frame: bytes, reply_code: int, what: str, timeout=None) -> Telegram:
        reply = self._request(frame, reply_code, timeout)
        if reply is None:
            raise LmsProtocolError(f"LMS: {what}: no answer")
        return reply

    def _mode(self, mode: int, what: str, password: bytes = b"") -> None:
        reply = self._required(set_mode(mode, password), REPLY_MODE, what, self.mode_timeout)
        if reply.data[:1] != b"\x00":
            code = reply.data[0] if reply.data else None
            why = MODE_REFUSALS.get(code, "not 01, wrong password, nor 02, LMS fault")
            raise LmsProtocolError(f"LMS: {what}: not switched "
                                   f"(A0 {reply.data[:1].hex() or '(no data)'}: {why})")

    def start(self) -> None:
        baud = self.detect_baud()
        if baud is None:
            raise LmsProtocolError(f"LMS on {self.link.url}: no answer at "
                                   f"{', '.join(map(str, self.rates_to_try))} baud")
        self._mode(MODE_ON_REQUEST, "values on request")
        reply = self._request(request_type(), REPLY_TYPE)
        self.type_string = reply.data.decode("ascii", "replace") if reply else ""
        config = self._required(encode_telegram(CMD_READ_CONFIG), REPLY_CONFIG,
                                "configuration read").data
        wanted = configured(config, unit=UNIT_MM, measuring_mode=self.measuring_mode)
        if wanted != config:                 # an EEPROM write: only when needed [SICK §4.5]
            self._mode(MODE_INSTALLATION, "installation mode", PASSWORD)
            reply = self._required(encode_telegram(CMD_WRITE_CONFIG, wanted), REPLY_WRITE_CONFIG,
                                   "configuration write", self.mode_timeout)
            if reply.data[:1] != b"\x01" or reply.data[1:] != wanted:
                raise LmsProtocolError("LMS: the configuration (mm, measuring mode "
                                       f"{self.measuring_mode:02X}) was rejected")
            self.config_writes += 1
            self._mode(MODE_ON_REQUEST, "values on request")
        self.config = wanted
        if self.status is None or (self.status.angle, self.status.resolution) != self.variant:
            reply = self._request(set_variant(*self.variant), REPLY_VARIANT, self.mode_timeout)
            if reply is None or not reply.data or reply.data[0] != 0x01:
                raise LmsProtocolError(f"LMS: variant {self.variant} not accepted")
        if baud != self.baud:
            self._mode(BAUD_MODES[self.baud], f"the change to {self.baud} baud")
            self.link.set_baudrate(self.baud)
        self._mode(MODE_STREAM, "the stream")
        self.needs_restart = False

    def poll(self) -> list[MeasuredValues]:
        out = []
        for item in self.stream.feed(self.link.read_available()):
            if not isinstance(item, Telegram):
                continue
            if item.address != 0x80 | self.address:
                self.foreign += 1
            elif item.command == REPLY_POWER_ON:
                self.power_on_seen += 1
                self.needs_restart = True
            elif item.command == REPLY_MEASURED:
                try:
                    out.append(decode_measured_values(item))
                except LmsProtocolError:
                    self.stream.counters.bad_length += 1
        self.scans += len(out)
        return out

    def stop(self) -> None:
        """Ends the stream and leaves the scanner at 9600 baud, its power-on rate
        (docs/devices.md §1), so the next start finds it at once; best effort."""
        try:
            self._request(set_mode(MODE_ON_REQUEST), REPLY_MODE, 0.5, attempts=1)
            if getattr(self.link, "baudrate", STARTUP_BAUD) != STARTUP_BAUD and \
                    self._request(set_baud(STARTUP_BAUD), REPLY_MODE, 0.5, attempts=1):
                self.link.set_baudrate(STARTUP_BAUD)
        except LmsProtocolError:
            pass


# --- the LeafSystem

class Lms2xxScanner(LeafSystem):
    """The LMS 2xx on a serial port, behind the simulated scanner's ports.

    .. pydrake_system::

        name: Lms2xxScanner
        input_ports:
        - pitch_measured (optional)
        output_ports:
        - scan
        - pitch
        - age

    Every ``period`` it polls the (started) driver and makes each scan that came a
    ``LaserScan`` as the simulated scanner does: its words, ranges and reflector
    levels, its beams' angles and times (the frame taken as complete when it
    arrived), and their pitch — the tilt's measured pitch if ``pitch_measured`` is
    connected, else the sweep profile's. ``pitch`` is the sweep profile now: what the
    tilt servo is told, so the mount moves in step with the scans. ``age``: how old
    the latest scan is [s]. Every frame passes :class:`ScanCheck` first (``check``: what
    it refused and dropped).
    """

    #: No scan for this long while unparsable bytes come: the scanner restarted at another rate.
    SILENT_RESTART_S = 1.0

    def __init__(self, *, driver: Lms2xxDriver, params, period: float = 0.01):
        LeafSystem.__init__(self)
        self.driver, self.params = driver, params
        self.check = ScanCheck(params)
        self._last_restart = -math.inf
        self._silent_since = self._skipped_then = None
        self.angles = beam_angles(params)
        self.offsets = beam_time_offsets(params)
        self._pitch_in = self.DeclareVectorInputPort("pitch_measured", 1)
        self._scan = self.DeclareAbstractState(Value(LaserScan()))
        self.DeclareStateOutputPort("scan", self._scan)
        self.DeclareVectorOutputPort("pitch", BasicVector(1), self._calc_pitch)
        self.DeclareVectorOutputPort("age", BasicVector(1), self._calc_age,
                                     prerequisites_of_calc={
                                         self.abstract_state_ticket(self._scan),
                                         self.time_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def counters(self) -> dict:
        return {**self.check.counters(), "stream": vars(self.driver.stream.counters).copy(),
                "restarts_seen": self.driver.power_on_seen}

    def _frame(self, context) -> int:
        return context.get_abstract_state(int(self._scan)).get_value().frame

    def _in_sweep(self, t: float) -> bool:
        """Whether the scanner sweeps at ``t``: always (continuous), during the sweep's
        window (sweep), never (fixed). The hardware's frames come at the line's rate, not
        one per pitch step as in the simulation, so the sweep runs on the clock."""
        p = self.params
        return p.mode == "continuous" or (
            p.mode == "sweep" and p.sweep_start_time <= t <= p.sweep_start_time + p.sweep_duration)

    def _profile_pitch(self, times, now: float):
        """The sweep profile's pitch at ``times`` (fixed when no sweep is on at ``now``)."""
        return sweep_pitch(self.params, times, 0 if self._in_sweep(now)
                           else self.params.sweep_frames)

    def _calc_pitch(self, context, out):
        t = context.get_time()
        out.SetAtIndex(0, float(self._profile_pitch(t, t)))

    def _calc_age(self, context, out):
        scan = context.get_abstract_state(int(self._scan)).get_value()
        out.SetAtIndex(0, context.get_time() - scan.time if scan.frame >= 0 else np.inf)

    def _restart_needed(self, t: float, came: bool) -> bool:
        """Whether the scanner restarted: its ``90`` telegram came, or no scan came for
        ``SILENT_RESTART_S`` while bytes that parse as nothing did (a scanner back at its
        power-on rate sends its ``90`` at 9600 baud, garbage at the raised rate). A line
        that goes quiet is not restarted: the scans' age says it."""
        skipped = self.driver.stream.counters.bytes_skipped + len(self.driver.stream.buffer)
        if came or self._silent_since is None:
            self._silent_since, self._skipped_then = t, skipped
            return self.driver.needs_restart
        if t - self._silent_since >= self.SILENT_RESTART_S and skipped > self._skipped_then:
            self.driver.needs_restart = True
        return self.driver.needs_restart

    def _update(self, context, state):
        t = context.get_time()
        scans = self.driver.poll()
        if self._restart_needed(t, bool(scans)) and t - self._last_restart >= 2.0:
            self._last_restart = t           # the scanner restarted: start it again
            try:
                self.driver.start()
            except LmsProtocolError:
                pass                         # tried again in 2 s; the scans' age grows
            self._silent_since = None
        if not scans:
            return
        for values in scans:                 # (each checked: the check keeps the last)
            checked = self.check.check(values)
        ranges, level, refused = checked
        if refused is not None:
            return                           # counted in self.check (see ScanCheck)
        frame = self._frame(context) + len(scans)
        beam_times = t + self.offsets
        measured = float(self._pitch_in.Eval(context)[0]) \
            if self._pitch_in.HasValue(context) else math.nan
        if math.isfinite(measured):          # the tilt's reading, once there is one
            pitch = np.full(len(self.angles), measured)
        else:
            pitch = self._profile_pitch(beam_times, t)
        scan = LaserScan(frame=frame, time=t, sweep_frame=self._in_sweep(t),
                         angles=self.angles, beam_times=beam_times, pitch=pitch,
                         words=values.words.copy(), ranges=ranges,
                         reflector=(level if self.driver.flags_are_reflector_levels
                                    else np.zeros_like(level)).astype(np.uint8))
        state.get_mutable_abstract_state(int(self._scan)).set_value(scan)


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = Lms2xxDriver(link)
    driver.start()
    scans = []

    def poll():
        rows = [{"t": now(), **{f"range_{j}": r for j, r in enumerate(s.ranges_m())}}
                for s in driver.poll()]
        scans.extend(rows[:1])
        return rows

    return ProbeSession(
        poll=poll, close=driver.stop,
        summary=lambda: {"type": driver.type_string,
                         "values_per_scan": len(scans[0]) - 1 if scans else 0,
                         "stream": vars(driver.stream.counters)})


#: The rate the LMS 2xx starts at after power-on; the start-up raises it (docs/devices.md).
STARTUP_BAUD = 9600

PROBE = DeviceProbe("lms", baud=lambda hw: STARTUP_BAUD, open=_probe)

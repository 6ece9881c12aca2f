"""The SICK LMS 2xx serial protocol (docs/devices.md §1): bytes ⇄ values, no I/O.

A telegram is ``STX(0x02) ADR LEN_L LEN_H CMD DATA… [STATUS] CRC_L CRC_H``; LEN
counts CMD + DATA (+ STATUS in the scanner's replies). There is no end byte and
no escaping, so frames are found by length and CRC: :class:`TelegramStream`
takes bytes as they come and gives back the telegrams, the lone ACK (0x06) and
NAK (0x15) bytes, and counts what it had to skip, resynchronising after garbage
or a bad CRC by dropping one byte and searching again.

Besides the framing: the host's requests, the scanner's value telegrams (B0 and the
other formats), its status (B1) and its configuration (74h / 77h). The driver
(:mod:`~mssr_drake.hw.lms2xx.driver`) runs them over a serial link; the LeafSystem
(:mod:`~mssr_drake.hw.lms2xx.system`) makes scans of them.
"""

import dataclasses as dc
from typing import NamedTuple

import numpy as np
from numba import njit

from mssr_drake.errors import MssrError
from mssr_drake.lms import WORD_RANGE_M, decode_words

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
#: The rate the LMS 2xx starts at after power-on; the start-up raises it (docs/devices.md).
STARTUP_BAUD = 9600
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


# --- the replies of the start-up: mode, variant, status, type, configuration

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


#: The 77h/F4h configuration's length [SICK T7-122]; an LMS 200 of an older firmware gives
#: (and takes) 32 bytes, the same fields without the last two (several open drivers write 32
#: bytes to an LMS 200): the scanner's own length is read and written back.
CONFIG_LENGTH = 34
CONFIG_LENGTHS = (32, 34)


def configured(config: bytes, *, unit: int, measuring_mode: int) -> bytes:
    """``config`` (74h's 34 bytes, or an older firmware's 32) with the unit (offset 6) and
    measuring mode (offset 5) set, everything else as it was, of the same length
    [SICK T7-122]."""
    if len(config) not in CONFIG_LENGTHS:
        raise LmsProtocolError(f"LMS: a configuration of {len(config)} bytes (32 or 34)")
    out = bytearray(config)
    out[5], out[6] = measuring_mode, unit
    return bytes(out)


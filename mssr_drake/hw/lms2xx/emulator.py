"""The LMS 2xx's side of its protocol on a pseudo-terminal, as SICK's telegram listing
describes it (docs/devices.md §1).

Power-on: 9600 baud (or the rate ``66 01`` kept), values on request (mode 25h), the
factory variant 180°/0.5°, the configuration kept in its EEPROM (an LMS-211's factory
unit is cm, measuring mode 00: flag bits field A/B/dazzle), and the ``90`` power-on
telegram. It hears only telegrams at its own rate (anything else is framing errors to
a UART, so it sends garbage to a host at another rate too), for its own address or the
broadcast address 0; a request whose bytes have a gap over 6 ms is dropped; a bad CRC
is answered NAK; every request it accepts is answered ACK, then its reply: reset ``10``
(``91``, then ``90`` after ``reset_s``), modes ``20`` (installation with the password,
diagnostic, the password test, the four baud rates, on request, and the streams: every
scan ``24``, means ``26``, a sub-range ``27``, means of a sub-range ``28``, values with
field values ``29``, partial scans ``2A``, beam ranges with reflectivity ``2B``
(LMS211/221/291, 1° only), the minimum of each segment ``2C``), values ``30`` (all, the
minimum vertical distance, taught data, every 2nd, every 20th, the current partial scan),
status ``31`` (``B1``, 152 bytes), errors ``32``, counters ``35``, type ``3A``, variant
``3B``, the power-on baud ``66``, and the configuration ``74`` / ``77`` and part 2
``7B`` / ``7C`` (the writes in installation mode only). What it does not know, or a
parameter out of range, it refuses as the scanner refuses what it cannot do now:
``92``; a mode change while ``fault`` is set, ``A0 02`` (a wrong password stays ``A0 01``).
While streaming it sends a telegram at the first revolution boundary after the
line is free [SICK T10-17]. Each scan's words come from ``scan_words(values)`` in the
simulated scanner's form (mm, 13 bits, reflector level in bits 13–15) and go out in
the configured unit and measuring mode; the formats' layouts and what the listing does
not give are in docs/devices.md §1.
"""
import math
import time

import numpy as np

from mssr_drake.hw.emulators.pty import PtyDevice
from mssr_drake.hw.lms2xx import protocol as lms
from mssr_drake.lms import ABOVE_MAXIMUM, FLAG_SHIFT, MIRROR_HZ, NO_ECHO, RANGE_MASK, telegram_bytes

#: A gap longer than this between two bytes of a request drops it [SICK §4.3].
BYTE_GAP_S = 0.006
#: The 77h/74h configuration at the factory, T7-122's defaults (``unit`` set per type):
#: blanking 0, stop threshold 46h, sensitivity standard, availability 0, measuring mode 00,
#: unit, temporary field 0, subtractive fields 0, multiple evaluation 2, restart mode 02,
#: restart time 02, 2nd multiple evaluation 0, contours A/B/C (0, 0A, 0A, 50, 64),
#: pixel-oriented 0, single value 0, restart times B/C 0, dazzle multiple evaluation 2.
FACTORY_CONFIG = bytes([0, 0, 0x46, 0, 0, 0, 0, 0, 0, 2, 2, 2, 0]
                       + [0, 0x0A, 0x0A, 0x50, 0x64] * 3 + [0, 0, 0, 0, 2, 0])
#: The measuring modes 77h offset 5 accepts, and the distance bits of each [SICK T7-122 D];
#: 0Dh / 0Eh, "remission normalized / direct", as CARMEN's sick.c sick_parse_conf_data writes
#: them before it streams 2Bh (not in the listing's list, docs/devices.md §1; their distance
#: bits are not known: 13 as mode 00, no flag bits, which CARMEN's 16-bit read of F5's
#: distances agrees with).
MEASURING_BITS = {0x00: 13, 0x01: 13, 0x02: 13, 0x03: 14, 0x04: 14, 0x05: 15, 0x06: 15,
                  0x0D: 13, 0x0E: 13, 0x0F: 13, 0x3F: 13}
#: B1's baud codes (offset 115) [SICK T7-34 B2]: the driver's table, the other way round.
BAUD_CODES = {baud: code for code, baud in lms.STATUS_BAUDS.items()}
MODE_DIAGNOSTIC, MODE_TEST_PASSWORD = 0x10, 0x30
#: The streaming modes of the 20h request beyond 24h [SICK T7-13; the codes as sicktoolbox
#: SickLMS2xx.hh sick_lms_2xx_operating_mode_t and GearBox sickdefines.h name them].
(MODE_MEAN, MODE_SUBRANGE, MODE_MEAN_SUBRANGE, MODE_FIELDS, MODE_PARTIAL,
 MODE_REFLECTIVITY, MODE_SEGMENT_MINIMA) = range(0x26, 0x2D)
#: What each stream sends (2Ch's B0 is unverified: docs/devices.md).
STREAM_REPLIES = {lms.MODE_STREAM: lms.REPLY_MEASURED, MODE_MEAN: lms.REPLY_MEAN,
                  MODE_SUBRANGE: lms.REPLY_SUBRANGE, MODE_MEAN_SUBRANGE: lms.REPLY_MEAN_SUBRANGE,
                  MODE_FIELDS: lms.REPLY_FIELDS, MODE_PARTIAL: lms.REPLY_MEASURED,
                  MODE_REFLECTIVITY: lms.REPLY_REFLECTIVITY,
                  MODE_SEGMENT_MINIMA: lms.REPLY_MEASURED}
#: The scans a mean may be over (26h, 28h) [sicktoolbox _setSickOpModeMonitorStreamMeanValues:
#: 2 to 250; unverified in SICK].
MEAN_SAMPLES = range(2, 251)
#: The types that measure reflectivity (mode 2Bh, reply F5) [SICK T7-13 "LMS211/221/291";
#: sicktoolbox accepts only their S14 variants for its 50h stream].
REFLECTIVITY_TYPES = ("LMS211", "LMS221", "LMS291")
#: The one resolution mode 2Bh streams at [CARMEN laser_main.c: "remission values are only
#: available with 1.0 degree resolution!"; that the LMS refuses the others is inferred].
REFLECTIVITY_RESOLUTION = 100
#: The 30h requests [SICK T7-22, §7.5.1]: all values, the minimum vertical distance, taught
#: (field comparison) data, every 2nd value, every 20th value, the current partial scan.
(VALUES_ALL, VALUES_MIN_VERTICAL, VALUES_TAUGHT, VALUES_EVERY_2ND, VALUES_EVERY_20TH,
 VALUES_PARTIAL) = 0x01, 0x02, 0x03, 0x06, 0x07, 0x08
#: Configuration part 2 (7Bh / 7Ch) [SICK §7.50/7.51]: its length and fields are not in
#: the sources at hand (unverified, docs/devices.md); kept as a block, factory all zero.
CONFIG2_LENGTH = 32
CMD_RESET, CMD_ERRORS, CMD_COUNTERS, CMD_POWER_ON_BAUD = 0x10, 0x32, 0x35, 0x66
CMD_READ_CONFIG2, CMD_WRITE_CONFIG2 = 0x7B, 0x7C


def convert_words(words, config: bytes) -> np.ndarray:
    """Words in the simulated scanner's form (mm, 13-bit distance, codes from 1FF7h,
    reflector level in bits 13–15) as the scanner sends them in ``config``'s unit
    (offset 6: 0 cm, 1 mm) and measuring mode (offset 5): the distance in that mode's
    bits, the codes at the top of its range (3FFxh, 7FFxh), and in the bits above the
    distance the reflector level (mode 01) or nothing (field A/B/dazzle and fields A/B/C
    with no fields set, or no flag bits at all) [SICK T7-122 D, T10-13..T10-15]."""
    words = np.asarray(words, np.uint16).astype(np.int64)
    distance, level = words & RANGE_MASK, words >> FLAG_SHIFT
    code = distance >= ABOVE_MAXIMUM
    bits = MEASURING_BITS.get(config[5], 13)
    top = (1 << bits) - 1
    value = distance if config[6] == lms.UNIT_MM else np.round(distance / 10.0).astype(np.int64)
    value = np.where(code, top - (RANGE_MASK - distance),
                     np.minimum(value, top - (RANGE_MASK - ABOVE_MAXIMUM) - 1))
    flags = np.where(code, 0, level) if config[5] == 0x01 else 0
    return (value | (flags << FLAG_SHIFT)).astype(np.uint16)


def stream_period(size: int, acquisition: float, baud: int) -> float:
    """Seconds between two streamed telegrams of ``size`` bytes whose data takes
    ``acquisition`` seconds: one is sent when the last one has gone out, at the end of
    the first whole acquisition that starts after that; none is lost when it goes out
    within one acquisition [SICK §3.4, T10-17: e.g. 8 scans lost between two at 38400
    baud and 1°]."""
    line = size * 10 / baud
    lost = 0 if line <= acquisition else math.ceil(line / acquisition - 1e-9)
    return (lost + 1) * acquisition


def frame_period(values: int, resolution_centideg: int, baud: int) -> float:
    """Seconds between two streamed whole scans (B0): an acquisition is 1, 2 or 4
    revolutions for 1°, 0.5°, 0.25° [SICK §3.4]."""
    return stream_period(telegram_bytes(values), (100 / resolution_centideg) / MIRROR_HZ, baud)


def beam_angles_deg(variant) -> np.ndarray:
    """The beams' angles [deg] (0° right, 90° ahead): 0°…180° or 40°…140° in the
    variant's steps [SICK §7.5.2, Fig. 7-1/7-2]."""
    angle, resolution = variant
    start = 0.0 if angle == 180 else 40.0
    return start + np.arange(lms.VARIANTS[variant]) * resolution / 100.0


def _distance(words) -> tuple[np.ndarray, np.ndarray]:
    """The simulated form's distances [mm] and whether each is one (not a code)."""
    distance = np.asarray(words, np.uint16).astype(np.int64) & RANGE_MASK
    return distance, distance < ABOVE_MAXIMUM


def mean_words(scans) -> np.ndarray:
    """Each beam's mean over ``scans`` (k, n) (simulated form), rounded, without flag bits;
    a beam with no distance in any scan keeps the last scan's code (the listing does not
    say what a mean of codes is: unverified)."""
    distance, valid = _distance(scans)
    counted = valid.sum(axis=0)
    mean = np.round(np.where(valid, distance, 0).sum(axis=0) / np.maximum(counted, 1))
    return np.where(counted > 0, mean, distance[-1]).astype(np.uint16)


def min_vertical_distance(words, angles_deg) -> np.ndarray:
    """One word: the least distance along the 90° axis, d·sin θ, over the beams that
    measured one (the no-echo code when none did) — this project's reading of "minimum
    vertical distance" [SICK T7-22], unverified."""
    distance, valid = _distance(words)
    along = np.round(distance * np.sin(np.radians(angles_deg)))
    return np.array([along[valid].min() if valid.any() else NO_ECHO], np.uint16)


def segment_minima(words, segments) -> np.ndarray:
    """The least distance of each 1-based segment (start, stop) of ``words`` (simulated
    form), its no-echo code when it measured none (mode 2Ch: unverified)."""
    distance, valid = _distance(words)
    masked = np.where(valid, distance, RANGE_MASK + 1)
    return np.array([min(int(masked[a - 1:b].min()), NO_ECHO) for a, b in segments], np.uint16)


def reflectivity_bytes(ranges) -> int:
    """F5's data bytes for the beam ranges [(a, b), …]: k (u16), then per range a, b, the
    info word and 4 bytes a beam [CARMEN sick.c sick_process_packet_remission]."""
    return 2 + sum(6 + 4 * (b - a + 1) for a, b in ranges)


def partial_scan(words, variant, index: int):
    """Partial scan ``index`` of an interlaced scan: the beams index, index + k, … (k = 2
    or 4 revolutions for 0.5°, 0.25°), and its offset in quarter degrees (None for a 1°
    scan, which is whole in one revolution) [SICK §3.4, T7-25]."""
    k = 100 // variant[1]
    if k == 1:
        return np.asarray(words), None
    p = index % k
    return np.asarray(words)[p::k], p * variant[1] // 25


def reflectivity(words) -> np.ndarray:
    """Each beam's reflectivity, F5's u16 [CARMEN sick.c], from the simulated form's
    reflector level (bits 13–15) as level · 255/7, 0 for a code: a model; the LMS measures
    an echo amplitude, whose scale in F5 no source gives (unverified)."""
    distance, valid = _distance(words)
    level = np.asarray(words, np.uint16).astype(np.int64) >> FLAG_SHIFT
    return np.where(valid, np.round(level * 255 / 7), 0).astype(np.uint16)


class Lms2xxEmulator(PtyDevice):
    """The scanner (see the module's doc). ``baud``, ``mode``, ``variant``, ``config``
    are its state now; ``streaming`` is mode 24h; ``powered = False`` is a scanner
    switched off (deaf and mute). ``power_on()`` power-cycles it. ``received`` counts
    the requests by command, ``naks`` the bad CRCs, ``ignored`` the telegrams for
    another address, ``dropped`` the requests cut by a gap, ``eeprom_writes`` the 77h
    and 7Ch writes it took. ``garbage``: bytes to send before the next scan (fault
    tests). ``fault = True``: a fault in the LMS (B1 offset 8 says defective; every mode
    change answers ``A0 02`` and leaves the mode as it was). ``stream``: the parameters of
    the streaming mode now (``samples``, ``beams`` (start, stop), ``ranges`` [(start,
    stop), …]); ``partial_index``: the partial scan the next one is (it counts them);
    ``scan_reflectivity(words)``: the reflectivity (u16) of a scan's simulated words
    (default :func:`reflectivity`)."""

    def __init__(self, *, scan_words=None, scan_reflectivity=None,
                 type_string: str = "LMS211;30106",
                 version: str = "V02.10 ", scanner_address: int = 0, unit: int | None = None,
                 reset_s: float = 0.3, mode_change_s: float = 0.02, status: int = 0x10,
                 config_length: int = lms.CONFIG_LENGTH):
        super().__init__()
        if not 0 <= scanner_address <= 0x7F:
            raise ValueError(f"LMS emulator: address {scanner_address} (0 to 127)")
        self.type_string, self.version = type_string, version
        self.scanner_address = scanner_address
        config = bytearray(FACTORY_CONFIG)
        # T6-9: cm is the factory unit of an LMS211/221/291, mm of an LMS200/220
        config[6] = unit if unit is not None else (
            lms.UNIT_CM if type_string[:6] in ("LMS211", "LMS221", "LMS291") else lms.UNIT_MM)
        if config_length not in lms.CONFIG_LENGTHS:
            raise ValueError(f"LMS emulator: a configuration of {config_length} bytes (32, 34)")
        self.config = bytes(config[:config_length])   # (an older firmware's: 32 bytes)
        self.status_byte = status
        self.reset_s, self.mode_change_s = reset_s, mode_change_s
        self.scan_words = scan_words or (lambda n: np.full(n, 2000, np.uint16))
        self.scan_reflectivity = scan_reflectivity or reflectivity
        self.config2 = bytes(CONFIG2_LENGTH)  # part 2 at the factory: all zero (unverified)
        self.partial_index = 0
        self.stream: dict = {}
        self.power_on_baud = 0x00            # 66h: 00 9600 at power-on, 01 keep the set rate
        self.powered = True
        self.switch_ons = 0
        self.started = time.monotonic()
        self.received: dict[int, int] = {}
        self.naks = self.ignored = self.dropped = self.eeprom_writes = 0
        self.sent_scans = 0
        self.garbage = b""
        self.fault = False
        self._rx = bytearray()
        self._last_rx = 0.0
        self._deaf_until = 0.0
        self._power_on_at = None
        self.next_scan = 0.0
        self.baud = 9600
        self._reset_state()

    # --- state

    def _reset_state(self) -> None:
        """What a power-on sets [SICK T4-7, §7.3.2]: the rate (unless 66h kept it), values
        on request, the factory variant; the EEPROM's configuration stays."""
        if self.power_on_baud != 0x01:
            self.baud = 9600
        self.mode = lms.MODE_ON_REQUEST
        self.stream = {}
        self.variant = (180, 50)
        self.switch_ons += 1

    @property
    def streaming(self) -> bool:
        return self.mode == lms.MODE_STREAM

    @streaming.setter
    def streaming(self, on: bool) -> None:
        self.mode = lms.MODE_STREAM if on else lms.MODE_ON_REQUEST
        self.stream = {}
        self.next_scan = time.monotonic()

    @property
    def reply_address(self) -> int:
        return 0x80 | self.scanner_address

    def power_on(self) -> None:
        """A power cycle: the power-on state, and the ``90`` telegram at the power-on rate."""
        self._reset_state()
        self._power_on_at = None
        self._reply(lms.REPLY_POWER_ON, self._type_bytes())

    # --- the line

    def _send_line(self, data: bytes) -> None:
        """Bytes at the scanner's rate: what a host at another rate reads is garbage."""
        if not self.powered:
            return
        if self.host_baud() != self.baud:
            data = self.rng.integers(0, 256, len(data), dtype=np.uint8).tobytes()
        self.send(data)

    def _reply(self, command: int, data: bytes = b"") -> None:
        self._send_line(lms.encode_telegram(command, data, address=self.reply_address,
                                            status=self.status_byte))

    def on_bytes(self, data: bytes) -> None:
        now = time.monotonic()
        if not self.powered or now < self._deaf_until:
            return                           # off, or resetting: not listening
        if self.host_baud() != self.baud:
            self._rx.clear()                 # framing errors at the wrong rate: nothing heard
            return
        if self._rx and now - self._last_rx > BYTE_GAP_S:
            self._rx.clear()                 # the request's bytes came with a gap: ignored
            self.dropped += 1
        self._last_rx = now
        self._rx += data
        self._parse()

    def _parse(self) -> None:
        rx = self._rx
        while rx:
            start = rx.find(lms.STX)
            if start < 0:
                rx.clear()
                return
            del rx[:start]
            if len(rx) < 4:
                return
            length = rx[2] | (rx[3] << 8)
            if not 1 <= length <= lms.MAX_LENGTH:
                del rx[0]
                continue
            end = 4 + length + 2
            if len(rx) < end:
                return
            frame = bytes(rx[:end])
            del rx[:end]
            if frame[1] not in (self.scanner_address, 0):
                self.ignored += 1            # another scanner's: silence [SICK §4.3]
                continue
            if lms.crc16(frame[:-2]) != frame[-2] | (frame[-1] << 8):
                self.naks += 1
                self._send_line(bytes([lms.NAK]))
                continue
            self._handle(frame[4], frame[5:-2])

    # --- the requests

    def _handle(self, command: int, data: bytes) -> None:
        self.received[command] = self.received.get(command, 0) + 1
        self._send_line(bytes([lms.ACK]))
        handler = {CMD_RESET: self._reset, lms.CMD_MODE: self._mode,
                   lms.CMD_SCAN: self._scan_request, lms.CMD_STATUS: self._status,
                   CMD_ERRORS: self._errors, CMD_COUNTERS: self._counters,
                   lms.CMD_TYPE: self._type, lms.CMD_VARIANT: self._variant,
                   CMD_POWER_ON_BAUD: self._power_on_baud,
                   lms.CMD_READ_CONFIG: self._read_config,
                   lms.CMD_WRITE_CONFIG: self._write_config,
                   CMD_READ_CONFIG2: self._read_config2,
                   CMD_WRITE_CONFIG2: self._write_config2}.get(command)
        if handler is None or not handler(data):
            self._reply(lms.REPLY_REFUSED)   # unknown, or not possible now [SICK §7.3.4]

    def _reset(self, data: bytes) -> bool:
        time.sleep(0.01)                     # 91h after ≈ 10 ms [SICK §7.3.1]
        self._reply(0x91)
        now = time.monotonic()
        self._deaf_until = self._power_on_at = now + self.reset_s
        self.mode = lms.MODE_ON_REQUEST
        return True

    def _mode(self, data: bytes) -> bool:
        if not data:
            return False
        code, params = data[0], data[1:]
        if code == MODE_TEST_PASSWORD:
            self._reply(lms.REPLY_MODE, b"\x00" if params == lms.PASSWORD else b"\x01")
            return True
        if code == lms.MODE_INSTALLATION and params != lms.PASSWORD:
            self._reply(lms.REPLY_MODE, b"\x01")     # wrong password [SICK T7-19]
            return True
        if self.fault and (code in lms.BAUD_MODES.values() or code in STREAM_REPLIES or code in
                           (lms.MODE_INSTALLATION, lms.MODE_ON_REQUEST, MODE_DIAGNOSTIC)):
            # not switched: a fault in the LMS [SICK T7-19 as GearBox sickdefines.h,
            # Robotics Library SickLms200.cpp and ARIA ArLMS2xx.cpp read it]
            self._reply(lms.REPLY_MODE, b"\x02")
            return True
        if code in lms.BAUD_MODES.values():
            self._reply(lms.REPLY_MODE, b"\x00")
            time.sleep(0.002)                # the answer goes out at the old rate
            self.baud = {c: b for b, c in lms.BAUD_MODES.items()}[code]
            return True
        if code in (lms.MODE_INSTALLATION, lms.MODE_ON_REQUEST, MODE_DIAGNOSTIC):
            stream = {}
        elif code in STREAM_REPLIES:
            stream = self._stream_parameters(code, params)
            if stream is None:
                return False                 # a parameter out of range: 92 [SICK §7.3.4]
        else:
            return False                     # 20h–23h, 2Eh, …: not emulated
        time.sleep(self.mode_change_s)       # a mode change takes its time [SICK §4.3]
        self.mode, self.stream = code, stream
        self.next_scan = time.monotonic()
        self._reply(lms.REPLY_MODE, b"\x00")
        return True

    def _stream_parameters(self, code: int, params: bytes):
        """A streaming mode's parameters, checked (None: out of range, or a mode this
        type has not) [sicktoolbox _switchSickOperatingMode and its checks: 26h n, 27h /
        29h start stop (u16, 1-based), 28h n start stop, 2Bh / 2Ch a u16 count then that
        many (start, stop); 24h and 2Ah none; extra bytes ignored, SICK §4.4]. 2Bh only
        on the types with reflectivity, at 1° (CARMEN's condition), and only ranges whose
        F5 fits the listing's 812-byte reply (one range: at most 181 beams, 1° whole)."""
        u16 = lambda at: int.from_bytes(params[at:at + 2], "little")    # noqa: E731
        values = lms.VARIANTS[self.variant]

        def beams(at, last=values):
            if len(params) < at + 4:
                return None
            start, stop = u16(at), u16(at + 2)
            return (start, stop) if 1 <= start <= stop <= last else None

        if code in (lms.MODE_STREAM, MODE_PARTIAL):
            return {}
        if code == MODE_MEAN:
            ok = params[:1] and params[0] in MEAN_SAMPLES
            return {"samples": params[0]} if ok else None
        if code in (MODE_SUBRANGE, MODE_FIELDS):
            pair = beams(0)
            return {"beams": pair} if pair else None
        if code == MODE_MEAN_SUBRANGE:
            pair = beams(1)
            ok = pair and params[0] in MEAN_SAMPLES
            return {"samples": params[0], "beams": pair} if ok else None
        # 2Bh / 2Ch: a count (1 to 5), then that many (start, stop) [CARMEN sick.c
        # sick_start_continuous_remission_part_mode: 20 2B 01 00 01 00 n 00]
        if code == MODE_REFLECTIVITY and (self.type_string[:6] not in REFLECTIVITY_TYPES
                                          or self.variant[1] != REFLECTIVITY_RESOLUTION):
            return None                      # an LMS200/220 measures no reflectivity; 1° only
        n = u16(0) if len(params) >= 2 else 0
        if not 1 <= n <= lms.MAX_REFLECTIVITY_RANGES:
            return None                      # an invalid segment count: 92 (docs/devices.md §1)
        ranges = [beams(2 + 4 * j) for j in range(n)]
        if not all(ranges):
            return None
        if code == MODE_REFLECTIVITY and reflectivity_bytes(ranges) > lms.MAX_REPLY_DATA:
            return None                      # an F5 longer than 812 bytes [SICK §4.2]
        return {"ranges": ranges}

    def _scan_request(self, data: bytes) -> bool:
        """30h [SICK T7-22]: B0 with all values, the minimum vertical distance (one value),
        taught data (no fields taught: the variant's count of zero words, unverified),
        every 2nd or every 20th value, or the current partial scan."""
        kind = data[0] if data else None
        if kind not in (VALUES_ALL, VALUES_MIN_VERTICAL, VALUES_TAUGHT, VALUES_EVERY_2ND,
                        VALUES_EVERY_20TH, VALUES_PARTIAL):
            return False                     # 04h, 05h, …: not emulated
        n = lms.VARIANTS[self.variant]
        partial = None
        if kind == VALUES_TAUGHT:
            words = np.zeros(n, np.uint16)
        else:
            words = np.asarray(self.scan_words(n), np.uint16)
        if kind == VALUES_MIN_VERTICAL:
            words = min_vertical_distance(words, beam_angles_deg(self.variant))
        elif kind == VALUES_EVERY_2ND:
            words = words[::2]
        elif kind == VALUES_EVERY_20TH:
            words = words[::20]
        elif kind == VALUES_PARTIAL:
            words, partial = self._next_partial(words)
        self._send_values(lms.REPLY_MEASURED, words, partial=partial)
        return True

    def _status(self, data: bytes) -> bool:
        self._reply(lms.REPLY_STATUS, self.status_block())
        return True

    def status_block(self) -> bytes:
        """B1's 152 data bytes [SICK T7-34; offsets as docs/devices.md §1 gives them]."""
        b = bytearray(152)
        b[0:7] = self.version.encode("ascii")[:7].ljust(7)
        b[7] = self.mode
        b[8] = 1 if self.fault else 0        # > 0: defective [SICK T7-34 C]
        b[66:68] = round(1e6 / MIRROR_HZ / 90).to_bytes(2, "little")   # µs per 1/90 rev
        b[101] = self.config[5]
        b[106:108] = self.variant[0].to_bytes(2, "little")
        b[108:110] = self.variant[1].to_bytes(2, "little")
        b[110], b[111] = self.config[10], self.config[11]
        b[115:117] = BAUD_CODES[self.baud].to_bytes(2, "little")
        b[117] = self.config[9]
        b[118] = 1 if self.power_on_baud == 0x01 else 0
        b[119] = self.scanner_address
        b[121] = self.config[6]
        b[123:130] = b"V01.01 "
        return bytes(b)

    def _errors(self, data: bytes) -> bool:
        self._reply(0xB2)                    # no errors: no (type, number) pairs [SICK T7-39]
        return True

    def _counters(self, data: bytes) -> bool:
        hours = int((time.monotonic() - self.started) / 3600)
        self._reply(0xB5, (hours // 2).to_bytes(2, "little")
                    + self.switch_ons.to_bytes(2, "little"))
        return True

    def _type_bytes(self) -> bytes:
        return f"{self.type_string};{self.version}".encode("ascii")

    def _type(self, data: bytes) -> bool:
        self._reply(lms.REPLY_TYPE, self._type_bytes())
        return True

    def _variant(self, data: bytes) -> bool:
        if len(data) != 4:
            return False
        wanted = (int.from_bytes(data[:2], "little"), int.from_bytes(data[2:], "little"))
        ok = wanted in lms.VARIANTS
        if ok:
            self.variant = wanted
        a, r = self.variant                  # refused: the variant kept is echoed
        self._reply(lms.REPLY_VARIANT, bytes([1 if ok else 0]) + a.to_bytes(2, "little")
                    + r.to_bytes(2, "little"))
        return True

    def _power_on_baud(self, data: bytes) -> bool:
        if len(data) != 1:
            return False
        ok = data[0] in (0x00, 0x01, 0x02)
        if ok:
            self.power_on_baud = data[0]
        self._reply(0xE6, bytes([1 if ok else 0, data[0]]))
        return True

    def _read_config(self, data: bytes) -> bool:
        self._reply(0xF4, self.config)
        return True

    def _read_config2(self, data: bytes) -> bool:
        self._reply(0xFB, self.config2)      # [SICK §7.50]
        return True

    def _write_config2(self, data: bytes) -> bool:
        """7Ch: part 2, in installation mode, as 77h is [SICK §7.51, T7-124]: ``FC 01`` and
        the block now active (its fields unverified: any block of the length is taken)."""
        if self.mode != lms.MODE_INSTALLATION or len(data) != CONFIG2_LENGTH:
            return False
        self.config2 = bytes(data)
        self.eeprom_writes += 1
        self._reply(0xFC, b"\x01" + self.config2)
        return True

    def _write_config(self, data: bytes) -> bool:
        if self.mode != lms.MODE_INSTALLATION or len(data) != len(self.config):
            return False                     # only in installation mode [SICK T7-124]
        valid = data[5] in MEASURING_BITS and data[6] in (lms.UNIT_CM, lms.UNIT_MM) \
            and 1 <= data[9] <= 125
        if valid:
            self.config = bytes(data)
            self.eeprom_writes += 1
        self._reply(0xF7, bytes([1 if valid else 0]) + self.config)
        return True

    # --- scans

    def _next_partial(self, words):
        """The next partial scan of ``words`` (a whole scan) and its offset; they follow
        one another as the mirror turns (x.00, x.50 at 0.5°; x.00 … x.75 at 0.25°)."""
        part, offset = partial_scan(words, self.variant, self.partial_index)
        self.partial_index += 1
        return part, offset

    def _send_values(self, command: int, words, **fields) -> None:
        """One value telegram of ``words`` (simulated form) in the configured unit and
        measuring mode."""
        if self.garbage:
            self.send(self.garbage)
            self.garbage = b""
        self._send_line(lms.scan_reply(command, convert_words(words, self.config),
                                       address=self.reply_address, unit=self.config[6],
                                       status=self.status_byte, **fields))
        self.sent_scans += 1

    def _send_scan(self) -> None:
        self._send_values(lms.REPLY_MEASURED, self.scan_words(lms.VARIANTS[self.variant]))

    def _send_stream(self) -> None:
        """The streaming mode's next telegram [SICK T7-13]."""
        n, mode, p = lms.VARIANTS[self.variant], self.mode, self.stream
        reply = STREAM_REPLIES[mode]
        if mode in (MODE_MEAN, MODE_MEAN_SUBRANGE):
            scans = np.array([self.scan_words(n) for _ in range(p["samples"])], np.uint16)
            words, fields = mean_words(scans), {"samples": p["samples"]}
        else:
            words, fields = np.asarray(self.scan_words(n), np.uint16), {}
        if "beams" in p:
            start, stop = p["beams"]
            words = words[start - 1:stop]    # (a variant changed since: what is left)
            if not len(words):
                return
            fields.update(start=start, stop=start + len(words) - 1)
        if mode == MODE_PARTIAL:
            words, fields["partial"] = self._next_partial(words)
        if mode == MODE_REFLECTIVITY:
            # only the ranges' beams, each with its reflectivity (a variant changed since:
            # what is left of them; at another resolution than 1°, nothing)
            if self.variant[1] != REFLECTIVITY_RESOLUTION:
                return
            level = np.asarray(self.scan_reflectivity(words), np.int64)
            ranges = [(a, min(b, n)) for a, b in p["ranges"] if a <= n]
            if not ranges:
                return
            fields["reflectivity"] = [(a, b, level[a - 1:b]) for a, b in ranges]
            words = np.concatenate([words[a - 1:b] for a, b in ranges])
        elif mode == MODE_SEGMENT_MINIMA:
            words = segment_minima(words, p["ranges"])
        self._send_values(reply, words, **fields)

    def _stream_bytes(self) -> int:
        """A telegram's size in the streaming mode now (for its period)."""
        n, p = lms.VARIANTS[self.variant], self.stream
        if "beams" in p:
            n = p["beams"][1] - p["beams"][0] + 1
        if self.mode == MODE_REFLECTIVITY:
            return 8 + reflectivity_bytes(p["ranges"])
        if self.mode == MODE_PARTIAL:
            n = len(partial_scan(np.zeros(n), self.variant, 0)[0])
        if self.mode == MODE_SEGMENT_MINIMA:
            n = len(p["ranges"])
        extra = sum(size for _, size in lms.VALUE_HEADERS[STREAM_REPLIES[self.mode]])
        return telegram_bytes(n) + extra

    def frame_period(self) -> float:
        """Seconds between two streamed telegrams: a whole scan's acquisition (n of them
        for a mean; one revolution at 1°, as 2Bh's), one revolution for a partial scan
        [SICK §3.4, T7-13]."""
        if self.mode not in STREAM_REPLIES:  # (not streaming: as a whole scan would)
            return frame_period(lms.VARIANTS[self.variant], self.variant[1], self.baud)
        revolutions = 100 / self.variant[1]
        if self.mode == MODE_PARTIAL:
            revolutions = 1
        elif self.mode in (MODE_MEAN, MODE_MEAN_SUBRANGE):
            revolutions *= self.stream["samples"]
        return stream_period(self._stream_bytes(), revolutions / MIRROR_HZ, self.baud)

    def on_tick(self) -> None:
        now = time.monotonic()
        if self._power_on_at is not None and now >= self._power_on_at:
            self.power_on()
        if self.powered and self.mode in STREAM_REPLIES and now >= self.next_scan:
            self.next_scan += self.frame_period()
            if self.next_scan < now:         # the thread was held up: the mirror went on
                self.next_scan = now + self.frame_period()
            self._send_stream()

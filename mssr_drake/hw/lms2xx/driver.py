"""The LMS 2xx driver (docs/devices.md §1): the scanner's start-up and its streamed scans
over a serial link, with the waits the protocol asks for (a reply's, a mode change's, the
pause after a NAK), and the ``PROBE`` that ``mssr hw probe`` reads it by.
"""

from mssr_drake.hw.link import ReplyWait
from mssr_drake.hw.lms2xx.protocol import (
    BAUD_MODES,
    CMD_READ_CONFIG,
    CMD_WRITE_CONFIG,
    MEASURING_REFLECTOR,
    MODE_INSTALLATION,
    MODE_ON_REQUEST,
    MODE_REFUSALS,
    MODE_STREAM,
    PASSWORD,
    REPLY_CONFIG,
    REPLY_MEASURED,
    REPLY_MODE,
    REPLY_POWER_ON,
    REPLY_REFUSED,
    REPLY_STATUS,
    REPLY_TYPE,
    REPLY_VARIANT,
    REPLY_WRITE_CONFIG,
    SCANNER_ADDRESS,
    STARTUP_BAUD,
    UNIT_MM,
    VARIANTS,
    LmsProtocolError,
    MeasuredValues,
    ScannerStatus,
    Telegram,
    TelegramStream,
    configured,
    decode_measured_values,
    decode_status,
    encode_telegram,
    request_status,
    request_type,
    set_baud,
    set_mode,
    set_variant,
)
from mssr_drake.hw.probe import DeviceProbe, ProbeSession

#: Wait at least this long after a NAK before sending again [SICK §4.3].
NAK_PAUSE_S = 0.03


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


PROBE = DeviceProbe("lms", baud=lambda hw: STARTUP_BAUD, open=_probe)

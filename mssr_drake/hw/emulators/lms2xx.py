"""The LMS 2xx's side of its protocol on a pseudo-terminal (docs/devices.md).

Power-on: 9600 baud, values on request, the 180°/1° variant. It answers only when
the host's tty is at its own rate (a wrong rate is garbage to a real scanner),
ACKs every well-formed request and NAKs a bad CRC, answers status, type, variant,
mode and baud-rate requests (switching its rate after the answer), sends one scan
on ``30 01``, and while streaming sends a scan as often as the line allows. Each
scan's words come from ``scan_words(values)`` (e.g. the simulated scanner's).
"""

import time

import numpy as np

from mssr_drake.hw import lms2xx as lms
from mssr_drake.hw.emulators.pty import PtyDevice
from mssr_drake.lms import MIRROR_HZ, telegram_bytes


class Lms2xxEmulator(PtyDevice):
    def __init__(self, *, scan_words=None, type_string: str = "LMS211;30106", address=0x80):
        super().__init__()
        self.baud = 9600
        self.variant = (180, 100)
        self.streaming = False
        self.address = address
        self.type_string = type_string
        self.scan_words = scan_words or (lambda n: np.full(n, 2000, np.uint16))
        self.requests = lms.TelegramStream(replies=False)
        self.next_scan = 0.0
        self.sent_scans = 0
        self.garbage = b""               # bytes to put before the next scan (fault tests)

    def _reply(self, command: int, data: bytes = b"", status: int = 0x10) -> None:
        self.send(lms.encode_telegram(command, data, address=self.address, status=status))

    def on_bytes(self, data: bytes) -> None:
        if self.host_baud() != self.baud:
            return                         # framing errors at the wrong rate: nothing heard
        for item in self.requests.feed(data):
            if isinstance(item, lms.Telegram):
                self._handle(item)
        if self.requests.counters.bad_crc:
            self.requests.counters.bad_crc = 0
            self.send(bytes([lms.NAK]))

    def _handle(self, t: lms.Telegram) -> None:
        self.send(bytes([lms.ACK]))
        if t.command == lms.CMD_STATUS:
            self._reply(lms.REPLY_STATUS, self.type_string.encode()[:7] + bytes(8))
        elif t.command == lms.CMD_TYPE:
            self._reply(lms.REPLY_TYPE, self.type_string.encode())
        elif t.command == lms.CMD_VARIANT and len(t.data) == 4:
            angle = int.from_bytes(t.data[:2], "little")
            res = int.from_bytes(t.data[2:], "little")
            ok = (angle, res) in lms.VARIANTS
            if ok:
                self.variant = (angle, res)      # set, then confirmed
            self._reply(lms.REPLY_VARIANT, bytes([1 if ok else 0]) + t.data)
        elif t.command == lms.CMD_MODE and t.data:
            mode = t.data[0]
            if mode == lms.MODE_STREAM:          # the mode set, then confirmed
                self.streaming, self.next_scan = True, time.monotonic()
            elif mode == lms.MODE_ON_REQUEST:
                self.streaming = False
            self._reply(lms.REPLY_MODE, b"\x00")
            for baud, code in lms.BAUD_MODES.items():
                if mode == code:
                    time.sleep(0.002)      # the answer goes out at the old rate
                    self.baud = baud
        elif t.command == lms.CMD_SCAN:
            self._send_scan()
        else:
            self._reply(lms.REPLY_REFUSED, bytes([t.command]))

    def _send_scan(self) -> None:
        n = lms.VARIANTS[self.variant]
        words = np.asarray(self.scan_words(n), np.uint16)
        if self.garbage:
            self.send(self.garbage)
            self.garbage = b""
        self.send(lms.measured_values_reply(words, address=self.address))
        self.sent_scans += 1

    def power_on(self) -> None:
        """A power cycle: 9600 baud, values on request, and the 0x90 power-on telegram."""
        self.baud, self.streaming = 9600, False
        self.send(lms.encode_telegram(lms.REPLY_POWER_ON, self.type_string.encode(),
                                      address=self.address, status=0x10))

    def frame_period(self) -> float:
        """One scan per mirror revolution, or as often as the line carries one."""
        n = lms.VARIANTS[self.variant]
        line = telegram_bytes(n) * 10 / self.baud
        acquisition = (100 / self.variant[1]) / MIRROR_HZ
        return max(acquisition, line)

    def on_tick(self) -> None:
        if self.streaming and time.monotonic() >= self.next_scan:
            self.next_scan += self.frame_period()
            if self.host_baud() == self.baud:
                self._send_scan()

"""A serial link over pyserial that any device driver reads and writes through.

It opens any pyserial URL (``/dev/tty…``, ``socket://host:port``,
``rfc2217://…``), never blocks longer than its timeout, and when the port fails
(unplugged, closed by the other side) it closes it, counts the failure and tries
to reopen it at most every ``reconnect_period`` — a driver keeps polling and the
link comes back by itself.

``write_time`` and ``read_time`` are the link clock's times of the latest write and
read: a driver stamps a device's samples with them (the device samples when asked),
so a reading's time is the real one, not the diagram's; a recording keeps them and a
replay gives them back.
"""

import time

import serial


class SerialLink:
    """``stopbits``: 1 (8N1, most devices) or 2 (8N2: the Devantech USB-I2C adapter)."""

    def __init__(self, url: str, *, baudrate: int = 9600, timeout: float = 0.05,
                 reconnect_period: float = 0.5, clock=time.monotonic, stopbits: int = 1):
        self.url, self.baudrate, self.timeout = url, baudrate, timeout
        self.stopbits = stopbits
        self.reconnect_period, self.clock = reconnect_period, clock
        self.port = None
        self.failures = 0
        self._last_attempt = -float("inf")
        self.write_time = self.read_time = float("nan")

    @property
    def is_open(self) -> bool:
        return self.port is not None

    def open(self) -> bool:
        """Opens the port (once per reconnect_period at most); whether it is open."""
        if self.port is not None:
            return True
        now = self.clock()
        if now - self._last_attempt < self.reconnect_period:
            return False
        self._last_attempt = now
        try:
            self.port = serial.serial_for_url(self.url, baudrate=self.baudrate,
                                              stopbits=self.stopbits, timeout=self.timeout,
                                              write_timeout=self.timeout)
        except (serial.SerialException, OSError, ValueError):
            self.failures += 1
            self.port = None
        return self.port is not None

    def close(self) -> None:
        if self.port is not None:
            try:
                self.port.close()
            except (serial.SerialException, OSError):
                pass
        self.port = None

    def _fail(self) -> None:
        self.failures += 1
        self.close()

    def set_baudrate(self, baudrate: int) -> None:
        self.baudrate = baudrate
        if self.port is not None:
            try:
                self.port.baudrate = baudrate
            except (serial.SerialException, OSError, ValueError):
                self._fail()

    def write(self, data: bytes, *, force: bool = False) -> bool:
        """Writes ``data``; ``force`` tries to reopen a failed port now (a stop command)."""
        if force:
            self._last_attempt = -float("inf")
        self.write_time = self.clock()
        if not self.open():
            return False
        try:
            # (into the kernel's buffer, which sends it on: no flush — tcdrain waits for the
            # other end, unbounded, and on a loaded machine held the control period 3 ms
            # every time the sonar's ranging fell in it)
            self.port.write(data)
            return True
        except (serial.SerialException, OSError):
            self._fail()
            return False

    def read_available(self, wait: float = 0.0) -> bytes:
        """What has arrived (waiting up to ``wait`` seconds for the first byte)."""
        self.read_time = self.clock()
        if not self.open():
            return b""
        try:
            n = self.port.in_waiting
            if n:
                return self.port.read(n)
            if wait > 0:
                self.port.timeout = wait
                data = self.port.read(1)
                self.port.timeout = self.timeout
                if data:
                    return data + self.port.read(self.port.in_waiting)
            return b""
        except (serial.SerialException, OSError, TypeError):
            self._fail()
            return b""

    def reset_input(self) -> None:
        if self.port is not None:
            try:
                self.port.reset_input_buffer()
            except (serial.SerialException, OSError):
                self._fail()


class LinkWatch:
    """Tells a driver that its link is new to it: the first look, and each time after the
    link has failed (and so been reopened, or will be) — when a device's set-up is due
    again. It reads the link's ``failures`` count (a replay's too: the replay link gives the
    recorded one), so a replay sets up where the run did."""

    def __init__(self):
        self._failures = None

    def renewed(self, link) -> bool:
        failures = getattr(link, "failures", 0)
        renewed, self._failures = failures != self._failures, failures
        return renewed


class ReplyWait:
    """A wait for an answer on the link's clock: ``timeout`` [s] from the latest write.
    ``over()``, asked after each read, is True once the link's read time is ``timeout``
    past it — or is not a number (a link with no clock), or did not move (a replay at its
    end). A replay of a recorded run then reads as often as the run did."""

    def __init__(self, link, timeout: float):
        self.link, self.timeout = link, timeout
        self.sent, self._last = link.write_time, None

    def over(self) -> bool:
        now = self.link.read_time
        if not now - self.sent < self.timeout or now == self._last:
            return True
        self._last = now
        return False

"""A pseudo-terminal whose other end a driver opens as a real tty."""

import os
import select
import termios
import threading
import tty

_SPEEDS = {getattr(termios, f"B{b}"): b for b in (9600, 19200, 38400, 57600, 115200, 230400,
                                                   460800, 500000) if hasattr(termios, f"B{b}")}


class PtyDevice:
    """Owns a pty pair and a thread that hands what the host writes to ``on_bytes``
    and calls ``on_tick`` every ``tick`` seconds. ``path`` is the tty the host opens;
    ``host_baud()`` the rate the host set on it (a device answers only at its own).

    Faults on what it sends (for the fault tests): ``byte_error_rate`` (each byte
    flipped with this probability), ``truncate_probability`` (a message cut short at
    a random point), from a seeded generator."""

    def __init__(self, *, tick: float = 0.005, seed: int = 0):
        import numpy as np

        self.rng = np.random.default_rng(seed)
        self.byte_error_rate = 0.0
        self.truncate_probability = 0.0
        self.corrupted_bytes = 0
        self.truncated = 0
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        self.path = os.ttyname(self.slave)
        self.tick = tick
        self._stop = threading.Event()
        self._thread = None

    def host_baud(self) -> int | None:
        try:
            return _SPEEDS.get(termios.tcgetattr(self.slave)[5])
        except termios.error:
            return None

    def host_stopbits(self) -> int | None:
        """The stop bits the host set on the tty (1 or 2), or None."""
        try:
            return 2 if termios.tcgetattr(self.slave)[2] & termios.CSTOPB else 1
        except termios.error:
            return None

    def send(self, data: bytes) -> None:
        if self.byte_error_rate and data:
            flip = self.rng.random(len(data)) < self.byte_error_rate
            if flip.any():
                data = bytearray(data)
                for i in flip.nonzero()[0]:
                    data[i] ^= int(self.rng.integers(1, 256))
                self.corrupted_bytes += int(flip.sum())
                data = bytes(data)
        if self.truncate_probability and len(data) > 1 \
                and self.rng.random() < self.truncate_probability:
            data = data[:int(self.rng.integers(1, len(data)))]
            self.truncated += 1
        try:
            os.write(self.master, data)
        except OSError:
            pass

    def on_bytes(self, data: bytes) -> None:       # overridden by the device
        pass

    def on_tick(self) -> None:                     # overridden by the device
        pass

    def _run(self):
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], self.tick)
            if ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    data = b""
                if data:
                    self.on_bytes(data)
            self.on_tick()

    def start(self) -> "PtyDevice":
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

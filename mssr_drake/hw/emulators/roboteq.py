"""The Roboteq controller's side on a pseudo-terminal: speed commands, encoder counts,
and its serial watchdog, which stops the motors when commands stop coming."""

import time

from mssr_drake.hw import roboteq
from mssr_drake.hw.emulators.pty import PtyDevice
from mssr_drake.hw.lines import LineStream


class RoboteqEmulator(PtyDevice):
    def __init__(self, *, counts_per_revolution: int = 8192):
        super().__init__()
        self.cpr = counts_per_revolution
        self.lines = LineStream(terminator=b"\r", max_length=128)
        self.rpm = [0.0, 0.0]
        self.counts = [0.0, 0.0]
        self.watchdog_ms = 0
        self.last_command = time.monotonic()
        self.stopped_by_watchdog = False
        self.stop_time = None
        self._last_tick = time.monotonic()

    def on_bytes(self, data: bytes) -> None:
        for line in self.lines.feed(data):
            text = line.decode("ascii", "replace").strip()
            for cmd in filter(None, text.split("_")):
                self._handle(cmd.strip())

    def _handle(self, cmd: str) -> None:
        parts = cmd.split()
        ok = True
        try:
            if parts[:1] == ["!S"] and len(parts) == 3 and parts[1] in ("1", "2"):
                self.rpm[int(parts[1]) - 1] = float(int(parts[2]))
                self.last_command, self.stopped_by_watchdog = time.monotonic(), False
            elif parts == ["?C"]:
                self._integrate(time.monotonic())    # the counts run on between ticks
                self.send(roboteq.encode_reply("C", [round(c) for c in self.counts]))
                return
            elif parts[:1] == ["^RWD"] and len(parts) == 2:
                self.watchdog_ms = int(parts[1])
            else:
                ok = False
        except ValueError:                   # garbage on the line: refused, as the device does
            ok = False
        self.send(b"+\r" if ok else b"-\r")

    def _integrate(self, now: float) -> None:
        dt, self._last_tick = now - self._last_tick, now
        for k in range(2):
            self.counts[k] += self.rpm[k] / 60.0 * self.cpr * dt

    def on_tick(self) -> None:
        now = time.monotonic()
        self._integrate(now)
        if self.watchdog_ms and now - self.last_command > self.watchdog_ms / 1000 \
                and any(self.rpm):
            self.rpm = [0.0, 0.0]
            self.stopped_by_watchdog, self.stop_time = True, now

"""The Maestro's side on a pseudo-terminal: a servo that moves to its target at a limited
speed and answers Get Position."""

import time

from mssr_drake.hw import maestro
from mssr_drake.hw.emulators.pty import PtyDevice


class MaestroEmulator(PtyDevice):
    def __init__(self, *, speed_us_per_s: float = 2000.0, start_us: float = 1500.0):
        super().__init__()
        self.commands = maestro.CommandStream()
        self.target = {}                           # channel -> quarter-µs
        self.position = {}
        self.speed = 4 * speed_us_per_s            # quarter-µs per second
        self.start_position = 4 * start_us
        self._last = time.monotonic()

    def on_bytes(self, data: bytes) -> None:
        for cmd in self.commands.feed(data):
            if cmd[0] == "target":
                self.target[cmd[1]] = cmd[2]
                self.position.setdefault(cmd[1], self.start_position)
            else:
                p = int(round(self.position.get(cmd[1], self.start_position)))
                self.send(bytes([p & 0xFF, p >> 8]))

    def on_tick(self) -> None:
        now = time.monotonic()
        step, self._last = self.speed * (now - self._last), now
        for ch, target in self.target.items():
            p = self.position.get(ch, self.start_position)
            self.position[ch] = min(p + step, target) if target > p else max(p - step, target)

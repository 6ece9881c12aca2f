"""The HMR3000's side on a pseudo-terminal: HDT and PTNTHPR sentences at its rate.

``heading_deg()`` gives the compass heading to report (e.g. from the simulated
plant: 90° − θ); ``silent`` makes it stop talking (a fault), ``alarm`` flags the
readings (a magnetic disturbance).
"""

import time

from mssr_drake.hw import hmr3000
from mssr_drake.hw.emulators.pty import PtyDevice


class Hmr3000Emulator(PtyDevice):
    def __init__(self, *, heading_deg=lambda: 0.0, rate_hz: float = 10.0):
        super().__init__()
        self.heading_deg, self.period = heading_deg, 1.0 / rate_hz
        self.next_time = time.monotonic()
        self.silent = False
        self.alarm = False
        self.sent = 0

    def on_tick(self) -> None:
        now = time.monotonic()
        if now < self.next_time:
            return
        self.next_time += self.period
        if self.silent:
            return
        h = self.heading_deg()
        self.send(hmr3000.heading_sentence(h) if self.sent % 2 else
                  hmr3000.thpr_sentence(h, status="M" if self.alarm else "N"))
        self.sent += 1

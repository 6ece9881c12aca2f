"""The Pixy's side on a pseudo-terminal: a frame of blobs every 20 ms (50 Hz), the blocks
from ``blocks()`` (e.g. the simulated camera's landmarks in view)."""

import time

from mssr_drake.hw import pixy
from mssr_drake.hw.emulators.pty import PtyDevice


class PixyEmulator(PtyDevice):
    def __init__(self, *, blocks=lambda: [], frame_period: float = 0.02):
        super().__init__()
        self.blocks, self.frame_period = blocks, frame_period
        self.next_time = time.monotonic()
        self.frames = 0

    def on_tick(self) -> None:
        now = time.monotonic()
        if now >= self.next_time:
            self.next_time += self.frame_period
            self.send(pixy.encode_frame(self.blocks()))
            self.frames += 1

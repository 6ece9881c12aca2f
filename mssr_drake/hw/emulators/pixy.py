"""The Pixy's side on a pseudo-terminal: a frame of blobs every 20 ms (50 Hz), the blocks
from ``blocks()`` (e.g. the simulated camera's landmarks in view), each frame followed by
zero words, as the firmware sends when it has nothing to send (and only zero words while
nothing is in view) [PXY-fw]; ``zero_words=False``: a camera that sends nothing at all (its
data out port not the UART)."""

import time

from mssr_drake.hw import pixy
from mssr_drake.hw.emulators.pty import PtyDevice


class PixyEmulator(PtyDevice):
    def __init__(self, *, blocks=lambda: [], frame_period: float = 0.02,
                 zero_words: bool = True):
        super().__init__()
        self.blocks, self.frame_period, self.zero_words = blocks, frame_period, zero_words
        self.next_time = time.monotonic()
        self.frames = 0

    def on_tick(self) -> None:
        now = time.monotonic()
        if now >= self.next_time:
            self.next_time += self.frame_period
            self.send(pixy.encode_frame(self.blocks()) + (b"\x00\x00" * 2 if self.zero_words
                                                           else b""))
            self.frames += 1

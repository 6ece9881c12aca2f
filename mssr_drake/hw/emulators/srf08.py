"""The USB-I2C adapter with SRF08 rangers behind it, on a pseudo-terminal.

A write of 0x51 to a ranger's register 0 starts a ranging of ``range_m(address)``,
ready 65 ms later; a read of registers 2–3 gives the last finished one (0: none
yet, or no echo). Writes are answered 0x01 (done), or 0x00 where no ranger answers at that
address (``present``: the addresses that have one; default every address) [I2C]; a read from
an absent address gives 0xFF bytes (the bus's pull-ups: what the adapter then returns is not
in its documents).
"""

import time

from mssr_drake.hw import srf08
from mssr_drake.hw.emulators.pty import PtyDevice


class Srf08Emulator(PtyDevice):
    def __init__(self, *, range_m=lambda address: 1.0, ranging_time: float = 0.065,
                 present=None):
        super().__init__()
        self.range_m, self.ranging_time = range_m, ranging_time
        self.present = None if present is None else set(present)
        self.commands = srf08.AdapterCommandStream()
        self.started = {}                 # address -> (time started, range)
        self.done = {}                    # address -> the last finished range [m]
        self.rangings = 0

    def on_bytes(self, data: bytes) -> None:
        for cmd in self.commands.feed(data):
            absent = self.present is not None and cmd[1] not in self.present
            if cmd[0] == "write":
                _, address, register, payload = cmd
                if absent:
                    self.send(b"\x00")                    # no acknowledge
                    continue
                if register == 0 and payload == bytes([srf08.RANGE_CM]):
                    self.started[address] = (time.monotonic(), self.range_m(address))
                    self.rangings += 1
                self.send(b"\x01")
            else:
                _, address, register, count = cmd
                if absent:
                    self.send(b"\xff" * count)
                    continue
                self._finish()
                value = self.done.get(address, float("nan"))
                reply = srf08.encode_range(value) if register == 2 else b""
                self.send((reply + bytes(count))[:count])

    def _finish(self) -> None:
        now = time.monotonic()
        for address, (t0, r) in list(self.started.items()):
            if now - t0 >= self.ranging_time:
                self.done[address] = r
                del self.started[address]

    def on_tick(self) -> None:
        self._finish()

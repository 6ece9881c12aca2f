"""The Pixy driver (docs/devices.md §6): the camera's frames over a serial link, and the
``PROBE`` that ``mssr hw probe`` reads it by.
"""

from mssr_drake.hw.pixy.protocol import Block, ColourCodeBlock, PixyStream
from mssr_drake.hw.probe import DeviceProbe, ProbeSession


class PixyDriver:
    """The camera's frames over a SerialLink; ``poll()`` returns the frames since."""

    def __init__(self, link):
        self.link = link
        self.stream = PixyStream()

    def poll(self) -> list[list[Block]]:
        return self.stream.feed(self.link.read_available())


# --- mssr hw probe

def _probe_row(t, b: Block) -> dict:
    cc = isinstance(b, ColourCodeBlock)
    return {"t": t, "colour_code": int(cc), "signature": b.signature, "x": b.x, "y": b.y,
            "width": b.width, "height": b.height, "angle": b.angle if cc else 0}


def _probe(link, now) -> ProbeSession:
    driver = PixyDriver(link)
    stream = driver.stream
    return ProbeSession(
        poll=lambda: [_probe_row(now(), b) for frame in driver.poll() for b in frame],
        summary=lambda: {"bad_checksums": stream.bad_checksum,
                         "out_of_step": stream.out_of_step,
                         "zero_words": stream.zero_words})


PROBE = DeviceProbe("camera", baud=lambda hw: hw.camera_baud, open=_probe)

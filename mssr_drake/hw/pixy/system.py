"""The Pixy in the diagram (docs/devices.md §6): :class:`PixyCamera`, behind the simulated
camera's port — the newest frame's bearings, each blob told as a landmark by its colour
signature or colour code."""

import collections
import math

import numpy as np

from mssr_drake.hw.device_system import MeasurementDevice
from mssr_drake.hw.pixy.driver import PixyDriver
from mssr_drake.hw.pixy.protocol import (
    FRAME_RATE_HZ,
    HORIZONTAL_FOV_DEG,
    SIGNATURES,
    WIDTH_PX,
    Block,
    ColourCodeBlock,
    PixyError,
    bearing_from_x,
    colour_code_tags,
)

#: Zero words alone for this long [s] (two of its 50 Hz frames) mean nothing is in view.
NOTHING_IN_VIEW = 2 / FRAME_RATE_HZ


def _checked_map(mapping, what, valid) -> dict[int, int]:
    out = {}
    for key, landmark in dict(mapping).items():
        if not valid(key) or not isinstance(landmark, (int, np.integer)) or landmark < 0:
            raise PixyError(f"Pixy: {what} {key!r} → landmark {landmark!r}: not a {what} "
                            "the camera can report, or not a landmark index")
        out[int(key)] = int(landmark)
    return out


class PixyCamera(MeasurementDevice):
    """The Pixy on a serial port, behind the simulated camera's port.

    .. pydrake_system::

        name: PixyCamera
        output_ports:
        - bearings
        - age

    Every ``period`` it latches the newest frame: ``bearings`` is a ``Measurement`` of
    each blob's bearing φ [rad] from its x (rows), with the landmark id it stands for.
    A landmark is told by its colour signature or by a colour code, as a Pixy's user tells
    them apart: ``landmark_of_signature`` maps a signature (1–7) to a landmark (by default
    signature k is landmark k − 1, as the simulated camera's ids), and
    ``landmark_of_colour_code`` a colour code (e.g. ``0o12``, see :func:`colour_code`) to
    one (none by default). A valid block whose signature or code is not mapped is left out
    and counted by its octal digits in ``unmapped``. A block outside the image, of a size
    the image cannot hold, with a signature the camera cannot have (not 1–7), a code that
    is none (not 2–5 tags 1–7) or an angle beyond ±180° is left out and counted in
    ``implausible``. When the camera sends only zero words for :data:`NOTHING_IN_VIEW`
    seconds, nothing is in view: the reading is an empty one (as the simulated camera's),
    not the last bearings held; a camera that sends nothing at all gives no reading.
    """

    def __init__(self, *, driver: PixyDriver, period: float = 0.02,
                 width_px: int = WIDTH_PX, fov_deg: float = HORIZONTAL_FOV_DEG,
                 landmark_of_signature=None, landmark_of_colour_code=()):
        MeasurementDevice.__init__(self, name="bearings", period=period)
        self.driver, self.width_px, self.fov_deg = driver, width_px, fov_deg
        if landmark_of_signature is None:
            landmark_of_signature = {k: k - 1 for k in SIGNATURES}
        self.landmark_of_signature = _checked_map(landmark_of_signature, "signature",
                                                  lambda k: k in SIGNATURES)
        self.landmark_of_colour_code = _checked_map(
            landmark_of_colour_code, "colour code",
            lambda k: isinstance(k, (int, np.integer)) and colour_code_tags(k) is not None)
        self.implausible = 0
        self.unmapped: collections.Counter = collections.Counter()
        self._zero_words = 0
        self._last_reading = -math.inf          # the diagram's time of the last reading

    def counters(self) -> dict:
        stream = self.driver.stream
        return {"implausible": self.implausible, "unmapped": dict(self.unmapped),
                "bad_checksums": stream.bad_checksum,
                "out_of_step": stream.out_of_step, "before_frame": stream.before_frame}

    def _landmark(self, block: Block) -> int | None:
        if isinstance(block, ColourCodeBlock):
            return self.landmark_of_colour_code.get(block.signature)
        return self.landmark_of_signature.get(block.signature)

    def read(self, context):
        frames = self.driver.poll()
        idle = self.driver.stream.zero_words != self._zero_words
        self._zero_words = self.driver.stream.zero_words
        now = context.get_time()
        if not frames:
            if not idle or now - self._last_reading < NOTHING_IN_VIEW:
                return None
            frames = [[]]                        # zero words only, for a while: nothing seen
        self._last_reading = now
        bearings, ids = [], []
        for b in frames[-1]:
            if not b.plausible():
                self.implausible += 1
                continue
            landmark = self._landmark(b)
            if landmark is None:
                self.unmapped[f"{b.signature:o}"] += 1
                continue
            bearings.append(bearing_from_x(b.x, width_px=self.width_px, fov_deg=self.fov_deg))
            ids.append(landmark)
        return np.array(bearings, float).reshape(-1, 1), np.array(ids, dtype=np.int64)

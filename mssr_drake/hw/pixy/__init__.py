"""The Pixy (CMUcam5) camera (docs/devices.md §6), one role a module:

- ``protocol``: the UART's blocks, frames and commands, bytes ⇄ values, no I/O, and
  :class:`PixyStream`, the frames in a byte stream;
- ``driver``: :class:`PixyDriver`, the frames over a serial link, and the ``PROBE`` that
  ``mssr hw probe`` reads;
- ``system``: :class:`PixyCamera`, the LeafSystem behind the simulated camera's port;
- ``emulator``: :class:`PixyEmulator`, the camera's side on a pseudo-terminal.

Their names are the package's too (``from mssr_drake.hw.pixy import PixyDriver``).
"""

from mssr_drake.hw.pixy.driver import PROBE, PixyDriver
from mssr_drake.hw.pixy.emulator import PixyEmulator
from mssr_drake.hw.pixy.protocol import (
    ANGLE_RANGE_DEG,
    BITS_PER_BYTE,
    BLOCK_BYTES,
    BRIGHTNESS_COMMAND,
    CC_BLOCK_BYTES,
    COLOUR_CODE_TAGS,
    DEFAULT_BAUD,
    FRAME_RATE_HZ,
    FRAME_START_BYTES,
    HEIGHT_PX,
    HORIZONTAL_FOV_DEG,
    LED_COMMAND,
    SERVO_COMMAND,
    SERVO_RANGE,
    SIGNATURES,
    SYNC,
    SYNC_CC,
    SYNC_OUT_OF_STEP,
    WIDTH_PX,
    Block,
    ColourCodeBlock,
    PixyError,
    PixyStream,
    bearing_from_x,
    colour_code,
    colour_code_tags,
    encode_block,
    encode_brightness,
    encode_frame,
    encode_led,
    encode_servos,
    frame_order,
)
from mssr_drake.hw.pixy.system import NOTHING_IN_VIEW, PixyCamera

__all__ = ["ANGLE_RANGE_DEG", "BITS_PER_BYTE", "BLOCK_BYTES", "BRIGHTNESS_COMMAND",
           "CC_BLOCK_BYTES", "COLOUR_CODE_TAGS", "DEFAULT_BAUD", "FRAME_RATE_HZ",
           "FRAME_START_BYTES", "HEIGHT_PX", "HORIZONTAL_FOV_DEG", "LED_COMMAND",
           "NOTHING_IN_VIEW", "PROBE", "SERVO_COMMAND", "SERVO_RANGE", "SIGNATURES", "SYNC",
           "SYNC_CC", "SYNC_OUT_OF_STEP", "WIDTH_PX", "Block", "ColourCodeBlock", "PixyCamera",
           "PixyDriver", "PixyEmulator", "PixyError", "PixyStream", "bearing_from_x",
           "colour_code", "colour_code_tags", "encode_block", "encode_brightness", "encode_frame",
           "encode_led", "encode_servos", "frame_order"]

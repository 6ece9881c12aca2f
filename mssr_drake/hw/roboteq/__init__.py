"""The Roboteq motor controller that drives the base (docs/devices.md §3), one role a
module:

- ``protocol``: the ASCII commands, queries and replies, bytes ⇄ values, no I/O, echo on
  or off (:class:`ReplyStream`);
- ``driver``: :class:`RoboteqDriver`, the start-up, the speeds and the encoder counts over
  a serial link, and the ``PROBE`` that ``mssr hw probe`` reads;
- ``system``: :class:`RoboteqBase`, the LeafSystem behind the simulated base's ports;
- ``emulator``: :class:`RoboteqEmulator`, the controller's side on a pseudo-terminal.

Their names are the package's too (``from mssr_drake.hw.roboteq import RoboteqDriver``).
"""

from mssr_drake.hw.roboteq.driver import (
    PROBE,
    STARTUP_REPLIES,
    STARTUP_TIMEOUT_S,
    RoboteqDriver,
    startup_lines,
)
from mssr_drake.hw.roboteq.emulator import RoboteqEmulator
from mssr_drake.hw.roboteq.protocol import (
    CLOSED_LOOP_SPEED,
    PREFIXES,
    SPEED_LIMIT_RPM,
    TEXT_ANSWERS,
    WATCHDOG_MAX_MS,
    Echo,
    ReplyStream,
    RoboteqError,
    counter_delta,
    decode_line,
    decode_reply,
    decode_segment,
    echo_command,
    encode_reply,
    query,
    speed_command,
    watchdog_command,
)
from mssr_drake.hw.roboteq.system import RoboteqBase

__all__ = ["CLOSED_LOOP_SPEED", "PREFIXES", "PROBE", "SPEED_LIMIT_RPM", "STARTUP_REPLIES",
           "STARTUP_TIMEOUT_S", "TEXT_ANSWERS", "WATCHDOG_MAX_MS", "Echo", "ReplyStream",
           "RoboteqBase", "RoboteqDriver", "RoboteqEmulator", "RoboteqError", "counter_delta",
           "decode_line", "decode_reply", "decode_segment", "echo_command", "encode_reply",
           "query", "speed_command", "startup_lines", "watchdog_command"]

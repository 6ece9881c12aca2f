"""The Pololu Maestro servo controller that tilts the laser (docs/devices.md §2), one role a
module:

- ``protocol``: the compact, Pololu and Mini SSC packets, bytes ⇄ values, no I/O, and the
  mount's :class:`ServoCalibration` (pitch ⇄ pulse);
- ``driver``: :class:`MaestroDriver`, the tilt's channel over a serial link, and the
  ``PROBE`` that ``mssr hw probe`` reads;
- ``system``: :class:`MaestroTilt`, the LeafSystem commanded by pitch;
- ``emulator``: :class:`MaestroEmulator`, the Maestro's side on a pseudo-terminal, and
  :class:`CommandParser`, its reading of the host's bytes.

Their names are the package's too (``from mssr_drake.hw.maestro import MaestroDriver``).
"""

from mssr_drake.hw.maestro.driver import DRIVER_SPEED, PROBE, MaestroDriver
from mssr_drake.hw.maestro.emulator import (
    Command,
    CommandParser,
    CommandStream,
    Fault,
    MaestroEmulator,
    mini_ssc_target,
)
from mssr_drake.hw.maestro.protocol import (
    CHANNEL_COMMANDS,
    CRC7_POLYNOMIAL,
    DATA_BYTES,
    DEFAULT_DEVICE_NUMBER,
    ERROR_BITS,
    ERROR_MASK,
    GET_ERRORS,
    GET_MOVING_STATE,
    GET_POSITION,
    GET_SCRIPT_STATUS,
    GO_HOME,
    MAX_14_BITS,
    MAX_ACCELERATION,
    MAX_CHANNELS,
    MINI_ONLY,
    MINI_SSC,
    POLOLU,
    REPLY_BYTES,
    RESTART_SCRIPT,
    RESTART_SCRIPT_WITH_PARAMETER,
    SERIAL_CRC,
    SERIAL_OVERRUN,
    SERIAL_PROTOCOL,
    SERIAL_RX_BUFFER_FULL,
    SERIAL_SIGNAL,
    SERIAL_TIMEOUT,
    SET_ACCELERATION,
    SET_MULTIPLE_TARGETS,
    SET_PWM,
    SET_SPEED,
    SET_TARGET,
    STOP_SCRIPT,
    MaestroError,
    ServoCalibration,
    crc7,
    decode_errors,
    decode_position,
    encode_command,
    error_names,
    get_errors,
    get_moving_state,
    get_position,
    get_script_status,
    go_home,
    mini_ssc,
    pack14,
    set_acceleration,
    set_multiple_targets,
    set_speed,
    set_target,
    unpack14,
)
from mssr_drake.hw.maestro.system import MaestroTilt

__all__ = ["CHANNEL_COMMANDS", "CRC7_POLYNOMIAL", "DATA_BYTES", "DEFAULT_DEVICE_NUMBER",
           "DRIVER_SPEED", "ERROR_BITS", "ERROR_MASK", "GET_ERRORS", "GET_MOVING_STATE",
           "GET_POSITION", "GET_SCRIPT_STATUS", "GO_HOME", "MAX_14_BITS", "MAX_ACCELERATION",
           "MAX_CHANNELS", "MINI_ONLY", "MINI_SSC", "POLOLU", "PROBE", "REPLY_BYTES",
           "RESTART_SCRIPT", "RESTART_SCRIPT_WITH_PARAMETER", "SERIAL_CRC", "SERIAL_OVERRUN",
           "SERIAL_PROTOCOL", "SERIAL_RX_BUFFER_FULL", "SERIAL_SIGNAL", "SERIAL_TIMEOUT",
           "SET_ACCELERATION", "SET_MULTIPLE_TARGETS", "SET_PWM", "SET_SPEED", "SET_TARGET",
           "STOP_SCRIPT", "Command", "CommandParser", "CommandStream", "Fault", "MaestroDriver",
           "MaestroEmulator", "MaestroError", "MaestroTilt", "ServoCalibration", "crc7",
           "decode_errors", "decode_position", "encode_command", "error_names", "get_errors",
           "get_moving_state", "get_position", "get_script_status", "go_home", "mini_ssc",
           "mini_ssc_target", "pack14", "set_acceleration", "set_multiple_targets", "set_speed",
           "set_target", "unpack14"]

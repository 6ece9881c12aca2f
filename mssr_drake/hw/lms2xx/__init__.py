"""The SICK LMS 2xx laser scanner (docs/devices.md §1), one role a module:

- ``protocol``: the telegrams, bytes ⇄ values, no I/O — the CRC, the host's requests, the
  scanner's value telegrams in every format, its status and configuration, and
  :class:`TelegramStream`, which finds the telegrams in a byte stream;
- ``driver``: :class:`Lms2xxDriver`, the start-up and the streamed scans over a serial
  link, with the protocol's waits, and the ``PROBE`` that ``mssr hw probe`` reads;
- ``system``: :class:`Lms2xxScanner`, the LeafSystem behind the simulated scanner's
  ports, and the :class:`ScanCheck` every frame passes;
- ``emulator``: :class:`Lms2xxEmulator`, the scanner's side on a pseudo-terminal.

Their names are the package's too (``from mssr_drake.hw.lms2xx import Lms2xxDriver``).
"""

from mssr_drake.hw.lms2xx.driver import NAK_PAUSE_S, PROBE, Lms2xxDriver
from mssr_drake.hw.lms2xx.emulator import Lms2xxEmulator
from mssr_drake.hw.lms2xx.protocol import (
    ACK,
    BAUD_MODES,
    CMD_MODE,
    CMD_READ_CONFIG,
    CMD_SCAN,
    CMD_STATUS,
    CMD_TYPE,
    CMD_VARIANT,
    CMD_WRITE_CONFIG,
    CONFIG_LENGTH,
    CONFIG_LENGTHS,
    COUNT_MASK,
    HOST_ADDRESS,
    MAX_LENGTH,
    MAX_REFLECTIVITY_RANGES,
    MAX_REPLY_BYTES,
    MAX_REPLY_DATA,
    MEASURING_REFLECTOR,
    MODE_INSTALLATION,
    MODE_ON_REQUEST,
    MODE_REFUSALS,
    MODE_STREAM,
    NAK,
    PARTIAL_FLAG,
    PARTIAL_SHIFT,
    PASSWORD,
    REPLY_CONFIG,
    REPLY_FIELDS,
    REPLY_MEAN,
    REPLY_MEAN_SUBRANGE,
    REPLY_MEASURED,
    REPLY_MODE,
    REPLY_POWER_ON,
    REPLY_REFLECTIVITY,
    REPLY_REFUSED,
    REPLY_RESET,
    REPLY_STATUS,
    REPLY_SUBRANGE,
    REPLY_TYPE,
    REPLY_VARIANT,
    REPLY_WRITE_CONFIG,
    SCANNER_ADDRESS,
    STARTUP_BAUD,
    STATUS_BAUDS,
    STX,
    UNIT_CM,
    UNIT_MM,
    UNIT_SHIFT,
    VALUE_HEADERS,
    VARIANTS,
    LmsProtocolError,
    MeasuredValues,
    ScannerStatus,
    ScanReply,
    StreamCounters,
    Telegram,
    TelegramStream,
    configured,
    crc16,
    crc16_listing,
    decode_measured_values,
    decode_scan_reply,
    decode_status,
    decode_telegram,
    encode_measured_values,
    encode_reflectivity,
    encode_scan_reply,
    encode_telegram,
    info_word,
    measured_values_reply,
    request_scan,
    request_status,
    request_type,
    scan_reply,
    set_baud,
    set_mode,
    set_variant,
)
from mssr_drake.hw.lms2xx.system import Lms2xxScanner, ScanCheck

# the words' layout, named here as before (mssr_drake.lms defines it)
from mssr_drake.lms import ABOVE_MAXIMUM, FLAG_SHIFT, RANGE_MASK

__all__ = ["ABOVE_MAXIMUM", "ACK", "BAUD_MODES", "CMD_MODE", "CMD_READ_CONFIG", "CMD_SCAN",
           "CMD_STATUS", "CMD_TYPE", "CMD_VARIANT", "CMD_WRITE_CONFIG", "CONFIG_LENGTH",
           "CONFIG_LENGTHS",
           "COUNT_MASK", "FLAG_SHIFT", "HOST_ADDRESS", "MAX_LENGTH", "MAX_REFLECTIVITY_RANGES",
           "MAX_REPLY_BYTES", "MAX_REPLY_DATA", "MEASURING_REFLECTOR", "MODE_INSTALLATION",
           "MODE_ON_REQUEST", "MODE_REFUSALS", "MODE_STREAM", "NAK", "NAK_PAUSE_S", "PARTIAL_FLAG",
           "PARTIAL_SHIFT", "PASSWORD", "PROBE", "RANGE_MASK", "REPLY_CONFIG", "REPLY_FIELDS",
           "REPLY_MEAN", "REPLY_MEAN_SUBRANGE", "REPLY_MEASURED", "REPLY_MODE", "REPLY_POWER_ON",
           "REPLY_REFLECTIVITY", "REPLY_REFUSED", "REPLY_RESET", "REPLY_STATUS", "REPLY_SUBRANGE",
           "REPLY_TYPE", "REPLY_VARIANT", "REPLY_WRITE_CONFIG", "SCANNER_ADDRESS", "STARTUP_BAUD",
           "STATUS_BAUDS", "STX", "UNIT_CM", "UNIT_MM", "UNIT_SHIFT", "VALUE_HEADERS", "VARIANTS",
           "Lms2xxDriver", "Lms2xxEmulator", "Lms2xxScanner", "LmsProtocolError", "MeasuredValues",
           "ScanCheck", "ScanReply", "ScannerStatus", "StreamCounters", "Telegram",
           "TelegramStream", "configured", "crc16", "crc16_listing", "decode_measured_values",
           "decode_scan_reply", "decode_status", "decode_telegram", "encode_measured_values",
           "encode_reflectivity", "encode_scan_reply", "encode_telegram", "info_word",
           "measured_values_reply", "request_scan", "request_status", "request_type", "scan_reply",
           "set_baud", "set_mode", "set_variant"]

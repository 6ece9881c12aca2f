"""The Honeywell HMR3000 compass (docs/devices.md §4), one role a module:

- ``protocol``: the NMEA 0183 sentences and ``#`` commands, bytes ⇄ values, no I/O, and
  :class:`CompassStream`, the readings in a byte stream;
- ``driver``: :class:`Hmr3000Driver`, the compass set up and read over a serial link, and
  the ``PROBE`` that ``mssr hw probe`` reads;
- ``system``: :class:`Hmr3000Compass`, the LeafSystem behind the simulated compass's port;
- ``emulator``: :class:`Hmr3000Emulator`, the compass's side on a pseudo-terminal.

Their names are the package's too (``from mssr_drake.hw.hmr3000 import Hmr3000Driver``).
"""

from mssr_drake.hw.hmr3000.driver import PROBE, Hmr3000Driver
from mssr_drake.hw.hmr3000.emulator import Hmr3000Emulator
from mssr_drake.hw.hmr3000.protocol import (
    ALARMS,
    BAUD_INDEX,
    BAUD_PARAMETER,
    MAX_LINE,
    NORMAL,
    QUERY_FIELDS,
    RATE_PARAMETERS,
    RATES_PER_MINUTE,
    TUNING,
    WARNINGS,
    CompassReading,
    CompassStream,
    NmeaError,
    ascii_heading,
    baud_command,
    checksum,
    compass_heading_to_theta,
    decode_command,
    decode_reading,
    decode_sentence,
    encode_command,
    encode_sentence,
    hdg_sentence,
    heading_sentence,
    heading_text,
    nearest_rate,
    query,
    rate_index,
    rate_query,
    set_rate_command,
    thpr_sentence,
    xdr_sentence,
)
from mssr_drake.hw.hmr3000.system import Hmr3000Compass

__all__ = ["ALARMS", "BAUD_INDEX", "BAUD_PARAMETER", "MAX_LINE", "NORMAL", "PROBE", "QUERY_FIELDS",
           "RATES_PER_MINUTE", "RATE_PARAMETERS", "TUNING", "WARNINGS", "CompassReading",
           "CompassStream", "Hmr3000Compass", "Hmr3000Driver", "Hmr3000Emulator", "NmeaError",
           "ascii_heading", "baud_command", "checksum", "compass_heading_to_theta",
           "decode_command", "decode_reading", "decode_sentence", "encode_command",
           "encode_sentence", "hdg_sentence", "heading_sentence", "heading_text", "nearest_rate",
           "query", "rate_index", "rate_query", "set_rate_command", "thpr_sentence", "xdr_sentence"]

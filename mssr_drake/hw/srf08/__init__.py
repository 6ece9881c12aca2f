"""The Devantech SRF08 rangers behind a USB-I2C adapter: the sonar ring (docs/devices.md
§5), one role a module:

- ``protocol``: the adapter's I²C transfers and the rangers' registers, bytes ⇄ values,
  no I/O;
- ``driver``: :class:`Srf08RingDriver`, the rangers fired in turn over a serial link, and
  the ``PROBE`` that ``mssr hw probe`` reads;
- ``system``: :class:`Srf08Ring`, the LeafSystem behind the simulated ring's ports;
- ``emulator``: :class:`Srf08Emulator`, the adapter and its rangers on a pseudo-terminal,
  and :class:`AdapterCommandStream`, the adapter's reading of the host's bytes.

Their names are the package's too (``from mssr_drake.hw.srf08 import Srf08RingDriver``).
"""

from mssr_drake.hw.srf08.driver import ANSWER_TIMEOUT, PROBE, Srf08RingDriver
from mssr_drake.hw.srf08.emulator import AdapterCommandStream, Srf08Emulator
from mssr_drake.hw.srf08.protocol import (
    ADDRESS_SEQUENCE,
    ANN_CM,
    ANN_IN,
    ANN_US,
    BROADCAST,
    BUSY,
    DEFAULT_ADDRESSES,
    DEFAULT_GAIN,
    DEFAULT_RANGE_REGISTER,
    ECHOES,
    I2C_AD1,
    I2C_AD2,
    I2C_MUL,
    I2C_SGL,
    I2C_USB,
    MAX_DATA,
    MAX_RANGE_M,
    RANGE_CM,
    RANGE_IN,
    RANGE_STEP_M,
    RANGE_US,
    REG_COMMAND,
    REG_GAIN,
    REG_RANGE,
    STOPBITS,
    USB_GETAD,
    USB_GETPINS,
    USB_REVISION,
    USB_SETPINS,
    Srf08Error,
    change_address,
    decode_range,
    encode_range,
    max_range_m,
    range_register_for,
    read_range,
    read_registers,
    read_revision,
    set_gain_and_range,
    start_ranging,
    usb_command,
    write_registers,
)
from mssr_drake.hw.srf08.system import Srf08Ring

__all__ = ["ADDRESS_SEQUENCE", "ANN_CM", "ANN_IN", "ANN_US", "ANSWER_TIMEOUT", "BROADCAST", "BUSY",
           "DEFAULT_ADDRESSES", "DEFAULT_GAIN", "DEFAULT_RANGE_REGISTER", "ECHOES", "I2C_AD1",
           "I2C_AD2", "I2C_MUL", "I2C_SGL", "I2C_USB", "MAX_DATA", "MAX_RANGE_M", "PROBE",
           "RANGE_CM", "RANGE_IN", "RANGE_STEP_M", "RANGE_US", "REG_COMMAND", "REG_GAIN",
           "REG_RANGE", "STOPBITS", "USB_GETAD", "USB_GETPINS", "USB_REVISION", "USB_SETPINS",
           "AdapterCommandStream", "Srf08Emulator", "Srf08Error", "Srf08Ring", "Srf08RingDriver",
           "change_address", "decode_range", "encode_range", "max_range_m", "range_register_for",
           "read_range", "read_registers", "read_revision", "set_gain_and_range", "start_ranging",
           "usb_command", "write_registers"]

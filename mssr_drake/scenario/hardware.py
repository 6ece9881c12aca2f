"""The hardware's part of the Scenario: the real robot's serial devices (docs/devices.md).

Each number's bounds (the devices' own ranges) and each baud rate's list are its field's
metadata; the ports, the SRF08s' addresses and the camera's colour codes are
:func:`~mssr_drake.scenario.loading.validate_scenario`'s rules. A bad value is refused at
load time, before a port is opened.
"""

import dataclasses as dc

from mssr_drake.scenario.fields import one_of, within
from mssr_drake.scenario.station import LMS_BAUD_RATES

#: The robot's serial devices, in the order a recording numbers them (hw.record): each has
#: a ``<name>_port`` and a ``<name>_baud`` in :class:`HardwareParams`.
DEVICE_NAMES = ("lms", "tilt", "base", "compass", "sonar", "camera")

#: The serial rates a port may be opened at (the standard ones pyserial offers).
BAUD_RATES = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000,
              921600, 1000000)

#: The I²C write addresses an SRF08 can be set to (docs/devices.md).
SRF08_ADDRESSES = tuple(range(0xE0, 0xFF, 2))


def _baud() -> dict:
    return one_of(BAUD_RATES, "baud, a serial rate")


@dc.dataclass
class HardwareParams:
    """The real robot's serial devices (docs/devices.md): each one's pyserial URL (a tty,
    ``socket://host:port`` or ``rfc2217://…``) and settings, for ``MakeStation(hardware=True)``."""

    lms_port: str = "/dev/ttyUSB0"
    # raised to this after the start-up at 9600
    lms_baud: int = dc.field(default=38400, metadata=one_of(LMS_BAUD_RATES, "baud, the LMS 2xx's"))
    tilt_port: str = "/dev/ttyACM0"
    # (the Maestro's USB serial port ignores it)
    tilt_baud: int = dc.field(default=115200, metadata=_baud())
    tilt_channel: int = dc.field(default=0, metadata=within(0, 23, "a Maestro channel"))
    # The Maestro's protocol: None the compact one (a Maestro alone on its port), a device
    # number 0-127 the Pololu protocol (Maestros chained on one line); tilt_crc: its
    # "Enable CRC" is set (every command then ends in a CRC-7) [MAE §5.a, §5.c].
    tilt_device_number: int | None = dc.field(default=None, metadata=within(
        0, 127, "a Maestro device number; null: the compact protocol"))
    tilt_crc: bool = False
    # the servo's pulse at 0° pitch
    tilt_centre_us: float = dc.field(default=1500.0, metadata=within(500.0, 2500.0,
                                                                     "µs, a servo pulse"))
    # negative for a servo mounted the other way
    tilt_us_per_degree: float = dc.field(default=10.0, metadata=within(
        0.1, 100.0, "µs per degree, negative for a servo mounted the other way",
        either_sign=True))
    base_port: str = "/dev/ttyUSB1"
    base_baud: int = dc.field(default=115200, metadata=_baud())
    base_counts_per_revolution: int = dc.field(default=8192,
                                               metadata=within(1, 10_000_000, "counts"))
    # the Roboteq stops its motors after this silence
    base_watchdog_ms: int = dc.field(default=200, metadata=within(0, 65_000, "ms, 0 = off"))
    compass_port: str = "/dev/ttyUSB2"
    compass_baud: int = dc.field(default=19200, metadata=_baud())
    # θ = this − the compass heading
    compass_theta_offset_deg: float = dc.field(default=90.0,
                                               metadata=within(-360.0, 360.0, "deg"))
    sonar_port: str = "/dev/ttyUSB3"
    sonar_baud: int = dc.field(default=19200, metadata=_baud())   # the USB-I2C adapter's
    # The SRF08s' write addresses (SRF08_ADDRESSES), each once.
    sonar_addresses: list[int] = dc.field(default_factory=lambda: [0xE0, 0xE2, 0xE4, 0xE6, 0xE8])
    camera_port: str = "/dev/ttyUSB4"
    camera_baud: int = dc.field(default=19200, metadata=_baud())
    # Landmarks the Pixy tells by a colour code: the code's signatures as PixyMon shows
    # them (octal digits 1–7, 2 to 5 of them, e.g. "12") -> the landmark's index. Signature
    # k is landmark k − 1 as in the simulation.
    camera_colour_codes: dict[str, int] = dc.field(default_factory=dict)
    # The control period of the device systems' polls [s].
    poll_period: float = dc.field(default=0.01, metadata=within(1e-4, 1.0, "s"))

"""What ``mssr hw probe`` needs to know of a device: a small descriptor per device driver.

Each device's driver (``lms2xx.driver``, ``maestro.driver``, ``roboteq.driver``,
``hmr3000.driver``, ``srf08.driver``, ``pixy.driver``; its package names it too) defines
``PROBE``: the name the command knows it by, the rate its port is opened at — read from
the same :class:`~mssr_drake.scenario.HardwareParams` field as the hardware station's —
and how to start reading it on an open link. The command
(:func:`mssr_drake.experiments.devices.probe`, a layer above) does the rest (the link,
the count, the time-out, the files), the same for all six.
"""

import dataclasses as dc
import typing


@dc.dataclass
class ProbeSession:
    """A device being probed: ``poll()`` gives the readings that came since, each a dict of
    columns (its time ``t`` first); ``summary()`` what the device said of itself;
    ``close()`` leaves it as it was."""

    poll: typing.Callable[[], list[dict]]
    summary: typing.Callable[[], dict] = dict
    close: typing.Callable[[], None] = lambda: None


@dc.dataclass(frozen=True)
class DeviceProbe:
    """How to probe one device: ``open(link, now)`` starts a :class:`ProbeSession` on an
    open link (``now()``: seconds since the probe began), ``baud(hardware)`` is the rate
    its port is opened at for the scenario's ``hardware`` parameters, ``stopbits`` its
    framing's (8N1, or 8N2 for the USB-I2C adapter)."""

    device: str
    baud: typing.Callable                  # (HardwareParams) -> int
    open: typing.Callable                  # (link, now) -> ProbeSession
    stopbits: int = 1

"""The HMR3000 in the diagram (docs/devices.md §4): :class:`Hmr3000Compass`, behind the
simulated compass's port — the newest usable reading's θ, its alarms and implausible
readings counted, not used."""

import numpy as np

from mssr_drake.hw.device_system import MeasurementDevice
from mssr_drake.hw.hmr3000.driver import Hmr3000Driver
from mssr_drake.hw.hmr3000.protocol import compass_heading_to_theta, usable_readings


class Hmr3000Compass(MeasurementDevice):
    """The HMR3000 on a serial port, as the navigation sees the simulated compass.

    .. pydrake_system::

        name: Hmr3000Compass
        output_ports:
        - heading
        - age

    Every ``period`` it polls the driver (which sets the compass up: see
    :class:`Hmr3000Driver`) and latches the newest reading into state: ``heading`` is a
    ``Measurement`` of θ [rad] (the world's angle, counter-clockwise from x:
    ``theta_offset_deg`` − the compass heading; 90 when x is east), ``age`` how old it is
    [s] (inf before the first). Statuses [HMR §3.10]: a warning (M, O) keeps its values,
    which are used and counted in ``warnings``; an alarm (L, P: the heading is null) or
    tuning (C) is counted in ``alarms`` and not used; a null HDT heading (no variation
    programmed) is no reading (``null_headings``). Readings no compass can give (a heading
    outside [0, 360), a pitch beyond ±90°, a roll beyond ±180°) are counted in
    ``implausible`` and not used.
    """

    def __init__(self, *, driver: Hmr3000Driver, period: float = 0.02,
                 theta_offset_deg: float = 90.0):
        MeasurementDevice.__init__(self, name="heading", period=period)
        self.driver, self.offset = driver, theta_offset_deg
        self.alarms = self.implausible = self.warnings = 0

    def counters(self) -> dict:
        return {"alarms": self.alarms, "warnings": self.warnings,
                "implausible": self.implausible, **self.driver.counters()}

    def read(self, context):
        plausible, alarms, implausible = usable_readings(self.driver.poll())
        self.alarms += alarms
        self.implausible += implausible
        self.warnings += sum(r.warning for r in plausible)
        if not plausible:
            return None
        theta = compass_heading_to_theta(plausible[-1].heading_deg, self.offset)
        return np.array([[theta]]), np.array([-1])

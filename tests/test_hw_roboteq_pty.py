"""The Roboteq base LeafSystem against its emulator over a pseudo-terminal."""

import math
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mssr_drake.hw.emulators.roboteq import RoboteqEmulator
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.roboteq import RoboteqBase, RoboteqDriver


def test_commands_drive_the_wheels_and_the_counts_give_their_speed():
    with RoboteqEmulator() as device:
        link = SerialLink(device.path, baudrate=115200)
        builder = DiagramBuilder()
        base = builder.AddSystem(RoboteqBase(driver=RoboteqDriver(link), watchdog_ms=200))
        command = builder.AddSystem(ConstantVectorSource([5.0, -3.0]))
        builder.Connect(command.get_output_port(), base.GetInputPort("wheel_speed_command"))
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.set_target_realtime_rate(1.0)
        context = base.GetMyContextFromRoot(simulator.get_context())
        samples = []
        for k in range(20, 41):          # 0.4 s … 0.8 s: one speed per control period
            simulator.AdvanceTo(0.02 * k)
            samples.append(base.GetOutputPort("wheel_speed_measured").Eval(context).copy())
        # Each speed is over the 20 ms between two queries: the emulator's thread, in this
        # process, answers some late on a loaded machine, so the median is what is checked.
        measured = np.median(samples, axis=0)
        rpm_r, rpm_l = round(5 * 60 / (2 * math.pi)), round(-3 * 60 / (2 * math.pi))
        np.testing.assert_allclose(device.rpm, [rpm_r, rpm_l])
        # RPM are whole numbers: 5 rad/s is 48 RPM = 5.03 rad/s
        np.testing.assert_allclose(measured, [rpm_r * 2 * math.pi / 60, rpm_l * 2 * math.pi / 60],
                                   rtol=0.15)
        assert base.GetOutputPort("age").Eval(context)[0] < 0.1
        assert device.watchdog_ms == 200
        # Commands stop coming (the control process gone): the base stops by itself.
        stopped_at = time.monotonic()
        link.close()
        deadline = stopped_at + 1.0
        while time.monotonic() < deadline and not device.stopped_by_watchdog:
            time.sleep(0.01)
        assert device.stopped_by_watchdog and device.rpm == [0.0, 0.0]
        assert device.stop_time - stopped_at < 0.2 + 0.1


def test_stop_sends_zero_at_once():
    with RoboteqEmulator() as device:
        link = SerialLink(device.path, baudrate=115200)
        driver = RoboteqDriver(link)
        driver.command(10.0, 10.0)
        time.sleep(0.1)
        assert device.rpm[0] > 0
        RoboteqBase(driver=driver).stop()
        time.sleep(0.1)
        assert device.rpm == [0.0, 0.0] and not device.stopped_by_watchdog
        link.close()

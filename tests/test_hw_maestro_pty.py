"""The tilt servo's LeafSystem against the Maestro emulator over a pseudo-terminal."""

import math

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mssr_drake.hw.emulators.maestro import MaestroEmulator
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.maestro import MaestroDriver, MaestroTilt


def test_the_mount_reaches_the_commanded_pitch():
    with MaestroEmulator() as device:
        link = SerialLink(device.path, baudrate=115200)
        builder = DiagramBuilder()
        tilt = builder.AddSystem(MaestroTilt(driver=MaestroDriver(link, channel=2)))
        command = builder.AddSystem(ConstantVectorSource([math.radians(20.0)]))
        builder.Connect(command.get_output_port(), tilt.GetInputPort("pitch_command"))
        simulator = Simulator(builder.Build())
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(0.5)          # 200 µs to go at 2000 µs/s: 0.1 s
        context = tilt.GetMyContextFromRoot(simulator.get_context())
        assert tilt.GetOutputPort("pitch").Eval(context)[0] == pytest.approx(
            math.radians(20.0), abs=math.radians(0.1))
        assert tilt.GetOutputPort("age").Eval(context)[0] < 0.1
        assert device.target[2] == 4 * (1500 + 200)
        link.close()

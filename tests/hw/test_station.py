"""The hardware station on the six device emulators, over pseudo-terminals, in real time."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mssr_drake.diagram import MakeStation
from mssr_drake.hw import pixy, srf08
from mssr_drake.hw.hmr3000.emulator import Hmr3000Emulator
from mssr_drake.hw.lms2xx.emulator import Lms2xxEmulator
from mssr_drake.hw.maestro.emulator import MaestroEmulator
from mssr_drake.hw.pixy.emulator import PixyEmulator
from mssr_drake.hw.roboteq.emulator import RoboteqEmulator
from mssr_drake.hw.srf08.emulator import Srf08Emulator
from mssr_drake.hw.station import stop
from mssr_drake.scenario import load_scenario
from mssr_drake.systems.navigation.builder import MakeNavigation
from polling import advance_until, poll_until


@pytest.fixture
def devices(started):
    emulators = {"lms": Lms2xxEmulator(), "tilt": MaestroEmulator(), "base": RoboteqEmulator(),
                 "compass": Hmr3000Emulator(heading_deg=lambda: 0.0, rate_hz=20.0),
                 "sonar": Srf08Emulator(range_m=lambda a: 1.5),
                 "camera": PixyEmulator(blocks=lambda: [pixy.Block(2, 160, 100, 10, 10),
                                                        pixy.ColourCodeBlock(0o12, 60, 90, 20,
                                                                             8, 15)])}
    return {name: started(e) for name, e in emulators.items()}


def _scenario(devices, **extra):
    ports = {"lms_port": devices["lms"].path, "tilt_port": devices["tilt"].path,
             "base_port": devices["base"].path, "compass_port": devices["compass"].path,
             "sonar_port": devices["sonar"].path, "camera_port": devices["camera"].path}
    text = "hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in ports.items()) \
        + ", camera_colour_codes: {'12': 4}}"
    return load_scenario(scenario_text=[text, "scanner: {mode: continuous, field_of_view_deg: "
                                              "180.0, sweep_duration: 10.0}"])


def test_the_hardware_station_has_the_simulated_ports_and_data_flows(devices):
    scenario = _scenario(devices)
    station = MakeStation(scenario, hardware=True)
    # The navigation diagram finds every port it reads (but the simulation-only ground truth).
    navigation = MakeNavigation(load_scenario(scenario_name="navigate"))
    needed = {navigation.get_input_port(i).get_name() for i in range(navigation.num_input_ports())}
    have = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    assert needed <= have
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station)
    command = builder.AddSystem(ConstantVectorSource([4.0, 4.0]))
    builder.Connect(command.get_output_port(), station.GetInputPort("base.wheel_speed_command"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(1.0)
    simulator.AdvanceTo(0.8)
    c = station.GetMyContextFromRoot(simulator.get_context())
    out = lambda name: station.GetOutputPort(name).Eval(c)  # noqa: E731
    # every device has spoken (polled: their emulators' threads run late on a loaded machine)
    advance_until(simulator, lambda root: out("scanner.scan").frame >= 3
                  and out("compass.heading").seq >= 0 and len(out("camera.bearings").ids) == 2
                  and np.isfinite(out("sonar.ranges")).any()
                  and out("base.pose_measured")[0] > 0.1 and devices["tilt"].target)
    speeds = []
    t0 = simulator.get_context().get_time()
    for k in range(1, 11):             # 0.2 s more: one speed per control period
        simulator.AdvanceTo(t0 + 0.02 * k)
        speeds.append(out("base.wheel_speed_measured").copy())
    assert out("scanner.scan").frame >= 3
    assert out("compass.heading").values[0, 0] == pytest.approx(math.pi / 2)   # north
    assert sorted(out("camera.bearings").ids.tolist()) == [1, 4]    # a signature, a code
    assert np.nanmax(out("sonar.ranges")) == pytest.approx(1.5)
    sonar = station.GetSubsystemByName("sonar").counters()
    # the range register the scenario's 6 m asks (36 ms of ranging): read 65 ms after its
    # firing, no ranger is still ranging (at 255, 65 ms, a read could find it so). Checked on
    # the rangers' registers: a count of busy reads depends on the simulator keeping pace,
    # and after a stall a real-time simulator catches up, its reads closer than 65 ms.
    register = srf08.range_register_for(scenario.sensors.sonar.max_range)
    assert 0.065 * (register + 1) / 256 < 0.040           # its ranging: 65 ms at 255 [SRF]
    assert {s.range_register for s in devices["sonar"].sonars.values()} == {register}
    assert sonar["startups"] == 1
    assert set(sonar["revisions"].values()) == {10}
    assert devices["sonar"].host_stopbits() == 2       # the USB-I2C adapter's 8N2
    assert devices["compass"].host_stopbits() == 1
    # Each speed is over the 20 ms between two queries, and the emulator's thread (in this
    # process) reads some late on a loaded machine: the median is what is checked.
    np.testing.assert_allclose(np.median(speeds, axis=0), [4.0, 4.0], rtol=0.1)
    assert out("base.pose_measured")[0] > 0.1                      # odometry moved forward
    for name in ("scanner", "tilt", "base", "compass", "sonar", "camera"):
        assert out(f"{name}.age")[0] < 0.3, name
    assert devices["tilt"].target                                  # the mount was commanded
    stop(station)                         # every way out sends the base zero at once
    poll_until(lambda: devices["base"].rpm == [0.0, 0.0])
    assert devices["base"].rpm == [0.0, 0.0]


@pytest.mark.parametrize("number, obeyed", [(13, True), (12, False)])
def test_the_tilt_speaks_the_pololu_protocol_to_its_device_number(devices, started, number,
                                                                  obeyed):
    """hardware.tilt_device_number: the Pololu protocol, which only the Maestro with that
    number obeys (this one is 13)."""
    devices["tilt"].close()
    devices["tilt"] = started(MaestroEmulator(device_number=13))
    scenario = _scenario(devices)
    scenario.hardware.tilt_device_number = number
    station = MakeStation(scenario, hardware=True)
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station)
    command = builder.AddSystem(ConstantVectorSource([0.0, 0.0]))
    builder.Connect(command.get_output_port(), station.GetInputPort("base.wheel_speed_command"))
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(1.0)
    # until the Maestro took a target, or the driver gave up on its answers (polled)
    tilt = station.GetSubsystemByName("tilt")
    advance_until(simulator, lambda root: devices["tilt"].target or tilt.driver.unanswered > 0)
    assert bool(devices["tilt"].target) == obeyed
    stop(station)

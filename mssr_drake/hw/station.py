"""The hardware station: the six serial device systems behind the simulated station's ports.

``MakeHardwareStation(scenario)`` (what :func:`mssr_drake.diagram.MakeStation` with
``hardware=True`` calls) opens each device's port from ``scenario.hardware``, runs the LMS start-up,
and exports the ports the navigation diagram reads and drives:

- ``base.wheel_speed_command`` (in) → the Roboteq; ``base.wheel_speed_measured`` and
  ``encoders.wheel_speed`` (out): the wheel speeds from its encoder counts;
- ``base.pose_measured`` (out): the base's odometry (eq. 2 on those speeds:
  :class:`~mssr_drake.systems.station.odometry.WheelOdometry`);
- ``scanner.scan``, ``scanner.pitch`` (out): the LMS scans, the tilt's pitch
  command (the mount moves in step with the sweep);
- ``compass.heading``, ``camera.bearings``, ``sonar.ranges``, ``sonar.times`` (out);
- ``<device>.age`` (out) for each device: how old its latest data is [s].

Each ``_Add*`` helper below adds one device's system, wired to the others it works with
(the tilt to the scanner; the base with the odometry on its speeds), as
:func:`~mssr_drake.systems.navigation.builder.MakeNavigation`'s helpers add its stages;
``MakeHardwareStation`` calls them in turn and exports the ports.

There is no ``ground_truth.pose``: a real robot has none. ``stop(station)`` sends
the base a zero command at once (every way out of a run calls it); the Roboteq's
own serial watchdog stops the motors if commands stop coming.
"""

import dataclasses as dc

from pydrake.systems.framework import Diagram, DiagramBuilder

from mssr_drake.hw.hmr3000 import Hmr3000Compass, Hmr3000Driver
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.lms2xx import STARTUP_BAUD, Lms2xxDriver, Lms2xxScanner, TelegramStream
from mssr_drake.hw.maestro import MaestroDriver, MaestroTilt, ServoCalibration
from mssr_drake.hw.pixy import PixyCamera, PixyDriver
from mssr_drake.hw.record import DEVICE_NAMES, Recorder, RecordingLink, ReplayLink
from mssr_drake.hw.roboteq import RoboteqBase, RoboteqDriver
from mssr_drake.hw.srf08 import STOPBITS as SRF08_STOPBITS
from mssr_drake.hw.srf08 import Srf08Ring, Srf08RingDriver, range_register_for
from mssr_drake.scenario import Scenario
from mssr_drake.systems.station.odometry import WheelOdometry


@dc.dataclass
class _Links:
    """Where each device's bytes go and come from: its serial port, every byte of it kept by
    ``recorder`` (when there is one), or ``replay``'s records of that device (when it is
    given: nothing is opened)."""

    recorder: Recorder | None = None
    replay: list | None = None

    def kept(self, device: str, link):
        """``link``, its bytes kept by the recorder from now on (when there is one)."""
        if self.recorder is None:
            return link
        return RecordingLink(link, self.recorder, DEVICE_NAMES.index(device))

    def open(self, device: str, url: str, baud: int, stopbits: int = 1):
        if self.replay is not None:
            return ReplayLink(self.replay, DEVICE_NAMES.index(device), url=f"replay:{device}")
        return self.kept(device, SerialLink(url, baudrate=baud, stopbits=stopbits))


def _AddScanner(builder: DiagramBuilder, scenario: Scenario, links: _Links) -> Lms2xxScanner:
    """The LMS 2xx (``scanner``), started: found at its rate, set to the scenario's variant,
    raised to ``lms_baud``, streaming. Its bytes are kept from the stream on (the run starts
    on a clean stream; the start-up is not replayed). In a replay it is taken as streaming."""
    hw = scenario.hardware
    variant = (int(round(scenario.scanner.field_of_view_deg)),
               int(round(100 * scenario.scanner.angular_resolution_deg)))
    if links.replay is not None:
        driver = Lms2xxDriver(links.open("lms", hw.lms_port, hw.lms_baud), variant=variant,
                              baud=hw.lms_baud)
    else:
        link = SerialLink(hw.lms_port, baudrate=STARTUP_BAUD)
        driver = Lms2xxDriver(link, variant=variant, baud=hw.lms_baud)
        driver.start()
        driver.stream = TelegramStream(replies=True)   # the run starts on a clean stream
        driver.link = links.kept("lms", link)
    return builder.AddNamedSystem("scanner", Lms2xxScanner(
        driver=driver, params=scenario.scanner, period=hw.poll_period))


def _AddTilt(builder: DiagramBuilder, scenario: Scenario, links: _Links,
             scanner: Lms2xxScanner) -> MaestroTilt:
    """The Maestro that tilts the scanner (``tilt``): commanded by the scanner's sweep pitch,
    its measured pitch back to the scanner's beams."""
    hw = scenario.hardware
    tilt = builder.AddNamedSystem("tilt", MaestroTilt(driver=MaestroDriver(
        links.open("tilt", hw.tilt_port, hw.tilt_baud), channel=hw.tilt_channel,
        device_number=hw.tilt_device_number, crc=hw.tilt_crc,
        calibration=ServoCalibration(centre_us=hw.tilt_centre_us,
                                     us_per_degree=hw.tilt_us_per_degree)),
        period=hw.poll_period))
    builder.Connect(scanner.GetOutputPort("pitch"), tilt.GetInputPort("pitch_command"))
    builder.Connect(tilt.GetOutputPort("pitch"), scanner.GetInputPort("pitch_measured"))
    return tilt


def _AddBase(builder: DiagramBuilder, scenario: Scenario,
             links: _Links) -> tuple[RoboteqBase, WheelOdometry]:
    """The Roboteq base (``base``; its start-up runs here, a controller in another mode is
    refused) and the wheel odometry on its measured speeds (``odometry``)."""
    hw = scenario.hardware
    base = builder.AddNamedSystem("base", RoboteqBase(driver=RoboteqDriver(
        links.open("base", hw.base_port, hw.base_baud),
        counts_per_revolution=hw.base_counts_per_revolution),
        period=scenario.controller.update_period, watchdog_ms=hw.base_watchdog_ms,
        # (1.5x the motors' limit: a faster count change is a corrupted answer)
        max_wheel_speed=1.5 * scenario.robot.max_wheel_speed))
    odometry = builder.AddNamedSystem("odometry", WheelOdometry(
        robot=scenario.robot, period=scenario.controller.update_period,
        initial_pose=scenario.initial_pose.to_vector()))
    builder.Connect(base.GetOutputPort("wheel_speed_measured"),
                    odometry.GetInputPort("wheel_speed"))
    return base, odometry


def _AddCompass(builder: DiagramBuilder, scenario: Scenario, links: _Links) -> Hmr3000Compass:
    """The HMR3000 (``compass``), its heading turned into the world's θ."""
    hw = scenario.hardware
    return builder.AddNamedSystem("compass", Hmr3000Compass(
        driver=Hmr3000Driver(links.open("compass", hw.compass_port, hw.compass_baud)),
        period=hw.poll_period, theta_offset_deg=hw.compass_theta_offset_deg))


def _AddSonar(builder: DiagramBuilder, scenario: Scenario, links: _Links) -> Srf08Ring:
    """The SRF08 ring behind its USB-I2C adapter (``sonar``), a ranger fired every
    ``ranging_period``."""
    hw = scenario.hardware
    return builder.AddNamedSystem("sonar", Srf08Ring(
        # the range register as far as the simulated sonar ranges (6 m: r = 139, 36 ms of
        # ranging, well inside a step; at 255 a ranger read one step after its firing
        # would still be ranging) [SRF "Changing the Range"]
        driver=Srf08RingDriver(
            links.open("sonar", hw.sonar_port, hw.sonar_baud, SRF08_STOPBITS),
            addresses=hw.sonar_addresses,
            range_register=range_register_for(scenario.sensors.sonar.max_range)),
        ranging_period=scenario.sensors.sonar.ranging_period))


def _AddCamera(builder: DiagramBuilder, scenario: Scenario, links: _Links) -> PixyCamera:
    """The Pixy (``camera``), its colour codes (octal, as ``hardware.camera_colour_codes``
    writes them) told as the landmarks they mark."""
    hw = scenario.hardware
    return builder.AddNamedSystem("camera", PixyCamera(
        driver=PixyDriver(links.open("camera", hw.camera_port, hw.camera_baud)),
        period=hw.poll_period,
        landmark_of_colour_code={int(code, 8): landmark
                                 for code, landmark in hw.camera_colour_codes.items()}))


def MakeHardwareStation(scenario: Scenario, *, recorder=None, replay=None) -> Diagram:
    """The hardware station Diagram for ``scenario`` (see the module docstring).

    ``recorder``: a :class:`~mssr_drake.hw.record.Recorder` that keeps every device's bytes
    from here on (the LMS start-up before it). ``replay``: the records of a recording to
    play back instead of the devices (nothing is opened; the LMS is taken as streaming).
    """
    builder = DiagramBuilder()
    links = _Links(recorder=recorder, replay=replay)
    # One device at a time, in the subsystems' order (their events run in it): the LMS
    # start-up, which takes seconds, before the Roboteq's arms the base's watchdog.
    scanner = _AddScanner(builder, scenario, links)
    tilt = _AddTilt(builder, scenario, links, scanner)
    base, odometry = _AddBase(builder, scenario, links)
    compass = _AddCompass(builder, scenario, links)
    sonar = _AddSonar(builder, scenario, links)
    camera = _AddCamera(builder, scenario, links)

    # The simulated station's ports, in the order they have always had.
    builder.ExportInput(base.GetInputPort("wheel_speed_command"), "base.wheel_speed_command")
    builder.ExportOutput(base.GetOutputPort("wheel_speed_measured"), "base.wheel_speed_measured")
    builder.ExportOutput(base.GetOutputPort("wheel_speed_measured"), "encoders.wheel_speed")
    builder.ExportOutput(odometry.GetOutputPort("pose"), "base.pose_measured")
    builder.ExportOutput(scanner.GetOutputPort("scan"), "scanner.scan")
    builder.ExportOutput(scanner.GetOutputPort("pitch"), "scanner.pitch")
    builder.ExportOutput(compass.GetOutputPort("heading"), "compass.heading")
    builder.ExportOutput(camera.GetOutputPort("bearings"), "camera.bearings")
    builder.ExportOutput(sonar.GetOutputPort("ranges"), "sonar.ranges")
    builder.ExportOutput(sonar.GetOutputPort("times"), "sonar.times")
    for name, system in (("scanner", scanner), ("tilt", tilt), ("base", base),
                         ("compass", compass), ("sonar", sonar), ("camera", camera)):
        builder.ExportOutput(system.GetOutputPort("age"), f"{name}.age")
    diagram = builder.Build()
    diagram.set_name("hardware_station")
    return diagram


#: The device systems of the hardware station, by name.
DEVICES = ("scanner", "tilt", "base", "compass", "sonar", "camera")


def device_counters(station) -> dict:
    """Each device's counters: what its checks refused, dropped or counted (``implausible``:
    decoded values that no such device gives, never passed on)."""
    return {name: station.GetSubsystemByName(name).counters() for name in DEVICES}


def stop(station) -> None:
    """Sends the base a zero command now (an exception, Ctrl-C, a stale sensor)."""
    station.GetSubsystemByName("base").stop()


#: :func:`stop` by the name the package's API gives it (``mssr.stop_base(loop.station)``).
stop_base = stop

__all__ = ["DEVICES", "MakeHardwareStation", "device_counters", "stop", "stop_base"]

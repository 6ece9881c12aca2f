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

There is no ``ground_truth.pose``: a real robot has none. ``stop(station)`` sends
the base a zero command at once (every way out of a run calls it); the Roboteq's
own serial watchdog stops the motors if commands stop coming.
"""

from pydrake.systems.framework import DiagramBuilder

from mssr_drake.hw.hmr3000 import Hmr3000Compass, Hmr3000Driver
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.lms2xx import STARTUP_BAUD, Lms2xxDriver, Lms2xxScanner
from mssr_drake.hw.maestro import MaestroDriver, MaestroTilt, ServoCalibration
from mssr_drake.hw.pixy import PixyCamera, PixyDriver
from mssr_drake.hw.roboteq import RoboteqBase, RoboteqDriver
from mssr_drake.hw.srf08 import STOPBITS as SRF08_STOPBITS
from mssr_drake.hw.srf08 import Srf08Ring, Srf08RingDriver, range_register_for
from mssr_drake.scenario import Scenario
from mssr_drake.systems.station.odometry import WheelOdometry


def MakeHardwareStation(scenario: Scenario, *, recorder=None, replay=None):
    """The hardware station Diagram for ``scenario`` (see the module docstring).

    ``recorder``: a :class:`~mssr_drake.hw.record.Recorder` that keeps every device's bytes
    from here on (the LMS start-up before it). ``replay``: the records of a recording to
    play back instead of the devices (nothing is opened; the LMS is taken as streaming).
    """
    from mssr_drake.hw.lms2xx import TelegramStream
    from mssr_drake.hw.record import DEVICE_NAMES, RecordingLink, ReplayLink

    hw = scenario.hardware
    period = hw.poll_period
    builder = DiagramBuilder()

    def link(device: str, url: str, baud: int, stopbits: int = 1):
        index = DEVICE_NAMES.index(device)
        if replay is not None:
            return ReplayLink(replay, index, url=f"replay:{device}")
        raw = SerialLink(url, baudrate=baud, stopbits=stopbits)
        return RecordingLink(raw, recorder, index) if recorder is not None else raw

    variant = (int(round(scenario.scanner.field_of_view_deg)),
               int(round(100 * scenario.scanner.angular_resolution_deg)))
    if replay is not None:
        lms_driver = Lms2xxDriver(link("lms", hw.lms_port, hw.lms_baud), variant=variant,
                                  baud=hw.lms_baud)
    else:
        lms_link = SerialLink(hw.lms_port, baudrate=STARTUP_BAUD)
        lms_driver = Lms2xxDriver(lms_link, variant=variant, baud=hw.lms_baud)
        lms_driver.start()
        lms_driver.stream = TelegramStream(replies=True)   # the run starts on a clean stream
        if recorder is not None:
            lms_driver.link = RecordingLink(lms_link, recorder, DEVICE_NAMES.index("lms"))
    scanner = builder.AddNamedSystem("scanner", Lms2xxScanner(
        driver=lms_driver, params=scenario.scanner, period=period))
    tilt = builder.AddNamedSystem("tilt", MaestroTilt(driver=MaestroDriver(
        link("tilt", hw.tilt_port, hw.tilt_baud), channel=hw.tilt_channel,
        device_number=hw.tilt_device_number, crc=hw.tilt_crc,
        calibration=ServoCalibration(centre_us=hw.tilt_centre_us,
                                     us_per_degree=hw.tilt_us_per_degree)), period=period))
    builder.Connect(scanner.GetOutputPort("pitch"), tilt.GetInputPort("pitch_command"))
    builder.Connect(tilt.GetOutputPort("pitch"), scanner.GetInputPort("pitch_measured"))

    base = builder.AddNamedSystem("base", RoboteqBase(driver=RoboteqDriver(
        link("base", hw.base_port, hw.base_baud),
        counts_per_revolution=hw.base_counts_per_revolution),
        period=scenario.controller.update_period, watchdog_ms=hw.base_watchdog_ms,
        # (1.5x the motors' limit: a faster count change is a corrupted answer)
        max_wheel_speed=1.5 * scenario.robot.max_wheel_speed))
    odometry = builder.AddNamedSystem("odometry", WheelOdometry(
        robot=scenario.robot, period=scenario.controller.update_period,
        initial_pose=scenario.initial_pose.to_vector()))
    builder.Connect(base.GetOutputPort("wheel_speed_measured"),
                    odometry.GetInputPort("wheel_speed"))
    compass = builder.AddNamedSystem("compass", Hmr3000Compass(
        driver=Hmr3000Driver(link("compass", hw.compass_port, hw.compass_baud)),
        period=period, theta_offset_deg=hw.compass_theta_offset_deg))
    sonar = builder.AddNamedSystem("sonar", Srf08Ring(
        # the range register as far as the simulated sonar ranges (6 m: r = 139, 36 ms of
        # ranging, well inside a step; at 255 a ranger read one step after its firing
        # would still be ranging) [SRF "Changing the Range"]
        driver=Srf08RingDriver(
            link("sonar", hw.sonar_port, hw.sonar_baud, SRF08_STOPBITS),
            addresses=hw.sonar_addresses,
            range_register=range_register_for(scenario.sensors.sonar.max_range)),
        ranging_period=scenario.sensors.sonar.ranging_period))
    camera = builder.AddNamedSystem("camera", PixyCamera(
        driver=PixyDriver(link("camera", hw.camera_port, hw.camera_baud)), period=period,
        landmark_of_colour_code={int(code, 8): landmark
                                 for code, landmark in hw.camera_colour_codes.items()}))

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

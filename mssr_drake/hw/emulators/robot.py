"""All six emulators driven by one simulated robot in a world: hardware in the loop.

A thread integrates the plant (the actual wheels of ``scenario``) at the speeds the
Roboteq emulator runs its motors at; the LMS emulator casts its scans from the
pose and the Maestro emulator's pitch, the compass reports the heading, the sonar
rangers and the camera see the world — so the hardware station on these ptys
behaves as the robot in that world would.
"""

import math
import threading
import time

import numpy as np

from mssr_drake.hw.hmr3000.emulator import Hmr3000Emulator
from mssr_drake.hw.lms2xx.emulator import Lms2xxEmulator
from mssr_drake.hw.maestro.emulator import MaestroEmulator
from mssr_drake.hw.maestro.protocol import ServoCalibration
from mssr_drake.hw.pixy import protocol as pixy
from mssr_drake.hw.pixy.emulator import PixyEmulator
from mssr_drake.hw.roboteq.emulator import RoboteqEmulator
from mssr_drake.hw.srf08.emulator import Srf08Emulator
from mssr_drake.kinematics import WheelGeometry, differential_drive_derivatives
from mssr_drake.lms import beam_angles, encode_ranges
from mssr_drake.scenario import Scenario
from mssr_drake.systems.station.builder import actual_wheels
from mssr_drake.systems.station.scanner_math import cast_frames
from mssr_drake.systems.station.sensors_math import landmarks_in_view
from mssr_drake.systems.station.sonar_math import cone_directions, obstacles_for_sonar, sonar_range
from mssr_drake.world import load_robot_geometry, load_world, resolve_world_path


class EmulatedRobot:
    """The six emulators and the simulated robot behind them (``start()`` / ``close()``,
    or a ``with`` block). ``ports()`` gives the ``hardware`` keys for a scenario;
    ``pose`` is the true pose now."""

    def __init__(self, scenario: Scenario, *, rate_hz: float = 200.0):
        self.scenario = scenario
        self.world = load_world(resolve_world_path(scenario.world))
        self.geometry = load_robot_geometry()
        self.wheels = actual_wheels(scenario) or WheelGeometry.nominal(scenario.robot)
        self.pose = np.array(scenario.initial_pose.to_vector(), float)
        self.period = 1.0 / rate_hz
        self.lock = threading.Lock()
        hw = scenario.hardware
        self.calibration = ServoCalibration(centre_us=hw.tilt_centre_us,
                                            us_per_degree=hw.tilt_us_per_degree)
        self.sonar_prims = obstacles_for_sonar(self.world.primitives)
        self.sonar_names = list(self.geometry.sonars)
        self.sonar_directions = cone_directions(scenario.sensors.sonar)
        self.base = RoboteqEmulator(counts_per_revolution=hw.base_counts_per_revolution)
        self.tilt = MaestroEmulator(start_us=hw.tilt_centre_us)
        self.lms = Lms2xxEmulator(scan_words=self._scan_words)
        self.compass = Hmr3000Emulator(heading_deg=self._heading_deg)
        self.sonar = Srf08Emulator(range_m=self._sonar_range)
        self.camera = PixyEmulator(blocks=self._blocks)
        self.devices = [self.base, self.tilt, self.lms, self.compass, self.sonar, self.camera]
        self._stop = threading.Event()
        self._thread = None

    def ports(self) -> dict:
        return {"lms_port": self.lms.path, "tilt_port": self.tilt.path,
                "base_port": self.base.path, "compass_port": self.compass.path,
                "sonar_port": self.sonar.path, "camera_port": self.camera.path}

    def _pitch(self) -> float:
        position = self.tilt.position.get(self.scenario.hardware.tilt_channel)   # (¼ µs)
        return self.calibration.pitch(position) if position else 0.0

    def _scan_words(self, n: int):
        params = self.scenario.scanner
        angles = beam_angles(params)
        if len(angles) != n:                  # another variant than the scenario's
            angles = np.radians(np.linspace(0, 180, n) if n in (181, 361)
                                else np.linspace(40, 140, n))
        with self.lock:
            pose = self.pose.copy()
        pitch = np.full(n, self._pitch())
        ranges, hit, _, _ = cast_frames(self.world, pose[None, None].repeat(n, axis=1),
                                        pitch[None], angles, self.geometry, params.max_range)
        reflective = np.where(hit[0] >= 0, self.world.reflective[np.maximum(hit[0], 0)], False)
        words, _, _ = encode_ranges(ranges[0], reflective, params)
        return words

    def _heading_deg(self) -> float:
        with self.lock:
            theta = self.pose[2]
        return (self.scenario.hardware.compass_theta_offset_deg - math.degrees(theta)) % 360.0

    def _sonar_range(self, address: int) -> float:
        addresses = list(self.scenario.hardware.sonar_addresses)
        k = addresses.index(address) if address in addresses else 0
        name = self.sonar_names[min(k, len(self.sonar_names) - 1)]
        position, yaw = self.geometry.sonars[name]
        with self.lock:
            pose = self.pose.copy()
        c, s = math.cos(pose[2]), math.sin(pose[2])
        origin = np.array([pose[0] + c * position[0] - s * position[1],
                           pose[1] + s * position[0] + c * position[1], position[2]])
        cy, sy = math.cos(pose[2] + yaw), math.sin(pose[2] + yaw)
        d = self.sonar_directions
        directions = np.column_stack([cy * d[:, 0] - sy * d[:, 1], sy * d[:, 0] + cy * d[:, 1],
                                      d[:, 2]])
        return sonar_range(self.sonar_prims, origin, directions, self.scenario.sensors.sonar,
                           np.ones(len(directions)))

    def _blocks(self):
        camera = self.scenario.sensors.camera
        focal = (pixy.WIDTH_PX / 2) / math.tan(math.radians(pixy.HORIZONTAL_FOV_DEG) / 2)
        with self.lock:
            pose = self.pose.copy()
        blocks = []
        for j, phi in landmarks_in_view(self.world, pose, self.geometry.camera_offset, camera):
            x = int(round(pixy.WIDTH_PX / 2 - focal * math.tan(phi)))
            if 0 <= x < pixy.WIDTH_PX:
                blocks.append(pixy.Block(j + 1, x, pixy.HEIGHT_PX // 2, 8, 8))
        return blocks

    def _run(self):
        last = time.monotonic()
        while not self._stop.is_set():
            time.sleep(self.period)
            now = time.monotonic()
            dt, last = now - last, now
            omega = np.radians(np.asarray(self.base.rpm, float) * 6.0)   # RPM -> rad/s
            with self.lock:
                pose_dot, _ = differential_drive_derivatives(
                    self.pose, omega[0], omega[1], self.scenario.robot, self.wheels)
                self.pose = self.pose + dt * pose_dot

    def start(self) -> "EmulatedRobot":
        for device in self.devices:
            device.start()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        for device in self.devices:
            device.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

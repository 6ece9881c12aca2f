"""The station's part of the Scenario: the robot's base and pose, its sensors and the LMS.

Each number's bounds and unit are its field's metadata (:func:`~.fields.within`): what the
hardware or the physics allows, widened so that no plausible robot is refused, and finite
so that nothing sized from them overflows. docs/configuration.md lists them.
"""

import dataclasses as dc
import math

from mssr_drake.scenario.fields import one_of, within

#: Where a pose may be [m]: a building, a campus, not the edge of a double.
POSITION_LIMIT = 1e6
#: The headings a pose may be given in [deg]: three turns either way.
HEADING_LIMIT_DEG = 1080.0
#: A period [s] at most this short (10 kHz): a shorter one would be an event loop that
#: never ends. Rates [Hz] likewise at most 10 kHz, at least one per 1000 s.
MIN_PERIOD = 1e-4
MIN_RATE_HZ, MAX_RATE_HZ = 1e-3, 1e4


def _rate() -> dict:
    return within(MIN_RATE_HZ, MAX_RATE_HZ, "Hz")


def _position() -> dict:
    return within(-POSITION_LIMIT, POSITION_LIMIT, "m")


@dc.dataclass
class Pose2d:
    """A planar pose; YAML writes the heading in degrees, as the paper does."""

    x: float = dc.field(default=0.0, metadata=_position())
    y: float = dc.field(default=0.0, metadata=_position())
    theta_deg: float = dc.field(default=0.0,
                                metadata=within(-HEADING_LIMIT_DEG, HEADING_LIMIT_DEG, "deg"))

    def to_vector(self) -> list[float]:
        """(x [m], y [m], θ [rad])."""
        return [float(self.x), float(self.y), math.radians(self.theta_deg)]


@dc.dataclass
class RobotParams:
    """The differential-drive base (eq. 2 and 18).

    The paper gives no dimensions for the MSSR; these are assumed values for a
    robot of its class (a body under 1.2 m on two driven wheels and a caster),
    chosen so that the base reaches 0.8 m/s at full wheel speed.
    """

    # R: wheel radius [m] (eq. 2, Δs = Δt·R·ω). Assumed: 0.08 m.
    wheel_radius: float = dc.field(default=0.08, metadata=within(1e-3, 10.0, "m"))
    # L: distance between the wheels [m] (eq. 2, Δθ = (Δs_R − Δs_L)/L). Assumed: 0.40 m.
    wheel_base: float = dc.field(default=0.40, metadata=within(1e-2, 100.0, "m"))
    # The motors' speed limit, per wheel [rad/s]; the plant clips each wheel to it.
    # Assumed: 10 rad/s (0.8 m/s at R = 0.08 m).
    max_wheel_speed: float = dc.field(default=10.0,
                                      metadata=within(0.0, 1e4, "rad/s", low_open=True))
    # The speed limits the navigation commands respect (docs/paper.md, errata; eq. 13 erratum:
    # every velocity command is saturated). Assumed: 0.5 m/s and 1.5 rad/s.
    max_linear_speed: float = dc.field(default=0.5,
                                       metadata=within(0.0, 100.0, "m/s", low_open=True))
    max_angular_speed: float = dc.field(default=1.5,
                                        metadata=within(0.0, 100.0, "rad/s", low_open=True))


@dc.dataclass
class PoseSensorParams:
    """The pose the controller is fed in simulation, before the EKF exists.

    Eq. 21–22: the measured pose is the true pose plus bounded errors
    (ε_X, ε_Y, ε_θ). Each error is drawn uniformly in [−bound, bound] once per
    sample period, from the diagram's seeded random context.
    """

    # ‖ε_X‖ = ‖ε_Y‖: the bound of the position error [m] (eq. 21).
    noise_bound_position: float = dc.field(default=0.0, metadata=within(0.0, 100.0, "m"))
    # ‖ε_θ‖: the bound of the heading error [rad] (eq. 21).
    noise_bound_heading: float = dc.field(default=0.0, metadata=within(0.0, math.pi, "rad"))
    sample_period: float = dc.field(default=0.02, metadata=within(MIN_PERIOD, 10.0, "s"))


@dc.dataclass
class EncoderParams:
    """Wheel encoders (odometry, §3): quantised ticks, random and systematic errors.

    The systematic errors are those of Borenstein's UMBmark: the actual wheel
    radii and wheel base differ from the nominal ones the odometry assumes
    (the plant drives with the actual ones).
    """

    rate_hz: float = dc.field(default=50.0, metadata=_rate())
    # Counts per wheel revolution (assumed: a 512-line encoder read in quadrature).
    ticks_per_revolution: int = dc.field(default=2048, metadata=within(1, 10_000_000, "ticks"))
    # δ of eq. 7: the wheel-speed noise variance is δ·ω² [(rad/s)² per (rad/s)²].
    wheel_speed_noise_delta: float = dc.field(default=1e-3,
                                           metadata=within(0.0, 1.0, "(rad/s)² per (rad/s)²"))
    # UMBmark's errors, as fractions of the nominal values: the actual right and
    # left wheel radii are R(1 + e), the actual wheel base L(1 + e).
    right_wheel_radius_error: float = dc.field(default=0.0, metadata=within(
        -0.5, 0.5, "a fraction", low_open=True, high_open=True))
    left_wheel_radius_error: float = dc.field(default=0.0, metadata=within(
        -0.5, 0.5, "a fraction", low_open=True, high_open=True))
    wheel_base_error: float = dc.field(default=0.0, metadata=within(
        -0.5, 0.5, "a fraction", low_open=True, high_open=True))


@dc.dataclass
class CompassParams:
    """A Honeywell HMR3000-like digital compass (§3): heading with noise, bias and the
    deflection of magnetic disturbance zones that the world declares."""

    rate_hz: float = dc.field(default=10.0, metadata=_rate())
    noise_std_deg: float = dc.field(default=0.5, metadata=within(0.0, 180.0, "deg"))
    bias_deg: float = dc.field(default=0.0, metadata=within(-180.0, 180.0, "deg"))


@dc.dataclass
class LaserLandmarkParams:
    """Reflective landmarks from the LMS's reflector returns (§3): range r and bearing ψ."""

    # The landmark posts' radius [m]: a return is from the surface, the map holds centres.
    landmark_radius: float = dc.field(default=0.04, metadata=within(0.0, 10.0, "m"))
    # Beams of one cluster lie within this range of their neighbours [m].
    cluster_gap: float = dc.field(default=0.15, metadata=within(1e-3, 10.0, "m"))


@dc.dataclass
class CameraParams:
    """A Pixy (CMUcam5)-like colour-blob camera (§3): the bearing φ to each coloured landmark."""

    rate_hz: float = dc.field(default=10.0, metadata=_rate())
    horizontal_fov_deg: float = dc.field(default=75.0, metadata=within(0.1, 360.0, "deg"))
    vertical_fov_deg: float = dc.field(default=47.0, metadata=within(0.1, 180.0, "deg"))
    width_px: int = dc.field(default=320, metadata=within(1, 100_000, "px"))
    pixel_noise_std: float = dc.field(default=1.0, metadata=within(0.0, 10_000.0, "px"))
    detection_probability: float = dc.field(default=0.9,
                                            metadata=within(0.0, 1.0, "a probability"))
    max_range: float = dc.field(default=6.0, metadata=within(1e-2, 1000.0, "m"))


@dc.dataclass
class SonarParams:
    """The SRF08-like ultrasonic ring of fig. 7 (front and both sides; the frames named
    sonar_* of the robot's SDF), fired one ranger after another."""

    # One ranging takes about 65 ms (the SRF08 holds its first echo ~65 ms after 0x51).
    ranging_period: float = dc.field(default=0.065, metadata=within(MIN_PERIOD, 10.0, "s"))
    min_range: float = dc.field(default=0.03, metadata=within(1e-3, 1000.0, "m"))
    max_range: float = dc.field(default=6.0, metadata=within(1e-3, 1000.0, "m"))
    # The beam: a cone of this half-angle about the ranger's axis (SRF08: about 55° wide),
    # cast as rays_azimuth × rays_elevation rays; it ranges in whole centimetres.
    cone_half_angle_deg: float = dc.field(default=27.5, metadata=within(0.1, 90.0, "deg"))
    cone_half_angle_vertical_deg: float = dc.field(default=10.0,
                                                   metadata=within(0.0, 90.0, "deg"))
    rays_azimuth: int = dc.field(default=9, metadata=within(1, 1000, "rays"))
    rays_elevation: int = dc.field(default=3, metadata=within(1, 1000, "rays"))
    resolution: float = dc.field(default=0.01, metadata=within(1e-4, 10.0, "m"))
    noise_std: float = dc.field(default=0.01, metadata=within(0.0, 10.0, "m"))
    # A surface hit more obliquely than this reflects the ping away: such a ray returns an
    # echo only with oblique_echo_probability (the sonar may miss an oblique wall).
    critical_incidence_deg: float = dc.field(default=45.0,
                                             metadata=within(0.0, 90.0, "deg", low_open=True))
    oblique_echo_probability: float = dc.field(default=0.3,
                                               metadata=within(0.0, 1.0, "a probability"))


@dc.dataclass
class Point2d:
    """A point of the floor plan [m]."""

    x: float = dc.field(default=0.0, metadata=_position())
    y: float = dc.field(default=0.0, metadata=_position())


@dc.dataclass
class PersonRoute:
    """One person who walks the given waypoints in turn (and round again), pausing at each."""

    waypoints: list[Point2d] = dc.field(default_factory=list)


#: At most this many people in one simulated building (each beam is cast against each).
MAX_PEOPLE = 200


@dc.dataclass
class PeopleParams:
    """People walking in the simulated building (docs/people.md): ``count`` of them between
    random free points of the world's floor plan, and one more per ``routes`` entry along
    its waypoints; each an upright cylinder, at its own preferred speed, pausing at its
    points, giving way to each other by the social force (Helbing & Molnár 1995, with
    Moussaïd et al. 2009's interaction, as PySocialForce) and to the robot too unless
    ``give_way`` is false (the worst case: they walk into it)."""

    count: int = dc.field(default=0, metadata=within(0, MAX_PEOPLE, "people"))
    routes: list[PersonRoute] = dc.field(default_factory=list)
    # A person's plan view: shoulders about 0.46 m wide (an adult's, ISO 7250 / ANSUR II),
    # arms swinging: a circle of 0.25 m radius; 1.7 m tall.
    radius: float = dc.field(default=0.25, metadata=within(0.05, 2.0, "m"))
    height: float = dc.field(default=1.7, metadata=within(0.1, 3.0, "m"))
    # Each person's preferred walking speed, drawn uniformly in [speed_min, speed_max]
    # (indoor walking: 0.5–1.4 m/s).
    speed_min: float = dc.field(default=0.5, metadata=within(0.0, 5.0, "m/s"))
    speed_max: float = dc.field(default=1.4, metadata=within(0.0, 5.0, "m/s"))
    # At each of its points a person stands this long, uniform in [pause_min, pause_max].
    pause_min: float = dc.field(default=1.0, metadata=within(0.0, 3600.0, "s"))
    pause_max: float = dc.field(default=4.0, metadata=within(0.0, 3600.0, "s"))
    # Whether people give way to the robot (the social force from it too, and never a step
    # nearer than robot_margin [m] beyond its footprint circle and their radius).
    give_way: bool = True
    robot_margin: float = dc.field(default=0.3, metadata=within(0.0, 10.0, "m"))
    # No one starts nearer the robot's start than this [m] (a random walker's draw).
    start_clearance: float = dc.field(default=1.5, metadata=within(0.0, 1000.0, "m"))
    # How often the people move [s].
    period: float = dc.field(default=0.05, metadata=within(MIN_PERIOD, 1.0, "s"))


@dc.dataclass
class SensorParams:
    """The simulated sensors; each has its own rate and its own seeded noise."""

    encoders: EncoderParams = dc.field(default_factory=EncoderParams)
    compass: CompassParams = dc.field(default_factory=CompassParams)
    laser_landmarks: LaserLandmarkParams = dc.field(default_factory=LaserLandmarkParams)
    camera: CameraParams = dc.field(default_factory=CameraParams)
    sonar: SonarParams = dc.field(default_factory=SonarParams)


LASER_MODES = ("sweep", "fixed", "continuous")

#: The LMS 2xx variants (field [deg], resolution [deg]) the scanner offers.
LMS_VARIANTS = ((100.0, 1.0), (100.0, 0.5), (100.0, 0.25), (180.0, 1.0), (180.0, 0.5))
#: The serial rates the LMS 2xx offers [baud] (its 20h telegram's).
LMS_BAUD_RATES = (9600, 19200, 38400, 500000)
#: The tilting mount's pitch range [deg] (§2.1).
PITCH_MIN_DEG, PITCH_MAX_DEG = -5.0, 30.0


def _pitch() -> dict:
    return within(PITCH_MIN_DEG, PITCH_MAX_DEG, "deg, the mount's range (§2.1)")


@dc.dataclass
class LaserScannerParams:
    """The SICK LMS-211 on its tilting mount (§2.1–2.2; docs/devices.md).

    Paper values: 8 m range, a 100° or 180° field at 0.25°, 0.5° or 1°
    (0.25° only with 100°), the pitch range −5° … +30°, and one 3D scan as
    81 frames in 10 s at 1° over 100° (§2.2). Range noise: the LMS 2xx
    technical description's mm-mode figures (statistical 1σ, systematic
    bound); check them against your unit.
    """

    # §2.1: the horizontal field of view [deg], 100 or 180 (LMS_VARIANTS: which pairs).
    field_of_view_deg: float = dc.field(default=100.0, metadata=within(100.0, 180.0, "deg"))
    # §2.1: the angular resolution [deg], 1, 0.5 or 0.25 (0.25 only with 100).
    angular_resolution_deg: float = dc.field(default=1.0, metadata=within(0.25, 1.0, "deg"))
    # §2.1: the maximum range [m] of the mode used (the 8 m mm mode).
    max_range: float = dc.field(default=8.0, metadata=within(0.1, 8.0, "m, the mm mode"))
    # mm mode: statistical error (1σ) and systematic error bound [m].
    range_noise_std: float = dc.field(default=0.005, metadata=within(0.0, 1.0, "m"))
    range_bias_bound: float = dc.field(default=0.015, metadata=within(0.0, 1.0, "m"))
    # The serial line's rate [baud]: it, not the mirror, limits the scan rate.
    baud_rate: int = dc.field(default=38400, metadata=one_of(LMS_BAUD_RATES, "baud"))
    # "sweep": one 3D sweep from sweep_start_time, then scans at fixed_pitch_deg;
    # "fixed": scans at fixed_pitch_deg only (the 2D mode for driving);
    # "continuous": sweeps up and down without end.
    mode: str = dc.field(default="sweep", metadata=one_of(LASER_MODES))
    # §2.1: the pitch range [deg], nose up > 0 (eq. 1 reads a down-pitched beam).
    pitch_min_deg: float = dc.field(default=PITCH_MIN_DEG, metadata=_pitch())
    pitch_max_deg: float = dc.field(default=PITCH_MAX_DEG, metadata=_pitch())
    # §2.2: one 3D scan = 81 frames (pitch steps) in 10 s.
    sweep_frames: int = dc.field(default=81, metadata=within(2, 100_000, "frames"))
    sweep_duration: float = dc.field(default=10.0, metadata=within(1e-3, 1e4, "s"))
    sweep_start_time: float = dc.field(default=0.0, metadata=within(0.0, 1e6, "s"))
    fixed_pitch_deg: float = dc.field(default=0.0, metadata=_pitch())
    # The reflector level (0–7) a return from a reflective surface carries in bits 13–15.
    reflector_level: int = dc.field(default=7, metadata=within(0, 7, "a level"))

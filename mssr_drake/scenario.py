"""The Scenario: one dataclass tree that configures a whole run.

Loaded as Drake's ``examples/hardware_sim`` does: a YAML file holds named
scenarios; one is chosen by name, then command-line YAML overrides are applied
on top (``--set 'controller: {k_v: 0.4}'``). Every paper parameter is a field
whose default is the paper's value, with the paper's equation in its comment;
every robot parameter the paper does not give is a documented assumption.

Bad input is refused with :class:`ScenarioError`, whose one-line message names
the offending key (``controller.k_v``), the scenario and the file.
:func:`scenario_to_text` and :func:`scenario_from_text` carry a whole scenario as
YAML (to a Monte Carlo worker, into a hardware recording, into a study's folder).
"""

import dataclasses as dc
import math
import re
import types
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from mssr_drake.errors import MssrError
from mssr_drake.inputs import InputError, check_yaml_bounds, quoted, read_text
from mssr_drake.resources import SCENARIOS_FILE

#: The scenario file that ships with the package.
DEFAULT_SCENARIO_FILE = SCENARIOS_FILE
DEFAULT_SCENARIO_NAME = "default"


class ScenarioError(MssrError, ValueError):
    """A scenario file, name or override that cannot be used, with the key named."""


def _positive(doc: str = "") -> dict:
    return {"positive": True, "doc": doc}


def _nonnegative(doc: str = "") -> dict:
    return {"nonnegative": True, "doc": doc}


@dc.dataclass
class Pose2d:
    """A planar pose; YAML writes the heading in degrees, as the paper does."""

    x: float = 0.0
    y: float = 0.0
    theta_deg: float = 0.0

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
    wheel_radius: float = dc.field(default=0.08, metadata=_positive("m"))
    # L: distance between the wheels [m] (eq. 2, Δθ = (Δs_R − Δs_L)/L). Assumed: 0.40 m.
    wheel_base: float = dc.field(default=0.40, metadata=_positive("m"))
    # The motors' speed limit, per wheel [rad/s]; the plant clips each wheel to it.
    # Assumed: 10 rad/s (0.8 m/s at R = 0.08 m).
    max_wheel_speed: float = dc.field(default=10.0, metadata=_positive("rad/s"))
    # The speed limits the navigation commands respect (docs/paper.md, errata; eq. 13 erratum:
    # every velocity command is saturated). Assumed: 0.5 m/s and 1.5 rad/s.
    max_linear_speed: float = dc.field(default=0.5, metadata=_positive("m/s"))
    max_angular_speed: float = dc.field(default=1.5, metadata=_positive("rad/s"))


LYAPUNOV_LAWS = ("corrected", "as_printed")


@dc.dataclass
class LyapunovControllerParams:
    """The pose controller of §5, eq. 17–20 (after Aicardi et al. 1995).

    The paper prints no gains; these are chosen so that the closed loop,
    linearised at the goal, has the eigenvalues −k_v = −0.5 and the roots of
    s² + k_α s + h k_v² = s² + 2 s + 1 (a double root at −1).
    """

    # k_v: linear-velocity gain [1/s], eq. 20 (v = k_v ρ cos α).
    k_v: float = dc.field(default=0.5, metadata=_positive("1/s"))
    # k_α: angular-velocity gain [1/s], eq. 20 (ω = k_α α + …).
    k_alpha: float = dc.field(default=2.0, metadata=_positive("1/s"))
    # h: weight of φ² in the Lyapunov function V = ρ²/2 + (α² + h φ²)/2, eq. 20.
    h: float = dc.field(default=4.0, metadata=_positive())
    # The controller's discrete update period [s] (its rate is 1/period).
    update_period: float = dc.field(default=0.02, metadata=_positive("s"))
    # The goal tolerance where the controller stops (both must hold).
    position_tolerance: float = dc.field(default=0.005, metadata=_positive("m"))
    heading_tolerance_deg: float = dc.field(default=0.5, metadata=_positive("deg"))
    # "corrected": eq. 20 without the printed /ρ (docs/paper.md, errata). "as_printed": with it,
    # only so that the stability analysis can show what goes wrong.
    law: str = "corrected"
    # Inside the position tolerance but not the heading's, turn in place onto the
    # goal heading rather than follow eq. 20 (whose α and φ are ill-defined there).
    # Off by default: the stability analysis proves the law of eq. 20 as it runs,
    # and the alignment mode lets V rise a little inside the tolerance.
    final_alignment: bool = False


@dc.dataclass
class PoseSensorParams:
    """The pose the controller is fed in simulation, before the EKF exists.

    Eq. 21–22: the measured pose is the true pose plus bounded errors
    (ε_X, ε_Y, ε_θ). Each error is drawn uniformly in [−bound, bound] once per
    sample period, from the diagram's seeded random context.
    """

    # ‖ε_X‖ = ‖ε_Y‖: the bound of the position error [m] (eq. 21).
    noise_bound_position: float = dc.field(default=0.0, metadata=_nonnegative("m"))
    # ‖ε_θ‖: the bound of the heading error [rad] (eq. 21).
    noise_bound_heading: float = dc.field(default=0.0, metadata=_nonnegative("rad"))
    sample_period: float = dc.field(default=0.02, metadata=_positive("s"))


@dc.dataclass
class EncoderParams:
    """Wheel encoders (odometry, §3): quantised ticks, random and systematic errors.

    The systematic errors are those of Borenstein's UMBmark: the actual wheel
    radii and wheel base differ from the nominal ones the odometry assumes
    (the plant drives with the actual ones).
    """

    rate_hz: float = dc.field(default=50.0, metadata=_positive("Hz"))
    # Counts per wheel revolution (assumed: a 512-line encoder read in quadrature).
    ticks_per_revolution: int = 2048
    # δ of eq. 7: the wheel-speed noise variance is δ·ω² [(rad/s)² per (rad/s)²].
    wheel_speed_noise_delta: float = dc.field(default=1e-3, metadata=_nonnegative())
    # UMBmark's errors, as fractions of the nominal values: the actual right and
    # left wheel radii are R(1 + e), the actual wheel base L(1 + e).
    right_wheel_radius_error: float = 0.0
    left_wheel_radius_error: float = 0.0
    wheel_base_error: float = 0.0


@dc.dataclass
class CompassParams:
    """A Honeywell HMR3000-like digital compass (§3): heading with noise, bias and the
    deflection of magnetic disturbance zones that the world declares."""

    rate_hz: float = dc.field(default=10.0, metadata=_positive("Hz"))
    noise_std_deg: float = dc.field(default=0.5, metadata=_nonnegative("deg"))
    bias_deg: float = 0.0


@dc.dataclass
class LaserLandmarkParams:
    """Reflective landmarks from the LMS's reflector returns (§3): range r and bearing ψ."""

    # The landmark posts' radius [m]: a return is from the surface, the map holds centres.
    landmark_radius: float = dc.field(default=0.04, metadata=_nonnegative("m"))
    # Beams of one cluster lie within this range of their neighbours [m].
    cluster_gap: float = dc.field(default=0.15, metadata=_positive("m"))


@dc.dataclass
class CameraParams:
    """A Pixy (CMUcam5)-like colour-blob camera (§3): the bearing φ to each coloured landmark."""

    rate_hz: float = dc.field(default=10.0, metadata=_positive("Hz"))
    horizontal_fov_deg: float = dc.field(default=75.0, metadata=_positive("deg"))
    vertical_fov_deg: float = dc.field(default=47.0, metadata=_positive("deg"))
    width_px: int = 320
    pixel_noise_std: float = dc.field(default=1.0, metadata=_nonnegative("px"))
    detection_probability: float = 0.9
    max_range: float = dc.field(default=6.0, metadata=_positive("m"))


@dc.dataclass
class SonarParams:
    """The SRF08-like ultrasonic ring of fig. 7 (front and both sides; the frames named
    sonar_* of the robot's SDF), fired one ranger after another."""

    # One ranging takes about 65 ms (the SRF08 holds its first echo ~65 ms after 0x51).
    ranging_period: float = dc.field(default=0.065, metadata=_positive("s"))
    min_range: float = dc.field(default=0.03, metadata=_positive("m"))
    max_range: float = dc.field(default=6.0, metadata=_positive("m"))
    # The beam: a cone of this half-angle about the ranger's axis (SRF08: about 55° wide),
    # cast as rays_azimuth × rays_elevation rays; it ranges in whole centimetres.
    cone_half_angle_deg: float = dc.field(default=27.5, metadata=_positive("deg"))
    cone_half_angle_vertical_deg: float = dc.field(default=10.0, metadata=_nonnegative("deg"))
    rays_azimuth: int = 9
    rays_elevation: int = 3
    resolution: float = dc.field(default=0.01, metadata=_positive("m"))
    noise_std: float = dc.field(default=0.01, metadata=_nonnegative("m"))
    # A surface hit more obliquely than this reflects the ping away: such a ray returns an
    # echo only with oblique_echo_probability (the sonar may miss an oblique wall).
    critical_incidence_deg: float = dc.field(default=45.0, metadata=_positive("deg"))
    oblique_echo_probability: float = 0.3


@dc.dataclass
class SensorParams:
    """The simulated sensors; each has its own rate and its own seeded noise."""

    encoders: EncoderParams = dc.field(default_factory=EncoderParams)
    compass: CompassParams = dc.field(default_factory=CompassParams)
    laser_landmarks: LaserLandmarkParams = dc.field(default_factory=LaserLandmarkParams)
    camera: CameraParams = dc.field(default_factory=CameraParams)
    sonar: SonarParams = dc.field(default_factory=SonarParams)


@dc.dataclass
class NavigationParams:
    """Map-based navigation (§4; docs/paper.md, interpretations): the global planner, the
    potential field, the arbiter and the safety limits. Off: the controller drives to the
    goal (or through ``waypoints``) directly."""

    enabled: bool = False
    # --- the global planner
    # The obstacles are inflated by the robot's footprint radius (from its SDF) plus
    # this margin [m]; cells within planner_margin more cost more.
    inflation_margin: float = dc.field(default=0.05, metadata=_nonnegative("m"))
    planner_margin: float = dc.field(default=0.3, metadata=_nonnegative("m"))
    # Plan through cells the scan has not seen (optimistic), or not.
    unknown_is_free: bool = True
    # Plan through passages narrower than the footprint's circle (a 0.9 m door; the MSSR
    # is 0.44 m wide, its circle 0.64 m across): only the cells within the robot's half
    # width plus inflation_margin of an obstacle are blocked, those within the circle cost
    # 20 times a free one (a turn sweeps the circle), and the potential field leaves the
    # obstacles the path clears by the half width. False: the circle blocks. (As Nav2's
    # costmap inflates: the inscribed radius lethal, the circumscribed one dear.) A building
    # needs it; the safety arbiter's turn guard keeps the corners off what the robot turns
    # beside (docs/configuration.md).
    narrow_passages: bool = True
    # The next reference pose once within this distance of the current one [m].
    waypoint_tolerance: float = dc.field(default=0.2, metadata=_positive("m"))
    replan_period: float = dc.field(default=1.0, metadata=_positive("s"))
    # A replan goes round every obstacle point sensed so far; if that leaves no path, round
    # those sensed in the last recent_memory [s] (older ones may be misplaced by the
    # estimate's drift), then on the map alone; only then is there no path.
    recent_memory: float = dc.field(default=10.0, metadata=_positive("s"))
    # --- the potential field (eq. 13–16, docs/paper.md §4)
    d_0: float = dc.field(default=0.7, metadata=_positive("m"))       # §4: d_0 = 0.7 m
    k_att: float = dc.field(default=10.0, metadata=_positive())       # §4: k_att = 10
    k_rep: float = dc.field(default=10.0, metadata=_positive())       # §4: k_rep = 10
    # Obstacles within ±field_of_view_deg of the heading count (§4: ±60°); θ_obs is the
    # goal direction turned steer_deg away from the obstacle's side (§4: 60°).
    field_of_view_deg: float = dc.field(default=60.0, metadata=_positive("deg"))
    # With a plan, only the obstacles within the footprint radius plus this margin [m] of
    # the path still to drive count for the field: the plan already keeps its distance
    # from what the map holds (so the field does not shut a door the plan goes through);
    # what it did not know of, the field avoids. Negative: every obstacle counts (§4).
    field_path_margin: float = 0.03
    steer_deg: float = dc.field(default=60.0, metadata=_positive("deg"))
    # A local minimum: the potential field active and the reference no closer by
    # stall_progress [m] over stall_time [s].
    stall_time: float = dc.field(default=4.0, metadata=_positive("s"))
    stall_progress: float = dc.field(default=0.1, metadata=_positive("m"))
    # The potential field's update period [s] (its sensors: the laser ~9 Hz, each
    # ranger ~3 Hz, the ring ~15 Hz).
    field_period: float = dc.field(default=0.05, metadata=_positive("s"))
    # How long a sensed obstacle point is remembered by the potential field [s].
    obstacle_memory: float = dc.field(default=0.7, metadata=_positive("s"))
    # Sonar sees the near obstacles (§4): an echo farther than this [m] is not one. (Its
    # place is only known to within the beam, ±27.5°: far echoes would smear across
    # the way.)
    sonar_obstacle_range: float = dc.field(default=1.5, metadata=_positive("m"))
    # --- safety
    max_linear_acceleration: float = dc.field(default=0.5, metadata=_positive("m/s^2"))
    max_angular_acceleration: float = dc.field(default=3.0, metadata=_positive("rad/s^2"))
    # No forward motion while an obstacle is within stop_distance [m] ahead of the
    # body (in its width); also slower, so that it can stop within the rest.
    stop_distance: float = dc.field(default=0.1, metadata=_positive("m"))
    # A pose estimate or sensor older than this [s] ramps the speed to zero.
    watchdog_timeout: float = dc.field(default=0.5, metadata=_positive("s"))
    # The start's 3D scan: the robot stands while the scanner sweeps, then plans; before
    # the sweep (scanner.sweep_start_time) it turns to face the goal, so that the scan's
    # half-space covers the way ahead.
    plan_after_sweep: bool = True
    face_goal_before_scan: bool = True
    # --- the run's time limit
    # "route": a run ends when the route's time is up: each plan (the first and every
    # replan) gives route_time_factor × its length / robot.max_linear_speed, plus
    # route_time_slack [s], from when it was made (a replan extends the limit only when
    # it needs more than is left; before the first plan: the start's sweep plus the slack).
    # "fixed": only simulation_duration ends it, which caps a "route" run too.
    time_limit: str = "route"
    # `mssr montecarlo navigation`: each sample a random corridor (False), or a random
    # start/goal pair in scenario.world's free space, a path existing on its true geometry
    # (True; `--world` sets it).
    study_pairs: bool = False
    route_time_factor: float = dc.field(default=3.0, metadata=_positive())
    route_time_slack: float = dc.field(default=20.0, metadata=_nonnegative("s"))


@dc.dataclass
class EkfParams:
    """The EKF of §3 (eq. 2–12). Each correction can be switched off: every fig. 11
    configuration is a setting."""

    enabled: bool = False
    use_compass: bool = True
    use_laser_landmarks: bool = True
    use_camera: bool = True
    # δ of eq. 7 as the filter assumes it (Q = diag(δ ω_R², δ ω_L²)): the encoders'.
    delta: float = dc.field(default=1e-3, metadata=_nonnegative())
    # A floor under Q [(rad/s)²], so that P grows even at rest. 0: the wheels' noise is
    # δω² (eq. 7), none at rest, and the encoders' quantisation (1 tick of 2048 in 20 ms,
    # 0.15 rad/s) does not accumulate: the ticks' sum is the wheel's angle to a tick. With
    # 1e-4 the filter was too cautious wherever the robot drove slowly or stood (the
    # `mssr montecarlo ekf` seeds 0–9: 9 of 10 consistent, the average NEES 2.7–3.2; with 0,
    # 10 of 10 and 2.8–3.3).
    q_floor: float = dc.field(default=0.0, metadata=_nonnegative())
    # The errors that persist over a run, estimated as states (random constants
    # with these prior standard deviations; 0 trusts the nominal value and does not
    # estimate it): each wheel's relative radius error and the wheel base's
    # (UMBmark's E_d and E_b), and the laser's systematic range error [m] (the LMS's
    # ±15 mm: a uniform error's 1σ is bound/√3).
    wheel_radius_error_std: float = dc.field(default=0.003, metadata=_nonnegative())
    wheel_base_error_std: float = dc.field(default=0.012, metadata=_nonnegative())
    laser_range_bias_std: float = dc.field(default=0.009, metadata=_nonnegative("m"))
    # How fast the odometry errors may drift [1/√s] (tyre wear, load): a random walk.
    odometry_error_walk: float = dc.field(default=1e-4, metadata=_nonnegative("1/sqrt(s)"))
    # R (eq. 12): the corrections' standard deviations. HMR3000: 0.5° RMS. Pixy: 1 px
    # noise and whole-pixel blob centres, √(1 + 1/12) px of a 320 px, 75° image (f =
    # 208.5 px) ≈ 0.29° at the image's centre (the filter scales it by cos²φ off the
    # axis, a pixel's span there). A laser landmark: the LMS's 5 mm 1σ, and a post's
    # centre placed from its few beams (one beam at a lateral offset u on a post of
    # radius a = 4 cm leaves the centre √(a² − u²) behind it, 0 to 4 cm: 0.9 cm 1σ
    # beyond 4.6 m, where one beam at most meets it, less nearer; the bearing is off by
    # up to half a beam, 0.29° 1σ of the 1° resolution, or asin(a/r)/√3 where that is
    # less) — measured 0.8 cm and 0.22° per reading over the route of `mssr montecarlo
    # ekf`. The filter uses a post again only once the beams have moved across it (the
    # Ekf's LANDMARK_SHIFT): the same view repeats the same centre error.
    compass_std_deg: float = dc.field(default=0.5, metadata=_positive("deg"))
    landmark_range_std: float = dc.field(default=0.008, metadata=_positive("m"))
    landmark_bearing_std_deg: float = dc.field(default=0.22, metadata=_positive("deg"))
    camera_bearing_std_deg: float = dc.field(default=0.29, metadata=_positive("deg"))
    # The χ² (Mahalanobis) gate's probability, per sensor.
    gate_probability: float = 0.997
    # Laser landmarks and camera bearings are used again only once the robot has
    # moved this far [m] or turned this much [deg] since their last use: at rest the
    # same beams see the same post frame after frame, their errors repeat, and
    # fusing them as independent would make the filter overconfident.
    min_motion_between_corrections: float = dc.field(default=0.02, metadata=_nonnegative("m"))
    min_turn_between_corrections_deg: float = dc.field(default=1.0, metadata=_nonnegative("deg"))
    # The initial estimate's standard deviations (the estimate starts at the start pose).
    initial_position_std: float = dc.field(default=0.05, metadata=_positive("m"))
    initial_heading_std_deg: float = dc.field(default=2.0, metadata=_positive("deg"))
    # Where the estimate starts, relative to the start pose: (x [m], y [m], θ [rad]).
    initial_estimate_offset: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    # The localizer's scan matches on the known map (``localization.map``), when there is one.
    use_map_match: bool = True
    # A map match is used again only once the robot has moved this far [m] or turned this much
    # [deg] since the last one used (as AMCL updates every update_min_d 0.2–0.25 m /
    # update_min_a 0.2 rad): frames this close see the same walls from nearly the same place,
    # their errors repeat, and fusing each as independent would make the filter overconfident.
    min_motion_between_map_matches: float = dc.field(default=0.1, metadata=_nonnegative("m"))
    min_turn_between_map_matches_deg: float = dc.field(default=3.0,
                                                      metadata=_nonnegative("deg"))


LOCALIZATION_MODES = ("tracking", "global")


@dc.dataclass
class LocalizationParams:
    """Localization on a known map by the laser alone (docs/localization.md): a scan matcher
    whose pose measurements the EKF fuses (tracking), and a particle filter with a global
    matcher for a robot that does not know where it is (global) or has lost itself.

    The likelihood field and the particle filter are AMCL's (their defaults beside, Nav2's /
    ROS 1's); the matcher is Olson's correlative one (2009), refined on the map's signed
    distance.
    """

    # The known map: a map_server YAML (and its image), or None (no map: the EKF has the
    # odometry, compass, laser landmarks and camera). ``mssr navigate --map`` sets it.
    map: str | None = None
    # "tracking": the estimate starts at the start pose with the EKF's P₀; "global": it is
    # not told where it is (``--localize global``).
    mode: str = "tracking"
    # The returns compared with the map: those whose 3D point lies between these heights
    # above the floor [m] (each tilting frame at its own pitch): a building's map holds what
    # stands from the floor up (its walls); the floor's returns, the ceiling's and what hangs
    # from it are not on it.
    height_band_min: float = dc.field(default=0.1, metadata=_nonnegative("m"))
    height_band_max: float = dc.field(default=2.0, metadata=_positive("m"))
    # The likelihood field (AMCL's laser model): p = z_hit·exp(−d²/2σ²) + z_rand/max_range,
    # d the return's distance to the nearest obstacle of the map. AMCL: σ_hit 0.2 m, z_hit
    # 0.5 / 0.95, z_rand 0.5 / 0.05; the matcher wants the map's own sharpness, the filter
    # AMCL's width (a particle is seldom within a cell of the truth).
    sigma_hit: float = dc.field(default=0.05, metadata=_positive("m"))
    z_hit: float = 0.95
    z_rand: float = 0.05
    # A frame's points: at most max_points are matched (evenly over the frame); a frame with
    # fewer than min_points in the band is not.
    max_points: int = 180
    min_points: int = 20
    # The matcher's window round the prior: ±3σ of the EKF's covariance, within these [m, deg].
    window_min: float = dc.field(default=0.1, metadata=_positive("m"))
    window_max: float = dc.field(default=0.5, metadata=_positive("m"))
    window_angle_min_deg: float = dc.field(default=2.0, metadata=_positive("deg"))
    window_angle_max_deg: float = dc.field(default=15.0, metadata=_positive("deg"))
    # The beams of one frame are not independent (a wall's returns share its place on the
    # map): the scan's log-likelihood is worth that of this many fewer independent returns,
    # in the match's covariance, the window's surface and the filter's weights.
    scan_correlation: float = dc.field(default=4.0, metadata=_positive())
    # The matched pose's covariance along the directions the fit constrains: the residuals'
    # variance times the inverse of the fit's normal matrix, times this (1: the frame's points
    # independent), plus the floor below (the errors the fit's curvature does not hold: the
    # beams each placed by the odometry from the frame's time, the map's raster) [m, deg];
    # both set so that the matches' NEES against the truth is χ²'s over `mssr montecarlo
    # localization` (measured on one sample's 383 matches, checked on the study's 20:
    # docs/localization.md).
    match_variance_scale: float = dc.field(default=1.5, metadata=_positive())
    match_floor_position: float = dc.field(default=1e-4, metadata=_nonnegative("m"))
    match_floor_heading_deg: float = dc.field(default=0.006, metadata=_nonnegative("deg"))
    # A match is used when at least this fraction of its points lie within 2σ of the map's
    # obstacles; lost_frames frames in a row below it (or as many of the EKF's χ² gate
    # refusing the matches) and the localizer says it is lost and searches the map again.
    accept_fraction: float = 0.5
    lost_frames: int = 8
    # --- the particle filter (global localization and recovery)
    # KLD sampling (Fox): ε and the normal quantile z (AMCL: pf_err 0.05 / 0.01, pf_z 0.99 —
    # a probability where the bound wants the quantile, ≈ 3: navigation2 #4190).
    min_particles: int = 500
    max_particles: int = 50000
    kld_epsilon: float = dc.field(default=0.05, metadata=_positive())
    kld_z: float = dc.field(default=3.0, metadata=_positive())
    # The odometry motion model's α₁…α₄ (AMCL: 0.2 each; Probabilistic Robotics Table 5.6).
    odometry_alphas: list[float] = dc.field(default_factory=lambda: [0.2, 0.2, 0.2, 0.2])
    # Augmented MCL (Probabilistic Robotics Table 8.3): the averages' rates (AMCL: 0 and 0,
    # off; suggested 0.001 and 0.1).
    alpha_slow: float = dc.field(default=0.001, metadata=_nonnegative())
    alpha_fast: float = dc.field(default=0.1, metadata=_nonnegative())
    # The filter's likelihood field width [m] (AMCL's σ_hit) and the points it weighs per
    # frame (AMCL: max_beams 60 / 30).
    particle_sigma_hit: float = dc.field(default=0.15, metadata=_positive("m"))
    particle_points: int = 60
    # Localized: one mode with this share of the weight, within these spreads [m, deg], that
    # the matcher confirms (accept_fraction) and no other pose of the map explains nearly as
    # well (the global matcher's second mode at least global_odds times less likely).
    converged_weight: float = 0.9
    converged_position_std: float = dc.field(default=0.3, metadata=_positive("m"))
    converged_heading_std_deg: float = dc.field(default=5.0, metadata=_positive("deg"))
    global_odds: float = dc.field(default=1000.0, metadata=_positive())
    # How often the global matcher searches the whole map while the localizer has no pose [s],
    # on the frames of the last search_memory seconds.
    global_search_period: float = dc.field(default=1.0, metadata=_positive("s"))
    search_memory: float = dc.field(default=6.0, metadata=_positive("s"))
    # `mssr montecarlo localization --kidnap`: each sample's robot carried 5–20 m on its way
    # without being told (experiments/map_localization.py).
    study_kidnap: bool = False


@dc.dataclass
class HardwareParams:
    """The real robot's serial devices (docs/devices.md): each one's pyserial URL (a tty,
    ``socket://host:port`` or ``rfc2217://…``) and settings, for ``MakeStation(hardware=True)``."""

    lms_port: str = "/dev/ttyUSB0"
    lms_baud: int = 38400                 # raised to this after the start-up at 9600
    tilt_port: str = "/dev/ttyACM0"
    tilt_baud: int = 115200               # (the Maestro's USB serial port ignores it)
    tilt_channel: int = 0
    # The Maestro's protocol: None the compact one (a Maestro alone on its port), a device
    # number 0-127 the Pololu protocol (Maestros chained on one line); tilt_crc: its
    # "Enable CRC" is set (every command then ends in a CRC-7) [MAE §5.a, §5.c].
    tilt_device_number: int | None = None
    tilt_crc: bool = False
    tilt_centre_us: float = 1500.0        # the servo's pulse at 0° pitch
    tilt_us_per_degree: float = 10.0
    base_port: str = "/dev/ttyUSB1"
    base_baud: int = 115200
    base_counts_per_revolution: int = 8192
    base_watchdog_ms: int = 200           # the Roboteq stops its motors after this silence
    compass_port: str = "/dev/ttyUSB2"
    compass_baud: int = 19200
    compass_theta_offset_deg: float = 90.0   # θ = this − the compass heading
    sonar_port: str = "/dev/ttyUSB3"
    sonar_baud: int = 19200               # the USB-I2C adapter's
    sonar_addresses: list[int] = dc.field(default_factory=lambda: [0xE0, 0xE2, 0xE4, 0xE6, 0xE8])
    camera_port: str = "/dev/ttyUSB4"
    camera_baud: int = 19200
    # Landmarks the Pixy tells by a colour code: the code's signatures as PixyMon shows
    # them (octal digits 1–7, 2 to 5 of them, e.g. "12") -> the landmark's index. Signature
    # k is landmark k − 1 as in the simulation.
    camera_colour_codes: dict[str, int] = dc.field(default_factory=dict)
    # The control period of the device systems' polls [s].
    poll_period: float = dc.field(default=0.01, metadata=_positive("s"))


LASER_MODES = ("sweep", "fixed", "continuous")


@dc.dataclass
class LaserScannerParams:
    """The SICK LMS-211 on its tilting mount (§2.1–2.2; docs/devices.md).

    Paper values: 8 m range, a 100° or 180° field at 0.25°, 0.5° or 1°
    (0.25° only with 100°), the pitch range −5° … +30°, and one 3D scan as
    81 frames in 10 s at 1° over 100° (§2.2). Range noise: the LMS 2xx
    technical description's mm-mode figures (statistical 1σ, systematic
    bound); check them against your unit.
    """

    # §2.1: the horizontal field of view [deg], 100 or 180.
    field_of_view_deg: float = 100.0
    # §2.1: the angular resolution [deg], 1, 0.5 or 0.25 (0.25 only with 100).
    angular_resolution_deg: float = 1.0
    # §2.1: the maximum range [m] of the mode used (the 8 m mm mode).
    max_range: float = dc.field(default=8.0, metadata=_positive("m"))
    # mm mode: statistical error (1σ) and systematic error bound [m].
    range_noise_std: float = dc.field(default=0.005, metadata=_nonnegative("m"))
    range_bias_bound: float = dc.field(default=0.015, metadata=_nonnegative("m"))
    # The serial line's rate [baud]: it, not the mirror, limits the scan rate.
    baud_rate: int = 38400
    # "sweep": one 3D sweep from sweep_start_time, then scans at fixed_pitch_deg;
    # "fixed": scans at fixed_pitch_deg only (the 2D mode for driving);
    # "continuous": sweeps up and down without end.
    mode: str = "sweep"
    # §2.1: the pitch range [deg], nose up > 0 (eq. 1 reads a down-pitched beam).
    pitch_min_deg: float = -5.0
    pitch_max_deg: float = 30.0
    # §2.2: one 3D scan = 81 frames (pitch steps) in 10 s.
    sweep_frames: int = 81
    sweep_duration: float = dc.field(default=10.0, metadata=_positive("s"))
    sweep_start_time: float = dc.field(default=0.0, metadata=_nonnegative("s"))
    fixed_pitch_deg: float = 0.0
    # The reflector level (0–7) a return from a reflective surface carries in bits 13–15.
    reflector_level: int = 7


@dc.dataclass
class MapParams:
    """The 3D → 2D navigation map of §2.2 (fig. 5): a height band and a grid."""

    # §2.2: keep the points with 0.8 m < z < 1.2 m (the robot is under 1.2 m).
    height_band_min: float = 0.8
    height_band_max: float = 1.2
    # The grid's cell size [m] and extent [m]; its lower-left corner, or None
    # to centre the grid on the robot's start.
    resolution: float = dc.field(default=0.05, metadata=_positive("m"))
    width: float = dc.field(default=20.0, metadata=_positive("m"))
    height: float = dc.field(default=20.0, metadata=_positive("m"))
    origin_x: float | None = None
    origin_y: float | None = None
    # A cell is occupied once this many in-band returns fell in it (against noise).
    hit_threshold: int = 2
    # Free space is kept per layer of the band this thick [m]; a cell is free only
    # if no stretch of its band taller than max_unseen_gap went unseen (so a table
    # top in the band, never seen from inside, is not free).
    layer_height: float = dc.field(default=0.01, metadata=_positive("m"))
    max_unseen_gap: float = dc.field(default=0.03, metadata=_nonnegative("m"))
    # Beams with no echo clear the band along their whole length (max_range).
    clear_on_no_echo: bool = True
    # "sweep": only the frames of 3D sweeps go into the map; "all": fixed-pitch
    # frames too (a 2D map from a scanner at a fixed pitch).
    frames: str = "sweep"


def _default_simulator_config() -> SimulatorConfig:
    # A fixed-step RK3 whose step is the controller's period: the plant's input
    # is piecewise constant between controller updates, so the steps land on
    # the update times and the integration error is O(h⁴) per step.
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=0.02,
        use_error_control=False,
        target_realtime_rate=0.0,
        publish_every_time_step=False,
    )


@dc.dataclass
class Scenario:
    """Everything one run needs, loaded from ``models/*.scenarios.yaml``."""

    # The seed of the diagram's random context (docs/architecture.md, conventions).
    random_seed: int = 0
    # How long to simulate at most [s]; a pose-control run stops at its goal.
    simulation_duration: float = dc.field(default=60.0, metadata=_positive("s"))
    # Stop the simulation as soon as the controller reports the goal reached.
    stop_at_goal: bool = True
    simulator_config: SimulatorConfig = dc.field(default_factory=_default_simulator_config)
    # The period at which signals are logged to log.csv [s].
    log_period: float = dc.field(default=0.02, metadata=_positive("s"))
    initial_pose: Pose2d = dc.field(default_factory=Pose2d)
    goal_pose: Pose2d = dc.field(default_factory=lambda: Pose2d(2.0, 2.0, 90.0))
    # Reference poses O₁, O₂, … driven through before the goal (§5); passed
    # once within waypoint_tolerance [m].
    waypoints: list[Pose2d] = dc.field(default_factory=list)
    waypoint_tolerance: float = dc.field(default=0.15, metadata=_positive("m"))
    robot: RobotParams = dc.field(default_factory=RobotParams)
    controller: LyapunovControllerParams = dc.field(default_factory=LyapunovControllerParams)
    pose_sensor: PoseSensorParams = dc.field(default_factory=PoseSensorParams)
    # The world (an SDF file: a path, or the name of one in models/worlds/);
    # None: an empty plane (no scanner is built).
    world: str | None = None
    scanner: LaserScannerParams = dc.field(default_factory=LaserScannerParams)
    map: MapParams = dc.field(default_factory=MapParams)
    sensors: SensorParams = dc.field(default_factory=SensorParams)
    ekf: EkfParams = dc.field(default_factory=EkfParams)
    navigation: NavigationParams = dc.field(default_factory=NavigationParams)
    localization: LocalizationParams = dc.field(default_factory=LocalizationParams)
    hardware: HardwareParams = dc.field(default_factory=HardwareParams)


# ---------------------------------------------------------------------------
# Loading


def _yaml_error_to_key(message: str) -> str:
    """Turns the YAML reader's message into a short one line."""
    text = " ".join(message.split())
    text = re.sub(r"^YAML file [^:]*:\d+:\d+:\s*", "", text)
    return text


def _schema_fields(schema) -> dict[str, object] | None:
    """The field name -> type map of a dataclass or a pybind11 config struct."""
    if dc.is_dataclass(schema):
        return typing.get_type_hints(schema)
    fields = getattr(schema, "__fields__", None)
    if fields is not None:
        return {f.name: f.type for f in fields}
    return None


def _type_name(schema) -> str:
    return getattr(schema, "__name__", str(schema))


def check_yaml_against_schema(node, schema, *, path: str = "") -> None:
    """Raises ScenarioError naming the first key of ``node`` that ``schema`` refuses.

    The YAML reader itself refuses the same things, but without the key's full
    path; this walk gives the user ``controller.k_v: expected a number``.
    """
    where = path or "(top level)"
    fields = _schema_fields(schema)
    if fields is not None:
        if not isinstance(node, dict):
            raise ScenarioError(
                f"{where}: expected a mapping of {_type_name(schema)} fields, "
                f"got {_short(node)}"
            )
        for key, value in node.items():
            key_path = f"{path}.{key}" if path else str(key)
            if key not in fields:
                raise ScenarioError(
                    f"{key_path}: unknown key (known here: {', '.join(fields)})"
                )
            check_yaml_against_schema(value, fields[key], path=key_path)
        return
    origin = typing.get_origin(schema)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(schema)
        if node is None and type(None) in args:
            return
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                check_yaml_against_schema(node, arg, path=path)
                return
            except ScenarioError as e:
                errors.append(str(e))
        raise ScenarioError(errors[0])
    if origin is list:
        if not isinstance(node, list):
            raise ScenarioError(f"{where}: expected a list, got {_short(node)}")
        (item,) = typing.get_args(schema)
        for i, value in enumerate(node):
            check_yaml_against_schema(value, item, path=f"{path}[{i}]")
        return
    if origin is dict:
        if not isinstance(node, dict):
            raise ScenarioError(f"{where}: expected a mapping, got {_short(node)}")
        _, item = typing.get_args(schema)
        for key, value in node.items():
            check_yaml_against_schema(value, item, path=f"{path}.{key}")
        return
    if schema is float:
        if isinstance(node, bool) or not isinstance(node, (int, float)):
            raise ScenarioError(f"{where}: expected a number, got {_short(node)}")
    elif schema is int:
        if isinstance(node, bool) or not isinstance(node, int):
            raise ScenarioError(f"{where}: expected an integer, got {_short(node)}")
    elif schema is bool:
        if not isinstance(node, bool):
            raise ScenarioError(f"{where}: expected true or false, got {_short(node)}")
    elif schema is str:
        if not isinstance(node, str):
            raise ScenarioError(f"{where}: expected a string, got {_short(node)}")


class _Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats (``1e-3``), as Drake's reader has them,
    and duplicate keys refused rather than silently overwritten."""


_Yaml12Loader.yaml_implicit_resolvers = {
    k: [(tag, regexp) for tag, regexp in v if tag != "tag:yaml.org,2002:float"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _mapping_without_duplicates(loader, node, deep=False):
    keys = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in keys:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key '{key}'", key_node.start_mark)
        keys.add(key)
    return loader.construct_mapping(node, deep=deep)


_Yaml12Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                              _mapping_without_duplicates)


def _short(node) -> str:
    """A YAML node for a message: its repr, a line of it at most."""
    text = repr(node)
    return text if len(text) <= 60 else text[:60] + "…"


def _parse_yaml(text: str, *, what: str):
    try:
        check_yaml_bounds(text, what=what)        # (before anything is built of it)
    except InputError as e:
        raise ScenarioError(str(e)) from None
    try:
        return yaml.load(text, Loader=_Yaml12Loader)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{what}: not valid YAML: {_yaml_error_to_key(str(e))}") from None


def load_scenario(
    *,
    filename: str | Path | None = None,
    scenario_name: str | None = None,
    scenario_text: str | list[str] = "{}",
) -> Scenario:
    """Loads a Scenario: the named one from ``filename``, then the overrides.

    ``scenario_text`` is YAML (or a list of YAML strings, applied in order)
    whose keys override the file's, as ``hardware_sim.py`` does with
    ``--scenario_text``. Raises :class:`ScenarioError` naming the bad key.
    """
    filename = Path(filename) if filename is not None else DEFAULT_SCENARIO_FILE
    scenario_name = scenario_name or DEFAULT_SCENARIO_NAME
    if not filename.exists():
        raise ScenarioError(f"scenario file not found: {filename}")
    try:
        text = read_text(filename, what="scenario file")
    except InputError as e:
        raise ScenarioError(str(e)) from None
    document = _parse_yaml(text, what=str(filename))
    if not isinstance(document, dict) or scenario_name not in document:
        names = list(document) if isinstance(document, dict) else []
        raise ScenarioError(
            f"{filename}: no scenario named '{scenario_name}' "
            f"(it has: {', '.join(map(str, names))})"
        )
    where = f"{filename} [{scenario_name}]"
    node = document[scenario_name]
    scenario = Scenario()
    if node is not None:  # an empty scenario is the defaults
        try:
            check_yaml_against_schema(node, Scenario)
        except ScenarioError as e:
            raise ScenarioError(f"{where}: {e}") from None
        try:
            scenario = yaml_load_typed(schema=Scenario, filename=str(filename),
                                       child_name=scenario_name, defaults=scenario)
        except Exception as e:  # The YAML reader raises RuntimeError, TypeError, ...
            raise ScenarioError(f"{where}: {_yaml_error_to_key(str(e))}") from None
    validate_scenario(scenario, where=where)
    texts = [scenario_text] if isinstance(scenario_text, str) else list(scenario_text)
    for text in texts:
        what = f"override {quoted(text)}"
        node = _parse_yaml(text, what=what)
        if node is None:  # an empty override changes nothing
            continue
        try:
            check_yaml_against_schema(node, Scenario)
        except ScenarioError as e:
            raise ScenarioError(f"{what}: {e}") from None
        try:
            scenario = yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
        except Exception as e:
            raise ScenarioError(f"{what}: {_yaml_error_to_key(str(e))}") from None
        validate_scenario(scenario, where=what)
    return scenario


#: Bounds that the YAML schema alone cannot say, key by key: (key, low, high, why), both
#: ends included. A period below 0.1 ms or a run beyond 10⁶ s would not end; counts of 0
#: build nothing; the hardware's values are the devices' own ranges (docs/devices.md).
_BOUNDS = [
    ("simulation_duration", 0.0, 1e6, "s"),
    ("log_period", 1e-4, 1e4, "s"),
    ("controller.update_period", 1e-4, 10.0, "s"),
    ("pose_sensor.sample_period", 1e-4, 10.0, "s"),
    ("sensors.encoders.rate_hz", 1e-3, 1e4, "Hz"),
    ("sensors.encoders.ticks_per_revolution", 1, 10_000_000, "ticks"),
    ("sensors.compass.rate_hz", 1e-3, 1e4, "Hz"),
    ("sensors.camera.rate_hz", 1e-3, 1e4, "Hz"),
    ("sensors.camera.width_px", 1, 100_000, "px"),
    ("sensors.camera.horizontal_fov_deg", 0.0, 360.0, "deg"),
    ("sensors.camera.vertical_fov_deg", 0.0, 180.0, "deg"),
    ("sensors.camera.detection_probability", 0.0, 1.0, "a probability"),
    ("sensors.sonar.ranging_period", 1e-4, 10.0, "s"),
    ("sensors.sonar.rays_azimuth", 1, 1000, "rays"),
    ("sensors.sonar.rays_elevation", 1, 1000, "rays"),
    ("sensors.sonar.cone_half_angle_deg", 0.0, 90.0, "deg"),
    ("sensors.sonar.cone_half_angle_vertical_deg", 0.0, 90.0, "deg"),
    ("sensors.sonar.critical_incidence_deg", 0.0, 90.0, "deg"),
    ("sensors.sonar.oblique_echo_probability", 0.0, 1.0, "a probability"),
    ("navigation.replan_period", 1e-4, 1e4, "s"),
    ("navigation.field_period", 1e-4, 10.0, "s"),
    ("scanner.sweep_frames", 2, 100_000, "frames"),
    ("map.resolution", 1e-3, 100.0, "m"),
    ("map.layer_height", 1e-3, 10.0, "m"),
    ("map.hit_threshold", 1, 1_000_000, "returns"),
    ("hardware.tilt_channel", 0, 23, "a Maestro channel"),
    ("hardware.tilt_centre_us", 500.0, 2500.0, "µs, a servo pulse"),
    ("hardware.base_counts_per_revolution", 1, 10_000_000, "counts"),
    ("hardware.base_watchdog_ms", 0, 65_000, "ms, 0 = off"),
    ("hardware.poll_period", 1e-4, 1.0, "s"),
]

#: The serial rates a port may be opened at (the standard ones pyserial offers).
BAUD_RATES = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000,
              921600, 1000000)

#: The I²C write addresses an SRF08 can be set to (docs/devices.md).
SRF08_ADDRESSES = tuple(range(0xE0, 0xFF, 2))


def _value_at(scenario, key: str):
    value = scenario
    for part in key.split("."):
        value = getattr(value, part)
    return value


def _check_bounds(scenario: Scenario, where: str) -> None:
    for key, low, high, unit in _BOUNDS:
        value = _value_at(scenario, key)
        if not low <= value <= high:
            raise ScenarioError(f"{where}: {key} must be within {low:g} … {high:g} ({unit}), "
                                f"not {value!r}")


def _check_hardware(hw: HardwareParams, where: str) -> None:
    """The hardware block at load time: a bad value is refused before a port is opened."""
    for device in ("lms", "tilt", "base", "compass", "sonar", "camera"):
        port, baud = getattr(hw, f"{device}_port"), getattr(hw, f"{device}_baud")
        if not port.strip():
            raise ScenarioError(f"{where}: hardware.{device}_port is empty (a tty, socket://"
                                "host:port or rfc2217://...)")
        if baud not in BAUD_RATES:
            raise ScenarioError(f"{where}: hardware.{device}_baud must be a serial rate ("
                                f"{', '.join(map(str, BAUD_RATES))}), not {baud}")
    if hw.lms_baud not in LMS_BAUD_RATES:
        raise ScenarioError(f"{where}: hardware.lms_baud must be one the LMS 2xx offers "
                            f"({', '.join(map(str, LMS_BAUD_RATES))}), not {hw.lms_baud}")
    if hw.tilt_us_per_degree == 0:
        raise ScenarioError(f"{where}: hardware.tilt_us_per_degree must not be 0 (µs per degree;"
                            " negative for a servo mounted the other way)")
    addresses = hw.sonar_addresses
    if not addresses:
        raise ScenarioError(f"{where}: hardware.sonar_addresses is empty (the SRF08s' "
                            "addresses, e.g. [0xE0, 0xE2])")
    bad = [a for a in addresses if a not in SRF08_ADDRESSES]
    if bad:
        raise ScenarioError(f"{where}: hardware.sonar_addresses: {bad[0]:#x} is not an SRF08 "
                            "address (0xE0, 0xE2, … 0xFE)")
    if len(set(addresses)) != len(addresses):
        raise ScenarioError(f"{where}: hardware.sonar_addresses names an address twice")
    if hw.tilt_device_number is not None and not 0 <= hw.tilt_device_number <= 127:
        raise ScenarioError(f"{where}: hardware.tilt_device_number must be a Maestro device "
                            f"number 0-127 (or null: the compact protocol), not "
                            f"{hw.tilt_device_number}")
    for code, landmark in hw.camera_colour_codes.items():
        if not (2 <= len(code) <= 5 and set(code) <= set("1234567")):
            raise ScenarioError(f"{where}: hardware.camera_colour_codes: {code!r} is not a "
                                "colour code (2 to 5 signatures 1-7, e.g. '12')")
        if not (isinstance(landmark, int) and landmark >= 0):
            raise ScenarioError(f"{where}: hardware.camera_colour_codes: {code!r} -> "
                                f"{landmark!r} is not a landmark index (0, 1, …)")


def check_map_size(params: MapParams, *, where: str = "map") -> None:
    """Refuses a grid of more than 10⁸ cells (with its band's layers), in floating point, so
    that a world 100 km wide or a resolution of 5e-324 m is a message, not an overflow."""
    layers = max(1.0, math.ceil((params.height_band_max - params.height_band_min)
                                / params.layer_height - 1e-9))
    cells = (math.ceil(params.width / params.resolution)
             * math.ceil(params.height / params.resolution) * layers)
    if not cells <= 100_000_000:
        raise ScenarioError(
            f"{where}: a map of {params.width:g} m × {params.height:g} m at "
            f"{params.resolution:g} m (and {layers:g} band layers) makes {cells:.3g} cells; "
            "at most 1e8 (a coarser "
            "map.resolution, or a smaller map: map.origin_x, origin_y, width, height)")


def validate_scenario(scenario: Scenario, *, where: str = "scenario") -> None:
    """Checks the values that the YAML schema alone cannot (signs, bounds, enums,
    finiteness): the whole tree, the hardware block included, at load time."""
    _validate_dataclass(scenario, prefix="", where=where)
    _check_bounds(scenario, where)
    _check_hardware(scenario.hardware, where)
    sonar = scenario.sensors.sonar
    if not sonar.min_range < sonar.max_range:
        raise ScenarioError(f"{where}: sensors.sonar.min_range must be below its max_range")
    law = scenario.controller.law
    if law not in LYAPUNOV_LAWS:
        raise ScenarioError(
            f"{where}: controller.law must be one of {', '.join(LYAPUNOV_LAWS)}, not {law!r}"
        )
    if not 0 <= scenario.random_seed < 2**32:
        raise ScenarioError(
            f"{where}: random_seed must be in [0, 2**32), not {scenario.random_seed}"
        )
    validate_scanner(scenario.scanner, where=where)
    if scenario.ekf.enabled and scenario.world is None:
        raise ScenarioError(f"{where}: ekf.enabled needs a world (its sensors and landmarks): "
                            "set world, e.g. --set 'world: lab'")
    if len(scenario.ekf.initial_estimate_offset) != 3:
        raise ScenarioError(f"{where}: ekf.initial_estimate_offset must be [x, y, theta]")
    if not 0 < scenario.ekf.gate_probability < 1:
        raise ScenarioError(f"{where}: ekf.gate_probability must be in (0, 1)")
    if not 0 <= scenario.sensors.camera.detection_probability <= 1:
        raise ScenarioError(f"{where}: sensors.camera.detection_probability must be in [0, 1]")
    e = scenario.sensors.encoders
    for key in ("right_wheel_radius_error", "left_wheel_radius_error", "wheel_base_error"):
        if not abs(getattr(e, key)) < 0.5:
            raise ScenarioError(f"{where}: sensors.encoders.{key} must be within ±0.5 (a fraction)")
    if scenario.sensors.encoders.ticks_per_revolution < 1:
        raise ScenarioError(f"{where}: sensors.encoders.ticks_per_revolution must be >= 1")
    band = scenario.map
    if not band.height_band_min < band.height_band_max:
        raise ScenarioError(f"{where}: map.height_band_min must be below map.height_band_max")
    if scenario.navigation.time_limit not in ("route", "fixed"):
        raise ScenarioError(f"{where}: navigation.time_limit must be 'route' or 'fixed', "
                            f"not {scenario.navigation.time_limit!r}")
    if band.frames not in ("sweep", "all"):
        raise ScenarioError(f"{where}: map.frames must be 'sweep' or 'all', not {band.frames!r}")
    check_map_size(band, where=where)
    if (band.origin_x is None) != (band.origin_y is None):
        raise ScenarioError(f"{where}: map.origin_x and map.origin_y go together")
    if band.hit_threshold < 1:
        raise ScenarioError(f"{where}: map.hit_threshold must be >= 1")
    config = scenario.simulator_config
    for key in ("accuracy", "target_realtime_rate"):
        if not getattr(config, key) >= 0:
            raise ScenarioError(f"{where}: simulator_config.{key} must be >= 0")
    if config.integration_scheme not in GetIntegrationSchemes():
        raise ScenarioError(
            f"{where}: simulator_config.integration_scheme must be one of "
            f"{', '.join(GetIntegrationSchemes())}, not {config.integration_scheme!r}"
        )
    if not config.max_step_size > 0:
        raise ScenarioError(f"{where}: simulator_config.max_step_size must be > 0")


def _validate_dataclass(obj, *, prefix: str, where: str) -> None:
    for f in dc.fields(obj):
        value = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dc.is_dataclass(value):
            _validate_dataclass(value, prefix=f"{key}.", where=where)
            continue
        if isinstance(value, list):
            for i, item in enumerate(value):
                if dc.is_dataclass(item):
                    _validate_dataclass(item, prefix=f"{key}[{i}].", where=where)
                elif isinstance(item, float) and not math.isfinite(item):
                    raise ScenarioError(f"{where}: {key}[{i}] must be finite, not {item}")
            continue
        if isinstance(value, float) and not math.isfinite(value):
            raise ScenarioError(f"{where}: {key} must be finite, not {value}")
        if f.metadata.get("positive") and not value > 0:
            raise ScenarioError(f"{where}: {key} must be > 0, not {value}")
        if f.metadata.get("nonnegative") and not value >= 0:
            raise ScenarioError(f"{where}: {key} must be >= 0, not {value}")


#: The LMS 2xx variants (field [deg], resolution [deg]) the scanner offers.
LMS_VARIANTS = ((100.0, 1.0), (100.0, 0.5), (100.0, 0.25), (180.0, 1.0), (180.0, 0.5))
LMS_BAUD_RATES = (9600, 19200, 38400, 500000)


def validate_scanner(p: LaserScannerParams, *, where: str = "scanner") -> None:
    """Refuses a scanner configuration the LMS-211 does not offer."""
    if (p.field_of_view_deg, p.angular_resolution_deg) not in LMS_VARIANTS:
        extra = (" (the LMS offers 0.25° only with the 100° field)"
                 if p.angular_resolution_deg == 0.25 else "")
        raise ScenarioError(
            f"{where}: scanner: {p.field_of_view_deg:g}° at "
            f"{p.angular_resolution_deg:g}° is not an "
            f"LMS 2xx variant{extra}; it offers "
            + ", ".join(f"{f:g}°/{r:g}°" for f, r in LMS_VARIANTS))
    if p.baud_rate not in LMS_BAUD_RATES:
        raise ScenarioError(f"{where}: scanner.baud_rate must be one of "
                            f"{', '.join(map(str, LMS_BAUD_RATES))}, not {p.baud_rate}")
    if p.mode not in LASER_MODES:
        raise ScenarioError(f"{where}: scanner.mode must be one of {', '.join(LASER_MODES)}, "
                            f"not {p.mode!r}")
    if not -5.0 <= p.pitch_min_deg < p.pitch_max_deg <= 30.0:
        raise ScenarioError(f"{where}: scanner pitch range must satisfy -5 <= pitch_min_deg < "
                            f"pitch_max_deg <= 30 (the mount's range, §2.1)")
    if not -5.0 <= p.fixed_pitch_deg <= 30.0:
        raise ScenarioError(f"{where}: scanner.fixed_pitch_deg must be within -5 … 30")
    if p.max_range > 8.0:
        raise ScenarioError(f"{where}: scanner.max_range must be <= 8 m (the mm mode)")
    if p.sweep_frames < 2:
        raise ScenarioError(f"{where}: scanner.sweep_frames must be >= 2")
    if not 0 <= p.reflector_level <= 7:
        raise ScenarioError(f"{where}: scanner.reflector_level must be within 0 … 7")


# ---------------------------------------------------------------------------
# (De)serialisation


def scenario_to_text(scenario: Scenario) -> str:
    """The whole scenario as YAML (every key, defaults included): what a Monte Carlo worker
    is sent (pybind structs do not all pickle), and what a recording and a study keep."""
    return yaml_dump_typed(scenario)


def scenario_from_text(text: str, *, where: str = "scenario text") -> Scenario:
    """The scenario :func:`scenario_to_text` wrote, checked as a loaded one is (``where``
    names it in a :class:`ScenarioError`: a recording's scenario, a study's)."""
    node = _parse_yaml(text, what=where)
    if node is not None:
        try:
            check_yaml_against_schema(node, Scenario)
        except ScenarioError as e:
            raise ScenarioError(f"{where}: {e}") from None
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except Exception as e:
        raise ScenarioError(f"{where}: {_yaml_error_to_key(str(e))}") from None
    validate_scenario(scenario, where=where)
    return scenario

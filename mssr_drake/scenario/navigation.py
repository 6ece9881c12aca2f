"""The navigation's part of the Scenario: the controller, the EKF, the localizer, the map,
the planner and the potential field.

Each number's bounds and unit are its field's metadata (:func:`~.fields.within`); the rules
that relate two fields (a band's ends, a window's) are
:func:`~mssr_drake.scenario.loading.validate_scenario`'s. docs/configuration.md lists them.
"""

import dataclasses as dc

from mssr_drake.scenario.fields import one_of, within
from mssr_drake.scenario.station import MIN_PERIOD, POSITION_LIMIT

LYAPUNOV_LAWS = ("corrected", "as_printed")


def _gain(unit: str) -> dict:
    return within(0.0, 100.0, unit, low_open=True)


def _weight() -> dict:
    """A dimensionless weight or factor above 0."""
    return within(0.0, 1e4, "a weight", low_open=True)


def _length(low: float, high: float) -> dict:
    return within(low, high, "m")


def _angle(low: float, high: float) -> dict:
    return within(low, high, "deg")


def _time(high: float = 1e4) -> dict:
    """A span of time [s] above 0 (how long something is remembered, waited for)."""
    return within(0.0, high, "s", low_open=True)


def _period(high: float = 10.0) -> dict:
    """The period of a periodic event [s]."""
    return within(MIN_PERIOD, high, "s")


def _probability() -> dict:
    return within(0.0, 1.0, "a probability")


@dc.dataclass
class LyapunovControllerParams:
    """The pose controller of §5, eq. 17–20 (after Aicardi et al. 1995).

    The paper prints no gains; these are chosen so that the closed loop,
    linearised at the goal, has the eigenvalues −k_v = −0.5 and the roots of
    s² + k_α s + h k_v² = s² + 2 s + 1 (a double root at −1).
    """

    # k_v: linear-velocity gain [1/s], eq. 20 (v = k_v ρ cos α).
    k_v: float = dc.field(default=0.5, metadata=_gain("1/s"))
    # k_α: angular-velocity gain [1/s], eq. 20 (ω = k_α α + …).
    k_alpha: float = dc.field(default=2.0, metadata=_gain("1/s"))
    # h: weight of φ² in the Lyapunov function V = ρ²/2 + (α² + h φ²)/2, eq. 20.
    h: float = dc.field(default=4.0, metadata=_weight())
    # The controller's discrete update period [s] (its rate is 1/period).
    update_period: float = dc.field(default=0.02, metadata=_period())
    # The goal tolerance where the controller stops (both must hold).
    position_tolerance: float = dc.field(default=0.005, metadata=_length(1e-6, 100.0))
    heading_tolerance_deg: float = dc.field(default=0.5, metadata=_angle(1e-4, 180.0))
    # "corrected": eq. 20 without the printed /ρ (docs/paper.md, errata). "as_printed": with it,
    # only so that the stability analysis can show what goes wrong.
    law: str = dc.field(default="corrected", metadata=one_of(LYAPUNOV_LAWS))
    # Inside the position tolerance but not the heading's, turn in place onto the
    # goal heading rather than follow eq. 20 (whose α and φ are ill-defined there).
    # Off by default: the stability analysis proves the law of eq. 20 as it runs,
    # and the alignment mode lets V rise a little inside the tolerance.
    final_alignment: bool = False


TIME_LIMITS = ("route", "fixed")


@dc.dataclass
class NavigationParams:
    """Map-based navigation (§4; docs/paper.md, interpretations): the global planner, the
    potential field, the arbiter and the safety limits. Off: the controller drives to the
    goal (or through ``waypoints``) directly."""

    enabled: bool = False
    # --- the global planner
    # The obstacles are inflated by the robot's footprint radius (from its SDF) plus
    # this margin [m]; cells within planner_margin more cost more.
    inflation_margin: float = dc.field(default=0.05, metadata=_length(0.0, 10.0))
    planner_margin: float = dc.field(default=0.3, metadata=_length(0.0, 10.0))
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
    waypoint_tolerance: float = dc.field(default=0.2, metadata=_length(1e-3, 100.0))
    # A corner whose next leg turns more than this off the robot's heading [deg] is turned
    # in place first: the laser looks along the leg before the body moves across it (nothing
    # senses behind the robot: an arc into a side door met a walker overtaking on that side).
    # 180: never.
    corner_turn_deg: float = dc.field(default=60.0, metadata=within(0.0, 180.0, "deg"))
    replan_period: float = dc.field(default=1.0, metadata=_period(1e4))
    # A replan that finds no way round what the sensors saw (a person standing in a door)
    # makes the robot stand and try again for this long [s] before the run fails (0: it
    # fails at once; with a localizer at least 5 s). `--people` makes it 15 s.
    blocked_patience: float = dc.field(default=0.0, metadata=within(0.0, 1e5, "s"))
    # A replan goes round every obstacle point sensed so far; if that leaves no path, round
    # those sensed in the last recent_memory [s] (older ones may be misplaced by the
    # estimate's drift), then on the map alone; only then is there no path.
    recent_memory: float = dc.field(default=10.0, metadata=_time(1e6))
    # --- the potential field (eq. 13–16, docs/paper.md §4)
    d_0: float = dc.field(default=0.7, metadata=_length(1e-3, 100.0))   # §4: d_0 = 0.7 m
    k_att: float = dc.field(default=10.0, metadata=_weight())           # §4: k_att = 10
    k_rep: float = dc.field(default=10.0, metadata=_weight())           # §4: k_rep = 10
    # Obstacles within ±field_of_view_deg of the heading count (§4: ±60°); θ_obs is the
    # goal direction turned steer_deg away from the obstacle's side (§4: 60°).
    field_of_view_deg: float = dc.field(default=60.0, metadata=_angle(0.1, 180.0))
    # With a plan, only the obstacles within the footprint radius plus this margin [m] of
    # the path still to drive count for the field: the plan already keeps its distance
    # from what the map holds (so the field does not shut a door the plan goes through);
    # what it did not know of, the field avoids. Negative: every obstacle counts (§4).
    field_path_margin: float = dc.field(default=0.03, metadata=_length(-100.0, 100.0))
    steer_deg: float = dc.field(default=60.0, metadata=_angle(0.1, 180.0))
    # A local minimum: the potential field active and the reference no closer by
    # stall_progress [m] over stall_time [s].
    stall_time: float = dc.field(default=4.0, metadata=_time())
    stall_progress: float = dc.field(default=0.1, metadata=_length(1e-4, 100.0))
    # The potential field's update period [s] (its sensors: the laser ~9 Hz, each
    # ranger ~3 Hz, the ring ~15 Hz).
    field_period: float = dc.field(default=0.05, metadata=_period())
    # How long a sensed obstacle point is remembered by the potential field [s].
    obstacle_memory: float = dc.field(default=0.7, metadata=_time())
    # Sonar sees the near obstacles (§4): an echo farther than this [m] is not one. (Its
    # place is only known to within the beam, ±27.5°: far echoes would smear across
    # the way.)
    sonar_obstacle_range: float = dc.field(default=1.5, metadata=_length(1e-3, 1000.0))
    # --- safety
    max_linear_acceleration: float = dc.field(
        default=0.5, metadata=within(0.0, 1000.0, "m/s^2", low_open=True))
    max_angular_acceleration: float = dc.field(
        default=3.0, metadata=within(0.0, 1000.0, "rad/s^2", low_open=True))
    # Stopping for something in the way — giving way, the stop zone, the social distance —
    # the speed comes down at this deceleration [m/s^2] rather than max_linear_acceleration
    # (a comfort slew: 1 s and 0.25 m from 0.5 m/s; a walker crossing at 1.3 m/s covers 1.3 m
    # in it). An indoor base brakes at 1-2.5 m/s^2 (Nav2's velocity smoother and DWB:
    # 2.5; its collision monitor stops at once). Never below max_linear_acceleration.
    braking_deceleration: float = dc.field(
        default=1.5, metadata=within(0.0, 1000.0, "m/s^2", low_open=True))
    # No forward motion while an obstacle is within stop_distance [m] ahead of the
    # body (in its width); also slower, so that it can stop within the rest.
    stop_distance: float = dc.field(default=0.1, metadata=_length(1e-3, 100.0))
    # Giving way: the robot stands while something moving (a person; its laser points'
    # velocities from the frame of 0.12 s before) would come within give_way_margin [m] of
    # the footprint's circle — the robot standing, or driving on as it does — in less than
    # give_way_time [s] beyond the time the robot takes to stop (v / the deceleration); and
    # GIVE_WAY_HOLD after. Nav2's collision monitor stops for what is in its polygon;
    # this stops for what is coming into it. 0: never.
    give_way_time: float = dc.field(default=1.0, metadata=within(0.0, 60.0, "s"))
    give_way_margin: float = dc.field(default=0.15, metadata=_length(0.0, 10.0))
    # A social distance: the robot does not drive on toward a person standing ahead within
    # social_distance [m] of its footprint's circle who was seen moving in the last 5 s
    # (potential_field.MOVER_MEMORY: a walker pauses up to 4 s and walks on — one who stood
    # 25 cm off the robot's corner walked into it as it passed). It may turn; it goes on
    # once the person has walked away or stood still that long. 0: never.
    social_distance: float = dc.field(default=0.3, metadata=_length(0.0, 10.0))
    # A pose estimate or sensor older than this [s] ramps the speed to zero.
    watchdog_timeout: float = dc.field(default=0.5, metadata=_time())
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
    time_limit: str = dc.field(default="route", metadata=one_of(TIME_LIMITS))
    # `mssr montecarlo navigation`: each sample a random corridor (False), or a random
    # start/goal pair in scenario.world's free space, a path existing on its true geometry
    # (True; `--world` sets it).
    study_pairs: bool = False
    route_time_factor: float = dc.field(default=3.0, metadata=_weight())
    route_time_slack: float = dc.field(default=20.0, metadata=within(0.0, 1e6, "s"))


@dc.dataclass
class EkfParams:
    """The EKF of §3 (eq. 2–12). Each correction can be switched off: every fig. 11
    configuration is a setting."""

    enabled: bool = False
    use_compass: bool = True
    use_laser_landmarks: bool = True
    use_camera: bool = True
    # δ of eq. 7 as the filter assumes it (Q = diag(δ ω_R², δ ω_L²)): the encoders'.
    delta: float = dc.field(default=1e-3, metadata=within(0.0, 1.0, "(rad/s)² per (rad/s)²"))
    # A floor under Q [(rad/s)²], so that P grows even at rest. 0: the wheels' noise is
    # δω² (eq. 7), none at rest, and the encoders' quantisation (1 tick of 2048 in 20 ms,
    # 0.15 rad/s) does not accumulate: the ticks' sum is the wheel's angle to a tick. With
    # 1e-4 the filter was too cautious wherever the robot drove slowly or stood (the
    # `mssr montecarlo ekf` seeds 0–9: 9 of 10 consistent, the average NEES 2.7–3.2; with 0,
    # 10 of 10 and 2.8–3.3).
    q_floor: float = dc.field(default=0.0, metadata=within(0.0, 1.0, "(rad/s)^2"))
    # The errors that persist over a run, estimated as states (random constants
    # with these prior standard deviations; 0 trusts the nominal value and does not
    # estimate it): each wheel's relative radius error and the wheel base's
    # (UMBmark's E_d and E_b), and the laser's systematic range error [m] (the LMS's
    # ±15 mm: a uniform error's 1σ is bound/√3).
    wheel_radius_error_std: float = dc.field(default=0.003,
                                             metadata=within(0.0, 0.5, "a fraction"))
    wheel_base_error_std: float = dc.field(default=0.012, metadata=within(0.0, 0.5, "a fraction"))
    laser_range_bias_std: float = dc.field(default=0.009, metadata=_length(0.0, 1.0))
    # How fast the odometry errors may drift [1/√s] (tyre wear, load): a random walk.
    odometry_error_walk: float = dc.field(default=1e-4, metadata=within(0.0, 1.0, "1/sqrt(s)"))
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
    # (Each at least a little: R of 0 would make the filter certain of a reading.)
    compass_std_deg: float = dc.field(default=0.5, metadata=_angle(0.01, 180.0))
    landmark_range_std: float = dc.field(default=0.008, metadata=_length(1e-4, 10.0))
    landmark_bearing_std_deg: float = dc.field(default=0.22, metadata=_angle(0.01, 180.0))
    camera_bearing_std_deg: float = dc.field(default=0.29, metadata=_angle(0.01, 180.0))
    # The χ² (Mahalanobis) gate's probability, per sensor.
    gate_probability: float = dc.field(default=0.997, metadata=within(
        0.0, 1.0, "a probability", low_open=True, high_open=True))
    # Laser landmarks and camera bearings are used again only once the robot has
    # moved this far [m] or turned this much [deg] since their last use: at rest the
    # same beams see the same post frame after frame, their errors repeat, and
    # fusing them as independent would make the filter overconfident.
    min_motion_between_corrections: float = dc.field(default=0.02, metadata=_length(0.0, 100.0))
    min_turn_between_corrections_deg: float = dc.field(default=1.0, metadata=_angle(0.0, 360.0))
    # The initial estimate's standard deviations (the estimate starts at the start pose).
    initial_position_std: float = dc.field(default=0.05, metadata=_length(1e-4, 1e4))
    initial_heading_std_deg: float = dc.field(default=2.0, metadata=_angle(1e-3, 360.0))
    # Where the estimate starts, relative to the start pose: (x [m], y [m], θ [rad]).
    initial_estimate_offset: list[float] = dc.field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        metadata=within(-POSITION_LIMIT, POSITION_LIMIT, "m, m and rad"))
    # The localizer's scan matches on the known map (``localization.map``), when there is one.
    use_map_match: bool = True
    # A map match is used again only once the robot has moved this far [m] or turned this much
    # [deg] since the last one used (as AMCL updates every update_min_d 0.2–0.25 m /
    # update_min_a 0.2 rad): frames this close see the same walls from nearly the same place,
    # their errors repeat, and fusing each as independent would make the filter overconfident.
    min_motion_between_map_matches: float = dc.field(default=0.1, metadata=_length(0.0, 100.0))
    min_turn_between_map_matches_deg: float = dc.field(default=3.0,
                                                      metadata=_angle(0.0, 360.0))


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
    mode: str = dc.field(default="tracking", metadata=one_of(LOCALIZATION_MODES))
    # The returns compared with the map: those whose 3D point lies between these heights
    # above the floor [m] (each tilting frame at its own pitch): a building's map holds what
    # stands from the floor up (its walls); the floor's returns, the ceiling's and what hangs
    # from it are not on it.
    height_band_min: float = dc.field(default=0.1, metadata=_length(0.0, 100.0))
    height_band_max: float = dc.field(default=2.0, metadata=_length(0.0, 100.0))
    # The likelihood field (AMCL's laser model): p = z_hit·exp(−d²/2σ²) + z_rand/max_range,
    # d the return's distance to the nearest obstacle of the map. AMCL: σ_hit 0.2 m, z_hit
    # 0.5 / 0.95, z_rand 0.5 / 0.05; the matcher wants the map's own sharpness, the filter
    # AMCL's width (a particle is seldom within a cell of the truth).
    sigma_hit: float = dc.field(default=0.05, metadata=_length(1e-3, 10.0))
    z_hit: float = dc.field(default=0.95, metadata=_probability())
    z_rand: float = dc.field(default=0.05, metadata=_probability())
    # A frame's points: at most max_points are matched (evenly over the frame); a frame with
    # fewer than min_points in the band is not.
    max_points: int = dc.field(default=180, metadata=within(1, 100_000, "points"))
    min_points: int = dc.field(default=20, metadata=within(0, 100_000, "points"))
    # The matcher's window round the prior: ±3σ of the EKF's covariance, within these [m, deg].
    # (At most 5 m and 90°: the window's surface holds a score per cell and step of it.)
    window_min: float = dc.field(default=0.1, metadata=_length(1e-3, 5.0))
    window_max: float = dc.field(default=0.5, metadata=_length(1e-3, 5.0))
    window_angle_min_deg: float = dc.field(default=2.0, metadata=_angle(0.01, 90.0))
    window_angle_max_deg: float = dc.field(default=15.0, metadata=_angle(0.01, 90.0))
    # The beams of one frame are not independent (a wall's returns share its place on the
    # map): the scan's log-likelihood is worth that of this many fewer independent returns,
    # in the match's covariance, the window's surface and the filter's weights.
    scan_correlation: float = dc.field(default=4.0, metadata=within(1e-2, 1e4, "a factor"))
    # The window's best pose refined with a narrower σ than σ_hit [m]: within a cell of the
    # map, the points off the map's faces by more than the LMS's noise and a quarter cell
    # (a corner's raster, a chair's leg) pull the pose by their weight.
    match_sigma: float = dc.field(default=0.02, metadata=_length(1e-3, 10.0))
    # The matched pose's covariance along the directions the fit constrains: the residuals'
    # variance (a range bias fitted out: the filter takes the bias through the match's
    # sensitivity), at least the LMS's noise², times the inverse of the fit's normal matrix,
    # times this (1: the frame's points independent), plus the floor below (the errors the
    # fit's curvature does not hold: the beams each placed by the odometry from the frame's
    # time, the map's raster) [m, deg]; set so that the matches' NEES against the truth is
    # χ²'s over `mssr montecarlo localization` (seed 11's 20 samples, 6,900 matches:
    # docs/localization.md).
    match_variance_scale: float = dc.field(default=1.5, metadata=within(1e-3, 1e4, "a factor"))
    match_floor_position: float = dc.field(default=1e-4, metadata=_length(0.0, 10.0))
    match_floor_heading_deg: float = dc.field(default=0.006, metadata=_angle(0.0, 180.0))
    # A match is used when at least this fraction of its points lie within 2σ of the map's
    # obstacles; lost_frames frames in a row below it (or as many of the EKF's χ² gate
    # refusing the matches) and the localizer says it is lost and searches the map again.
    accept_fraction: float = dc.field(default=0.5, metadata=within(0.0, 1.0, "a fraction"))
    lost_frames: int = dc.field(default=8, metadata=within(1, 1_000_000, "frames"))
    # --- the particle filter (global localization and recovery)
    # KLD sampling (Fox): ε and the normal quantile z (AMCL: pf_err 0.05 / 0.01, pf_z 0.99 —
    # a probability where the bound wants the quantile, ≈ 3: navigation2 #4190).
    # (At most 10⁶ particles: each is a row of the filter's arrays.)
    min_particles: int = dc.field(default=500, metadata=within(1, 1_000_000, "particles"))
    max_particles: int = dc.field(default=50000, metadata=within(1, 1_000_000, "particles"))
    kld_epsilon: float = dc.field(default=0.05, metadata=within(1e-4, 1.0, "KLD's ε"))
    kld_z: float = dc.field(default=3.0, metadata=within(1e-3, 10.0, "a normal quantile"))
    # The odometry motion model's α₁…α₄ (AMCL: 0.2 each; Probabilistic Robotics Table 5.6).
    odometry_alphas: list[float] = dc.field(default_factory=lambda: [0.2, 0.2, 0.2, 0.2],
                                            metadata=within(0.0, 10.0, "each, a factor"))
    # Augmented MCL (Probabilistic Robotics Table 8.3): the averages' rates (AMCL: 0 and 0,
    # off; suggested 0.001 and 0.1).
    alpha_slow: float = dc.field(default=0.001, metadata=within(0.0, 1.0, "a rate per update"))
    alpha_fast: float = dc.field(default=0.1, metadata=within(0.0, 1.0, "a rate per update"))
    # The filter's likelihood field width [m] (AMCL's σ_hit) and the points it weighs per
    # frame (AMCL: max_beams 60 / 30).
    particle_sigma_hit: float = dc.field(default=0.15, metadata=_length(1e-3, 10.0))
    particle_points: int = dc.field(default=60, metadata=within(1, 100_000, "points"))
    # Localized: one mode with this share of the weight, within these spreads [m, deg], that
    # the matcher confirms (accept_fraction) and no other pose of the map explains nearly as
    # well (the global matcher's second mode at least global_odds times less likely).
    converged_weight: float = dc.field(default=0.9, metadata=within(0.0, 1.0, "a fraction"))
    converged_position_std: float = dc.field(default=0.3, metadata=_length(1e-3, 1e4))
    converged_heading_std_deg: float = dc.field(default=5.0, metadata=_angle(0.01, 360.0))
    global_odds: float = dc.field(default=1000.0, metadata=within(1.0, 1e12, "odds"))
    # How often the global matcher searches the whole map while the localizer has no pose [s],
    # on the frames of the last search_memory seconds.
    global_search_period: float = dc.field(default=1.0, metadata=_period(1e4))
    search_memory: float = dc.field(default=6.0, metadata=_time())
    # `mssr montecarlo localization --kidnap`: each sample's robot carried 5–20 m on its way
    # without being told (experiments/map_localization.py).
    study_kidnap: bool = False


MAP_FRAMES = ("sweep", "all")
#: Where the navigation map lies without an origin (``map.extent``).
MAP_EXTENTS = ("auto", "start", "world", "known_map")


@dc.dataclass
class MapParams:
    """The 3D → 2D navigation map of §2.2 (fig. 5): a height band and a grid."""

    # §2.2: keep the points with 0.8 m < z < 1.2 m (the robot is under 1.2 m).
    height_band_min: float = dc.field(default=0.8, metadata=_length(-100.0, 100.0))
    height_band_max: float = dc.field(default=1.2, metadata=_length(-100.0, 100.0))
    # The grid's cell size [m] and extent [m]; its lower-left corner, or None
    # to centre the grid on the robot's start. (The cells, with the band's layers, at
    # most 10⁸: check_map_size.)
    resolution: float = dc.field(default=0.05, metadata=_length(1e-3, 100.0))
    width: float = dc.field(default=20.0, metadata=_length(1e-3, 1e5))
    height: float = dc.field(default=20.0, metadata=_length(1e-3, 1e5))
    origin_x: float | None = dc.field(default=None,
                                      metadata=_length(-POSITION_LIMIT, POSITION_LIMIT))
    origin_y: float | None = dc.field(default=None,
                                      metadata=_length(-POSITION_LIMIT, POSITION_LIMIT))
    # Where the grid lies when origin_x and origin_y are None: "start", width × height centred
    # on the robot's start (the paper's); "known_map", over localization.map (Nav2's static
    # layer); "world", over the world's bounds and 1 m round them (a simulation's: a robot is
    # not told its world's bounds); "auto", the known map where there is one, else the start.
    extent: str = dc.field(default="auto", metadata=one_of(MAP_EXTENTS))
    # A cell is occupied once this many in-band returns fell in it (against noise).
    hit_threshold: int = dc.field(default=2, metadata=within(1, 1_000_000, "returns"))
    # Free space is kept per layer of the band this thick [m]; a cell is free only
    # if no stretch of its band taller than max_unseen_gap went unseen (so a table
    # top in the band, never seen from inside, is not free).
    layer_height: float = dc.field(default=0.01, metadata=_length(1e-3, 10.0))
    max_unseen_gap: float = dc.field(default=0.03, metadata=_length(0.0, 100.0))
    # Beams with no echo clear the band along their whole length (max_range).
    clear_on_no_echo: bool = True
    # Forget a cell's returns once its whole band has been seen empty since (what moved
    # away: a person, a door opened), as a costmap's obstacle layer clears by ray tracing.
    # Off, the map is the paper's sum of the marked frames (§2.2); `--people` turns it on.
    clear_moved: bool = False
    # With clear_moved: a cell's returns that beams have passed by since (at any height of
    # the band) and that have not come again for this long [s] are forgotten too — a person
    # seen at heights the scanner cannot see again from where the robot stands (0: never;
    # `--people` sets one nod of the scanner).
    moved_decay: float = dc.field(default=0.0, metadata=within(0.0, 1e5, "s"))
    # "sweep": only the frames of 3D sweeps go into the map; "all": fixed-pitch
    # frames too (a 2D map from a scanner at a fixed pitch).
    frames: str = dc.field(default="sweep", metadata=one_of(MAP_FRAMES))

# The MSSR's scenarios. Each top-level key is one scenario, loaded with
#   mssr ... --scenario-file models/mssr.scenarios.yaml --scenario-name NAME
# onto the defaults of mssr_drake.scenario.Scenario (the paper's values and the
# documented assumed robot parameters); a key left out keeps its default.
# Overrides go on the command line: --set 'controller: {k_v: 0.4}'.

# The built-in default: the last fig. 12 run, (0, 0, 0) to (2, 2, 90°).
default:
  initial_pose: {x: 0.0, y: 0.0, theta_deg: 0.0}
  goal_pose: {x: 2.0, y: 2.0, theta_deg: 90.0}

# Fig. 12 (§6): Lyapunov control from (0, 0, 0) to (2, 2, 30°), (2, 2, 60°)
# and (2, 2, 90°). `mssr experiment fig12` runs these three.
fig12_30:
  initial_pose: {x: 0.0, y: 0.0, theta_deg: 0.0}
  goal_pose: {x: 2.0, y: 2.0, theta_deg: 30.0}
fig12_60:
  initial_pose: {x: 0.0, y: 0.0, theta_deg: 0.0}
  goal_pose: {x: 2.0, y: 2.0, theta_deg: 60.0}
fig12_90:
  initial_pose: {x: 0.0, y: 0.0, theta_deg: 0.0}
  goal_pose: {x: 2.0, y: 2.0, theta_deg: 90.0}

# The same route with the pose measured under bounded noise (eq. 21–22):
# 5 cm and 0.05 rad, drawn once per controller period.
fig12_90_noisy:
  initial_pose: {x: 0.0, y: 0.0, theta_deg: 0.0}
  goal_pose: {x: 2.0, y: 2.0, theta_deg: 90.0}
  simulation_duration: 30.0
  stop_at_goal: false
  pose_sensor: {noise_bound_position: 0.05, noise_bound_heading: 0.05}

# Fig. 11 (§6): one run through the lab along waypoints; the estimate of every
# EKF configuration on the same measurements. The full fusion drives; the
# wheels have UMBmark-type systematic errors, so odometry alone drifts.
fig11:
  world: lab
  initial_pose: {x: 0.0, y: 0.3, theta_deg: 0.0}
  waypoints:
    - {x: 3.2, y: 0.2, theta_deg: 0.0}
    - {x: 5.8, y: 0.2, theta_deg: 0.0}
    - {x: 7.0, y: 1.5, theta_deg: 90.0}
    - {x: 6.9, y: 3.0, theta_deg: 90.0}
    - {x: 5.0, y: 2.0, theta_deg: 180.0}
    - {x: 2.8, y: 1.5, theta_deg: 180.0}
  goal_pose: {x: 0.5, y: 1.0, theta_deg: 180.0}
  waypoint_tolerance: 0.25
  simulation_duration: 150.0
  controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0}
  scanner: {mode: fixed, fixed_pitch_deg: 0.0, field_of_view_deg: 180.0, angular_resolution_deg: 1.0}
  sensors:
    encoders: {right_wheel_radius_error: 0.004, left_wheel_radius_error: -0.004, wheel_base_error: 0.02}
  ekf: {enabled: true}

# The Monte Carlo studies' scenarios (mssr montecarlo ekf | noise).
montecarlo_ekf:
  world: lab
  initial_pose: {x: 0.0, y: 0.3, theta_deg: 0.0}
  waypoints:
    - {x: 3.2, y: 0.2, theta_deg: 0.0}
    - {x: 5.8, y: 0.2, theta_deg: 0.0}
    - {x: 7.0, y: 1.5, theta_deg: 90.0}
    - {x: 6.9, y: 3.0, theta_deg: 90.0}
    - {x: 5.0, y: 2.0, theta_deg: 180.0}
    - {x: 2.8, y: 1.5, theta_deg: 180.0}
  goal_pose: {x: 0.5, y: 1.0, theta_deg: 180.0}
  waypoint_tolerance: 0.25
  simulation_duration: 45.0
  stop_at_goal: false
  controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0}
  scanner: {mode: fixed, fixed_pitch_deg: 0.0, field_of_view_deg: 180.0, angular_resolution_deg: 1.0}
  ekf: {enabled: true}
montecarlo_noise:
  world: lab
  initial_pose: {x: 0.0, y: 0.3, theta_deg: 0.0}
  goal_pose: {x: 2.0, y: 1.5, theta_deg: 90.0}
  simulation_duration: 30.0
  stop_at_goal: false
  # A goal tolerance a noisy pose can meet (see the stability analysis, f).
  controller: {position_tolerance: 0.02, heading_tolerance_deg: 2.0}

# Fig. 13–14 (§6): navigation in the arch corridor from (0, 0, 0) to (0, 7, 0)
# on the 2D map made from the 3D scan taken at the start (the robot stands
# during the 10 s sweep, then plans and drives with the EKF in the loop).
# `mssr experiment fig13` runs these three.
fig13_arch:
  world: arch_corridor
  initial_pose: {x: 0.0, y: 0.0, theta_deg: 0.0}
  goal_pose: {x: 0.0, y: 7.0, theta_deg: 0.0}
  simulation_duration: 90.0
  controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0, final_alignment: true}
  scanner: {mode: sweep, field_of_view_deg: 180.0, sweep_start_time: 3.0}
  map: {origin_x: -3.0, origin_y: -2.0, width: 6.0, height: 11.0}
  ekf: {enabled: true}
  navigation: {enabled: true}
# The same route with a low crate on it: below the height band, so not in the
# map; the sonar and the laser see it and the potential field avoids it.
fig13_arch_obstacle:
  world: arch_corridor_obstacle
  initial_pose: {x: 0.0, y: 0.0, theta_deg: 0.0}
  goal_pose: {x: 0.0, y: 7.0, theta_deg: 0.0}
  simulation_duration: 90.0
  controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0, final_alignment: true}
  scanner: {mode: sweep, field_of_view_deg: 180.0, sweep_start_time: 3.0}
  map: {origin_x: -3.0, origin_y: -2.0, width: 6.0, height: 11.0}
  ekf: {enabled: true}
  navigation: {enabled: true}
# The same map made from a single 2D scan at the laser's 0.40 m instead of the
# height band: the gate's posts are all it shows, so the path goes through the
# gate and the robot, taller than the crossbar, hits it.
fig13_arch_2d_only:
  world: arch_corridor
  initial_pose: {x: 0.0, y: 0.0, theta_deg: 0.0}
  goal_pose: {x: 0.0, y: 7.0, theta_deg: 0.0}
  simulation_duration: 90.0
  controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0, final_alignment: true}
  scanner: {mode: fixed, fixed_pitch_deg: 0.0, field_of_view_deg: 180.0}
  map: {origin_x: -3.0, origin_y: -2.0, width: 6.0, height: 11.0, height_band_min: 0.3,
        height_band_max: 0.5, frames: all}
  ekf: {enabled: true}
  navigation: {enabled: true}

# The built-in default of `mssr navigate` (and `make demo`): fig. 13's arch run, but the
# scanner keeps sweeping up and down while the robot drives (the map and the potential
# field see what the start's scan missed, e.g. a thin table top far away);
# --world/--start/--goal replace its world (the map then covers that world) and poses.
navigate:
  world: arch_corridor
  initial_pose: {x: 0.0, y: 0.0, theta_deg: 0.0}
  goal_pose: {x: 0.0, y: 7.0, theta_deg: 0.0}
  # a cap: the route's time (navigation.time_limit: route) ends a run long before
  simulation_duration: 1800.0
  controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0, final_alignment: true}
  scanner: {mode: continuous, field_of_view_deg: 180.0, sweep_start_time: 3.0}
  ekf: {enabled: true}
  navigation: {enabled: true}

# `mssr montecarlo navigation`: each sample a random corridor (6 m x 12 m, 2-4
# boxes, tables or arches between the start (0, 0, 90°) and the goal (0, 9, 90°);
# mssr_drake/analysis/random_worlds.py), its own sensor noise, the EKF in the loop.
montecarlo_navigation:
  world: arch_corridor        # each sample replaces it by its random corridor
  # a cap: the route's time (navigation.time_limit: route) ends a run long before
  simulation_duration: 1800.0
  controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0, final_alignment: true}
  scanner: {mode: continuous, field_of_view_deg: 180.0, sweep_start_time: 1.0}
  ekf: {enabled: true}
  navigation: {enabled: true}

# `mssr montecarlo localization --world W --map MAP.yaml`: each sample a random route in
# the building W, localized on its map MAP (the EKF fusing the localizer's matches; no
# landmarks there), with random systematic odometry errors (experiments/map_localization.py).
montecarlo_localization:
  world: arch_corridor        # each study sets it (--world)
  simulation_duration: 1800.0
  controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0, final_alignment: true}
  scanner: {mode: continuous, field_of_view_deg: 180.0, sweep_start_time: 3.0}
  ekf: {enabled: true}
  navigation: {enabled: true}

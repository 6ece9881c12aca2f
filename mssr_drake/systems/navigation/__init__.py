"""The navigation stages: the half of the diagram that thinks.

:mod:`~mssr_drake.systems.navigation.builder` assembles them, one stage at a time:

- :mod:`~mssr_drake.systems.navigation.projection`: the 3D scan's height band → the 2D map;
- :mod:`~mssr_drake.systems.navigation.landmarks` and
  :mod:`~mssr_drake.systems.navigation.ekf`: the laser landmarks and the EKF;
- :mod:`~mssr_drake.systems.navigation.planner`: the global planner's reference poses;
- :mod:`~mssr_drake.systems.navigation.potential_field`: obstacle avoidance;
- :mod:`~mssr_drake.systems.navigation.lyapunov`: the pose controller;
- :mod:`~mssr_drake.systems.navigation.safety`: the arbiter and the safety limits;
- :mod:`~mssr_drake.systems.navigation.waypoints`: a fixed route instead of the planner.

Each is a thin LeafSystem beside the plain functions of its math (``<stage>_math``).
Nothing here imports the station: the stages read and drive the station's ports, and
run unchanged on the simulated robot and on the real one.
"""

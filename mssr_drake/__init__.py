"""mssr-drake: the MSSR navigation stack as a Drake systems diagram.

The diagram has two halves (DESIGN.md §1). The **station** is the robot: simulated
(:mod:`mssr_drake.systems.station`: the plant, the sensors, the tilting laser, the
sonar, all reading one SDF world) or real (:mod:`mssr_drake.hw`: the six serial
devices), behind the same port names. The **navigation**
(:mod:`mssr_drake.systems.navigation`) is what thinks: the height-band map, the EKF,
the planner, the potential field, the Lyapunov controller and the safety limits. They
exchange the :mod:`mssr_drake.messages` over ports that :mod:`mssr_drake.diagram`
connects by name; nothing else joins them.

::

    station (sim: systems.station | hw: hw)  --messages-->  navigation (systems.navigation)
                         ^                                            |
                         +------------ base.wheel_speed_command ------+
                            diagram.AddClosedLoop / build_closed_loop

Each stage is a thin LeafSystem (``<stage>.py``) beside the plain functions of its math
(``<stage>_math.py``); a law that runs on floats in the diagram, on arrays in the
analyses and on AutoDiffXd or symbols in the proofs is written once, over a
:mod:`mssr_drake.numeric` namespace.

Layers, from the bottom. A module imports only from its own layer and from those below
it, never in a cycle; the station and the navigation never import each other, and the
hardware never imports the navigation (``tests/test_layers.py`` holds the package to
this table)::

    0  foundation     errors, numeric, copying, results
    1  models         scenario, messages, kinematics, lms, raycast, world, maps, plotting, viz
    2  systems        systems, systems.*
    3  hardware       hw, hw.*
    4  diagram        diagram
    5  analysis       analysis, analysis.*
    6  applications   experiments, experiments.*, hw.run, hw.commands
    7  command line   cli

- foundation: the error base class, angles and numeric helpers, cheap copies, atomic
  result files;
- models: the Scenario (YAML in and out), the messages, the kinematics (eq. 2, 18),
  the LMS's data sheet, the worlds and their ray caster, map files, figures;
- systems: the two halves' LeafSystems and their builders
  (``systems.station.builder``, ``systems.navigation.builder``);
- hardware: each device's codec, driver and LeafSystem, the hardware station, the
  emulators;
- diagram: the station of a scenario (simulated or hardware) joined to its navigation;
- analysis: the stability analysis, the batch closed loop, the Monte Carlo engine,
  metrics;
- applications: the paper's experiments and the Monte Carlo studies, ``mssr hw run``,
  ``probe`` and ``emulate``;
- command line: ``mssr`` (and this package, whose API sits on top of everything).
"""

__version__ = "0.1.0"

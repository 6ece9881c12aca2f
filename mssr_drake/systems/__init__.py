"""The diagram's systems, in its two halves.

- :mod:`mssr_drake.systems.station`: the simulated robot (plant, sensors, scanner,
  sonar), behind the station's ports (its hardware twin is :mod:`mssr_drake.hw`);
- :mod:`mssr_drake.systems.navigation`: the navigation stages (projection, EKF,
  planner, potential field, controller, safety), which read and drive those ports.

Each stage is a thin LeafSystem (``<stage>.py``: ports, state, events) beside the
plain functions of its math (``<stage>_math.py``); :mod:`mssr_drake.systems.ports`
holds what every LeafSystem here shares. The halves never import each other: they
exchange :mod:`mssr_drake.messages` over the ports that :mod:`mssr_drake.diagram`
connects by name.
"""

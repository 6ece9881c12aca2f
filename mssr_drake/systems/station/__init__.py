"""The simulated station: the robot's half of the diagram, in simulation.

:mod:`~mssr_drake.systems.station.builder` assembles it from the plant
(:mod:`~mssr_drake.systems.station.plant`), the simulated sensors
(:mod:`~mssr_drake.systems.station.sensors`), the tilting LMS
(:mod:`~mssr_drake.systems.station.scanner`) and the sonar ring
(:mod:`~mssr_drake.systems.station.sonar`), each a thin LeafSystem beside the module
of its math (``*_math``). :mod:`~mssr_drake.systems.station.odometry` is the real
base's pose measurement, which the hardware station uses. Nothing here imports the
navigation stages: the halves meet only through the station's ports.
"""

"""Hardware I/O: the real robot's half of the diagram, the simulated station's twin.

One package per serial device — the SICK LMS-211 (``lms2xx``), the Pololu Maestro tilt
servo (``maestro``), the Roboteq base (``roboteq``), the HMR3000 compass (``hmr3000``),
the SRF08 sonar ring (``srf08``) and the Pixy camera (``pixy``) — and in each one role a
module, as Drake's ``manipulation/kuka_iiwa`` keeps them: ``protocol`` (bytes ⇄ values,
no I/O), ``driver`` (the device over a serial link, with its timing, and the ``PROBE``
descriptor ``mssr hw probe`` reads it by), ``system`` (its LeafSystem behind the
simulated station's port types) and ``emulator`` (the device's side on a
pseudo-terminal, for the tests and the hardware-in-the-loop runs); each package names
what its modules define. ``link`` and ``lines`` are the serial link and line framing
the drivers share, ``device_system`` what the LeafSystems share, ``probe`` the probe
descriptor; ``record`` keeps and replays a run's bytes; ``station`` builds the hardware
station; ``emulators/`` holds the pseudo-terminal the emulators share and the emulated
robot that drives all six. The ``mssr hw`` commands, which build the whole closed loop
on the station or read one device, are applications, a layer above
(:mod:`mssr_drake.experiments.hardware`, :mod:`mssr_drake.experiments.devices`).
"""

"""Hardware I/O: the real robot's half of the diagram, the simulated station's twin.

One module per serial device — the SICK LMS-211 (``lms2xx``), the Pololu Maestro tilt
servo (``maestro``), the Roboteq base (``roboteq``), the HMR3000 compass (``hmr3000``),
the SRF08 sonar ring (``srf08``) and the Pixy camera (``pixy``) — each with its codec
(bytes ⇄ values, no I/O), its pyserial driver, its LeafSystem behind the simulated
station's port types, and the ``PROBE`` descriptor ``mssr hw probe`` reads it by.
``link`` and ``lines`` are the serial link and line framing they share; ``record``
keeps and replays a run's bytes; ``station`` builds the hardware station;
``emulators/`` speaks each protocol on a pseudo-terminal for the tests and the
hardware-in-the-loop runs. ``run`` and ``commands`` are the ``mssr hw`` commands (a
layer above: they build the whole closed loop).
"""

"""What the device emulators share, and what drives them together: ``pty`` (a
pseudo-terminal whose other end a driver opens as a real tty: each device's emulator,
``hw/<device>/emulator.py``, is one) and ``robot`` (all six emulators driven by one
simulated robot in a world, for the hardware-in-the-loop runs)."""

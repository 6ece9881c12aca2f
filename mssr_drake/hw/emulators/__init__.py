"""The devices' side of each protocol, on pseudo-terminals, for tests and hardware-in-the-loop."""

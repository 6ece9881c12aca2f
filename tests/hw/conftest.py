"""Fixtures of the device tests (tests/hw/)."""

import pytest


class FakeLink:
    """A SerialLink's interface with no port: what is written is kept in ``written`` (each
    write succeeds while ``ok``), ``incoming`` is what the next read returns; no clock."""

    def __init__(self, ok=True):
        self.ok, self.written, self.incoming = ok, [], b""
        self.read_time = self.write_time = float("nan")     # (no clock)

    def write(self, data):
        self.written.append(data)
        return self.ok

    def read_available(self, wait=0.0):
        data, self.incoming = self.incoming, b""
        return data


@pytest.fixture
def fake_link():
    """Makes a :class:`FakeLink`: ``fake_link(ok=False)``."""
    return FakeLink


@pytest.fixture
def started():
    """``started(emulator)``: starts an emulated device (its pty and its thread) and
    returns it; every one started is closed after the test."""
    running = []

    def start(device):
        running.append(device)
        return device.start()

    yield start
    for device in reversed(running):
        device.close()

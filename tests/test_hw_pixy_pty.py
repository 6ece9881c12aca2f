"""The Pixy's LeafSystem against its emulator over a pseudo-terminal."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mssr_drake.hw.emulators.pixy import PixyEmulator
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.pixy import Block, PixyCamera, PixyDriver, bearing_from_x

BLOCKS = [Block(1, 100, 90, 12, 10), Block(3, 250, 95, 8, 8)]


def test_the_camera_gives_bearings_with_landmark_ids():
    with PixyEmulator(blocks=lambda: BLOCKS) as device:
        link = SerialLink(device.path, baudrate=19200)
        camera = PixyCamera(driver=PixyDriver(link))
        simulator = Simulator(camera)
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(0.3)
        context = simulator.get_context()
        m = camera.GetOutputPort("bearings").Eval(context)
        assert m.seq >= 3 and list(m.ids) == [0, 2]
        np.testing.assert_allclose(m.values[:, 0], [bearing_from_x(100), bearing_from_x(250)])
        assert m.values[0, 0] > 0 > m.values[1, 0]          # left of centre, right of it
        assert camera.GetOutputPort("age").Eval(context)[0] < 0.1
        link.close()


def test_nothing_in_view_is_an_empty_reading_and_a_silent_camera_none():
    """Zero words alone (the camera there, nothing in view): an empty reading, as the
    simulated camera's; a camera that sends nothing at all: no reading."""
    with PixyEmulator(blocks=lambda: []) as device:
        link = SerialLink(device.path, baudrate=19200)
        camera = PixyCamera(driver=PixyDriver(link))
        simulator = Simulator(camera)
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(0.2)
        m = camera.GetOutputPort("bearings").Eval(simulator.get_context())
        assert m.seq >= 0 and len(m.values) == 0 and len(m.ids) == 0
        link.close()
    with PixyEmulator(blocks=lambda: [], zero_words=False) as device:
        link = SerialLink(device.path, baudrate=19200)
        camera = PixyCamera(driver=PixyDriver(link))
        simulator = Simulator(camera)
        simulator.AdvanceTo(0.1)
        assert camera.GetOutputPort("bearings").Eval(simulator.get_context()).seq == -1
        assert camera.GetOutputPort("age").Eval(simulator.get_context())[0] == pytest.approx(
            float("inf"))
        link.close()


def test_landmarks_leaving_the_view_are_not_held():
    """The blobs go out of view: the bearings become empty within a few frames, never the
    last ones held (the camera says "nothing" with zero words)."""
    shown = {"blocks": BLOCKS}
    with PixyEmulator(blocks=lambda: shown["blocks"]) as device:
        link = SerialLink(device.path, baudrate=19200)
        camera = PixyCamera(driver=PixyDriver(link))
        simulator = Simulator(camera)
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(0.2)
        assert list(camera.GetOutputPort("bearings").Eval(simulator.get_context()).ids) == [0, 2]
        shown["blocks"] = []
        simulator.AdvanceTo(0.4)
        assert len(camera.GetOutputPort("bearings").Eval(simulator.get_context()).ids) == 0
        link.close()

"""The Pixy's LeafSystem against its emulator over a pseudo-terminal, and our codec against
the worked frames of docs/devices.md §6 byte for byte."""

import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator

import pixy_worked
from mssr_drake.hw import pixy
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.pixy import (
    Block,
    ColourCodeBlock,
    PixyCamera,
    PixyDriver,
    PixyError,
    PixyStream,
    bearing_from_x,
    colour_code,
)
from mssr_drake.hw.pixy.emulator import PixyEmulator
from pixy_worked import FORUM, ROW1, ROW2, ROW4, ZEROS
from polling import advance_until

BLOCKS = [Block(1, 100, 90, 12, 10), Block(3, 250, 95, 8, 8)]


def _camera(device, baud=19200, **options):
    """A PixyCamera on the emulated ``device`` in a real-time simulator: (link, camera,
    simulator)."""
    link = SerialLink(device.path, baudrate=baud)
    camera = PixyCamera(driver=PixyDriver(link), **options)
    simulator = Simulator(camera)
    simulator.set_target_realtime_rate(1.0)
    return link, camera, simulator


def _bearings_once(simulator, camera, condition=lambda m: m.seq >= 3):
    """The bearings once ``condition(bearings)`` holds (polled on the camera's frames: at
    least three by default)."""
    bearings = camera.GetOutputPort("bearings")
    advance_until(simulator, lambda context: condition(bearings.Eval(context)))
    return bearings.Eval(simulator.get_context())


def test_the_camera_gives_bearings_with_landmark_ids():
    with PixyEmulator(blocks=lambda: BLOCKS) as device:
        link, camera, simulator = _camera(device)
        m = _bearings_once(simulator, camera)
        context = simulator.get_context()
        assert m.seq >= 3 and list(m.ids) == [0, 2]
        np.testing.assert_allclose(m.values[:, 0], [bearing_from_x(100), bearing_from_x(250)])
        assert m.values[0, 0] > 0 > m.values[1, 0]          # left of centre, right of it
        assert camera.GetOutputPort("age").Eval(context)[0] < 0.1
        link.close()


def test_nothing_in_view_is_an_empty_reading_and_a_silent_camera_none():
    """Zero words alone (the camera there, nothing in view): an empty reading, as the
    simulated camera's; a camera that sends nothing at all: no reading."""
    with PixyEmulator(blocks=lambda: []) as device:
        link, camera, simulator = _camera(device)
        m = _bearings_once(simulator, camera, lambda m: m.seq >= 0)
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
        link, camera, simulator = _camera(device)
        assert list(_bearings_once(simulator, camera, lambda m: m.seq >= 1).ids) == [0, 2]
        shown["blocks"] = []
        seq = camera.GetOutputPort("bearings").Eval(simulator.get_context()).seq
        m = _bearings_once(simulator, camera, lambda m: m.seq >= seq + 10 or not len(m.ids))
        assert len(m.ids) == 0
        link.close()


def test_colour_coded_landmarks_are_told_by_their_code():
    """Landmark 2 wears the colour code 0o12 (tags of signatures 1 and 2): with the code
    mapped to it, the camera gives its bearing under id 2; without, the block is left out
    and counted under its code, not lost silently."""
    code = colour_code(1, 2)
    with PixyEmulator(blocks=lambda: BLOCKS, colour_code_of_landmark={2: code}) as device:
        link, camera, simulator = _camera(device, landmark_of_colour_code={code: 2})
        m = _bearings_once(simulator, camera)
        assert list(m.ids) == [0, 2]
        np.testing.assert_allclose(m.values[:, 0], [bearing_from_x(100), bearing_from_x(250)])
        assert camera.counters()["unmapped"] == {} and camera.implausible == 0
        link.close()
    with PixyEmulator(blocks=lambda: BLOCKS, colour_code_of_landmark={2: code}) as device:
        link, camera, simulator = _camera(device)
        m = _bearings_once(simulator, camera)
        assert list(m.ids) == [0]
        assert 1 <= camera.counters()["unmapped"]["12"] <= m.seq + 1
        link.close()


def test_at_19200_baud_the_camera_reads_what_the_line_carries():
    """Six landmarks in view: a 19200-baud line carries two or three blocks a frame (the
    rest tossed by the camera), the station's reading has as many; at 115200 all six."""
    six = [Block(k, 20 * k, 50, 6, 6) for k in range(1, 7)]
    for baud, rows in ((19200, (2, 3)), (115200, (6,))):
        with PixyEmulator(blocks=lambda: six, baudrate=baud) as device:
            link, camera, simulator = _camera(device, baud)
            m = _bearings_once(simulator, camera)
            assert m.seq >= 3 and len(m.ids) in rows
            assert list(m.ids) == list(range(len(m.ids)))
            assert camera.counters()["bad_checksums"] == 0
            link.close()


class ScriptedDriver:
    """Frames as a driver's poll returns them, one list per poll."""

    def __init__(self, polls):
        self.polls = list(polls)
        self.stream = PixyStream()

    def poll(self):
        return self.polls.pop(0) if self.polls else []


def test_blocks_are_mapped_counted_or_refused():
    frame = [Block(1, 160, 100, 10, 10), Block(2, 100, 100, 10, 10),
             ColourCodeBlock(0o12, 60, 100, 10, 10, -30),
             ColourCodeBlock(0o34, 60, 100, 10, 10, 0),
             ColourCodeBlock(0o12, 60, 100, 10, 10, 200),        # angle beyond ±180°
             ColourCodeBlock(0o7, 60, 100, 10, 10, 0)]           # one tag: no code
    camera = PixyCamera(driver=ScriptedDriver([[frame]]), landmark_of_signature={1: 5},
                        landmark_of_colour_code={0o12: 7})
    context = camera.CreateDefaultContext()
    Simulator(camera, context).AdvanceTo(0.01)
    m = camera.GetOutputPort("bearings").Eval(context)
    assert m.ids.tolist() == [5, 7]
    np.testing.assert_allclose(m.values[:, 0], [bearing_from_x(160), bearing_from_x(60)])
    counters = camera.counters()
    assert counters["unmapped"] == {"2": 1, "34": 1} and counters["implausible"] == 2


@pytest.mark.parametrize("kwargs", [{"landmark_of_signature": {8: 0}},
                                    {"landmark_of_signature": {1: -1}},
                                    {"landmark_of_colour_code": {0o7: 1}},
                                    {"landmark_of_colour_code": {0o102: 1}},
                                    {"landmark_of_colour_code": {0o12: 1.5}}])
def test_a_map_the_camera_cannot_meet_is_refused(kwargs):
    with pytest.raises(PixyError):
        PixyCamera(driver=ScriptedDriver([]), **kwargs)


# --- docs/devices.md §6, "Worked frames", byte for byte: our codec (test_pixy_client.py's
# client reads the same bytes and checks the emulator sends them)

WORKED = [(data, [pixy.Block(*b) if len(b) == 5 else pixy.ColourCodeBlock(*b) for b in blocks],
           checksum) for data, blocks, checksum in pixy_worked.WORKED]


@pytest.mark.parametrize("data, blocks, checksum", WORKED)
def test_worked_frames_byte_for_byte(data, blocks, checksum):
    assert pixy.encode_frame(blocks) == data
    last = pixy.encode_block(blocks[-1])
    assert data.endswith(last) and struct.unpack_from("<H", last, 2)[0] == checksum
    stream = pixy.PixyStream()
    assert stream.feed(data) == []                      # not known to be whole yet
    assert stream.feed(ZEROS) == [blocks]
    assert stream.bad_checksum == stream.bytes_skipped == 0
    assert all(b.plausible() for b in blocks)


def test_the_forum_code_is_three_tags():
    assert pixy.colour_code_tags(0o343) == (3, 4, 3) == pixy.colour_code_tags(0xE3)
    assert pixy.colour_code(3, 4, 3) == 0xE3 and pixy.colour_code(1, 2) == 0x0A
    assert pixy.colour_code_tags(7) is None                          # one tag: a signature
    assert pixy.colour_code_tags(0o10) is None                       # no signature 0
    assert pixy.colour_code_tags(0o123456) is None                   # six tags
    with pytest.raises(pixy.PixyError):
        pixy.colour_code(1, 8)


def test_a_frame_that_starts_with_a_colour_code_is_its_own():
    """(The old parser added the normal blocks after such a start to the frame before.)"""
    stream = pixy.PixyStream()
    second = FORUM + ROW2                               # a normal block after a colour code
    frames = stream.feed(ROW1 + second + ROW1)
    assert frames == [[pixy.Block(1, 160, 100, 20, 10)],
                      [pixy.ColourCodeBlock(0o343, 273, 170, 25, 8, 146),
                       pixy.Block(2, 40, 150, 8, 6)]]


def test_a_bad_checksum_drops_the_block_and_the_frame_goes_on():
    for first, later in ((ROW4, ROW2), (ROW1, FORUM[2:])):
        bad = bytearray(first)
        bad[6] ^= 0x01                                  # the first block's first field
        stream = pixy.PixyStream()
        frames = stream.feed(bytes(bad) + later + ZEROS)
        expected = pixy.PixyStream().feed(first[:2] + later + ZEROS)
        assert frames == expected and len(frames[0]) == 1 and stream.bad_checksum == 1


def test_a_block_cut_short_costs_only_itself():
    """Bytes lost inside a block: its checksum fails and the next block, begun within the
    14 bytes read for it, is found (the maker's client loses it too)."""
    stream = pixy.PixyStream()
    frames = stream.feed(ROW1[:10] + ROW2 + FORUM[2:] + ZEROS)
    assert frames == [[pixy.Block(2, 40, 150, 8, 6),
                       pixy.ColourCodeBlock(0o343, 273, 170, 25, 8, 146)]]
    assert stream.bad_checksum == 1


def test_bytes_out_of_step_resynchronise_by_one_byte():
    """A byte lost or added puts the reader a byte off: it reads the sync as 0x55AA and
    drops one byte. The maker's client loses that frame and reads the next; ours reads
    both and counts it (the maker's: test_pixy_client.py)."""
    stream = pixy.PixyStream()
    frames = stream.feed(ZEROS + b"\xAA" + ROW1 + ZEROS + b"\x07" + ROW4 + ZEROS)
    assert frames == [[pixy.Block(1, 160, 100, 20, 10)],
                      [pixy.ColourCodeBlock(0o12, 200, 80, 30, 12, -45)]]
    assert stream.out_of_step == 1 and stream.bytes_skipped == 2


def test_blocks_of_a_frame_joined_late_are_counted():
    stream = pixy.PixyStream()
    assert stream.feed(ROW2 + FORUM[2:] + ZEROS) == []
    assert stream.before_frame == 2


@pytest.mark.parametrize("block, plausible", [
    (pixy.ColourCodeBlock(0o12, 200, 80, 30, 12, -180), True),
    (pixy.ColourCodeBlock(0o12345, 0, 0, 320, 200, 180), True),
    (pixy.ColourCodeBlock(0o12, 200, 80, 30, 12, 181), False),      # angle
    (pixy.ColourCodeBlock(0o12, 200, 80, 30, 12, -181), False),
    (pixy.ColourCodeBlock(0o7, 200, 80, 30, 12, 0), False),         # a signature, not a code
    (pixy.ColourCodeBlock(0o120, 200, 80, 30, 12, 0), False),       # digit 0
    (pixy.ColourCodeBlock(0o123456, 200, 80, 30, 12, 0), False),    # six tags
    (pixy.ColourCodeBlock(0o12, 320, 80, 30, 12, 0), False),        # x
    (pixy.ColourCodeBlock(0o12, 200, 200, 30, 12, 0), False),       # y
    (pixy.ColourCodeBlock(0o12, 200, 80, 0, 12, 0), False),         # width
    (pixy.ColourCodeBlock(0o12, 200, 80, 30, 201, 0), False),       # height
    (pixy.Block(0o12, 200, 80, 30, 12), False),                     # a code in a normal block
])
def test_colour_code_plausibility(block, plausible):
    """docs/devices.md §6; a colour code is 2–5 tags [PXY "Using Color Codes"]."""
    assert block.plausible() is plausible


# --- round trips of our codec (moved from test_pixy_client.py)

normal_blocks = st.builds(pixy.Block, st.integers(1, 7), st.integers(0, 319),
                          st.integers(0, 199), st.integers(1, 320), st.integers(1, 200))
colour_codes = st.lists(st.integers(1, 7), min_size=2, max_size=5).map(
    lambda tags: pixy.colour_code(*tags))
cc_blocks = st.builds(pixy.ColourCodeBlock, colour_codes, st.integers(0, 319),
                      st.integers(0, 199), st.integers(1, 320), st.integers(1, 200),
                      st.integers(-180, 180))
frames = st.lists(st.one_of(normal_blocks, cc_blocks), min_size=1, max_size=6)


@given(st.lists(frames, min_size=1, max_size=4), st.integers(1, 40))
def test_frames_of_both_kinds_round_trip_through_any_chunking(frames_in, chunk):
    """Each frame (its normal blocks first, as the camera sends them) comes back whole, in
    any chunking, ended by the camera's zero words."""
    data = b"".join(pixy.encode_frame(f) + ZEROS for f in frames_in)
    stream = pixy.PixyStream()
    got = []
    for i in range(0, len(data), chunk):
        got += stream.feed(data[i:i + chunk])
    expected = [pixy.frame_order(f) for f in frames_in]
    assert got == expected
    assert stream.bad_checksum == stream.bytes_skipped == stream.out_of_step == 0
    assert all(b.plausible() for f in got for b in f)


@given(st.one_of(normal_blocks, cc_blocks), st.integers(0, 15), st.integers(1, 255))
def test_any_one_changed_byte_of_a_block_is_caught_or_resynchronised(block, at, flip):
    """One byte changed in a block never yields a different block that passes: its checksum
    fails, or the sync is lost and the block is skipped, or (a sync turned into the other
    kind's) it reads as a block the plausibility checks refuse; the next frame is read as
    ever."""
    frame = pixy.encode_frame([block])
    data = bytearray(frame)
    at = 2 + at % (len(frame) - 2)
    data[at] ^= flip
    stream = pixy.PixyStream()
    got = stream.feed(bytes(data) + ZEROS + frame + ZEROS)
    assert got[-1] == [block]
    assert all(b == block or not b.plausible() for f in got for b in f)

"""The LMS 2xx in the diagram (docs/devices.md §1): :class:`Lms2xxScanner`, the LeafSystem
behind the simulated scanner's ports, and :class:`ScanCheck`, the host's check of every
frame before its ranges are used.
"""

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.hw.lms2xx.driver import Lms2xxDriver
from mssr_drake.hw.lms2xx.protocol import UNIT_MM, LmsProtocolError, MeasuredValues
from mssr_drake.lms import beam_angles, beam_time_offsets, blind_corruptions, sweep_pitch
from mssr_drake.messages import LaserScan


class ScanCheck:
    """The host's check of each B0 frame before its ranges are used (docs/devices.md §1).

    A frame is refused whole (``refused``, by reason) when its info word, length or status
    disagree with the scanner's setting: a count that is not the variant's, a unit that is
    not ``unit`` (mm), a partial-scan bit (the driver never asks for one), or a status whose
    error bits (0–2) say error or fatal or whose bit 6 says implausible values. In a frame
    that passes, the beams that a corruption the CRC cannot see explains
    (:func:`~mssr_drake.lms.blind_corruptions`, against the previous frame too) are dropped:
    their ranges NaN, their reflector bits 0, counted in ``beams_dropped`` — their words are
    kept as they came, so the map does not take them for "no echo" (it clears only for
    that code and "above the maximum").
    """

    def __init__(self, params, *, unit: int = UNIT_MM):
        self.count = len(beam_angles(params))
        self.unit = unit
        # a lone beam's step must exceed the range noise several times over (5σ, ≥ 2.5 cm)
        self.isolation = max(0.025, 5 * params.range_noise_std)
        self.previous = None
        self.refused = {}
        self.beams_dropped = 0

    def _refuse(self, reason: str):
        self.refused[reason] = self.refused.get(reason, 0) + 1
        return None, None, reason

    def check(self, values: MeasuredValues):
        """(ranges [m], reflector levels, None) of a frame that passes, with its dropped
        beams NaN; (None, None, reason) for a frame refused whole."""
        if len(values.words) != self.count:
            return self._refuse("count")
        if values.unit != self.unit:
            return self._refuse("unit")
        if values.info is not None and values.info & 0x3C00:
            return self._refuse("partial scan")
        if values.status is not None and ((values.status & 0x07) >= 3 or values.status & 0x40):
            return self._refuse("status")
        ranges, flags = values.ranges_m(), values.flags()
        drop = blind_corruptions(values.words, isolation=self.isolation, previous=self.previous)
        self.previous = values.words
        if drop.any():
            ranges, flags = ranges.copy(), flags.copy()
            ranges[drop], flags[drop] = np.nan, 0
            self.beams_dropped += int(drop.sum())
        return ranges, flags, None

    def counters(self) -> dict:
        return {"frames_refused": dict(self.refused), "beams_dropped": self.beams_dropped}


class Lms2xxScanner(LeafSystem):
    """The LMS 2xx on a serial port, behind the simulated scanner's ports.

    .. pydrake_system::

        name: Lms2xxScanner
        input_ports:
        - pitch_measured (optional)
        output_ports:
        - scan
        - pitch
        - age

    Every ``period`` it polls the (started) driver and makes each scan that came a
    ``LaserScan`` as the simulated scanner does: its words, ranges and reflector
    levels, its beams' angles and times (the frame taken as complete when it
    arrived), and their pitch — the tilt's measured pitch if ``pitch_measured`` is
    connected, else the sweep profile's. ``pitch`` is the sweep profile now: what the
    tilt servo is told, so the mount moves in step with the scans. ``age``: how old
    the latest scan is [s]. Every frame passes :class:`ScanCheck` first (``check``: what
    it refused and dropped).
    """

    #: No scan for this long while unparsable bytes come: the scanner restarted at another rate.
    SILENT_RESTART_S = 1.0

    def __init__(self, *, driver: Lms2xxDriver, params, period: float = 0.01):
        LeafSystem.__init__(self)
        self.driver, self.params = driver, params
        self.check = ScanCheck(params)
        self._last_restart = -math.inf
        self._silent_since = self._skipped_then = None
        self.angles = beam_angles(params)
        self.offsets = beam_time_offsets(params)
        self._pitch_in = self.DeclareVectorInputPort("pitch_measured", 1)
        self._scan = self.DeclareAbstractState(Value(LaserScan()))
        self.DeclareStateOutputPort("scan", self._scan)
        self.DeclareVectorOutputPort("pitch", BasicVector(1), self._calc_pitch)
        self.DeclareVectorOutputPort("age", BasicVector(1), self._calc_age,
                                     prerequisites_of_calc={
                                         self.abstract_state_ticket(self._scan),
                                         self.time_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def counters(self) -> dict:
        return {**self.check.counters(), "stream": vars(self.driver.stream.counters).copy(),
                "restarts_seen": self.driver.power_on_seen}

    def _frame(self, context) -> int:
        return context.get_abstract_state(int(self._scan)).get_value().frame

    def _in_sweep(self, t: float) -> bool:
        """Whether the scanner sweeps at ``t``: always (continuous), during the sweep's
        window (sweep), never (fixed). The hardware's frames come at the line's rate, not
        one per pitch step as in the simulation, so the sweep runs on the clock."""
        p = self.params
        return p.mode == "continuous" or (
            p.mode == "sweep" and p.sweep_start_time <= t <= p.sweep_start_time + p.sweep_duration)

    def _profile_pitch(self, times, now: float):
        """The sweep profile's pitch at ``times`` (fixed when no sweep is on at ``now``)."""
        return sweep_pitch(self.params, times, 0 if self._in_sweep(now)
                           else self.params.sweep_frames)

    def _calc_pitch(self, context, out):
        t = context.get_time()
        out.SetAtIndex(0, float(self._profile_pitch(t, t)))

    def _calc_age(self, context, out):
        scan = context.get_abstract_state(int(self._scan)).get_value()
        out.SetAtIndex(0, context.get_time() - scan.time if scan.frame >= 0 else np.inf)

    def _restart_needed(self, t: float, came: bool) -> bool:
        """Whether the scanner restarted: its ``90`` telegram came, or no scan came for
        ``SILENT_RESTART_S`` while bytes that parse as nothing did (a scanner back at its
        power-on rate sends its ``90`` at 9600 baud, garbage at the raised rate). A line
        that goes quiet is not restarted: the scans' age says it."""
        skipped = self.driver.stream.counters.bytes_skipped + len(self.driver.stream.buffer)
        if came or self._silent_since is None:
            self._silent_since, self._skipped_then = t, skipped
            return self.driver.needs_restart
        if t - self._silent_since >= self.SILENT_RESTART_S and skipped > self._skipped_then:
            self.driver.needs_restart = True
        return self.driver.needs_restart

    def _update(self, context, state):
        t = context.get_time()
        scans = self.driver.poll()
        if self._restart_needed(t, bool(scans)) and t - self._last_restart >= 2.0:
            self._last_restart = t           # the scanner restarted: start it again
            try:
                self.driver.start()
            except LmsProtocolError:
                pass                         # tried again in 2 s; the scans' age grows
            self._silent_since = None
        if not scans:
            return
        for values in scans:                 # (each checked: the check keeps the last)
            checked = self.check.check(values)
        ranges, level, refused = checked
        if refused is not None:
            return                           # counted in self.check (see ScanCheck)
        frame = self._frame(context) + len(scans)
        beam_times = t + self.offsets
        measured = float(self._pitch_in.Eval(context)[0]) \
            if self._pitch_in.HasValue(context) else math.nan
        if math.isfinite(measured):          # the tilt's reading, once there is one
            pitch = np.full(len(self.angles), measured)
        else:
            pitch = self._profile_pitch(beam_times, t)
        scan = LaserScan(frame=frame, time=t, sweep_frame=self._in_sweep(t),
                         angles=self.angles, beam_times=beam_times, pitch=pitch,
                         words=values.words.copy(), ranges=ranges,
                         reflector=(level if self.driver.flags_are_reflector_levels
                                    else np.zeros_like(level)).astype(np.uint8))
        state.get_mutable_abstract_state(int(self._scan)).set_value(scan)

"""The laser landmarks (§3): the EKF's LRF measurements, found in the scanner's frames.

A navigation stage, not a sensor of its own: it reads the frames as the LMS sends
them (ranges, angles, reflector bits, pitch), so it runs on the real scanner
unchanged. Its math is :mod:`mssr_drake.systems.navigation.landmarks_math`.
"""

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from mssr_drake.messages import LaserScan, Measurement
from mssr_drake.systems.navigation.landmarks_math import cluster_reflector_returns


class LaserLandmarkDetector(LeafSystem):
    """Reflective landmarks in the LMS's frames: (r, ψ) of each reflector cluster (§3).

    .. pydrake_system::

        name: LaserLandmarkDetector
        input_ports:
        - scan
        output_ports:
        - landmarks

    It reads the scanner's frames as the hardware would send them (ranges,
    angles, reflector bits, pitch), so it runs on the real LMS unchanged.
    """

    def __init__(self, *, params, period, geometry=None, reference=(0.0, 0.0),
                 range_noise_std=0.0):
        LeafSystem.__init__(self)
        self.params, self.geometry, self.reference = params, geometry, tuple(reference)
        self.range_noise_std = float(range_noise_std)   # the LMS's 1σ [m]
        self._scan = self.DeclareAbstractInputPort("scan", Value(LaserScan()))
        self._state = self.DeclareAbstractState(Value(Measurement(values=np.zeros((0, 2)))))
        self.DeclareStateOutputPort("landmarks", self._state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def _update(self, context, state):
        old = context.get_abstract_state(int(self._state)).get_value()
        scan = self._scan.Eval(context)
        if scan.frame < 0 or scan.frame == old.source_frame:
            return
        values, times, stds = cluster_reflector_returns(
            scan.ranges, scan.angles, scan.reflector, scan.pitch, gap=self.params.cluster_gap,
            landmark_radius=self.params.landmark_radius, beam_times=scan.beam_times,
            geometry=self.geometry, reference=self.reference,
            range_noise_std=self.range_noise_std)
        state.get_mutable_abstract_state(int(self._state)).set_value(
            Measurement(seq=old.seq + 1, time=float(scan.time), values=values,
                        ids=np.full(values.shape[0], -1), source_frame=scan.frame, times=times,
                        stds=stds))

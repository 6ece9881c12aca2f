"""The laser landmarks' math (§3): reflective posts found in one LMS frame (no Drake system)."""

import math

import numpy as np


def cluster_reflector_returns(ranges, angles, reflector, pitch, *, gap, landmark_radius,
                              beam_times=None, geometry=None, reference=(0.0, 0.0)):
    """Laser landmarks from one frame: runs of neighbouring beams with reflector bits whose
    ranges differ by less than ``gap``. Returns (k, 2) rows (r, ψ) of each post's centre
    (``landmark_radius`` is the posts') in the horizontal plane, seen from the point
    ``reference`` (x, y) of the base frame: the EKF's LRF offset; and each cluster's mean
    beam time (if ``beam_times`` is given).

    With the robot's ``geometry``, each return is placed in the base frame along its own
    3D ray (the mount pitched by its own ``pitch``), so a tilted scanner's landmarks are
    right too; without it the beams are taken as level, from ``reference``.
    """
    ranges = np.asarray(ranges, float)
    hits = (np.asarray(reflector) > 0) & np.isfinite(ranges)
    if geometry is not None:
        o_B, d_B = geometry.laser_rays_in_base(pitch, angles)
        x = o_B[0] + ranges * d_B[0] - reference[0]
        y = o_B[1] + ranges * d_B[1] - reference[1]
    else:
        x = ranges * np.sin(angles)
        y = -ranges * np.cos(angles)
    out, times = [], []
    j, n = 0, len(ranges)
    while j < n:
        if not hits[j]:
            j += 1
            continue
        k = j
        while k + 1 < n and hits[k + 1] and abs(ranges[k + 1] - ranges[k]) < gap:
            k += 1
        mx, my = float(np.mean(x[j:k + 1])), float(np.mean(y[j:k + 1]))
        # A beam that meets a post of radius a at a lateral offset u from its centre
        # returns a − √(a² − u²) short of it, a(1 − π/4) on average over u: so
        # the centre lies a·π/4 behind the mean return.
        r = math.hypot(mx, my) + landmark_radius * np.pi / 4
        out.append((r, math.atan2(my, mx)))
        if beam_times is not None:
            times.append(float(np.mean(beam_times[j:k + 1])))
        j = k + 1
    return np.array(out, dtype=float).reshape(-1, 2), np.array(times, dtype=float)

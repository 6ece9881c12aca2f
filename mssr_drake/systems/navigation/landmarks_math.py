"""The laser landmarks' math (§3): reflective posts found in one LMS frame (no Drake system)."""

import math

import numpy as np

#: The quadrature nodes over the bearings a post's centre may have (see
#: :func:`cluster_reflector_returns`): the integrand's square-root ends make the midpoint
#: rule's error fall as n^-1.5, 0.02 mm of a 4 cm post's centre at 64.
CENTRE_NODES = 64


def cluster_reflector_returns(ranges, angles, reflector, pitch, *, gap, landmark_radius,
                              beam_times=None, geometry=None, reference=(0.0, 0.0),
                              range_noise_std=0.0):
    """Laser landmarks from one frame: runs of neighbouring beams with reflector bits whose
    ranges differ by less than ``gap``. Returns (k, 2) rows (r, ψ) of each post's centre
    (``landmark_radius`` is the posts') in the horizontal plane, seen from the point
    ``reference`` (x, y) of the base frame: the EKF's LRF offset; each cluster's mean
    beam time (if ``beam_times`` is given, else none); and (k, 2) rows (σ_r, σ_ψ), how
    well the beams placed each centre (below), with the LMS's ``range_noise_std`` over
    the run's beams.

    With the robot's ``geometry``, each return is placed in the base frame along its own
    3D ray (the mount pitched by its own ``pitch``), so a tilted scanner's landmarks are
    right too; without it the beams are taken as level, from ``reference``.

    A run whose neighbouring beam returned nearer (something in front of the post, beside
    the beams that saw it: part of the post may be hidden) or that ends the frame is not
    a landmark: its beams no longer tell where the post's middle is.

    The centre: a beam of azimuth β meeting a post of radius a whose centre lies at
    bearing ψ returns at d = r cos t − √(a² − r² sin² t), t = β − ψ, so r = d cos t +
    √(a² − d² sin² t). Which beams hit the post, and that their neighbours missed it, says
    ψ lies in an interval (each hit within asin(a/r) of it, each neighbour beyond); the
    beam grid's phase is uniform, so ψ is too: the estimate is the interval's middle and r
    the mean of that expression over it and over the run's beams; σ_ψ is the interval's
    width over √12, σ_r that mean's spread over the interval (0 to 0.223 a, for one beam
    on a post the grid may miss). (The mean return
    a·π/4 short of the centre is this for one beam of a grid coarser than the post; a run
    of two or three beams sits that much nearer the post's flanks, and a·π/4 put the
    centre up to 2.4 mm short at 3–4 m, a bias the filter's range-bias state took in.)
    """
    ranges = np.asarray(ranges, float)
    hits = (np.asarray(reflector) > 0) & np.isfinite(ranges)
    if geometry is not None:
        o_B, d_B = geometry.laser_rays_in_base(pitch, angles)
        x = o_B[0] + ranges * d_B[0] - reference[0]
        y = o_B[1] + ranges * d_B[1] - reference[1]
        azimuths = np.broadcast_to(np.arctan2(d_B[1], d_B[0]), ranges.shape)
    else:
        x = ranges * np.sin(angles)
        y = -ranges * np.cos(angles)
        azimuths = np.broadcast_to(np.asarray(angles, float) - np.pi / 2, ranges.shape)
    a = landmark_radius
    out, times, stds = [], [], []
    j, n = 0, len(ranges)
    while j < n:
        if not hits[j]:
            j += 1
            continue
        k = j
        while k + 1 < n and hits[k + 1] and abs(ranges[k + 1] - ranges[k]) < gap:
            k += 1
        first, last = j, k
        j = k + 1
        nearest = ranges[first:last + 1].min()
        if first == 0 or last == n - 1 or not all(
                np.isnan(ranges[b]) or ranges[b] > nearest for b in (first - 1, last + 1)):
            continue                       # hidden in part, or cut by the frame's edge
        d = np.hypot(x[first:last + 1], y[first:last + 1])
        beta = np.arctan2(y[first:last + 1], x[first:last + 1])
        beta = beta[0] + np.angle(np.exp(1j * (beta - beta[0])))        # unwrapped
        lo_beam, hi_beam = beta.min(), beta.max()
        half = math.asin(min(1.0, a / (float(d.mean()) + a * math.pi / 4))) if a > 0 else 0.0
        lo, hi = hi_beam - half, lo_beam + half
        for b in (first - 1, last + 1):    # the neighbours that missed it bound it too
            nb = beta[0] + math.remainder(float(azimuths[b]) - beta[0], 2 * math.pi)
            if nb < lo_beam:
                lo = max(lo, nb + half)
            elif nb > hi_beam:
                hi = min(hi, nb - half)
        if not lo < hi:                    # (noise): anywhere the beams could meet it
            lo, hi = min(hi_beam - half, lo_beam + half), max(hi_beam - half, lo_beam + half)
        psi = 0.5 * (lo + hi)
        t = beta[:, None] - (lo + (hi - lo) * (np.arange(CENTRE_NODES) + 0.5)
                             / CENTRE_NODES)[None, :]
        r = (d[:, None] * np.cos(t) + np.sqrt(np.maximum(a * a - (d[:, None] * np.sin(t)) ** 2,
                                                         0.0))).mean(axis=0)
        out.append((float(r.mean()), math.remainder(psi, 2 * math.pi)))
        stds.append((math.sqrt(float(r.var()) + range_noise_std ** 2 / len(d)),
                     (hi - lo) / math.sqrt(12)))
        if beam_times is not None:
            times.append(float(np.mean(beam_times[first:last + 1])))
    return (np.array(out, dtype=float).reshape(-1, 2), np.array(times, dtype=float),
            np.array(stds, dtype=float).reshape(-1, 2))

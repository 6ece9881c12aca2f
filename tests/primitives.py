"""Collision primitives built by hand for the tests of what meets them (the ray caster,
the sonar): ``primitives(box(...), (HALFSPACE, R, p, half), ...)``."""

import math

import numpy as np

from mssr_drake.raycast import BOX, Primitives


def box(center, half, yaw=0.0):
    """A box turned ``yaw`` about z: the (kind, R, p, half) of one primitive."""
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return BOX, R, np.asarray(center, float), np.asarray(half, float)


def primitives(*items):
    kinds, Rs, ps, hs = zip(*items)
    return Primitives(list(kinds), list(Rs), list(ps), list(hs))

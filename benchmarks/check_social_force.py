"""The walkers' rule checked against its source: our social force
(:func:`mssr_drake.systems.station.people_math.social_force`) against PySocialForce's own
``DesiredForce`` + ``SocialForce`` (its default pedestrian model, Moussaïd et al. 2009, with
its default constants) on random crowds, people only (PySocialForce has no robot).

Two differences are by design and taken out before comparing: PySocialForce's desired force
heads for each person's goal at its *maximum* speed (1.3 × the initial one) where ours heads for
the path's next corner at the preferred speed (so the desired velocity is given to both), and
its angle θ is the difference of two atan2 left unwrapped (a pair whose difference crosses ±π
gets no force there; ours wraps it): those pairs are counted and left out.

    python benchmarks/check_social_force.py [--crowds 200] [--people 8]
"""

import argparse
import logging
import math
import os
import sys
import tempfile

import numpy as np

from peers import import_peer


def theirs(psf, state, desired_velocity):
    """PySocialForce's forces on the people of ``state`` (n, 6: x, y, vx, vy, gx, gy), its
    desired force given ``desired_velocity``."""
    from pysocialforce import forces
    from pysocialforce.scene import PedState
    from pysocialforce.utils.config import DefaultConfig

    config = DefaultConfig()

    class Scene:
        peds = PedState(state.copy(), [], config.sub_config("scene"))

    social = forces.SocialForce()
    social.init(Scene, config)
    tau = config.sub_config("desired_force")("relaxation_time", 0.5)
    desired = (desired_velocity - state[:, 2:4]) / tau       # (their DesiredForce, at v_d)
    return desired + social.get_force()


def unwrapped(state) -> np.ndarray:
    """Per person, whether one of its pairs' θ (PySocialForce's unwrapped difference) lies
    outside (−π, π] (there the two differ by design)."""
    p, v = state[:, :2], state[:, 2:4]
    n = len(p)
    out = np.zeros(n, bool)
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            d = p[i] - p[j]
            e = d / np.linalg.norm(d)
            D = 2.0 * (v[j] - v[i]) + e
            raw = math.atan2(D[1], D[0]) - math.atan2(e[1], e[0])
            out[i] |= not (-math.pi < raw <= math.pi)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--crowds", type=int, default=500)
    parser.add_argument("--people", type=int, default=4)
    args = parser.parse_args(argv)
    logging.disable(logging.INFO)        # (it sets the root logger to DEBUG on import)
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as folder:
        os.chdir(folder)                 # (and opens a log file, file.log, where it runs)
        try:
            psf, why = import_peer("pysocialforce", "pysocialforce")
        finally:
            os.chdir(here)
    if psf is None:
        print(f"PySocialForce left out: {why}")
        return 1
    from mssr_drake.systems.station import people_math as pm

    rng = np.random.default_rng(0)
    worst, compared, skipped = 0.0, 0, 0
    for _ in range(args.crowds):
        n = args.people
        state = np.column_stack([rng.uniform(0, 4, (n, 2)), rng.uniform(-1.4, 1.4, (n, 2)),
                                 rng.uniform(0, 4, (n, 2))])
        desired = rng.uniform(-1.4, 1.4, (n, 2))
        ours = pm.social_force(state[:, :2], state[:, 2:4], desired)
        keep = ~unwrapped(state)
        diff = np.abs(ours - theirs(psf, state, desired))[keep]
        if len(diff):
            worst = max(worst, float(diff.max()))
        compared += int(keep.sum())
        skipped += int((~keep).sum())
    print(f"social force on {compared} people of {args.crowds} random crowds of {args.people} "
          f"(and {skipped} left out: one of their pairs' θ beyond ±π, which PySocialForce "
          f"leaves unwrapped): largest difference from PySocialForce {worst:.2e} m/s^2 "
          f"({'agree' if worst < 1e-9 else 'DISAGREE'})")
    return 0 if worst < 1e-9 and compared else 1


if __name__ == "__main__":
    sys.exit(main())

"""The map localization study's logger, alone."""

import numpy as np
from pydrake.systems.analysis import Simulator

from mssr_drake.experiments.map_localization import MatchLogger
from mssr_drake.messages import PoseMeasurement


def test_the_match_logger_keeps_each_new_match_once():
    logger = MatchLogger(period=0.1)
    context = logger.CreateDefaultContext()
    port = logger.GetInputPort("map_match")
    simulator = Simulator(logger, context)
    for seq, until in ((-1, 0.2), (0, 0.4), (0, 0.6), (1, 0.8), (3, 1.0)):
        port.FixValue(context, PoseMeasurement(seq=seq, time=until, pose=np.array([seq, 0, 0])))
        simulator.AdvanceTo(until)
    assert [m.seq for m in logger.records] == [0, 1, 3]       # none before the first; once each
    assert [m.pose[0] for m in logger.records] == [0.0, 1.0, 3.0]

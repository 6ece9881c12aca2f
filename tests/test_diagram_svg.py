"""diagram.svg: the closed loop drawn without Graphviz — every leaf a box in its diagram's
frame, every connection a curve from the port that computes it to each port that reads it."""

import xml.etree.ElementTree as ET

from pydrake.systems.framework import Diagram, DiagramBuilder

from mssr_drake.diagram import AddClosedLoop
from mssr_drake.diagram_svg import _connections, _leaves, diagram_svg
from mssr_drake.scenario import load_scenario

SVG = "{http://www.w3.org/2000/svg}"


def _loop():
    s = load_scenario(scenario_name="navigate")
    s.navigation.enabled = True
    builder = DiagramBuilder()
    AddClosedLoop(builder, s)
    return builder.Build()


def test_every_leaf_is_a_box_and_every_connection_a_curve():
    diagram = _loop()
    root = ET.fromstring(diagram_svg(diagram, title="navigate"))
    boxes = root.findall(f".//{SVG}g[@class='system']")
    leaves = list(_leaves(diagram))
    assert len(boxes) == len(leaves) > 20
    names = {"".join(g.find(f"{SVG}text").itertext()) for g in boxes}
    for name in ("planner", "safety", "scanner", "ekf", "height_band_projector"):
        assert name in names
    assert not any(n.startswith("drake/") for n in names)    # loggers named by what they log
    frames = ["".join(g.find(f"{SVG}text").itertext())
              for g in root.findall(f".//{SVG}g[@class='frame']")]
    assert frames[:2] == ["station", "navigation"]
    curves = root.findall(f".//{SVG}path[@class='connection']")
    assert len(curves) == len(_connections(diagram))
    # through the exported ports: the station's scanner feeds the navigation's leaves; the
    # planner's plan its field and its projector
    tips = {"".join(c.find(f"{SVG}title").itertext()) for c in curves}
    assert "scan → scan" in tips and "plan → plan" in tips


def test_a_connection_is_drawn_between_leaves_not_diagrams():
    diagram = _loop()
    for (a, _), (b, _) in _connections(diagram):
        assert not isinstance(a, Diagram) and not isinstance(b, Diagram)

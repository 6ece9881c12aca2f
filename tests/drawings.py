"""A result folder's diagram.svg, checked as the diagram it draws (mssr_drake.diagram_svg)."""

import xml.etree.ElementTree as ET

SVG = "{http://www.w3.org/2000/svg}"


def check_diagram_svg(folder, *systems: str) -> set[str]:
    """Asserts ``folder``/diagram.svg is an SVG of the station and a navigation half with a
    box for each of ``systems`` (leaf names), connections drawn; returns the names."""
    root = ET.parse(folder / "diagram.svg").getroot()
    assert root.tag == f"{SVG}svg"
    names = {"".join(g.find(f"{SVG}text").itertext())
             for g in root.findall(f".//{SVG}g[@class='system']")}
    frames = ["".join(g.find(f"{SVG}text").itertext())
              for g in root.findall(f".//{SVG}g[@class='frame']")]
    assert frames[:2] == ["station", "navigation"], frames
    assert len(names) > 5 and len(root.findall(f".//{SVG}path[@class='connection']")) > 5
    missing = [name for name in ("lyapunov_controller", *systems) if name not in names]
    assert not missing, f"no box for {missing} in {sorted(names)}"
    return names

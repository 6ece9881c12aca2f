"""The live view (``--meshcat``): on loopback only, and drawing what the run has."""

from mssr_drake.diagram import build_closed_loop, make_simulator
from mssr_drake.live_view import live_meshcat, live_meshcat_instance
from mssr_drake.scenario import load_scenario


def _listening(port: int) -> list[str]:
    """The local addresses (hex, as /proc/net/tcp{,6} gives them) that listen on ``port``."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for line in f.readlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                address, hex_port = local.split(":")
                if state == "0A" and int(hex_port, 16) == port:      # 0A: LISTEN
                    found.append(address)
    return found


def test_meshcat_listens_on_loopback_only():
    with live_meshcat() as meshcat:
        assert live_meshcat_instance() is meshcat
        assert meshcat.web_url().startswith("http://127.0.0.1:")
        addresses = _listening(meshcat.port())
        assert addresses == ["0100007F"], addresses          # 127.0.0.1, and nothing else
    assert live_meshcat_instance() is None


def test_the_live_view_draws_the_robot_the_points_the_map_and_the_plan():
    scenario = load_scenario(scenario_name="navigate", scenario_text=["simulation_duration: 16"])
    with live_meshcat() as meshcat:
        loop = build_closed_loop(scenario)
        assert "live_view" in [s.get_name() for s in loop.diagram.GetSystems()]
        simulator = make_simulator(scenario, loop)
        assert simulator.get_target_realtime_rate() == 1.0      # paced to be watched
        simulator.set_target_realtime_rate(0.0)                  # (the test need not watch)
        simulator.AdvanceTo(scenario.simulation_duration)        # the scan ends at 13 s
        for path in ("/mssr/robot", "/mssr/driven_path", "/mssr/estimated_path", "/mssr/points",
                     "/mssr/map/occupied", "/mssr/map/free", "/mssr/plan", "/mssr/world"):
            assert meshcat.HasPath(path), path
    # Outside the block nothing is added, and nothing keeps pace with the clock.
    plain = build_closed_loop(scenario)
    assert "live_view" not in [s.get_name() for s in plain.diagram.GetSystems()]
    assert make_simulator(scenario, plain).get_target_realtime_rate() == 0.0

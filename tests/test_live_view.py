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


def test_the_live_view_draws_the_people_walking_where_they_are():
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from mssr_drake.live_view import LiveView

    class Recorder:                  # the Meshcat calls the view makes, for the people's
        def __init__(self):
            self.objects, self.transforms = {}, {}

        def Delete(self, path=""):
            pass

        def SetObject(self, path, shape, rgba=None):
            self.objects[path] = shape

        def SetTransform(self, path, X):
            self.transforms[path] = X.translation()

        def SetLine(self, *args):
            pass

    meshcat = Recorder()
    builder = DiagramBuilder()
    view = builder.AddSystem(LiveView(meshcat, people=(2, 0.25, 1.7)))
    pose = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    people = builder.AddSystem(ConstantVectorSource(np.array([1.0, 2.0, 0.5, 0.0,
                                                              -3.0, 4.0, 0.0, 1.0])))
    builder.Connect(pose.get_output_port(), view.get_pose_input_port())
    builder.Connect(people.get_output_port(), view.GetInputPort("people"))
    Simulator(builder.Build()).AdvanceTo(0.3)
    assert meshcat.objects["/mssr/people/1"].radius() == 0.25
    np.testing.assert_allclose(meshcat.transforms["/mssr/people/0"], [1.0, 2.0, 0.85])
    np.testing.assert_allclose(meshcat.transforms["/mssr/people/1"], [-3.0, 4.0, 0.85])


def test_the_command_prints_the_address_and_refuses_a_bad_port(tmp_path, capsys):
    import socket

    import pytest

    from mssr_drake.cli import main

    with socket.socket() as taken:                    # a port something else listens on
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code = main(["map", "--world", "lab", "--pose", "1,1,0", "--out", str(tmp_path / "a"),
                     "--meshcat-port", str(port), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err == [err[0]] and err[0].startswith(
        f"mssr: error: --meshcat: cannot start Meshcat on 127.0.0.1 port {port}")
    with pytest.raises(SystemExit) as e:
        main(["map", "--world", "lab", "--pose", "1,1,0", "--out", str(tmp_path / "b"),
              "--meshcat-port", "80"])
    assert e.value.code == 2 and "a port from 1024 to 65535, not 80" in capsys.readouterr().err


def test_the_live_view_on_the_hardware_station():
    """On the robot the view draws the estimate (there is no truth), once."""
    from mssr_drake.hw.emulators.robot import EmulatedRobot
    from mssr_drake.hw.station import stop

    text = ["world: arch_corridor", "initial_pose: {x: 0.0, y: 0.0, theta_deg: 90.0}",
            "goal_pose: {x: 0.0, y: 2.0, theta_deg: 90.0}", "ekf: {enabled: true}",
            "scanner: {mode: fixed, fixed_pitch_deg: 0.0, field_of_view_deg: 180.0}",
            "navigation: {enabled: true}"]
    with EmulatedRobot(load_scenario(scenario_text=text)) as robot, live_meshcat() as meshcat:
        ports = "hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in robot.ports().items()) + "}"
        scenario = load_scenario(scenario_text=text + [ports])
        loop = build_closed_loop(scenario, hardware=True)
        view = loop.diagram.GetSubsystemByName("live_view")
        context = view.GetMyContextFromRoot(loop.diagram.CreateDefaultContext())
        assert not view.GetInputPort("pose_estimate").HasValue(context)   # drawn once
        simulator = make_simulator(scenario, loop, realtime=True)
        try:
            simulator.AdvanceTo(1.0)
        finally:
            stop(loop.station)
        assert meshcat.HasPath("/mssr/robot") and meshcat.HasPath("/mssr/world")


def test_the_view_alone_draws_the_world_once_and_the_robot_where_its_pose_says(shipped_world):
    """The LiveView in a diagram of its own, its pose from a source: the world and the
    robot drawn, its driven path growing; what is not connected is not drawn."""
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from mssr_drake.live_view import LiveView

    with live_meshcat() as meshcat:
        builder = DiagramBuilder()
        view = builder.AddSystem(LiveView(meshcat, world=shipped_world("lab"), period=0.1))
        pose = builder.AddSystem(ConstantVectorSource([1.0, 2.0, 0.5]))
        builder.Connect(pose.get_output_port(), view.get_pose_input_port())
        simulator = Simulator(builder.Build())
        simulator.AdvanceTo(0.35)
        assert meshcat.HasPath("/mssr/world") and meshcat.HasPath("/mssr/robot")
        assert meshcat.HasPath("/mssr/driven_path")
        assert len(view._path) >= 3 and np.allclose(view._path[-1], [1.0, 2.0])
        for path in ("/mssr/estimated_path", "/mssr/points", "/mssr/plan"):
            assert not meshcat.HasPath(path), path

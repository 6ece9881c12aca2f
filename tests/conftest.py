"""What every test folder shares: the hypothesis profile, and fixtures of the package's
inputs (the default scenario, the robot's geometry, the shipped worlds).

tests/ mirrors mssr_drake/ (tests/hw/pixy/ tests mssr_drake/hw/pixy/, ...), without
__init__.py files: pytest puts each test file's folder, and this one, on sys.path, so a
test file's basename must be unique in the whole tree (pytest refuses a second one), and
the helpers the folders share live here beside this file (polling.py, primitives.py,
children.py). Fixtures of one folder are in its own conftest.py (tests/hw/,
tests/experiments/)."""

import functools
import os

import pytest
from hypothesis import HealthCheck, settings

# Deterministic property tests: a fixed derandomised profile for CI and here.
settings.register_profile("mssr", derandomize=True, max_examples=200, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "mssr"))


@pytest.fixture
def scenario():
    from mssr_drake.scenario import load_scenario

    return load_scenario()


@pytest.fixture(scope="session")
def robot_geometry():
    """The MSSR's geometry (models/mssr.sdf), read once."""
    from mssr_drake.world import load_robot_geometry

    return load_robot_geometry()


@pytest.fixture(scope="session")
def shipped_world():
    """``shipped_world(name)``: a shipped world (``lab``, ``arch_corridor``, ...), read once a
    session; the tests only read it."""
    from mssr_drake.world import load_world, resolve_world_path

    return functools.cache(lambda name: load_world(resolve_world_path(name)))


@pytest.fixture(autouse=True)
def _every_saved_figure_keeps_the_figure_rules(monkeypatch):
    """Every figure a test's command saves is checked against tests/figure_lint.py's rules
    (its texts: titles, labels, legends) as it is saved."""
    from matplotlib.figure import Figure

    from figure_lint import problems

    save = Figure.savefig

    def checked(fig, *args, **kwargs):
        found = problems(fig)
        assert not found, "a figure breaks the figure rules: " + "; ".join(found)
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", checked)

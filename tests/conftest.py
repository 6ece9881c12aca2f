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

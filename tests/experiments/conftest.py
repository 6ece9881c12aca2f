"""Fixtures of the experiments' tests (tests/experiments/)."""

import pytest


@pytest.fixture(scope="session")
def experiment(tmp_path_factory):
    """``experiment(name)``: runs ``mssr experiment NAME`` once a session (a worker's, under
    xdist) into a fresh folder; (that folder, the command's exit status)."""
    from mssr_drake.cli import main

    done = {}

    def run(name: str):
        if name not in done:
            out = tmp_path_factory.mktemp(name)
            done[name] = out, main(["experiment", name, "--out", str(out)])
        return done[name]

    return run

"""Fixtures of the experiments' tests (tests/experiments/)."""

import pytest


@pytest.fixture(scope="session")
def experiment(tmp_path_factory):
    """``experiment(name, *options)``: runs ``mssr experiment NAME OPTIONS`` once a session (a
    worker's, under xdist) into a fresh folder; (that folder, the command's exit status)."""
    from mssr_drake.cli import main

    done = {}

    def run(name: str, *options: str):
        key = (name, *options)
        if key not in done:
            out = tmp_path_factory.mktemp(name)
            done[key] = out, main(["experiment", name, *options, "--out", str(out)])
        return done[key]

    return run

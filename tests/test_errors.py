"""One error base class: every typed error of the package derives from MssrError, so that
the command (and any caller) catches one type; the command turns it into one line and
exit status 2."""

import importlib
import inspect
import pkgutil

import pytest

import mssr_drake
from mssr_drake.errors import MssrError


def test_every_error_class_of_the_package_derives_from_mssr_error():
    errors = []
    for info in pkgutil.walk_packages(mssr_drake.__path__, "mssr_drake."):
        module = importlib.import_module(info.name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if issubclass(cls, KeyboardInterrupt):   # a stop (SIGTERM as Ctrl-C), no error
                continue
            if issubclass(cls, BaseException) and cls.__module__ == info.name:
                errors.append(cls)
    assert len(errors) >= 12        # scenario, world, map, planning, usage, the devices', ...
    assert [c for c in errors if not issubclass(c, MssrError)] == []


@pytest.mark.parametrize("error", ["ScenarioError", "WorldError", "MapError", "SignalError"])
def test_the_command_prints_any_of_them_in_one_line(error, monkeypatch, capsys):
    from mssr_drake import cli, errors, maps, scenario, world
    from mssr_drake.cli import simulate

    cls = {"ScenarioError": scenario.ScenarioError, "WorldError": world.WorldError,
           "MapError": maps.MapError, "SignalError": errors.SignalError}[error]

    def fail(args):
        raise cls(f"a {error} that names what and where")

    monkeypatch.setattr(simulate, "_cmd_simulate", fail)
    assert cli.main(["simulate", "--out", "/tmp/unused"]) == 2
    err = capsys.readouterr().err
    assert err == f"mssr: error: a {error} that names what and where\n"

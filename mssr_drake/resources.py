"""The files that ship inside the package: the scenarios, the robot's SDF, the worlds.

They are package data (``mssr_drake/models/``; the checkout's top-level ``models/``
is a link to it), found through :mod:`importlib.resources` so that an installed wheel
reads its own copies from any working folder. Drake's parsers take file names, so the
data must lie on a file system, as it does in every wheel install and checkout; a
package imported from a zip archive is refused with one line.
"""

from importlib.resources import files
from pathlib import Path

from mssr_drake.errors import MssrError


class ResourceError(MssrError, RuntimeError):
    """The package's data files cannot be read where it is installed."""


def models_dir() -> Path:
    """The folder of the shipped models: ``mssr.scenarios.yaml``, ``mssr_robot.sdf``,
    ``worlds/*.sdf``."""
    folder = files("mssr_drake") / "models"
    if not isinstance(folder, Path) or not folder.is_dir():
        raise ResourceError(f"the package's models are not a folder on disk ({folder}): "
                            "install mssr-drake from its wheel, not from a zip archive")
    return folder


#: The folder itself, resolved at import: the paths below are plain Paths.
MODELS_DIR = models_dir()
WORLDS_DIR = MODELS_DIR / "worlds"
ROBOT_SDF = MODELS_DIR / "mssr_robot.sdf"
#: The scenario file that ships with the package.
SCENARIOS_FILE = MODELS_DIR / "mssr.scenarios.yaml"

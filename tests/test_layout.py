"""tests/ mirrors the package: each folder of tests stands for a folder of mssr_drake (its
tests beside the modules they test), and, with no __init__.py files, each test file's name
is its own in the whole tree."""

from collections import Counter
from pathlib import Path

TESTS = Path(__file__).resolve().parent
PACKAGE = TESTS.parent / "mssr_drake"
NOT_TESTS = {"data", "__pycache__"}


def _folders():
    return [p for p in TESTS.rglob("*") if p.is_dir()
            and not NOT_TESTS & set(p.relative_to(TESTS).parts)]


def test_every_folder_of_tests_is_a_folder_of_the_package():
    strays = [str(p.relative_to(TESTS)) for p in _folders()
              if not (PACKAGE / p.relative_to(TESTS) / "__init__.py").is_file()]
    assert not strays, f"tests/ folders with no mssr_drake/ package of the same path: {strays}"


def test_test_files_are_named_once_and_no_folder_is_a_package():
    files = [p for p in TESTS.rglob("test_*.py") if "__pycache__" not in p.parts]
    twice = [name for name, n in Counter(p.name for p in files).items() if n > 1]
    assert not twice, f"test files of the same name (rename one): {twice}"
    assert not list(TESTS.rglob("__init__.py")), "tests/ has no __init__.py (see conftest.py)"

"""The package's layers: no import runs up them, none runs between the diagram's two halves,
and there is no import cycle.

Every ``import`` and ``from … import`` of every module is read with ``ast`` — the ones
inside functions too (an import put off to call time is still a dependency) — and
resolved to the module it names (``from mssr_drake.hw import pixy`` is
``mssr_drake.hw.pixy``). The allowed direction is the table below, downward only: a
module may import from its own layer and from those below it. The package docstring
draws the same table (checked here too), so that the documentation cannot drift from
the rule.
"""

import ast
import fnmatch
import re
from pathlib import Path

import pytest

import mssr_drake

PACKAGE = Path(mssr_drake.__file__).resolve().parent

#: The layers, from the bottom. A module belongs to the first layer one of whose
#: patterns (relative to ``mssr_drake``) it matches; it may import from its own layer and
#: from those below it, never from one above.
LAYERS = [
    ("foundation", ["errors", "numeric", "copying", "results", "resources", "progress",
                    "inputs"]),
    ("models", ["scenario", "scenario.*", "messages", "kinematics", "lms", "raycast",
                "raycast_grid", "world", "maps", "map_world", "plotting", "viz",
                "grid_search", "rosbag"]),
    ("systems", ["systems", "systems.*"]),
    ("hardware", ["hw", "hw.*"]),
    ("diagram", ["diagram", "live_view", "diagram_svg", "compiled", "realtime"]),
    ("analysis", ["analysis", "analysis.*"]),
    ("applications", ["experiments", "experiments.*"]),
    ("command line", ["cli", "cli.*", ""]),  # "": the package itself (its API)
]
#: Imports forbidden even where the layers allow them: (importer pattern, imported
#: pattern, why).
FORBIDDEN = [
    ("systems.station*", "systems.navigation*",
     "the simulated station never sees the navigation: the halves meet at the ports"),
    ("systems.navigation*", "systems.station*",
     "the navigation runs on any station: it reads ports, not the simulated one's parts"),
    ("hw*", "systems.navigation*",
     "the hardware station is the simulated one's twin: only the diagram wires it to "
     "the navigation"),
]


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE).with_suffix("")
    parts = [p for p in rel.parts if p != "__init__"]
    return ".".join(parts)


def all_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports_of(name: str, path: Path, modules: dict) -> set[str]:
    """The package modules that ``name`` imports (relative names), anywhere in it."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                base = base[:len(base) - node.level + 1]
                source = ".".join(["mssr_drake", *base] + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            # `from pkg import sub` names the submodule where there is one
            targets = [f"{source}.{a.name}" if _relative(f"{source}.{a.name}") in modules
                       else source for a in node.names]
        else:
            continue
        for target in targets:
            relative = _relative(target)
            if relative is None:
                continue                                          # not the package's
            while relative and relative not in modules:           # a name inside a module
                relative = relative.rpartition(".")[0]
            if relative != name:
                found.add(relative)
    return found


def _relative(full: str) -> str | None:
    """``mssr_drake.a.b`` -> ``a.b`` (``mssr_drake`` -> ""); None outside the package."""
    if full == "mssr_drake":
        return ""
    return full[len("mssr_drake."):] if full.startswith("mssr_drake.") else None


def layer_of(name: str) -> int:
    for index, (_, patterns) in enumerate(LAYERS):
        if any(fnmatch.fnmatchcase(name, p) for p in patterns):
            return index
    raise AssertionError(f"mssr_drake.{name} is in no layer: add it to LAYERS (and to the "
                         "package docstring)")


@pytest.fixture(scope="module")
def graph():
    modules = all_modules()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def test_every_module_has_a_layer(graph):
    for name in graph:
        layer_of(name)


def test_no_import_runs_up_the_layers(graph):
    upward = []
    for name, targets in sorted(graph.items()):
        for target in sorted(targets):
            if layer_of(target) > layer_of(name):
                upward.append(f"mssr_drake.{name} ({LAYERS[layer_of(name)][0]}) imports "
                              f"mssr_drake.{target} ({LAYERS[layer_of(target)][0]})")
    assert not upward, "imports that run up the layers:\n" + "\n".join(upward)


def test_no_import_between_the_halves(graph):
    crossing = []
    for name, targets in sorted(graph.items()):
        for target in sorted(targets):
            for importer, imported, why in FORBIDDEN:
                if fnmatch.fnmatchcase(name, importer) and fnmatch.fnmatchcase(target, imported):
                    crossing.append(f"mssr_drake.{name} imports mssr_drake.{target}: {why}")
    assert not crossing, "\n".join(crossing)


def test_no_import_cycle(graph):
    state, stack, cycles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for target in sorted(graph[node]):
            if state.get(target) == "open":
                cycles.append(" -> ".join(stack[stack.index(target):] + [target]))
            elif target not in state:
                visit(target)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_a_stages_math_declares_no_system(graph):
    """``<stage>_math`` modules are plain functions: no LeafSystem, no Drake framework."""
    offenders = []
    for name, path in all_modules().items():
        if not name.endswith("_math"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            module = node.module if isinstance(node, ast.ImportFrom) else None
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if any((m or "").startswith("pydrake.systems") for m in [module, *names]):
                offenders.append(name)
    assert not offenders, offenders


def test_the_package_docstring_draws_the_same_layers():
    """The rule written down for readers is the rule tested: each layer's line in the
    package docstring (``k  name  patterns``) names the patterns of LAYERS."""
    doc = mssr_drake.__doc__
    for index, (layer, patterns) in enumerate(LAYERS):
        # the layer's line, and the lines that carry on its list (a trailing comma)
        match = re.search(rf"^\s*{index}\s+{re.escape(layer)}\s+((?:.*,\n)*.*)$", doc, re.M)
        assert match, f"the package docstring has no line for layer {index} ({layer})"
        listed = {p.strip() for p in re.split(r",\s*", match.group(1).split("(")[0]) if p.strip()}
        expected = {p for p in patterns if p}
        assert listed == expected, f"layer {index} ({layer}): the docstring lists {listed}"


def test_the_resolver_sees_what_it_must():
    """The walk itself: a lazy import inside a function, ``from pkg import module`` and a
    name imported from a module all count."""
    modules = all_modules()
    diagram = imports_of("diagram", modules["diagram"], modules)
    assert "hw.station" in diagram                      # imported inside MakeStation
    assert "systems.navigation.builder" in diagram
    ekf = imports_of("systems.navigation.ekf", modules["systems.navigation.ekf"], modules)
    assert "systems.navigation.ekf_math" in ekf          # from ...navigation import ekf_math
    assert "messages" in ekf

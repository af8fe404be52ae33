"""The package's shape: every stage imports only the stages before it, the physics core imports
neither MuJoCo nor MCAP, and no two modules of a stage import each other in a circle.

There is no cap on the length of modules or functions any more: the 600- and 80-line caps cut
rooms in the wrong places (the twin's spring drive became module functions taking ``self``,
private state was shared across modules to stay under them, a ten-argument helper existed only
for the count). Size is a matter for review, cohesion first; what is checked here is what a
review cannot see at a glance: the direction of every import and the absence of circles.

The order is the pipeline (README "Layout"): errors and lie (the kit every stage uses) -> spec
-> model -> control -> sim -> record -> loop -> batch -> analysis -> viz -> commands -> cli.
Imports are read with ``ast`` from the source, function-level imports included, so a lazy
import cannot hide a backward edge.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "twin"
ORDER = ["_lazy", "_version", "errors", "interrupt", "lie", "spec", "model", "control", "sim",
         "record", "loop", "batch", "analysis", "viz", "commands", "cli", "__main__"]
#: The top-level package re-exports the cheap stages only.
TOP_LEVEL_REACHES = "model"
#: Third-party packages a stage must not need: the physics and the planner are pure numpy/scipy.
FORBIDDEN = {"spec": ("mujoco", "mcap", "matplotlib"), "model": ("mujoco", "mcap", "matplotlib"),
             "control": ("mujoco", "mcap", "matplotlib"), "sim": ("mcap", "matplotlib"),
             "record": ("matplotlib",), "loop": ("matplotlib",), "analysis": ("matplotlib",),
             "batch": ("matplotlib",)}


def modules():
    return sorted(p for p in PACKAGE.rglob("*.py"))


def stage_of(rel: Path) -> str:
    """The stage of a module given by its path relative to the package."""
    name = rel.parts[0].removesuffix(".py")
    return "__init__" if name == "__init__" else name


def rank(stage: str) -> int:
    return ORDER.index(TOP_LEVEL_REACHES if stage == "__init__" else stage)


def imports(rel: Path, src: str):
    """``(line, dotted name)`` of every import in ``src`` (relative ones resolved)."""
    package = ".".join(("twin",) + rel.with_suffix("").parts[:-1])
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                names = [".".join(base + ([node.module] if node.module else []))]
            else:
                names = [node.module]
        else:
            continue
        for name in names:
            yield node.lineno, name


def violations(rel: Path, src: str) -> list[str]:
    """Backward imports (a later stage) and forbidden third-party imports of one module."""
    here = stage_of(rel)
    out = []
    for line, name in imports(rel, src):
        parts = name.split(".")
        if parts[0] == "twin" and len(parts) > 1 and rank(parts[1]) > rank(here):
            out.append(f"{rel}:{line} imports a later stage: {name}")
        elif parts[0] in FORBIDDEN.get(here, ()):
            out.append(f"{rel}:{line} ({here}) imports {name}")
    return out


def test_every_stage_is_known():
    assert {stage_of(p.relative_to(PACKAGE)) for p in modules()} <= set(ORDER) | {"__init__"}


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_run_down_the_pipeline(path):
    assert not violations(path.relative_to(PACKAGE), path.read_text())


def test_the_check_catches_a_backward_import():
    # the rule can fail: a model module that imports the simulator, a lazy import included
    assert violations(Path("model/probe.py"), "from twin.sim import Twin\n")
    assert violations(Path("control/probe.py"), "def f():\n    import twin.loop.validate\n")
    assert violations(Path("model/probe.py"), "import mujoco\n")
    assert not violations(Path("loop/probe.py"), "from twin.record import Recorder\n")


def module_graph(stage: str) -> dict[str, set[str]]:
    """``{module: modules of the same stage it imports}`` for the modules of ``stage`` (every
    import: top-level, function-level and ``TYPE_CHECKING`` ones; a package's ``__init__``
    is left out, it re-exports)."""
    root = PACKAGE / stage
    names = {p.stem for p in root.glob("*.py") if p.stem != "__init__"}
    graph = {}
    for name in names:
        rel = (root / f"{name}.py").relative_to(PACKAGE)
        graph[name] = set()
        for _, dotted in imports(rel, (root / f"{name}.py").read_text()):
            parts = dotted.split(".")
            if parts[:2] == ["twin", stage] and len(parts) > 2 and parts[2] in names:
                graph[name].add(parts[2])
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every import circle of ``graph`` (one path per circle found by depth-first search)."""
    out, state = [], {}

    def visit(node, path):
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                out.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return out


@pytest.mark.parametrize("stage", sorted(p.name for p in PACKAGE.iterdir() if p.is_dir()
                                            and (p / "__init__.py").exists()))
def test_no_import_circle_inside_a_stage(stage):
    # a circle (even a lazy or TYPE_CHECKING one) means two modules are one room split in two
    assert not cycles(module_graph(stage))


def test_the_circle_check_catches_a_circle():
    assert cycles({"build": {"host"}, "host": {"build"}, "rest": set()}) == [
        ["build", "host", "build"]]
    assert not cycles({"twin": {"springs", "build"}, "springs": {"build"}, "build": set()})


def defines_getattr(src: str) -> bool:
    """Whether a module's source defines a module-level ``__getattr__`` (``def`` or ``=``)."""
    tree = ast.parse(src)
    defined = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    defined |= {t.id for n in tree.body if isinstance(n, ast.Assign)
                for e in n.targets for t in ast.walk(e) if isinstance(t, ast.Name)}
    return "__getattr__" in defined


def lazy_packages() -> list[str]:
    """The packages whose ``__init__`` defines a module ``__getattr__`` (PEP 562); a module
    that is not a package's ``__init__`` must not."""
    out = []
    for path in modules():
        if defines_getattr(path.read_text()):
            assert path.name == "__init__.py", f"{path}: only a package exports lazily"
            out.append(".".join(path.parent.relative_to(PACKAGE.parent).parts))
    return out


def test_lazy_exports_are_tables_of_the_objects_an_eager_import_gives():
    # the old control/__init__ resolved names on attribute access, so that `from twin.control
    # import solve` could be the module or the function; a lazy export (twin._lazy) is a table
    # of names and defining modules, none of them a submodule's name, each resolving to the
    # very object its module defines, and none reaching past the package's stage
    import importlib
    import pkgutil

    packages = lazy_packages()
    assert {"twin", "twin.model", "twin.record", "twin.spec"} <= set(packages)
    for name in packages:
        package = importlib.import_module(name)
        table = package._EXPORTS
        submodules = {m.name for m in pkgutil.iter_modules(package.__path__)}
        assert not set(table) & submodules, name
        here = stage_of(Path(*name.split(".")[1:], "__init__.py")) if "." in name else "__init__"
        for attr, module in table.items():
            assert getattr(package, attr) is getattr(importlib.import_module(module), attr)
            assert rank(module.split(".")[1]) <= rank(here), (name, attr, module)
        assert set(package.__all__) >= set(table) and len(set(package.__all__)) == len(
            package.__all__), name
        assert set(package.__all__) <= set(dir(package)), name
        with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
            package.no_such_name  # noqa: B018


def test_the_lazy_check_sees_a_module_getattr():
    # the guard can fail: both spellings of a module __getattr__ are seen, a local one is not
    assert defines_getattr("def __getattr__(name):\n    raise AttributeError(name)\n")
    assert defines_getattr("__getattr__, __dir__ = exports('p', {}, globals())\n")
    assert not defines_getattr("def f():\n    def __getattr__(name):\n        pass\n")

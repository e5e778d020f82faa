"""The shape of the code: no import cycle between the project's modules, no overlong function, and one set
of environment options shared by the commands (read from their --help).
"""

from __future__ import annotations

import ast
import dataclasses
import re
from pathlib import Path

from helpers import help_options, help_text

from hand_fit_env.settings import EnvSettings

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hand_fit_env", "optimizers")
MAX_FUNCTION_LINES = 80
ENV_GROUP = "environment (as gym.make('HandFit-v0', ...) takes it)"
#: EnvSettings fields that are no environment option: the sequence is track's own option, the render mode none
NOT_OPTIONS = ("sequence", "render_mode")
#: EnvSettings fields whose option is not "--" + the field's name with dashes
OPTION_OF_FIELD = {"model_path": "--model", "camera": "--scale"}


def project_modules(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, tuple[Path, bool]]:
    """Every module of ``packages`` under ``root``: dotted name -> (file, whether it is a package's ``__init__``)."""
    modules = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            is_package = parts[-1] == "__init__"
            modules[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return modules


def imported_names(tree: ast.AST, module: str, is_package: bool, modules) -> list[tuple[str, int]]:
    """``(dotted name, line)`` of everything ``tree`` imports, anywhere in the file (functions too), with
    relative imports resolved; ``from a.b import c`` names ``a.b.c`` where that is a module, else ``a.b``."""
    package = module if is_package else module.rpartition(".")[0]
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module
            for alias in node.names:
                name = f"{base}.{alias.name}"
                names.append((name if name in modules else base, node.lineno))
    return names


def import_graph(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, dict[str, str]]:
    """module -> {imported project module: "file:line" of the first import of it}.

    Importing ``a.b.c`` runs ``a/__init__`` and ``a/b/__init__`` first, so an import is an edge to the module
    it names and to each package above it; left out are the edges from a module to its own ancestor packages
    (Python has imported those before the module runs) and to itself."""
    modules = project_modules(root, packages)
    graph: dict[str, dict[str, str]] = {name: {} for name in modules}
    for module, (path, is_package) in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        for name, line in imported_names(tree, module, is_package, modules):
            parts = name.split(".")
            while parts and ".".join(parts) not in modules:  # the most specific project module it names
                parts.pop()
            for depth in range(len(parts), 0, -1):  # that module, then the packages above it
                target = ".".join(parts[:depth])
                if target != module and not (module + ".").startswith(target + "."):
                    graph[module].setdefault(target, f"{path.relative_to(root)}:{line}")
    return graph


def strongly_connected(graph: dict[str, dict[str, str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of ``graph``."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in graph[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return components


def cycle_in(graph: dict[str, dict[str, str]], component: list[str]) -> list[str]:
    """One cycle through ``component``'s first module, as ``[a, b, ..., a]`` (breadth first: a shortest one)."""
    start, members = component[0], set(component)
    paths = {start: [start]}
    queue = [start]
    while queue:
        node = queue.pop(0)
        for target in sorted(graph[node]):
            if target == start:
                return paths[node] + [start]
            if target in members and target not in paths:
                paths[target] = paths[node] + [target]
                queue.append(target)
    raise AssertionError(f"no cycle through {start}")  # a component of more than one module always has one


# ------------------------------------------------------------------------------------------------- imports
def import_cycles(graph: dict[str, dict[str, str]]) -> list[str]:
    """Each cycle of ``graph`` as ``"a -> b -> a (a imports b at file:line, ...)"``; ``[]`` where there is none."""
    cycles = []
    for component in strongly_connected(graph):
        if len(component) > 1 or component[0] in graph[component[0]]:
            cycle = cycle_in(graph, component)
            where = ", ".join(f"{a} imports {b} at {graph[a][b]}" for a, b in zip(cycle[:-1], cycle[1:], strict=True))
            cycles.append(f"{' -> '.join(cycle)} ({where})")
    return cycles


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert len(graph) > 20 and "hand_fit_env.render.raycast_kernels" in graph["hand_fit_env.render.raycast"]
    cycles = import_cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_cycle_check_sees_a_cycle_through_package_init_files(tmp_path):
    """The shape of the cycle the two packages once had: no module imports another module back, but ``a``'s
    ``__init__`` imports ``a.calibration``, which imports ``b.methods``; importing that runs ``b/__init__``,
    which imports ``b.cma``, which imports ``a.checks`` and so runs ``a/__init__`` again."""
    files = {"a/__init__.py": "from a.calibration import calibrate\n", "a/checks.py": "",
             "a/calibration.py": "import b.methods\n", "b/__init__.py": "from b.cma import CMA\n",
             "b/methods.py": "", "b/cma.py": "from a.checks import integer\n"}
    for name, source in files.items():
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text(source)
    graph = import_graph(tmp_path, ("a", "b"))
    assert graph["a.calibration"] == {"b.methods": "a/calibration.py:1", "b": "a/calibration.py:1"}
    assert graph["b.cma"] == {"a.checks": "b/cma.py:1", "a": "b/cma.py:1"}
    (cycle,) = import_cycles(graph)
    assert cycle.startswith("a -> a.calibration -> b -> b.cma -> a ("), cycle
    (tmp_path / "b/cma.py").write_text("")  # the package edge gone: no cycle
    assert import_cycles(import_graph(tmp_path, ("a", "b"))) == []


def test_the_search_package_imports_nothing_of_the_environment():
    """optimizers stands alone: none of its modules imports hand_fit_env, gymnasium, mujoco or cv2 (the optional
    libraries of the baselines are imported where they are used)."""
    outside = ("hand_fit_env", "gymnasium", "mujoco", "cv2")
    found = []
    for module, (path, is_package) in project_modules().items():
        if module.split(".")[0] == "optimizers":
            names = imported_names(ast.parse(path.read_text()), module, is_package, {})
            found += [f"{module} imports {name} at line {line}" for name, line in names
                      if name.split(".")[0] in outside]
    assert not found, found


def test_the_import_graph_reads_imports_as_python_does():
    """The resolution the cycle check stands on: relative imports, submodules named by ``from``, ancestors."""
    modules = {name: None for name in ("a", "a.b", "a.b.c", "a.b.d")}
    source = "import a.b.c\nfrom a.b import c, X\nfrom . import d\nfrom .. import b\ndef f():\n    from .d import Y\n"
    names = imported_names(ast.parse(source), "a.b.c", False, modules)
    assert names == [("a.b.c", 1), ("a.b.c", 2), ("a.b", 2), ("a.b.d", 3), ("a.b", 4), ("a.b.d", 6)]
    assert imported_names(ast.parse("from . import c\n"), "a.b", True, modules) == [("a.b.c", 1)]
    graph = import_graph()
    assert "hand_fit_env.render" not in graph["hand_fit_env.render.raycast"]  # its own package: no edge
    assert graph["hand_fit_env.cli.options"].keys() >= {"hand_fit_env.render", "hand_fit_env.settings"}


# ---------------------------------------------------------------------------------------- function lengths
def test_no_function_is_longer_than_80_lines():
    too_long, seen = [], 0
    for path in sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        stack = [(node, "") for node in ast.iter_child_nodes(tree)]
        while stack:
            node, prefix = stack.pop()
            name = prefix
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}{node.name}"
                if not isinstance(node, ast.ClassDef):
                    seen += 1
                    length = node.end_lineno - node.lineno + 1
                    if length > MAX_FUNCTION_LINES:
                        too_long.append(f"{path.relative_to(ROOT)}:{name}:{length}")
                name += "."
            stack += [(child, name) for child in ast.iter_child_nodes(node)]
    assert seen > 100
    assert not too_long, f"functions longer than {MAX_FUNCTION_LINES} lines:\n" + "\n".join(sorted(too_long))


# ------------------------------------------------------------------------------ the commands' environment
def env_options(capsys, command: str) -> set[str]:
    return {o.long_name for o in help_options(help_text(capsys, [command])) if o.group == ENV_GROUP}


def all_options(capsys, command: str) -> set[str]:
    return {o.long_name for o in help_options(help_text(capsys, [command]))}


def test_environment_options_are_the_env_settings_fields(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    fields = [f.name for f in dataclasses.fields(EnvSettings) if f.name not in NOT_OPTIONS]
    assert set(OPTION_OF_FIELD) <= set(fields)
    expected = {OPTION_OF_FIELD.get(name, "--" + name.replace("_", "-")) for name in fields}
    track = env_options(capsys, "track")
    assert track == expected, (sorted(track - expected), sorted(expected - track))
    assert all(re.fullmatch(r"--[a-z][a-z0-9-]*", option) for option in track)


def test_bench_takes_every_environment_option_of_track_and_demo_a_subset_of_track(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    track = env_options(capsys, "track")
    assert len(track) >= 15
    bench = env_options(capsys, "bench")
    assert track <= bench, sorted(track - bench)
    demo, track_all = all_options(capsys, "demo"), all_options(capsys, "track")
    assert len(demo) >= 5 and demo <= track_all, sorted(demo - track_all)

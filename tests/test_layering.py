"""The layers: ``pipeline`` (curation, metrics) never imports ``models`` (torch); ``models`` and ``stages`` sit above.

Checked on the source (an AST walk of every file under pipeline/: ``import``/``from`` anywhere, and module names
handed to ``importlib.import_module`` or kept in command tables), and at run time (building the curation parser
loads no ``models`` module). The console script still offers every command: it is ``models.cli:run_aotdepth``,
which adds the model commands to pipeline's. Test-only packages (``webdataset``) stay out of the runtime code
and the runtime dependencies.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# package -> the optional extras that list it: readers and checkers the tests (and benches) use, never the runtime
TEST_ONLY_PACKAGES = {
    "webdataset": ("test", "bench"),   # proves the shards are WebDataset's
    "mlcroissant": ("test",),          # validates the Croissant metadata the shard stage writes
    "datasets": ("test",),             # loads the shards folder through its dataset card
    "playwright": ("test",),           # drives chromium over the review page
}


def _docstrings(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def imports_of(path: Path, package: str, root: Path = ROOT) -> list[str]:
    """``file:line: what`` for every place ``path`` imports ``package`` (statically or by a module-name string)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    rel = path.relative_to(root).as_posix()
    skip = _docstrings(tree)
    name_re = re.compile(rf"{re.escape(package)}(\.[A-Za-z_]\w*)*")
    found = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module or ""]
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip
              and name_re.fullmatch(node.value)):
            # a module name kept as a string (importlib.import_module, a command table): only real modules count
            parts = node.value.split(".")
            target = root.joinpath(*parts)
            if target.with_suffix(".py").is_file() or (target / "__init__.py").is_file():
                names = [node.value]
        found += [f"{rel}:{node.lineno}: {n}" for n in names if n == package or n.startswith(package + ".")]
    return found


def python_files(folder: str, root: Path = ROOT) -> list[Path]:
    return sorted((root / folder).rglob("*.py"))


def test_pipeline_never_imports_models():
    files = python_files("pipeline")
    assert len(files) > 40
    found = [hit for f in files for hit in imports_of(f, "models")]
    assert not found, "pipeline/ imports models/ (the layers go models -> pipeline):\n" + "\n".join(found)


def test_the_checker_sees_every_kind_of_import(tmp_path):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "__init__.py").write_text("")
    (tmp_path / "models" / "cli.py").write_text("")
    src = tmp_path / "bad.py"
    src.write_text('"""models.cli is named in a docstring, which is fine."""\nimport importlib\n'
                   "def f():\n    from models import cli\n    import models.cli as c\n"
                   "TABLE = {'x': 'models.cli', 'y': 'models.yaml', 'z': 'models'}\n"
                   "importlib.import_module('models.cli')\n")
    assert imports_of(src, "models", tmp_path) == [
        "bad.py:4: models", "bad.py:5: models.cli", "bad.py:6: models.cli", "bad.py:6: models", "bad.py:7: models.cli"]


def test_building_the_curation_parser_loads_no_model_code():
    code = ("import sys\nfrom pipeline import cli\ncli.build_parser()\n"
            "print(sorted(m for m in sys.modules if m == 'models' or m.startswith(('models.', 'torch'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_the_console_script_offers_every_command(capsys):
    from models.cli import MODEL_COMMANDS, run_aotdepth
    from pipeline.cli import COMMANDS

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["scripts"]
    assert scripts["aotdepth"] == "models.cli:run_aotdepth"
    with pytest.raises(SystemExit) as exit_:
        run_aotdepth(["--help"])
    assert exit_.value.code == 0
    shown = capsys.readouterr().out
    names = [*COMMANDS, *MODEL_COMMANDS]
    assert "model-info" in names and "evaluate" in names and not set(COMMANDS) & set(MODEL_COMMANDS)
    for name in names:
        assert re.search(rf"^\s+{re.escape(name)}\b", shown, re.M), f"aotdepth --help does not list {name}"
    # a model command reaches its module through the script, and fails cleanly on bad input
    assert run_aotdepth(["model-info", "--variant", "no_such_variant", "--params", str(ROOT / "params.yaml")]) == 2
    assert "unknown variant 'no_such_variant'" in capsys.readouterr().err


@pytest.mark.parametrize("package", sorted(TEST_ONLY_PACKAGES))
def test_test_only_packages_stay_out_of_the_runtime(package):
    found = [hit for folder in ("pipeline", "models", "stages") for f in python_files(folder)
             for hit in imports_of(f, package)]
    assert not found, f"{package} is a test/bench dependency, but runtime code imports it:\n" + "\n".join(found)
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    names = lambda reqs: {re.split(r"[\s<>=!~\[;]", r, maxsplit=1)[0].lower() for r in reqs}  # noqa: E731
    assert package not in names(project["dependencies"])
    for extra in TEST_ONLY_PACKAGES[package]:
        assert package in names(project["optional-dependencies"][extra])


def _lock() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep, f"requirements.lock: {line!r} is not an exact `name==version` pin"
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def test_the_lock_pins_every_declared_dependency():
    # `make test` on a fresh clone installs requirements.lock only (then the project with --no-deps): every runtime,
    # test and bench dependency of pyproject.toml must be pinned there, at a version its range accepts
    from packaging.requirements import Requirement

    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    declared = list(project["dependencies"]) + [r for reqs in project["optional-dependencies"].values() for r in reqs]
    pins = _lock()
    problems = []
    for text in declared:
        req = Requirement(text)
        name = re.sub(r"[-_.]+", "-", req.name).lower()
        if name not in pins:
            problems.append(f"{req.name}: not in requirements.lock")
        elif not req.specifier.contains(pins[name], prereleases=True):
            problems.append(f"{req.name}: requirements.lock pins {pins[name]}, outside {req.specifier}")
    assert not problems, "pyproject.toml and requirements.lock disagree:\n" + "\n".join(problems)


# The floors, lowest first: a module may import its own floor (sideways) or any floor below, never one above.
# A unit is a top-level module or a subpackage (``pipeline.metrics`` holds every module under pipeline/metrics/).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("pipeline", "pipeline.core", "pipeline.depthbins"),
    ("pipeline.aot",),
    ("pipeline.sources", "pipeline.shards", "pipeline.interpolation", "pipeline.predictions"),
    ("pipeline.curation",),
    ("pipeline.metrics", "pipeline.review", "pipeline.export"),
    ("pipeline.reporting",),
    ("pipeline.cli",),
    # models: the building blocks, then what combines them; inference (predict) sits below the training engine,
    # whose validation runs it
    ("models", "models.device", "models.network", "models.depth", "models.assign", "models.decode", "models.nms",
     "models.checkpoint", "models.data"),
    ("models.yolox_loss", "models.build", "models.info"),
    ("models.predict",),
    ("models.engine",),
    ("models.train", "models.runtime", "models.crossfit"),
    ("models.cli", "models.predict_cli"),
    ("stages",),
)
# Imports that run back up, each with why it is tolerated: none today, and the test keeps it so.
KNOWN_BACK_ARROWS: set[tuple[str, str]] = set()


def project_modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module under pipeline/, models/, stages/ by dotted name (a package by its ``__init__.py``)."""
    out = {}
    for top in ("pipeline", "models", "stages"):
        for path in python_files(top, root):
            parts = list(path.relative_to(root).with_suffix("").parts)
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """module -> the project modules it imports (anywhere in the file, by ``import``, ``from`` or a module-name
    string); ``from pipeline import depthbins`` imports the module ``pipeline.depthbins``."""
    modules = project_modules(root)
    graph = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        wanted: set[str] = set()
        skip = _docstrings(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                wanted |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([node.module] if node.module else []))
                # ``from a import b`` imports the module a.b where there is one, else the name b of module a
                wanted |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names}
            elif isinstance(node, ast.Constant) and node.value in modules and id(node) not in skip:
                wanted.add(node.value)   # a module kept by name (importlib.import_module, a command table)
        found = set()
        for target in wanted:
            while target and target not in modules:   # a name imported from a module -> that module
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
        graph[name] = found
    return graph


def unit_of(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] != "stages" else "stages"


def floor_of(module: str) -> int:
    unit = unit_of(module)
    for floor, units in enumerate(LAYERS):
        if unit in units:
            return floor
    raise AssertionError(f"{module}: its unit {unit} is on no floor of tests/test_layering.py LAYERS; place it")


def back_arrows(graph: dict[str, set[str]]) -> set[tuple[str, str]]:
    return {(a, b) for a, targets in graph.items() for b in targets if floor_of(b) > floor_of(a)}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One import loop per strongly connected component of more than one module (Tarjan's algorithm)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_runs_back_up_a_floor():
    graph = import_graph()
    assert len(graph) > 100
    arrows = back_arrows(graph)
    new = sorted(arrows - KNOWN_BACK_ARROWS)
    assert not new, "imports that run up a floor (tests/test_layering.py LAYERS):\n" + "\n".join(
        f"{a} (floor {floor_of(a)}) -> {b} (floor {floor_of(b)})" for a, b in new)
    assert not KNOWN_BACK_ARROWS - arrows, f"gone, drop from KNOWN_BACK_ARROWS: {sorted(KNOWN_BACK_ARROWS - arrows)}"


def test_no_import_forms_a_loop():
    loops = cycles(import_graph())
    assert not loops, "modules that import each other, directly or round a loop:\n" + "\n".join(map(str, loops))


def test_the_floor_checks_see_a_back_arrow_and_a_loop(tmp_path):
    files = {"pipeline/__init__.py": "", "pipeline/core/errors.py": "from pipeline.curation import rules\n",
             "pipeline/curation/__init__.py": "", "pipeline/curation/rules.py": "from . import split\n",
             "pipeline/curation/split.py": "def f():\n    from pipeline.curation.rules import x\n",
             "models/__init__.py": "", "stages/__init__.py": ""}
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    graph = import_graph(tmp_path)
    assert back_arrows(graph) == {("pipeline.core.errors", "pipeline.curation.rules")}
    assert cycles(graph) == [["pipeline.curation.rules", "pipeline.curation.split"]]


# ---------------------------------------------------------------- names come from where they are defined

def _module_file(module: str, root: Path = ROOT) -> Path | None:
    path = root.joinpath(*module.split("."))
    if path.with_suffix(".py").is_file():
        return path.with_suffix(".py")
    return path / "__init__.py" if (path / "__init__.py").is_file() else None


def defined_names(path: Path) -> set[str]:
    """The names a module binds itself at its top level (functions, classes, assignments), not those it imports."""
    names, todo = set(), list(ast.parse(path.read_text(encoding="utf-8")).body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names |= {n.id for n in ast.walk(target) if isinstance(n, ast.Name)}
        elif isinstance(node, (ast.If, ast.Try, ast.With)):   # a top-level block still binds module names
            todo += [*node.body, *getattr(node, "orelse", []), *getattr(node, "finalbody", []),
                     *(h for handler in getattr(node, "handlers", []) for h in handler.body)]
    return names


def imports_of_names_not_defined(path: Path, root: Path = ROOT) -> list[str]:
    """``file:line: from M import N`` where project module M only hands N on (a package's ``__init__`` face may)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not (isinstance(node, ast.ImportFrom) and node.module and not node.level
                and node.module.split(".")[0] in ("pipeline", "models", "stages", "tests", "bench")):
            continue
        source = _module_file(node.module, root)
        if source is None or source.name == "__init__.py":
            continue
        defined = defined_names(source)
        found += [f"{path.relative_to(root).as_posix()}:{node.lineno}: from {node.module} import {a.name}"
                  for a in node.names if a.name != "*" and a.name not in defined
                  and _module_file(f"{node.module}.{a.name}", root) is None]
    return found


def test_every_name_is_imported_from_the_module_that_defines_it():
    files = [f for folder in ("pipeline", "models", "stages", "tests", "bench") for f in python_files(folder)]
    found = [hit for f in files for hit in imports_of_names_not_defined(f)]
    assert not found, "import these names from the module that defines them:\n" + "\n".join(found)


def test_the_definition_check_sees_a_name_handed_on(tmp_path):
    (tmp_path / "pipeline").mkdir()
    (tmp_path / "pipeline" / "a.py").write_text("from pipeline.b import X\nY = 1\ndef f():\n    pass\n")
    (tmp_path / "pipeline" / "b.py").write_text("X = 2\n")
    user = tmp_path / "user.py"
    user.write_text("from pipeline.a import X, Y, f\nfrom pipeline.b import X\n")
    assert imports_of_names_not_defined(user, tmp_path) == ["user.py:1: from pipeline.a import X"]

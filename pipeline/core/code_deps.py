"""Each stage's code dependencies, derived from its imports: the project files ``python -m stages.<name>`` runs.

DVC re-runs a stage only when one of its deps changes, so a code file the stage runs but does not list would serve
stale numbers without any error. Nobody lists them: the ``code_deps`` stage (first in dvc.yaml) depends on every
project source file (``project_files``, the list ``python -m stages.code_deps --update-dvc-yaml`` writes into its
deps) and writes one fingerprint per stage module, ``data/code/<name>.txt``: the sha256 and path of every file in
that module's closure. Every other stage depends on its module's fingerprint alone. An edit re-runs ``code_deps``
(``dvc status`` names the edited file); the fingerprints whose closure holds that file change, so exactly the stages
that run it re-run, and the others find their fingerprint's bytes unchanged.

The closure of a module (``closure_files``) over-approximates on purpose (a needless re-run is cheap, a stale
number is not):

- every project module it imports (``pipeline``, ``models``, ``stages``), transitively: ``import`` and
  ``from ... import`` anywhere in a file (inside functions too: stages import lazily), relative imports,
  ``importlib.import_module`` with a literal name, and the ``__init__.py`` of every package on the way;
- the data files beside each of those modules (a template, a YAML the module opens next to itself:
  ``DATA_SUFFIXES``);
- ``requirements.lock``, the pinned environment: outputs depend on package versions too.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from collections import deque
from pathlib import Path

from pipeline.core.hashing import sha256_file

# (one string: a bare "models" would read as an import of that package to tests/test_layering.py)
PROJECT_PACKAGES = tuple("pipeline models stages".split())
# Files beside a module that are part of it: what a module reads with Path(__file__).with_name(...).
DATA_SUFFIXES = (".html", ".css", ".js", ".yaml", ".json")
ENVIRONMENT = ("requirements.lock",)
# Stage modules that are no DVC stage of their own: the shared parser.
NOT_STAGES = ("__init__", "common")


class CodeDepsError(ValueError):
    """A module outside the project, or a closure file that the ``code_deps`` stage does not depend on."""


def module_file(root: Path, module: str) -> Path | None:
    """The file that defines project module ``module`` (a .py or a package's __init__.py), or None."""
    base = root.joinpath(*module.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _is_project(module: str) -> bool:
    return module.split(".")[0] in PROJECT_PACKAGES


def _with_parents(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def from_base(root: Path, module: str, node: ast.ImportFrom) -> str:
    """The absolute module of ``from X import ...`` in ``module`` (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    path = module_file(root, module)
    package = module if path is not None and path.name == "__init__.py" else module.rpartition(".")[0]
    anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
    return ".".join(anchor + ([node.module] if node.module else []))


def imported_modules(root: Path, module: str, tree: ast.AST) -> set[str]:
    """Project modules that ``module`` imports anywhere in its source (parent packages included)."""
    found: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = from_base(root, module, node)
            names = [base]
            # `from a import b`: b may be a submodule of a
            names += [f"{base}.{alias.name}" for alias in node.names
                      if alias.name != "*" and module_file(root, f"{base}.{alias.name}") is not None]
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and (getattr(node.func, "attr", None) == "import_module"
                   or getattr(node.func, "id", None) == "import_module")):
            names = [node.args[0].value]
        for name in names:
            if name and _is_project(name):
                found.update(m for m in _with_parents(name) if module_file(root, m) is not None)
    found.discard(module)
    return found


@functools.lru_cache(maxsize=None)
def parse(path: Path, stamp: tuple[int, int]) -> ast.AST:
    """``path``'s syntax tree (``stamp``: its mtime and size, so that an edited file is parsed again)."""
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


@functools.lru_cache(maxsize=None)
def _imports(root: Path, module: str, path: Path, stamp: tuple[int, int]) -> tuple[str, ...]:
    return tuple(sorted(imported_modules(root, module, parse(path, stamp))))


def module_imports(root: Path, module: str) -> tuple[str, ...]:
    """``imported_modules`` of ``module``'s file, sorted; walked once per version of the file (a training process
    asks for its code's identity once per seed)."""
    path = module_file(root, module)
    st = path.stat()
    return _imports(root, module, path, (st.st_mtime_ns, st.st_size))


def syntax_tree(path: Path) -> ast.AST:
    """``path`` parsed (once per version of the file)."""
    st = path.stat()
    return parse(path, (st.st_mtime_ns, st.st_size))


def import_closure(root: Path, start: str) -> dict[str, list[str]]:
    """Project module -> the import chain from ``start`` that reaches it (``start`` and its packages included)."""
    root = Path(root)
    if module_file(root, start) is None:
        raise CodeDepsError(f"module {start} has no file under {root.name}/")
    chains: dict[str, list[str]] = {}
    queue: deque[str] = deque()
    for m in _with_parents(start):   # `python -m a.b` runs a/__init__.py first
        if module_file(root, m) is not None:
            chains[m] = [m] if m == start else [start, m]
            queue.append(m)
    while queue:
        current = queue.popleft()
        for nxt in module_imports(root, current):
            if nxt not in chains:
                chains[nxt] = chains[current] + [nxt]
                queue.append(nxt)
    return chains


def _data_files(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.is_file() and p.suffix in DATA_SUFFIXES]


def closure_files(root: Path, start: str) -> dict[str, str]:
    """Every file the stage module ``start`` runs or reads beside its code -> why (the import chain), as paths
    relative to ``root``."""
    root = Path(root)
    files: dict[str, str] = {}
    for module, chain in sorted(import_closure(root, start).items()):
        path = module_file(root, module)
        why = " -> ".join(chain)
        files.setdefault(path.relative_to(root).as_posix(), why)
        for data in _data_files(path.parent):
            files.setdefault(data.relative_to(root).as_posix(), f"beside {module} ({why})")
    for name in ENVIRONMENT:
        if (root / name).is_file():
            files.setdefault(name, "the pinned environment")
    return dict(sorted(files.items()))


def project_files(root: Path) -> list[str]:
    """Every file a closure may hold: the packages' Python and data files and the environment lock, sorted."""
    root = Path(root)
    found = set(n for n in ENVIRONMENT if (root / n).is_file())
    for package in PROJECT_PACKAGES:
        for path in (root / package).rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix in (".py", *DATA_SUFFIXES):
                found.add(path.relative_to(root).as_posix())
    return sorted(found)


def stage_modules(root: Path) -> list[str]:
    """The stage modules (``stages/<name>.py``), as ``stages.<name>``."""
    stages = PROJECT_PACKAGES[2]
    return sorted(f"{stages}.{p.stem}" for p in (Path(root) / stages).glob("*.py") if p.stem not in NOT_STAGES)


def fingerprint_name(module: str) -> str:
    """``stages.train`` -> ``train.txt``: the fingerprint file of a stage module."""
    return f"{module.removeprefix('stages.')}.txt"


def fingerprint(root: Path, module: str) -> str:
    """The text of ``module``'s fingerprint: one ``<sha256>  <path>`` line per closure file, sorted by path."""
    lines = [f"{sha256_file(Path(root) / rel)}  {rel}" for rel in closure_files(root, module)]
    return "".join(line + "\n" for line in lines)


def code_identity(module: str, root: Path | None = None) -> str:
    """The sha256 of ``module``'s fingerprint: what a resumable run records, so that it never resumes (or skips)
    across a change of the code it runs."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[2]
    return hashlib.sha256(fingerprint(root, module).encode()).hexdigest()


def unlisted(root: Path, listed: list[str]) -> list[str]:
    """One line per closure file of any stage module that ``listed`` (the ``code_deps`` stage's deps) misses."""
    have = set(listed)
    problems = {}
    for module in stage_modules(root):
        for rel, why in closure_files(root, module).items():
            if rel not in have:
                problems.setdefault(rel, f"{rel} (run by {module}: {why})")
    return [problems[k] for k in sorted(problems)]


def write_fingerprints(root: Path, out: Path) -> dict[str, int]:
    """``out/<name>.txt`` for every stage module; returns module -> closure size."""
    out.mkdir(parents=True, exist_ok=True)
    sizes = {}
    for module in stage_modules(root):
        text = fingerprint(root, module)
        (out / fingerprint_name(module)).write_text(text, encoding="utf-8")
        sizes[module] = text.count("\n")
    return sizes

"""Every stage of dvc.yaml declares what it reads: its code through the fingerprint of its module, the params
sections it reads by name.

DVC re-runs a stage only when one of its ``deps`` or ``params`` changes, so a missing entry serves stale numbers
without any error (change the bin edges in ``pipeline/depthbins.py`` and the metrics would still come from models
trained with the old bins).

- **Code** is derived, not listed (pipeline/core/code_deps.py): stage ``code_deps`` depends on every project file
  and writes each stage module's closure; every other stage depends on ``data/code/<module>.txt`` and lists no code
  path of its own. Checked here: that layout, that the ``code_deps`` list is current, and the closure walk itself on
  a small project. The end-to-end test edits files of several packages in a finished run and checks that exactly
  the stages running them go stale, and that ``dvc status`` names the file.
- **Params**, a small taint walk: the whole params mapping comes from ``load_params(...)``; a top-level section is
  read by ``section("name")`` / ``project_section("name")``, or by ``X["name"]`` / ``X.get("name")`` on a value
  holding the whole mapping (also ``X[k] for k in CONSTANT`` with a module-level tuple of names). The mapping is
  followed through assignments, ``X or {}``, ``dict(X)`` and calls of project functions and class methods (argument
  -> parameter). Any other use of the whole mapping (iterating it, handing it to code outside the project) is
  reported, because the checker could not see what it reads. Only sections that exist in the project's
  params.yaml are required (DVC refuses a declared key that is missing); a declared ``a.b`` counts as declaring
  section ``a`` (the stage is trusted to read only ``b`` of it).

``foreach`` stages are expanded for every row (``${key}``, ``${item.x}``, ``${section.key}`` from params.yaml),
and a failure names the stage row, the file or section it misses, and the import chain that reaches it.
"""

from __future__ import annotations

import ast
import functools
import itertools
import re
import shlex
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml

from pipeline.core.code_deps import (PROJECT_PACKAGES, closure_files, fingerprint_name, from_base, import_closure,
                                     module_file, project_files, stage_modules, syntax_tree, unlisted)

ROOT = Path(__file__).resolve().parents[1]
STAGE_CMD = re.compile(r"\bpython3?\s+-m\s+(stages(?:\.\w+)+)")
INTERPOLATION = re.compile(r"\$\{\s*([\w.@-]+)\s*\}")
# The loader itself (load_params, section): its calls are the sources, its body is not a stage's read.
LOADER_MODULES = ("pipeline.core.params",)


# ---------------------------------------------------------------------------------------------- dvc.yaml stages

@dataclass(frozen=True)
class Stage:
    name: str                      # e.g. "train@2d_only"
    cmd: str
    deps: tuple[str, ...]
    params: tuple[str, ...]
    outs: tuple[str, ...] = ()     # outs, metrics and plots: what the stage writes


def _written(body: Mapping[str, Any]) -> tuple[str, ...]:
    return tuple(p for kind in ("outs", "metrics", "plots") for p in _entries(body.get(kind)))


def _lookup(context: Mapping[str, Any], dotted: str, where: str) -> Any:
    value: Any = context
    for part in dotted.split("."):
        if not isinstance(value, Mapping) or part not in value:
            raise KeyError(f"dvc.yaml {where}: ${{{dotted}}} is not defined (params.yaml or foreach row)")
        value = value[part]
    return value


def _interpolate(value: Any, context: Mapping[str, Any], where: str) -> Any:
    if isinstance(value, str):
        whole = INTERPOLATION.fullmatch(value.strip())
        if whole:
            return _lookup(context, whole.group(1), where)
        return INTERPOLATION.sub(lambda m: str(_lookup(context, m.group(1), where)), value)
    if isinstance(value, list):
        return [_interpolate(v, context, where) for v in value]
    if isinstance(value, dict):
        return {_interpolate(k, context, where): _interpolate(v, context, where) for k, v in value.items()}
    return value


def _entries(items: list | None) -> tuple[str, ...]:
    """A deps/params list as plain strings (an entry may be a mapping, e.g. ``params.yaml: [a, b]``)."""
    out: list[str] = []
    for entry in items or []:
        if isinstance(entry, Mapping):
            for key, sub in entry.items():
                out.extend(str(s) for s in (sub or [])) if str(key).endswith((".yaml", ".yml")) else out.append(str(key))
        else:
            out.append(str(entry))
    return tuple(out)


def _rows(spec: Mapping[str, Any], params: Mapping[str, Any], name: str) -> list[tuple[str, dict[str, Any]]]:
    """(key, extra context) of every row of a ``foreach`` or ``matrix`` stage, named as DVC names them: dict rows
    by key, lists of plain values by value (else by index); matrix rows by their values joined with "-"."""
    if "matrix" in spec:
        axes = {k: _interpolate(v, params, f"stages.{name}.matrix.{k}") for k, v in spec["matrix"].items()}
        combos = itertools.product(*(list(v) for v in axes.values()))   # a dict axis iterates its keys, as DVC's
        return [("-".join(str(v) for v in combo), {"item": dict(zip(axes, combo))}) for combo in combos]
    rows = _interpolate(spec["foreach"], params, f"stages.{name}.foreach")
    if isinstance(rows, Mapping):
        return [(str(k), {"key": k, "item": v}) for k, v in rows.items()]
    by_index = any(isinstance(v, (Mapping, list)) for v in rows)
    return [(str(i if by_index else v), {"key": i, "item": v}) for i, v in enumerate(rows)]


def expand_stages(dvc: Mapping[str, Any], params: Mapping[str, Any]) -> list[Stage]:
    """Every stage of ``dvc.yaml``, ``foreach`` and ``matrix`` ones once per row (``name@key``, see ``_rows``)."""
    stages: list[Stage] = []
    for name, spec in (dvc.get("stages") or {}).items():
        if "foreach" in spec or "matrix" in spec:
            template = spec["do"] if "foreach" in spec else {k: v for k, v in spec.items() if k != "matrix"}
            for key, extra in _rows(spec, params, name):
                body = _interpolate(template, {**params, **extra}, f"stages.{name}@{key}")
                stages.append(Stage(f"{name}@{key}", body["cmd"], _entries(body.get("deps")),
                                    _entries(body.get("params")), _written(body)))
        else:
            body = _interpolate(spec, params, f"stages.{name}")
            stages.append(Stage(name, body["cmd"], _entries(body.get("deps")), _entries(body.get("params")),
                                _written(body)))
    return stages


def stage_module(stage: Stage) -> str:
    match = STAGE_CMD.search(stage.cmd)
    if not match:
        raise AssertionError(f"dvc.yaml stage {stage.name}: cmd {stage.cmd!r} is not `python -m stages.<name> ...`")
    return match.group(1)


# ---------------------------------------------------------------------------------------------- code deps

CODE_DIR = "data/code"


def stage_code_problems(root: Path, stage: Stage) -> list[str]:
    """A stage other than code_deps must depend on its module's fingerprint and on no project code path."""
    if stage.name == "code_deps":
        return []
    want = f"{CODE_DIR}/{fingerprint_name(stage_module(stage))}"
    problems = [] if want in stage.deps else [f"stage {stage.name}: dvc.yaml deps miss {want} (its code)"]
    problems += [f"stage {stage.name}: dvc.yaml lists code path {d} (the fingerprint {want} covers it)"
                 for d in stage.deps if d.split("/")[0] in PROJECT_PACKAGES]
    return problems


# ---------------------------------------------------------------------------------------------- params sections

@dataclass
class ParamsReads:
    sections: dict[str, str] = field(default_factory=dict)   # section -> where it is read (module:line)
    unfollowed: list[str] = field(default_factory=list)      # uses of the whole mapping the checker cannot see into


class _Index:
    """The closure's modules: their ASTs, top-level functions, class methods, constants and imported names."""

    def __init__(self, root: Path, modules: list[str]):
        self.trees = {m: syntax_tree(module_file(root, m)) for m in modules}
        self.functions: dict[tuple[str, str], ast.FunctionDef] = {}
        self.constants: dict[tuple[str, str], tuple[str, ...]] = {}
        self.aliases: dict[str, dict[str, str]] = {}   # module -> local name -> "module:function" or "module"
        for m, tree in self.trees.items():
            aliases: dict[str, str] = {}
            for node in tree.body:
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    self.functions[(m, node.name)] = node
                elif isinstance(node, ast.ClassDef):
                    for item in node.body:
                        if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                            self.functions[(m, f"{node.name}.{item.name}")] = item
                elif isinstance(node, ast.Assign) and isinstance(node.value, (ast.Tuple, ast.List)):
                    values = [e.value for e in node.value.elts if isinstance(e, ast.Constant)]
                    if len(values) == len(node.value.elts) and all(isinstance(v, str) for v in values):
                        for target in node.targets:
                            if isinstance(target, ast.Name):
                                self.constants[(m, target.id)] = tuple(values)
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom):
                    base = from_base(root, m, node)
                    for alias in node.names:
                        sub = f"{base}.{alias.name}"
                        aliases[alias.asname or alias.name] = sub if sub in self.trees else f"{base}:{alias.name}"
                elif isinstance(node, ast.Import):
                    for alias in node.names:
                        # `import a.b` binds a (module a); `import a.b as c` binds c (module a.b)
                        local = alias.asname or alias.name.split(".")[0]
                        aliases[local] = alias.name if alias.asname else alias.name.split(".")[0]
            self.aliases[m] = aliases

    def defined(self, module: str, name: str, hops: int = 4) -> tuple[str, str] | None:
        """Where ``module.name`` is defined, following re-exports (``from .reader import iter_samples``)."""
        if (module, name) in self.functions:
            return module, name
        head, _, rest = name.partition(".")
        target = self.aliases.get(module, {}).get(head, "")
        if hops and ":" in target:
            mod, real = target.split(":")
            return self.defined(mod, f"{real}.{rest}" if rest else real, hops - 1)
        return None

    def resolve(self, module: str, func: ast.expr) -> tuple[str, str] | None:
        """The (module, function) a call's ``func`` names, if it is project code the index holds."""
        if isinstance(func, ast.Name):
            if (module, func.id) in self.functions:
                return module, func.id
            target = self.aliases[module].get(func.id, "")
            return self.defined(*target.split(":")) if ":" in target else None
        if isinstance(func, ast.Attribute):
            owner = func.value
            if isinstance(owner, ast.Name):
                # Class.method of this module or an imported class; function of an imported module
                target = self.aliases[module].get(owner.id, "")
                candidates = [(module, f"{owner.id}.{func.attr}")]
                if ":" in target:
                    mod, cls = target.split(":")
                    found = self.defined(mod, f"{cls}.{func.attr}")
                    candidates += [found] if found else []
                elif target in self.trees:
                    candidates.append((target, func.attr))
                return next((c for c in candidates if c in self.functions), None)
            if isinstance(owner, ast.Attribute):   # a.b.function after `import a.b`
                dotted = ast.unparse(owner)
                return (dotted, func.attr) if (dotted, func.attr) in self.functions else None
        return None


def _call_name(func: ast.expr) -> str | None:
    return func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None


def _literal(node: ast.expr | None) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


class _ParamsWalk:
    def __init__(self, index: _Index):
        self.index = index
        self.reads = ParamsReads()
        self.seen: set[tuple[str, str, str]] = set()

    def where(self, module: str, node: ast.AST) -> str:
        return f"{module}:{getattr(node, 'lineno', '?')}"

    def whole(self, node: ast.expr, tainted: set[str]) -> bool:
        """Does ``node`` evaluate to the whole params mapping?"""
        if isinstance(node, ast.Name):
            return node.id in tainted
        if isinstance(node, ast.Call):
            name = _call_name(node.func)
            if name == "load_params":
                return True
            if name in ("dict", "deepcopy") and node.args:
                return self.whole(node.args[0], tainted)
        if isinstance(node, ast.BoolOp):
            return any(self.whole(v, tainted) for v in node.values)
        return False

    def function(self, module: str, name: str, param: str | None) -> None:
        """Walk a project function once per parameter holding the mapping (None: reached by a plain call)."""
        if (module, name, param) in self.seen or module in LOADER_MODULES:
            return
        self.seen.add((module, name, param))
        self.body(module, self.index.functions[(module, name)], {param} if param else set())

    def body(self, module: str, scope: ast.AST, tainted: set[str]) -> None:
        tainted = set(tainted)
        nodes = list(ast.walk(scope))
        for _ in range(3):   # names assigned from the mapping (a few passes settle chains of assignments)
            for node in nodes:
                if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    if self.whole(node.value, tainted):
                        tainted.update(t.id for t in targets if isinstance(t, ast.Name))
        loop_vars = self.loop_constants(module, nodes)
        handled: set[int] = set()
        for node in nodes:
            if isinstance(node, ast.Call) and _call_name(node.func) in ("section", "project_section"):
                name = _literal(node.args[0]) if node.args else None
                if name is None:
                    self.reads.unfollowed.append(f"{self.where(module, node)}: section() with a computed name")
                else:
                    self.reads.sections.setdefault(name, self.where(module, node))
            elif isinstance(node, ast.Subscript) and self.whole(node.value, tainted):
                handled.add(id(node.value))
                key = _literal(node.slice)
                if key is not None:
                    self.reads.sections.setdefault(key, self.where(module, node))
                elif isinstance(node.slice, ast.Name) and node.slice.id in loop_vars:
                    for key in loop_vars[node.slice.id]:
                        self.reads.sections.setdefault(key, self.where(module, node))
                else:
                    self.reads.unfollowed.append(f"{self.where(module, node)}: params[{ast.unparse(node.slice)}]")
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and self.whole(node.func.value, tainted):
                handled.add(id(node.func.value))
                key = _literal(node.args[0]) if node.args else None
                if node.func.attr == "get" and key is not None:
                    self.reads.sections.setdefault(key, self.where(module, node))
                else:
                    self.reads.unfollowed.append(f"{self.where(module, node)}: {ast.unparse(node)[:80]}")
            elif isinstance(node, ast.Call):
                self.call(module, node, tainted, handled)
            elif isinstance(node, ast.Compare) and any(isinstance(op, (ast.In, ast.NotIn)) for op in node.ops):
                handled.update(id(c) for c in node.comparators if self.whole(c, tainted))
        # any other appearance of the whole mapping (iterated, returned, stored) is a read the checker cannot see
        for node in nodes:
            if (isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load) and node.id in tainted
                    and id(node) not in handled and not self.is_assignment_source(node, nodes, tainted)):
                self.reads.unfollowed.append(f"{self.where(module, node)}: the params mapping {node.id!r} is used "
                                             f"in a way the checker does not follow")

    def is_assignment_source(self, name: ast.Name, nodes: list[ast.AST], tainted: set[str]) -> bool:
        for node in nodes:
            if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
                if any(n is name for n in ast.walk(node.value)) and self.whole(node.value, tainted):
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    return all(isinstance(t, ast.Name) for t in targets)
        return False

    def loop_constants(self, module: str, nodes: list[ast.AST]) -> dict[str, tuple[str, ...]]:
        """Loop variables that run over a module-level tuple of names (``for k in SECTIONS``)."""
        out = {}
        for node in nodes:
            if isinstance(node, (ast.For, ast.comprehension)) and isinstance(node.target, ast.Name):
                if isinstance(node.iter, ast.Name):
                    const = self.index.constants.get((module, node.iter.id))
                    target = self.index.aliases[module].get(node.iter.id, "")
                    if const is None and ":" in target:
                        const = self.index.constants.get(tuple(target.split(":")))
                    if const is not None:
                        out[node.target.id] = const
        return out

    def call(self, module: str, node: ast.Call, tainted: set[str], handled: set[int]) -> None:
        """Follow a call into project code: with the parameter that receives the mapping, or plainly (the callee
        may load params itself, e.g. ``get_variant``)."""
        passed = [(i, a) for i, a in enumerate(node.args) if self.whole(a, tainted)]
        passed += [(k.arg, k.value) for k in node.keywords if k.arg and self.whole(k.value, tainted)]
        if passed and _call_name(node.func) in ("dict", "deepcopy"):
            return   # a copy: the assignment it feeds is followed
        target = self.index.resolve(module, node.func)
        if target is None:
            if passed:
                self.reads.unfollowed.append(f"{self.where(module, node)}: the params mapping goes to "
                                             f"{ast.unparse(node.func)}(), outside the code the checker follows")
            return
        if not passed:
            self.function(*target, None)
            return
        fn = self.index.functions[target]
        names = [a.arg for a in fn.args.posonlyargs + fn.args.args]
        if "." in target[1] and names and names[0] in ("self", "cls"):
            names = names[1:]
        for slot, arg in passed:
            handled.update(id(n) for n in ast.walk(arg))
            param = names[slot] if isinstance(slot, int) and slot < len(names) else slot
            if isinstance(param, str):
                self.function(*target, param)


def params_reads(root: Path, stage: Stage) -> ParamsReads:
    """The top-level params sections the stage's code reads (see the module docstring for how)."""
    return _module_params_reads(root, stage_module(stage))


@functools.lru_cache(maxsize=None)
def _module_params_reads(root: Path, module: str) -> ParamsReads:
    walk = _ParamsWalk(_Index(root, sorted(import_closure(root, module))))
    # the stage module is the entry: its module-level code and every function in it
    walk.body(module, walk.index.trees[module], set())
    return walk.reads


def missing_params(root: Path, stage: Stage, known_sections: set[str]) -> list[str]:
    reads = params_reads(root, stage)
    declared = {p.split(".")[0] for p in stage.params}
    problems = [f"stage {stage.name}: dvc.yaml params miss section {name!r} (read at {where})"
                for name, where in sorted(reads.sections.items()) if name in known_sections and name not in declared]
    problems += [f"stage {stage.name}: cannot tell which params sections are read at {u}"
                 for u in sorted(set(reads.unfollowed))]
    return problems


# ---------------------------------------------------------------------------------------------- the project

def project_stages(root: Path = ROOT) -> tuple[list[Stage], dict]:
    params = yaml.safe_load((root / "params.yaml").read_text(encoding="utf-8")) or {}
    dvc = yaml.safe_load((root / "dvc.yaml").read_text(encoding="utf-8")) or {}
    return expand_stages(dvc, params), params


def _grouped(problems: list[str], stages: list[Stage]) -> str:
    """Identical problems of a foreach stage's rows on one line: ``train@* (every row)`` or ``train@{a, b}``."""
    rows_of: dict[str, int] = {}
    for s in stages:
        rows_of[s.name.split("@")[0]] = rows_of.get(s.name.split("@")[0], 0) + 1
    groups: dict[tuple[str, str], list[str]] = {}
    for line in problems:
        m = re.match(r"stage ([^@:\s]+)(?:@(\S+?))?: (.*)", line)
        groups.setdefault((m.group(1), m.group(3)), []).append(m.group(2) or "")
    out = []
    for (base, rest), rows in groups.items():
        if rows == [""]:
            name = base
        elif len(rows) == rows_of.get(base) and len(rows) > 1:
            name = f"{base}@* (every row)"
        else:
            name = f"{base}@{{{', '.join(rows)}}}"
        out.append(f"  {name}: {rest}")
    return "\n".join(out)


def test_every_stage_depends_on_its_code_fingerprint_and_lists_no_code():
    stages, _ = project_stages()
    assert len(stages) > 12, "dvc.yaml expanded to too few stages"
    problems = [p for s in stages for p in stage_code_problems(ROOT, s)]
    assert not problems, "dvc.yaml:\n" + _grouped(problems, stages)
    # every stage module has its fingerprint, and every fingerprint a stage that runs it (or a by-hand use)
    assert {stage_module(s) for s in stages} <= set(stage_modules(ROOT))


def test_the_code_deps_stage_lists_every_project_file():
    stages, _ = project_stages()
    listed = next(s for s in stages if s.name == "code_deps").deps
    assert sorted(listed) == project_files(ROOT), \
        "dvc.yaml stage code_deps is not current: run `python -m stages.code_deps --update-dvc-yaml`"
    assert unlisted(ROOT, list(listed)) == []


def test_every_stage_declares_the_params_sections_it_reads():
    stages, params = project_stages()
    problems = [p for s in stages for p in missing_params(ROOT, s, set(params))]
    assert not problems, "dvc.yaml: stages read params they do not declare:\n" + _grouped(problems, stages)


def cmd_paths_not_declared(stage: Stage) -> list[str]:
    """The paths (words with a ``/``) in ``stage``'s cmd that are none of its deps or outs nor a folder holding one:
    a path the stage reads or writes behind DVC's back."""
    declared = [d.strip().rstrip("/") for d in stage.deps + stage.outs]
    words = shlex.split(stage.cmd)
    return [w for w in words[words.index("-m") + 2:] if "/" in w
            and not any(d == w.rstrip("/") or d.startswith(w.rstrip("/") + "/") for d in declared)]


def test_every_path_in_a_stage_cmd_is_a_dep_or_an_out():
    stages, _ = project_stages()
    problems = [f"stage {s.name}: cmd path {p} is no dep or out (nor a folder holding one)"
                for s in stages for p in cmd_paths_not_declared(s)]
    assert not problems, "dvc.yaml:\n" + _grouped(problems, stages)
    odd = Stage("odd", "python -m stages.odd --in data/a --out results/b/c.json", ("data/a/x.parquet",),
                (), ("results/b/c.json",))
    assert cmd_paths_not_declared(odd) == []
    # the checker itself: a folder holding a dep counts, an undeclared out is named
    assert cmd_paths_not_declared(Stage(odd.name, odd.cmd, odd.deps, ())) == ["results/b/c.json"]


def test_every_stage_reads_some_params_it_declares():
    # the walk must see something for every stage, or it has stopped following the code
    stages, params = project_stages()
    for stage in stages:
        if stage.name == "code_deps":   # reads code, no params
            continue
        reads = params_reads(ROOT, stage)
        assert set(reads.sections) & set(params), f"stage {stage.name}: the checker found no params read"


# ---------------------------------------------------------------------------------------------- the checker itself

def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text, encoding="utf-8")


@pytest.fixture
def mini(tmp_path):
    """A tiny project: stages.go imports pipeline.a, which imports pipeline.sub.b inside a function."""
    _write(tmp_path, {
        "stages/__init__.py": "",
        "stages/go.py": ("from pipeline.core.params import load_params, section\nfrom pipeline import a\n"
                         "from pipeline.sub import load_more\n"
                         "def main():\n    p = load_params('params.yaml')\n    a.run(p, cfg=section('alpha'))\n"
                         "    load_more()\n"),
        "pipeline/__init__.py": "",
        "pipeline/core/params.py": "def load_params(path):\n    return {}\ndef section(name):\n    return {}\n",
        "pipeline/a.py": ("from .helpers import SECTIONS\n"
                          "def run(params, cfg):\n    from pipeline.sub import b\n"
                          "    return b.use(params.get('beta'), {k: params[k] for k in SECTIONS})\n"),
        "pipeline/helpers.py": "SECTIONS = ('gamma', 'delta')\n",
        "pipeline/sub/__init__.py": "from pipeline.sub.c import X, load_more\n",
        "pipeline/sub/b.py": "def use(x, y):\n    return x\n",
        "pipeline/sub/template.html": "<p>read beside pipeline/sub/b.py</p>\n",
        "pipeline/sub/c.py": ("from pipeline.core.params import load_params\nX = 1\n"
                              "def load_more():\n    return load_params('params.yaml')['epsilon']\n"),
    })
    return tmp_path


def test_closure_follows_every_kind_of_import_and_names_the_chain(mini):
    files = closure_files(mini, "stages.go")
    # pipeline.sub.b: imported inside a function; pipeline.sub.c: through the package __init__; the data file
    # beside a module of the closure; stages/__init__.py: `python -m stages.go` runs it first
    assert sorted(files) == ["pipeline/__init__.py", "pipeline/a.py",
                             "pipeline/core/params.py", "pipeline/helpers.py", "pipeline/sub/__init__.py",
                             "pipeline/sub/b.py", "pipeline/sub/c.py", "pipeline/sub/template.html",
                             "stages/__init__.py", "stages/go.py"]
    assert files["pipeline/sub/b.py"] == "stages.go -> pipeline.a -> pipeline.sub.b"
    assert files["pipeline/sub/template.html"].startswith("beside pipeline.sub")
    # a file no closure reaches is in no fingerprint, and the code_deps list must hold every one that is
    (mini / "pipeline" / "unused.py").write_text("X = 1\n", encoding="utf-8")
    assert "pipeline/unused.py" not in closure_files(mini, "stages.go")
    missing = unlisted(mini, ["stages/go.py", "pipeline/a.py"])
    assert "pipeline/sub/b.py (run by stages.go: stages.go -> pipeline.a -> pipeline.sub.b)" in missing


def test_a_fingerprint_changes_exactly_when_a_file_of_its_closure_does(mini):
    from pipeline.core.code_deps import fingerprint

    before = fingerprint(mini, "stages.go")
    (mini / "pipeline" / "unused.py").write_text("X = 1\n", encoding="utf-8")
    assert fingerprint(mini, "stages.go") == before
    (mini / "pipeline" / "sub" / "b.py").write_text("def use(x, y):\n    return y\n", encoding="utf-8")
    after = fingerprint(mini, "stages.go")
    assert after != before
    changed = {line.split("  ")[1] for line in set(after.splitlines()) ^ set(before.splitlines())}
    assert changed == {"pipeline/sub/b.py"}


def test_checker_finds_the_params_sections_read_through_calls(mini):
    stage = Stage("go", "python -m stages.go", (), ("alpha", "beta.x"))
    reads = params_reads(mini, stage)
    # epsilon: read by a function the stage calls plainly, re-exported by a package __init__
    assert set(reads.sections) == {"alpha", "beta", "gamma", "delta", "epsilon"} and reads.unfollowed == []
    problems = missing_params(mini, stage, {"alpha", "beta", "gamma", "delta", "epsilon"})
    assert [re.search(r"section '(\w+)'", p).group(1) for p in problems] == ["delta", "epsilon", "gamma"]
    assert "stage go: dvc.yaml params miss section 'delta' (read at pipeline.a:" in problems[0]
    # a section params.yaml does not have cannot be declared, so it is not asked for
    assert missing_params(mini, stage, {"alpha", "beta"}) == []


def test_checker_reports_a_params_mapping_it_cannot_follow(mini):
    _write(mini, {"stages/go.py": ("import json\nfrom pipeline.core.params import load_params\n"
                                   "def main():\n    print(json.dumps(load_params('params.yaml')))\n")})
    problems = missing_params(mini, Stage("go", "python -m stages.go", (), ()), set())
    assert len(problems) == 1 and "json.dumps()" in problems[0] and "stages.go:4" in problems[0]


def test_foreach_stages_expand_per_row_with_key_item_and_params():
    dvc = {"stages": {
        "one": {"cmd": "python -m stages.one", "deps": ["stages/one.py"], "params": ["one"]},
        "many": {"foreach": "${rows}", "do": {"cmd": "python -m stages.many --v ${item.v} --n ${key}",
                                              "deps": ["results/${item.v}", "${shared.dir}"],
                                              "params": ["rows.${key}", {"params.yaml": ["extra"]}]}},
    }}
    params = {"rows": {"r1": {"v": "a"}, "r2": {"v": "b"}}, "shared": {"dir": "data/x"}}
    stages = expand_stages(dvc, params)
    assert [s.name for s in stages] == ["one", "many@r1", "many@r2"]
    assert stages[2] == Stage("many@r2", "python -m stages.many --v b --n r2", ("results/b", "data/x"),
                              ("rows.r2", "extra"))
    with pytest.raises(KeyError, match=r"stages.many@r1.*\$\{item.w\}"):
        expand_stages({"stages": {"many": {"foreach": "${rows}", "do": {"cmd": "${item.w}"}}}}, params)


def test_a_stage_cmd_that_is_not_a_stage_module_is_refused():
    with pytest.raises(AssertionError, match="stage odd: cmd 'bash run.sh'"):
        stage_module(Stage("odd", "bash run.sh", (), ()))


def test_python_bytecode_is_no_part_of_a_folder_dependency():
    # where PYTHONDONTWRITEBYTECODE is unset, a stage's imports write __pycache__/ into the folders (pipeline/core,
    # models/network, ...) that other stages depend on: DVC must not hash it, or a first run would leave stale stages
    from dvc.repo import Repo

    ignore = Repo(str(ROOT)).dvcignore
    assert ignore.is_ignored_file(str(ROOT / "pipeline" / "core" / "__pycache__" / "params.cpython-311.pyc"))
    assert ignore.is_ignored_file(str(ROOT / "models" / "network" / "head.pyc"))
    assert not ignore.is_ignored_file(str(ROOT / "pipeline" / "core" / "params.py"))

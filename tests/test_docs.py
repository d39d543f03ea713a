"""The README and the docs pages say only what is true of the repository, statically (no command is run):

- every relative Markdown link or image resolves to a file (and a ``#anchor`` to a heading of a Markdown target);
  a ``results/...`` path that is not on disk is allowed only as a ``dvc.yaml`` output or a committed file;
- every ``aotdepth <subcommand>`` in code exists, and every ``--flag`` written after it in the same command is an
  option of that subcommand's argparse parser (the console script's parser, built as ``models.cli`` builds it);
- every ``make <target>`` is a target of the Makefile;
- every ``python -m <module>`` (and torchrun's ``-m``) names a module file of the repository or a known package,
  and every ``--flag`` after a repository module is an option its source defines (the quoted string);
- README.md stays short.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import inspect
import io
import re
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from models.cli import MODEL_COMMANDS
from pipeline import cli

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
README_MAX_LINES = 160
# `python -m` modules that are installed packages, not files of this repository.
KNOWN_MODULES = {"dvc", "pytest", "pip", "venv", "torch.distributed.run"}
SUBCOMMAND_SCRIPTS = {"pipeline.cli", "models.cli"}

FENCE = re.compile(r"^[ \t]*(`{3,}|~{3,})[^\n]*\n(.*?)^[ \t]*\1[ \t]*$", re.M | re.S)
CODE_SPAN = re.compile(r"(?<!`)(`+)(?!`)(.+?)(?<!`)\1(?!`)", re.S)
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
SCHEME = re.compile(r"^[a-z][a-z0-9+.-]*:", re.I)
COMMAND_SEPARATORS = re.compile(r"&&|\|\||;|\s\|\s|\s#")   # `coco\|yolo` in a table cell is no pipe
AOTDEPTH = re.compile(r"(?<![\w./-])aotdepth\s+([^\s`]+)(.*)", re.S)
PIPELINE_CLI = re.compile(r"(?<![\w./-])python3?\s+-m\s+pipeline\.cli\s+([^\s`]+)(.*)", re.S)
MAKE = re.compile(r"(?<![\w./-])make\s+([a-z][\w.-]*)")
PYTHON_M = re.compile(r"(?<![\w-])(?:python3?\s+|torchrun\b[^\n]*?\s)-m\s+([\w.]+(?:<[\w-]+>)?)")
FLAG = re.compile(r"^[\[(]*(--[A-Za-z0-9][\w-]*)")


def _blank_out(text: str, pattern: re.Pattern[str]) -> str:
    """``text`` with each match of ``pattern`` replaced by spaces (newlines kept, so line numbers still hold)."""
    return pattern.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), text)


def _line(text: str, offset: int) -> int:
    return text.count("\n", 0, offset) + 1


def code_commands(text: str) -> Iterator[tuple[int, str]]:
    """(line, command) for every shell command written in code: each logical line of a fenced block (backslash
    continuations joined) and each inline code span, split at ``&&``, ``;``, pipes and ``#`` comments."""
    for block in FENCE.finditer(text):
        start = _line(text, block.start(2))
        logical: list[tuple[int, str]] = []
        for i, line in enumerate(block.group(2).splitlines()):
            if logical and logical[-1][1].endswith("\\"):
                logical[-1] = (logical[-1][0], logical[-1][1][:-1] + " " + line)
            else:
                logical.append((start + i, line))
        for lineno, line in logical:
            for part in COMMAND_SEPARATORS.split(line):
                yield lineno, part
    prose = _blank_out(text, FENCE)
    for span in CODE_SPAN.finditer(prose):
        if "\n\n" in span.group(2):        # an unmatched backtick, not a span across paragraphs
            continue
        for part in COMMAND_SEPARATORS.split(span.group(2).replace("\n", " ")):
            yield _line(prose, span.start()), part


def links(text: str) -> Iterator[tuple[int, str]]:
    """(line, target) of every Markdown link and image outside code."""
    prose = _blank_out(_blank_out(text, FENCE), CODE_SPAN)
    for m in LINK.finditer(prose):
        yield _line(prose, m.start()), m.group(1)


def heading_anchors(text: str) -> set[str]:
    """GitHub's anchors of the headings of a page (lower case, punctuation dropped, spaces as ``-``, repeats
    numbered)."""
    anchors: set[str] = set()
    seen: dict[str, int] = {}
    for m in re.finditer(r"^#{1,6}[ \t]+(.+?)[ \t#]*$", _blank_out(text, FENCE), re.M):
        slug = re.sub(r"[^\w\- ]", "", m.group(1).replace("`", "").strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def _dvc_outputs() -> list[re.Pattern[str]]:
    """Every output path of dvc.yaml (``outs``, ``metrics``, ``plots`` of each stage, ``foreach`` bodies
    included), as a pattern matching the path or a file under it (``${...}`` matches one path component)."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text(encoding="utf-8"))["stages"]
    patterns = []
    for stage in stages.values():
        body = stage.get("do", stage)
        for key in ("outs", "metrics", "plots"):
            for entry in body.get(key, []):
                path = entry if isinstance(entry, str) else next(iter(entry))
                parts = re.split(r"\$\{[^}]*\}", path)
                patterns.append(re.compile("[^/]+".join(map(re.escape, parts)) + "(/.*)?"))
    return patterns


def _committed(rel: str) -> bool:
    try:
        out = subprocess.run(["git", "ls-files", "--error-unmatch", rel], cwd=ROOT, capture_output=True)
    except FileNotFoundError:   # no git: an unpacked release, where a committed file is simply on disk
        return False
    return out.returncode == 0


def broken_links(page: Path, text: str, dvc_outputs: list[re.Pattern[str]]) -> list[str]:
    problems = []
    for lineno, target in links(text):
        if SCHEME.match(target):
            continue
        path_part, _, anchor = target.partition("#")
        where = f"{page.relative_to(ROOT)}:{lineno}: {target}"
        if not path_part:                          # an anchor of this page
            if anchor not in heading_anchors(text):
                problems.append(f"{where}: no heading with anchor #{anchor} on this page")
            continue
        path = (page.parent / path_part).resolve()
        if not path.is_relative_to(ROOT):
            problems.append(f"{where}: points outside the repository")
            continue
        rel = path.relative_to(ROOT).as_posix()
        if not path.exists():
            generated = rel.startswith("results/") and any(p.fullmatch(rel) for p in dvc_outputs)
            if not (generated or _committed(rel)):
                problems.append(f"{where}: no such file (not a dvc.yaml output nor committed)")
            continue
        if anchor and path.suffix == ".md" and anchor not in heading_anchors(path.read_text(encoding="utf-8")):
            problems.append(f"{where}: no heading with anchor #{anchor} in {rel}")
    return problems


def _options(parser: argparse.ArgumentParser) -> dict[str, set[str]]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {name: {o for a in p._actions for o in a.option_strings} for name, p in sub.choices.items()}


def wrong_commands(page: Path, text: str, commands: dict[str, dict[str, set[str]]],
                   make_targets: set[str]) -> list[str]:
    """Problems with the ``aotdepth``, ``python -m pipeline.cli``, ``make`` and ``python -m`` commands in code."""
    problems = []
    for lineno, command in code_commands(text):
        where = f"{page.relative_to(ROOT)}:{lineno}: `{command.strip()}`"
        for pattern, script in ((AOTDEPTH, "aotdepth"), (PIPELINE_CLI, "pipeline.cli")):
            for m in pattern.finditer(command):
                name, rest = m.group(1), m.group(2)
                if name.startswith("-"):          # `aotdepth --help`
                    continue
                if name not in commands[script]:
                    problems.append(f"{where}: {script} has no subcommand {name!r}")
                    continue
                for token in rest.split():
                    flag = FLAG.match(token)
                    if flag and flag.group(1) not in commands[script][name]:
                        problems.append(f"{where}: {script} {name} has no option {flag.group(1)}")
        for m in MAKE.finditer(command):
            if m.group(1) not in make_targets:
                problems.append(f"{where}: the Makefile has no target {m.group(1)!r}")
        for m in PYTHON_M.finditer(command):
            if not module_exists(m.group(1)):
                problems.append(f"{where}: no module {m.group(1)!r} in the repository nor a known package")
                continue
            source = module_source(m.group(1))
            for token in command[m.end():].split() if source is not None else ():
                flag = FLAG.match(token)
                # an option is defined by add_argument("--x") or, for a stage's paths, add_paths(parser, "x")
                names = (flag.group(1), flag.group(1)[2:]) if flag else ()
                if flag and not any(f'"{n}"' in source or f"'{n}'" in source for n in names):
                    problems.append(f"{where}: {m.group(1)} defines no option {flag.group(1)}")
    return problems


def module_exists(name: str) -> bool:
    """A module file of the repository (``stages.<name>``: the package ``stages``) or a known installed package."""
    if "<" in name:
        name = name.split("<")[0].rstrip(".")
        return (ROOT / name.replace(".", "/") / "__init__.py").exists()
    base = ROOT / name.replace(".", "/")
    if base.with_suffix(".py").exists() or (base / "__init__.py").exists():
        return True
    return name in KNOWN_MODULES and importlib.util.find_spec(name.split(".")[0]) is not None


def module_source(name: str) -> str | None:
    """What a repository module run with ``python -m`` defines as options, as text: its ``--help`` where it has a
    ``main(argv)`` (the parser itself, shared option helpers included), else its source (None: a package or a
    placeholder, not checked)."""
    if "<" in name or name in SUBCOMMAND_SCRIPTS:    # those two: their subcommands' parsers are checked instead
        return None
    path = ROOT / (name.replace(".", "/") + ".py")
    if not path.exists():
        return None
    main = getattr(importlib.import_module(name), "main", None)
    if main is None or not inspect.signature(main).parameters:
        return path.read_text(encoding="utf-8") + '"--help"'   # argparse adds --help
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        main(["--help"])
    return " ".join(f'"{flag}"' for flag in re.findall(r"--[\w-]+", out.getvalue()))


def make_targets() -> set[str]:
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    targets = set(re.findall(r"^([A-Za-z0-9_][\w.-]*)[ \t]*:(?!=)", makefile, re.M))
    for phony in re.findall(r"^\.PHONY:(.*)$", makefile, re.M):
        targets |= set(phony.split())
    return targets


@pytest.fixture(scope="module")
def commands() -> dict[str, dict[str, set[str]]]:
    return {"aotdepth": _options(cli.build_parser({**cli.COMMANDS, **MODEL_COMMANDS})),
            "pipeline.cli": _options(cli.build_parser())}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves(page):
    problems = broken_links(page, page.read_text(encoding="utf-8"), _dvc_outputs())
    assert not problems, "broken links:\n" + "\n".join(problems)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_command_subcommand_flag_target_and_module_exists(page, commands):
    problems = wrong_commands(page, page.read_text(encoding="utf-8"), commands, make_targets())
    assert not problems, "commands that do not exist:\n" + "\n".join(problems)


def test_the_readme_stays_short():
    n = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES}): move detail to docs/"


def test_the_checkers_see_what_is_wrong(commands):
    page = ROOT / "docs" / "EXAMPLE.md"   # never written: the checkers read the text given
    text = (
        "# Title\n\n## A `code` heading\n\n"
        "[ok](../README.md) [ok](#a-code-heading) [gone](missing.md) [bad anchor](PIPELINE.md#no-such-heading)\n"
        "![run output](../results/per_range/per_range.png) ![stray](../results/nowhere.png)\n"
        "`[not a link](nowhere.md)` and `aotdepth download --source s3 --no-such-flag` and `aotdepth frobnicate`\n"
        "`aotdepth export --format coco\\|yolo [--split S]` `make repro && make nothing` `python -m stages.<name>`\n\n"
        "```bash\naotdepth evaluate --variant v \\\n  --bogus  # --also-bogus is a comment\n"
        "python -m no.such.module\ntorchrun --standalone -m stages.train --variant v --no-such-option\n```\n"
    )
    problems = broken_links(page, text, _dvc_outputs())
    assert [p.split(": ", 1)[1] for p in problems] == [
        "missing.md: no such file (not a dvc.yaml output nor committed)",
        "PIPELINE.md#no-such-heading: no heading with anchor #no-such-heading in docs/PIPELINE.md",
        "../results/nowhere.png: no such file (not a dvc.yaml output nor committed)",
    ]
    problems = wrong_commands(page, text, commands, make_targets())
    assert [p.rsplit(": ", 1)[1] for p in problems] == [
        "aotdepth evaluate has no option --bogus",
        "no module 'no.such.module' in the repository nor a known package",
        "stages.train defines no option --no-such-option",
        "aotdepth download has no option --no-such-flag",
        "aotdepth has no subcommand 'frobnicate'",
        "the Makefile has no target 'nothing'",
    ]
    assert problems[0].startswith("docs/EXAMPLE.md:11:")   # the block's first line, the continuation joined

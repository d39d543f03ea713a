"""DVC stage ``code_deps``: one fingerprint per stage module, the files it runs and their sha256 (data/code/).

``python -m stages.code_deps --out data/code`` writes ``<name>.txt`` for every ``stages/<name>.py``: its import
closure, its modules' data files and requirements.lock (pipeline/core/code_deps.py). Each stage of dvc.yaml
depends on its module's file, so an edit re-runs exactly the stages whose code it touches. This stage depends on
every project file; it refuses to run when a closure holds a file that its deps do not list (a new module), since
an edit of that file would then go unseen. ``python -m stages.code_deps --update-dvc-yaml`` rewrites that list in
dvc.yaml (comments and layout kept).
"""

from __future__ import annotations

from pathlib import Path

from stages.common import exit_stage, run_stage, stage_parser

STAGE = "code_deps"


def _listed(dvc_yaml: Path) -> list[str]:
    from pipeline.core import yaml_roundtrip

    stage = (yaml_roundtrip.load(dvc_yaml).get("stages") or {}).get(STAGE)
    if stage is None:
        raise ValueError(f"{dvc_yaml}: no stage {STAGE!r}")
    return [str(d) for d in stage.get("deps") or []]


def update_dvc_yaml(root: Path, dvc_yaml: Path) -> list[str]:
    """Sets the ``code_deps`` stage's deps to every project file; returns the files added and removed."""
    from pipeline.core import yaml_roundtrip
    from pipeline.core.code_deps import project_files

    doc = yaml_roundtrip.load(dvc_yaml)
    stage = doc["stages"][STAGE]
    old, new = [str(d) for d in stage.get("deps") or []], project_files(root)
    deps = stage["deps"]
    deps.clear()
    deps.extend(new)
    yaml_roundtrip.dump(doc, dvc_yaml)
    added, removed = sorted(set(new) - set(old)), sorted(set(old) - set(new))
    return [f"+ {f}" for f in added[:10]] + [f"- {f}" for f in removed[:10]] + \
        ([f"({len(added) + len(removed) - 20} more)"] if len(added) + len(removed) > 20 else [])


def code_deps(args) -> None:
    from pipeline.core.code_deps import unlisted, write_fingerprints

    root = Path.cwd()
    if args.update_dvc_yaml:
        changes = update_dvc_yaml(root, args.dvc_yaml)
        print(f"{args.dvc_yaml}: stage {STAGE}'s deps " + (", ".join(changes) if changes else "unchanged"))
        return
    if args.out is None:
        raise ValueError("--out is required (or --update-dvc-yaml)")
    missing = unlisted(root, _listed(args.dvc_yaml))
    if missing:
        raise ValueError(f"{args.dvc_yaml}: stage {STAGE} does not depend on " + "; ".join(missing)
                         + f"; run `python -m stages.{STAGE} --update-dvc-yaml`")
    sizes = write_fingerprints(root, args.out)
    print(f"{STAGE}: {len(sizes)} stage modules ({min(sizes.values())}-{max(sizes.values())} files each) -> "
          f"{args.out}")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser(STAGE, __doc__)
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="the fingerprints' folder (dvc.yaml "
                        "names it)")
    parser.add_argument("--dvc-yaml", type=Path, default=Path("dvc.yaml"), help="default: dvc.yaml")
    parser.add_argument("--update-dvc-yaml", action="store_true",
                        help=f"rewrite stage {STAGE}'s deps in dvc.yaml to every project file, and stop")
    return run_stage(STAGE, parser, code_deps, argv)


if __name__ == "__main__":
    exit_stage(main())

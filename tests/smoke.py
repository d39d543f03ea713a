"""``make smoke``: the whole DVC pipeline on the tiny profile (profiles/smoke.yaml) in a scratch copy.

The copy holds the git-tracked files only (what a fresh clone has), becomes its own git + DVC repository, gets the
smoke profile merged into its params.yaml, and runs ``dvc repro`` there; the user's workspace is never touched.
The copy starts without the default's dvc.lock: the profile changes every stage's params, so none of its entries
could be reused, and DVC rewrites the whole lock file after every stage (a lock of ~115 stale entries would cost
seconds per stage).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

from pipeline.core.profiles import apply_profile

ROOT = Path(__file__).resolve().parents[1]


def tracked_files(root: Path) -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         cwd=root, check=True, capture_output=True).stdout
    return sorted(p for p in out.decode().split("\0") if p and (root / p).is_file())


def make_scratch_copy(dest: Path, root: Path = ROOT) -> Path:
    if dest.exists():
        shutil.rmtree(dest)
    for rel in tracked_files(root):
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)
    (dest / "dvc.lock").unlink(missing_ok=True)
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)
    return dest


def copy_finished_run(src: Path, dest: Path) -> Path:
    """A second working copy of a finished smoke run, for a test that re-runs its data stages.

    The training checkpoints (~40 MB each, ~1.4 GB in all) stay behind: such a test never reaches the training
    stages, and a full copy ran CI's disk out. The DVC cache is hard-linked, not copied: DVC never writes a cache
    file in place (it writes a new one and renames it), so the two repositories cannot disturb each other's."""
    cache, left_behind = src / ".dvc" / "cache", {src / ".dvc" / "cache", src / "results" / "checkpoints"}
    shutil.copytree(src, dest, symlinks=True,
                    ignore=lambda folder, names: [n for n in names if Path(folder) / n in left_behind])
    shutil.copytree(cache, dest / ".dvc" / "cache", symlinks=True, copy_function=os.link)
    return dest


def smoke_env(dest: Path) -> dict[str, str]:
    """The environment of the smoke run's stages.

    Stages run as `python -m stages.X`: this interpreter's bin goes first on PATH so that the venv's python is used.
    Bytecode goes to a cache beside the copy (PYTHONPYCACHEPREFIX), never into it: DVC hashes the code folders as
    deps (a __pycache__ written by a later stage would change an earlier stage's deps), and each of the run's ~85
    stage processes then reuses the modules the first one compiled instead of compiling them again."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(dest.parent / f"{dest.name}.pycache")
    return env


def run_smoke(dest: Path, profile: str = "profiles/smoke.yaml", targets: list[str] | None = None) -> Path:
    make_scratch_copy(dest)
    apply_profile(dest / "params.yaml", dest / profile)
    env = smoke_env(dest)
    dvc = [sys.executable, "-m", "dvc"]
    subprocess.run(dvc + ["repro", *(targets or [])], cwd=dest, check=True, env=env)
    return dest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dest", type=Path, default=ROOT / ".smoke", help="scratch folder (default: .smoke/)")
    parser.add_argument("--profile", default="profiles/smoke.yaml")
    parser.add_argument("targets", nargs="*", help="dvc repro targets (default: the whole pipeline)")
    args = parser.parse_args(argv)
    dest = run_smoke(args.dest, args.profile, args.targets)
    print(f"smoke pipeline finished in {dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

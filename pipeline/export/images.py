"""Putting a frame's image beside an export: nothing (paths only), a relative symlink, or a byte copy.

Relative links keep the export movable together with the AOT tree it points into, and write no absolute path.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from pipeline.core.errors import AOTFormatError

IMAGE_MODES = ("none", "link", "copy")


def check_mode(mode: str) -> str:
    if mode not in IMAGE_MODES:
        raise AOTFormatError(f"images mode {mode!r} is not one of {', '.join(IMAGE_MODES)}")
    return mode


def place_image(source: Path, target: Path, mode: str) -> bool:
    """Links or copies ``source`` to ``target``; False for mode ``none``. A missing source is an error."""
    if check_mode(mode) == "none":
        return False
    if not source.is_file():
        raise AOTFormatError("image not found (the export links or copies it from the AOT tree: --raw)",
                             file=str(source))
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.is_symlink() or target.exists():
        target.unlink()
    if mode == "link":
        # abspath, not resolve: the link goes through data/raw as given (which may itself link elsewhere)
        target.symlink_to(os.path.relpath(os.path.abspath(source), os.path.abspath(target.parent)))
    else:
        shutil.copyfile(source, target)
    return True


def clear(folder: Path) -> None:
    """Removes an export's own folder (labels or images of one split) so that no stale file survives a re-export."""
    if folder.is_symlink() or folder.is_file():
        folder.unlink()
    elif folder.exists():
        shutil.rmtree(folder)

"""Folders this project writes whole and may later replace: marked as ours, swapped in atomically.

A command that fills a folder the user names (``fetch-pack --out DIR``, ``train-grounder --cache DIR``)
must never delete what the user keeps there. Such a folder gets a marker file when it is made; a
folder is replaced only if it is empty or carries the marker, and always by building the new content
in a staging folder beside it and renaming it into place, so a crash leaves the old folder or the
new one, never half of each.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

MARKER_FILE = ".hifics-sim-folder"


class FolderNotOursError(OSError):
    """A folder that holds the user's files and no marker of this project's: it is never deleted."""


def is_ours(folder: Path, legacy_marker: str | None = None) -> bool:
    """Whether ``folder`` carries the marker, or ``legacy_marker`` (a file that folders made before the
    marker existed always hold)."""
    if (folder / MARKER_FILE).is_file():
        return True
    return legacy_marker is not None and (folder / legacy_marker).is_file()


def check_replaceable(folder: Path, what: str, legacy_marker: str | None = None) -> None:
    """Raise ``FolderNotOursError`` if ``folder`` exists, is not empty and is not ours.

    Args:
        folder: the folder that is about to be filled or replaced.
        what: what the folder is for, for the message (e.g. "the robosuite pack").
        legacy_marker: see ``is_ours``.

    Raises:
        FolderNotOursError: naming the folder and the fix.
    """
    if not folder.exists():
        return
    if not folder.is_dir():
        raise FolderNotOursError(f"{folder} is a file, not a folder; choose another place for {what}")
    if any(folder.iterdir()) and not is_ours(folder, legacy_marker):
        raise FolderNotOursError(
            f"{folder} is not empty and was not made by hifics-sim (no {MARKER_FILE} in it); nothing was "
            f"deleted. Choose an empty or new folder for {what}"
        )


def staging_folder(destination: Path) -> Path:
    """A new, marked, empty folder beside ``destination`` (same file system, so it can be renamed in)."""
    destination.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{destination.name}.staging-", dir=destination.parent))
    (staging / MARKER_FILE).write_text(json.dumps({"made_by": "hifics-sim"}) + "\n")
    return staging


def replace_folder(staging: Path, destination: Path, what: str, legacy_marker: str | None = None) -> None:
    """Put the finished ``staging`` folder at ``destination``, replacing an empty or marked folder there.

    Args:
        staging: a folder from ``staging_folder(destination)``, complete.
        destination: where it goes.
        what: what the folder is for, for the message.
        legacy_marker: see ``is_ours``.

    Raises:
        FolderNotOursError: ``destination`` holds the user's files (``staging`` is removed).
    """
    try:
        check_replaceable(destination, what, legacy_marker)
    except FolderNotOursError:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if not destination.exists():
        staging.rename(destination)
        return
    # rename() cannot replace a non-empty folder: move the old one aside first, then drop it.
    old = Path(tempfile.mkdtemp(prefix=f".{destination.name}.old-", dir=destination.parent))
    os.rmdir(old)
    destination.rename(old)
    try:
        staging.rename(destination)
    except OSError:
        old.rename(destination)
        raise
    shutil.rmtree(old, ignore_errors=True)

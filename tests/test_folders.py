"""Folders the project fills on request: a user's folder is never deleted, ours is replaced whole."""

from __future__ import annotations

from pathlib import Path

import pytest

from assets.folders import MARKER_FILE, FolderNotOursError, replace_folder, staging_folder
from assets.robosuite_pack import WHEEL_ENV_VAR, fetch_robosuite_pack


def _users_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "thesis"
    folder.mkdir()
    (folder / "chapter1.tex").write_text("years of work")
    return folder


def test_fetch_pack_refuses_a_users_folder_and_keeps_its_files(tmp_path: Path, monkeypatch) -> None:
    folder = _users_folder(tmp_path)
    # The refusal comes before any download: a wheel that does not exist is never opened.
    monkeypatch.setenv(WHEEL_ENV_VAR, str(tmp_path / "absent.whl"))
    with pytest.raises(FolderNotOursError, match=r"thesis is not empty and was not made by hifics-sim"):
        fetch_robosuite_pack(folder)
    assert (folder / "chapter1.tex").read_text() == "years of work"


def test_a_marked_folder_is_replaced_whole_and_an_unmarked_one_is_kept(tmp_path: Path) -> None:
    destination = tmp_path / "cache"
    first = staging_folder(destination)
    (first / "old.txt").write_text("old")
    replace_folder(first, destination, "a test folder")
    second = staging_folder(destination)
    (second / "new.txt").write_text("new")
    replace_folder(second, destination, "a test folder")
    assert sorted(p.name for p in destination.iterdir()) == [MARKER_FILE, "new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache"]  # no staging or old folder left

    users = _users_folder(tmp_path)
    third = staging_folder(users)
    with pytest.raises(FolderNotOursError, match="nothing was deleted"):
        replace_folder(third, users, "a test folder")
    assert sorted(p.name for p in users.iterdir()) == ["chapter1.tex"] and not third.exists()


def test_an_empty_folder_is_filled(tmp_path: Path) -> None:
    destination = tmp_path / "empty"
    destination.mkdir()
    staging = staging_folder(destination)
    (staging / "file.txt").write_text("x")
    replace_folder(staging, destination, "a test folder")
    assert (destination / "file.txt").read_text() == "x"

"""samefile: every spelling of one file is the same file, and only those.

Built in tmp_path: a file, a hard link to it, a symlink to it, a symlink to its folder,
``sub/../`` and relative spellings, a copy with the same bytes (a different file), and
paths that do not exist yet (an output about to be written).
"""

from __future__ import annotations

import os

import pytest

from bakecli.errors import InputError
from bakecli.samefile import file_key, refuse_overwrite, same_file


@pytest.fixture
def files(tmp_path, monkeypatch):
    """{name: path} of the spellings, with the working folder at tmp_path."""
    monkeypatch.chdir(tmp_path)
    real = tmp_path / "real"
    (real / "sub").mkdir(parents=True)
    src = real / "low.obj"
    src.write_text("v 0 0 0\n")
    os.link(src, tmp_path / "hard.obj")
    os.symlink(src, tmp_path / "soft.obj")
    os.symlink(real, tmp_path / "folder_link")
    (tmp_path / "copy.obj").write_text("v 0 0 0\n")
    return {
        "file": src,
        "dotdot": real / "sub" / ".." / "low.obj",
        "relative": "real/low.obj",
        "hard": tmp_path / "hard.obj",
        "soft": tmp_path / "soft.obj",
        "via_folder_link": tmp_path / "folder_link" / "low.obj",
        "copy": tmp_path / "copy.obj",
        "missing": tmp_path / "real" / "out.png",
        "missing_dotdot": "real/sub/../out.png",
        "missing_via_link": tmp_path / "folder_link" / "out.png",
        "other_missing": tmp_path / "out.png",
    }


SAME = ["dotdot", "relative", "hard", "soft", "via_folder_link"]


@pytest.mark.parametrize("name", SAME)
def test_spellings_of_one_file_are_the_same_file(files, name):
    assert same_file(files[name], files["file"])
    assert same_file(files["file"], files[name])
    assert file_key(files[name]) == file_key(files["file"])


@pytest.mark.parametrize("name", ["copy", "missing", "other_missing"])
def test_other_files_are_not(files, name):
    assert not same_file(files[name], files["file"])
    assert not same_file(files["file"], files[name])
    assert file_key(files[name]) != file_key(files["file"])


def test_paths_not_yet_written_compare_resolved(files):
    assert same_file(files["missing"], files["missing_dotdot"])
    assert same_file(files["missing_via_link"], files["missing"])
    assert not same_file(files["missing"], files["other_missing"])
    assert file_key(files["missing_dotdot"]) == file_key(files["missing"]) == (
        "path", os.path.realpath(files["missing"]))
    assert file_key(files["missing"]) != file_key(files["other_missing"])


def test_a_folder_has_one_key_for_every_spelling(files, tmp_path):
    st = os.stat(tmp_path / "real")
    assert file_key(tmp_path / "folder_link") == file_key("real/sub/..") == (
        "inode", st.st_dev, st.st_ino)


def test_refuse_overwrite_names_the_output_and_the_input(files):
    with pytest.raises(InputError) as info:
        refuse_overwrite([files["other_missing"], files["hard"]], [None, files["copy"],
                                                                    files["file"]], "low-poly")
    assert str(info.value) == (f"{files['hard']}: output would overwrite the low-poly "
                               f"{files['file']}")
    assert info.value.path == str(files["hard"])


def test_refuse_overwrite_lets_distinct_files_through(files):
    refuse_overwrite([files["missing"], files["other_missing"], files["copy"]],
                     [files["file"], None, ""])
    refuse_overwrite([files["file"]], [])
    with pytest.raises(InputError, match="overwrite the input"):
        refuse_overwrite([files["missing_dotdot"]], [files["missing"]])

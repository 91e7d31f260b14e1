"""The repository carries everything its tests and scripts read: nothing names the sibling
reference folder (``..`` then ``/shared``).

Users, packagers and CI clones in an empty folder have no sibling ``shared/`` folder, so a
test or script that reads one passes here and fails for them.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Folders whose files run at test, demo or bench time.
RUN_TIME = ("bakecli", "tests", "tests_blender", "sample_assets", "bench", "docs", ".ci")
#: The sibling folder's name, spelled so that this file does not match its own pattern.
NAME = "sha" + "red"
#: "../<name>", or a quoted "<name>" path component next to a parent reference.
SHARED_PATTERN = re.compile(r"\.\./" + NAME + r"|parent\S*\s*/\s*[\"']" + NAME + r"[\"']")


def run_time_files() -> list[Path]:
    files = [ROOT / "Makefile"]
    for folder in RUN_TIME:
        files += [p for p in (ROOT / folder).rglob("*")
                  if p.is_file() and p.suffix in {".py", ".sh", ".toml", ""}
                  and "__pycache__" not in p.parts and p != Path(__file__).resolve()]
    return files


def test_no_test_or_script_names_the_shared_folder() -> None:
    offenders = [str(p.relative_to(ROOT)) for p in run_time_files()
                 if SHARED_PATTERN.search(p.read_text(errors="replace"))]
    assert offenders == [], f"these read ../{NAME}, which a fresh clone lacks: {offenders}"


def test_the_pattern_catches_both_spellings() -> None:
    """Negative control: the two ways the old code named the folder are caught."""
    quoted = '"' + NAME + '"'
    assert SHARED_PATTERN.search(f"HERE.parent.parent / {quoted} / 'models'")
    assert SHARED_PATTERN.search(f"cat ../{NAME}/README.md")
    assert not SHARED_PATTERN.search(f"vertex arrays are {NAME} with Embree")

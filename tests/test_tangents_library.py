"""The compiled MikkTSpace library (bakecli/_c/) is built by the install and, where a
tree has no current build, compiled on first use into the cache folder."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from test_tangents_reference import five_triangles

from bakecli import tangents
from bakecli._c import build

PACKAGE = Path(tangents.__file__).resolve().parent

#: Tangents of the five triangles (both bases) by the package on sys.path[0], as bytes.
_FIVE = """
import sys
sys.path.insert(0, sys.argv[1])
import numpy as np
from bakecli.tangents import corner_tangents
import bakecli.tangents as tangents
assert tangents.__file__.startswith(sys.argv[1]), tangents.__file__
arrays = np.load(sys.argv[2])
p, n, uv = arrays["p"], arrays["n"], arrays["uv"]
out = [corner_tangents(p, n, uv, basis=b) for b in ("mikktspace", "mikktspace-blender")]
sys.stdout.write(b"".join(a.tobytes() for pair in out for a in pair).hex())
"""


def _five_bytes() -> str:
    p, n, uv = five_triangles()
    out = [tangents.corner_tangents(p, n, uv, basis=b)
           for b in ("mikktspace", "mikktspace-blender")]
    return b"".join(a.tobytes() for pair in out for a in pair).hex()


def _run_tree(root: Path, cache: Path, tmp_path: Path, **env_extra: str) -> str:
    p, n, uv = five_triangles()
    np.savez(tmp_path / "five.npz", p=p, n=n, uv=uv)
    env = dict(os.environ, BAKECLI_CACHE_DIR=str(cache), **env_extra)
    proc = subprocess.run([sys.executable, "-c", _FIVE, str(root), str(tmp_path / "five.npz")],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _copy_package(dest: Path, *, with_build: bool) -> Path:
    ignore = ["__pycache__", "*.pyc"] + ([] if with_build else ["*.so", "*.pyd", "*.dylib"])
    shutil.copytree(PACKAGE, dest / "bakecli", ignore=shutil.ignore_patterns(*ignore))
    return dest


def test_the_install_built_the_current_library():
    """`pip install -e .` (make venv) compiled bakecli/_c/ in place, from these sources."""
    libraries = build.installed_libraries()
    assert libraries, f"no compiled library in {build.HERE}: run pip install -e . (make venv)"
    keys = {tangents._open(path).bakecli_mikk_key().decode() for path in libraries}
    assert build.source_key() in keys, (keys, build.source_key())


def test_a_tree_without_a_build_compiles_one_into_the_cache(tmp_path):
    """A tree run through PYTHONPATH (no install, no compiled library: the bench's
    exported trees) compiles the library once into the cache folder and gives the
    installed library's results, bit for bit."""
    tree = _copy_package(tmp_path / "tree", with_build=False)
    cache = tmp_path / "cache"
    assert _run_tree(tree, cache, tmp_path) == _five_bytes()
    built = cache / f"mikktspace-{build.source_key()}{build.LIBRARY_SUFFIX}"
    assert built.is_file()
    inode = built.stat().st_ino
    assert _run_tree(tree, cache, tmp_path) == _five_bytes()
    assert built.stat().st_ino == inode  # reused, not rebuilt (a build replaces the file)


def test_a_build_of_other_sources_is_not_used(tmp_path):
    """C sources edited after the install: the installed library's key no longer matches,
    so a library of the edited sources is compiled into the cache instead."""
    tree = _copy_package(tmp_path / "tree", with_build=True)
    with open(tree / "bakecli" / "_c" / "bakecli_mikk.c", "a") as f:
        f.write("\n/* an edit */\n")
    cache = tmp_path / "cache"
    assert _run_tree(tree, cache, tmp_path) == _five_bytes()
    assert len(list(cache.glob("mikktspace-*"))) == 1
    assert not list(cache.glob(f"mikktspace-{build.source_key()}*"))  # another key


def test_an_unwritable_cache_root_builds_in_the_temp_folder(tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    temp = tmp_path / "tmp"
    temp.mkdir()
    tree = _copy_package(tmp_path / "tree", with_build=False)
    assert _run_tree(tree, blocker / "cache", tmp_path, TMPDIR=str(temp)) == _five_bytes()
    assert list((temp / f"bakecli-{os.getuid()}").glob("mikktspace-*"))

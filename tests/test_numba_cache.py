"""The compiled-kernel cache is keyed by the *contents* of bakecli's sources (_numba.py).

numba checks a cached kernel only against its own source file; kernels inline device
functions from other modules, so the key must change when any source file does. It must
not change with paths or file times: another clone, a CI checkout or a non-editable
install of the same code reuses the cache.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from bakecli import _numba

PACKAGE = Path(_numba.__file__).resolve().parent


def _key_of(pkg: Path, monkeypatch) -> str:
    monkeypatch.setattr(_numba, "_PACKAGE", pkg)
    _numba.source_key.cache_clear()
    try:
        return _numba.source_key()
    finally:
        _numba.source_key.cache_clear()


def test_key_follows_contents_not_paths_or_times(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "kernel.py").write_text("x = 1\n")
    (pkg / "sub" / "helper.py").write_text("y = 1\n")
    first = _key_of(pkg, monkeypatch)
    assert first == _key_of(pkg, monkeypatch)  # stable while nothing changes
    os.utime(pkg / "kernel.py", (1, 1))  # another mtime: same key
    other = tmp_path / "elsewhere" / "pkg"
    shutil.copytree(pkg, other)  # another clone, same contents: same key
    assert _key_of(pkg, monkeypatch) == first == _key_of(other, monkeypatch)
    (pkg / "sub" / "helper.py").write_text("y = 2\n")  # a module the kernel inlines from
    assert _key_of(pkg, monkeypatch) != first


def test_cache_root_from_the_environment(tmp_path, monkeypatch):
    for var in ("BAKECLI_CACHE_DIR", "NUMBA_CACHE_DIR"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _numba.cache_root() == tmp_path / "xdg" / "bakecli"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert _numba.cache_root() == tmp_path / "numba"
    monkeypatch.setenv("BAKECLI_CACHE_DIR", str(tmp_path / "ours"))
    assert _numba.cache_root() == tmp_path / "ours"
    assert _numba.cache_dir().parent == tmp_path / "ours"


#: Compile (or load) one small kernel of the package on sys.path[0]; numba's cache log
#: (NUMBA_DEBUG_CACHE) says whether it was loaded or compiled and saved.
_ONE_KERNEL = """
import sys
sys.path.insert(0, sys.argv[1])
import numpy as np
import bakecli.normals as normals
assert normals.__file__.startswith(sys.argv[1]), normals.__file__
tri = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2], [0, 0, 1]])
print(normals.faces_with_area(*tri).tolist())
"""


def _run_copy(root: Path, cache: Path) -> str:
    env = dict(os.environ, BAKECLI_CACHE_DIR=str(cache), NUMBA_DEBUG_CACHE="1")
    proc = subprocess.run([sys.executable, "-c", _ONE_KERNEL, str(root)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "[True, False]" in proc.stdout
    return proc.stdout


def _copy_package(dest: Path) -> Path:
    shutil.copytree(PACKAGE, dest / "bakecli",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def test_another_clone_reuses_the_cache_and_an_edit_does_not(tmp_path):
    """Two copies of the package at different paths with different file times: the
    second loads the first one's kernel; after an edit to an unrelated module it
    compiles afresh."""
    cache = tmp_path / "cache"
    one = _copy_package(tmp_path / "one")
    log = _run_copy(one, cache)
    assert "data saved" in log and "_area_kernel" in log
    two = _copy_package(tmp_path / "two")
    for path in (two / "bakecli").rglob("*.py"):
        os.utime(path, (2_000_000_000, 2_000_000_000))
    log = _run_copy(two, cache)
    assert "data loaded" in log and "data saved" not in log, log
    with open(two / "bakecli" / "groups.py", "a") as f:
        f.write("\n# an edit\n")
    log = _run_copy(two, cache)
    assert "data saved" in log, log
    assert len(list(cache.glob("numba-*"))) == 2


def test_unwritable_cache_root_falls_back_to_the_temp_folder(tmp_path):
    """A cache root that cannot be created (a file in the way, like a read-only home):
    the kernels are cached in a per-user folder of the temp folder, same key."""
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    temp = tmp_path / "tmp"
    temp.mkdir()
    env = dict(os.environ, BAKECLI_CACHE_DIR=str(blocker / "cache"), TMPDIR=str(temp),
               NUMBA_DEBUG_CACHE="1")
    proc = subprocess.run([sys.executable, "-c", _ONE_KERNEL, str(PACKAGE.parent)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    saved = list((temp / f"bakecli-{os.getuid()}").glob("numba-*/*.nbi"))
    assert any(p.name.startswith("normals._area_kernel") for p in saved), proc.stdout


def test_folders_of_other_source_states_are_swept_only_when_stale(tmp_path):
    """A new cache folder removes sibling numba-* folders unused for STALE_AFTER_S; recent
    ones (another clone's, or one being filled) and other files stay."""
    import time

    root = tmp_path / "root"
    stale, recent, other = root / "numba-stale", root / "numba-recent", root / "notes"
    for folder in (stale, recent, other):
        folder.mkdir(parents=True)
    old = time.time() - _numba.STALE_AFTER_S - 60
    os.utime(stale, (old, old))
    os.utime(other, (old, old))
    # the MikkTSpace libraries bakecli.tangents builds there at run time, likewise
    old_lib, new_lib = root / "mikktspace-0000.so", root / "mikktspace-1111.so"
    for lib in (old_lib, new_lib):
        lib.write_bytes(b"")
    os.utime(old_lib, (old, old))
    _numba._sweep_stale(root / "numba-new")
    assert not stale.exists() and recent.exists() and other.exists()
    assert not old_lib.exists() and new_lib.exists()


def test_the_cli_skips_numbas_blas_probe_and_its_kernels_still_run(tmp_path):
    """A CLI bake loads its kernels without numba importing scipy.linalg (its BLAS probe,
    0.3-0.45 s of a warm process), and bakes the same maps as the library, which keeps
    the probe."""
    root = Path(__file__).resolve().parent.parent
    low, high = root / "sample_assets" / "crate_low.obj", root / "sample_assets" / "crate_high.ply"
    code = (
        "import atexit, sys\n"
        "atexit.register(lambda: print('linalg', 'scipy.linalg' in sys.modules))\n"
        "from bakecli.cli.main import main\n"
        "main()\n")
    proc = subprocess.run([sys.executable, "-c", code, "-q", "bake", str(low), str(high),
                           "--size", "64", "--samples", "1", "-o", str(tmp_path / "cli")],
                          capture_output=True, text=True, cwd=root, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "linalg False" in proc.stdout
    import numpy as np

    import bakecli
    from bakecli.imagefile import read_image

    lib = bakecli.bake(low, high, bakecli.BakeSettings(size=64, samples=1),
                       out_dir=tmp_path / "lib")
    exrs = [Path(p) for p in lib.files if str(p).endswith(".exr")]
    assert len(exrs) == 3
    for path in exrs:
        assert np.array_equal(read_image(path)[0], read_image(tmp_path / "cli" / path.name)[0])

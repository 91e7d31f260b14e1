"""The compiled-kernel cache folder follows the state of bakecli's sources (_numba.py).

numba checks a cached kernel only against its own source file; kernels inline device
functions from other modules, so the folder must change when any source file does.
"""

from __future__ import annotations

import os

from bakecli import _numba


def test_cache_folder_changes_when_any_source_changes(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "kernel.py").write_text("x = 1\n")
    (pkg / "sub" / "helper.py").write_text("y = 1\n")
    monkeypatch.setattr(_numba, "_PACKAGE", pkg)
    first = _numba.cache_dir()
    assert first == _numba.cache_dir()  # stable while nothing changes
    assert first.parent == pkg / "__pycache__" and first.name.startswith("numba-")
    (pkg / "sub" / "helper.py").write_text("y = 22\n")  # a module the kernel inlines from
    second = _numba.cache_dir()
    assert second != first and second.parent == first.parent


def test_read_only_package_caches_under_the_user_cache(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "kernel.py").write_text("x = 1\n")
    monkeypatch.setattr(_numba, "_PACKAGE", pkg)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p).startswith(str(pkg))
                        else real_access(p, mode))
    assert _numba.cache_dir().parent == tmp_path / "cache" / "bakecli"

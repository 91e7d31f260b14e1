"""setup.py: bakecli's compiled parts, its C libraries (bakecli/_c/README.md).

Everything else is in pyproject.toml. The build rules live in bakecli/_c/build.py, loaded
by path so that nothing of bakecli (or its dependencies) is imported at build time.
"""

import importlib.util
from pathlib import Path

from setuptools import Extension, setup

_spec = importlib.util.spec_from_file_location(
    "bakecli_c_build", Path(__file__).resolve().parent / "bakecli" / "_c" / "build.py")
_build = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_build)

setup(ext_modules=[Extension(**_build.extension_kwargs(name)) for name in _build.LIBRARIES])

"""_version.py: bakecli's version, a leaf module (the package root, the bake's stats and
the glb's generator string import it without importing the package's API)."""

__version__ = "0.1.0"

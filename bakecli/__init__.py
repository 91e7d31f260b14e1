"""bakecli: bake normal and height maps from a high-poly mesh onto a low-poly's UVs.

Library API::

    import bakecli
    result = bakecli.bake("crate_low.obj", "crate_high.ply",
                          bakecli.BakeSettings(size=(1024, 1024)), out_dir="out")
    result.maps["normal-tangent"]  # (H, W, 3) float32, row 0 = top (v = 1)

Heavy modules (trimesh, embreex, numba) load on first use, so importing bakecli and
running ``bakecli --help`` stay fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ._version import __version__
from .errors import BakeError, BakeFailed, InputError

if TYPE_CHECKING:
    from .result import BakeResult
    from .settings import BakeSettings

__all__ = ["BakeError", "BakeFailed", "BakeResult", "BakeSettings", "InputError", "bake",
           "__version__"]


def bake(*args: Any, **kwargs: Any) -> BakeResult:
    """Bake maps; see `bakecli.pipeline.bake` for the parameters."""
    from .pipeline import bake as _bake

    return _bake(*args, **kwargs)


def __getattr__(name: str) -> Any:
    """`BakeSettings` and `BakeResult` on first use: the package itself imports only
    leaf modules, so the console command (`bakecli.__main__`) answers signals within
    milliseconds of starting, before the settings and map kinds load (~60 ms)."""
    if name == "BakeResult":
        from .result import BakeResult

        return BakeResult
    if name == "BakeSettings":
        from .settings import BakeSettings

        return BakeSettings
    raise AttributeError(name)

"""maps: the map kinds a bake can make, each declared once (kind.py), one module per kind
under kinds/, and how their values are stored (codecs.py).

`KINDS` holds every kind by name, in `MapKind.order`; `MAP_NAMES` their ``--maps``
names and `DEFAULT_MAPS` those baked when ``--maps`` is not given. The kinds are found by
listing kinds/: a new module there is a new map kind, with nothing else to register.
"""

from __future__ import annotations

import importlib
import pkgutil

from . import kinds as _kinds_package
from .kind import MapKind


def _find_kinds() -> dict[str, MapKind]:
    """Every ``KIND`` of the modules in kinds/, by name, in their declared order."""
    found = []
    for info in pkgutil.iter_modules(_kinds_package.__path__):
        module = importlib.import_module(f"{_kinds_package.__name__}.{info.name}")
        found.append(module.KIND)
    found.sort(key=lambda k: (k.order, k.name))
    kinds = {k.name: k for k in found}
    if not kinds:
        raise RuntimeError("no map kind in bakecli/maps/kinds/")
    if len(kinds) != len(found):
        raise RuntimeError("two map kinds share a name")
    if len({k.file_name for k in found}) != len(found):
        raise RuntimeError("two map kinds share a file name")
    if sum(k.repairs_cancelled for k in found) > 1:
        raise RuntimeError("more than one map kind repairs cancelled normals")
    return kinds


KINDS: dict[str, MapKind] = _find_kinds()
MAP_NAMES: tuple[str, ...] = tuple(KINDS)
DEFAULT_MAPS: tuple[str, ...] = tuple(n for n, k in KINDS.items() if k.default)


def kind_of(name: str) -> MapKind | None:
    """The kind called `name`, or None (the --debug-rays maps are not map kinds)."""
    return KINDS.get(name)

"""groups.py: bake groups, matching low-poly parts to high-poly parts by name.

A part named ``door_low`` (or ``door_lo``, any case, optionally followed by a number
such as ``.001`` or ``_2``) bakes only against parts named ``door_high`` / ``door_hi``.
A high part without such a suffix is seen by every low part (shared detail); a low part
without one, or without a matching high part (a warning says so), sees every high part.
This is how overlapping or interpenetrating pieces of one model bake without picking up
each other's surface: each group gets its own Embree scene (scenes.build_scenes).

Part names are the scene nodes / objects of a file, or the file stem of a file holding
a single mesh (bakecli.meshio), so ``bakecli bake parts_low.glb door_high.ply
lid_high.ply`` groups as well as one scene file with nodes door_low, lid_low, ...
"""

from __future__ import annotations

import logging
import re

import numpy as np

log = logging.getLogger("bakecli")
_SUFFIX = re.compile(r"^(?P<key>.+?)[_.\- ](?P<role>low|lo|high|hi)(?:[._\- ]?\d+)?$", re.I)


def group_key(name: str) -> tuple[str, str] | None:
    """("door", "low") for "Door_Low.001"; None for a name without a role suffix."""
    m = _SUFFIX.match(name.strip())
    if not m:
        return None
    role = "low" if m["role"].lower() in ("low", "lo") else "high"
    return m["key"].lower(), role


def match_groups(low_parts: list[str], high_parts: list[str]) -> list[tuple[list[int], list[int]]]:
    """Pair low parts with the high parts they may see.

    Returns a list of (low part indices, high part indices). With no named pairs at all
    the result is one group: every low part against every high part.
    """
    low_keys = [group_key(n) for n in low_parts]
    high_keys = [group_key(n) for n in high_parts]
    named_high = {k[0] for k in high_keys if k and k[1] == "high"}
    shared_high = [i for i, k in enumerate(high_keys) if not (k and k[1] == "high")]
    groups: dict[str | None, list[int]] = {}
    for i, k in enumerate(low_keys):
        key = k[0] if (k and k[1] == "low" and k[0] in named_high) else None
        groups.setdefault(key, []).append(i)
    result = []
    for key, lows in groups.items():
        if key is None:
            highs = list(range(len(high_parts)))
        else:
            highs = sorted({i for i, k in enumerate(high_keys) if k == (key, "high")}
                           | set(shared_high))
        result.append((lows, highs))
    if len(result) > 1 and None in groups:
        unmatched = [low_parts[i] for i in groups[None] if low_keys[i]]
        if unmatched:
            log.warning("low-poly parts %s have no matching *_high part: they see every "
                        "high-poly part", ", ".join(repr(n) for n in unmatched))
    return result


def faces_of_parts(face_part: np.ndarray, parts: list[int]) -> np.ndarray:
    """(F,) bool: faces belonging to any of `parts`."""
    return np.isin(face_part, np.asarray(parts, dtype=face_part.dtype))

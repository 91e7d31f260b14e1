"""raydebug.debug_codes: each texel's --debug-rays code from its rays, on hand-built
tiles whose codes are written out, and on random tiles against a slow per-texel loop
written from the module docstring (0 no UV, 1 all hit, 2 some missed, 3 all missed,
+ 4 when a hit was on a back face)."""

from __future__ import annotations

import numpy as np
import pytest

from bakecli.raydebug import CODES, debug_codes


def _reference(texel, ok, back, n_tex):
    codes = []
    for t in range(n_tex):
        rays = [(o, b) for x, o, b in zip(texel, ok, back, strict=True) if x == t]
        if not rays:
            codes.append(0)
            continue
        hits = sum(o for o, _ in rays)
        code = 1 if hits == len(rays) else 3 if hits == 0 else 2
        if any(o and b for o, b in rays):
            code += 4
        codes.append(code)
    return codes


def test_codes_of_a_hand_built_tile():
    # texel: 0 no rays; 1 all hit; 2 one of three missed; 3 all missed (one "back" flag on a
    # miss: not a hit, so not a back-face hit); 4 all hit, one on a back face; 5 one
    # missed, one back-face hit; 6 a single back-face hit; 7 no rays
    rays = [  # (texel, hit, back face)
        (1, True, False), (1, True, False),
        (2, True, False), (2, False, False), (2, True, False),
        (3, False, False), (3, False, True),
        (4, True, True), (4, True, False),
        (5, False, False), (5, True, True),
        (6, True, True),
    ]
    texel = np.array([r[0] for r in rays], np.int64)
    ok = np.array([r[1] for r in rays])
    back = np.array([r[2] for r in rays])
    code = debug_codes(texel, ok, back, 8)
    assert code.dtype == np.uint8
    assert code.tolist() == [0, 1, 2, 3, 5, 6, 5, 0]
    assert set(code.tolist()) <= set(CODES)  # 4 and 7 cannot happen
    # the order of the rays does not matter
    perm = np.random.default_rng(0).permutation(len(rays))
    assert debug_codes(texel[perm], ok[perm], back[perm], 8).tolist() == code.tolist()


def test_an_empty_tile_is_all_no_uv():
    empty = np.zeros(0, np.int64)
    assert debug_codes(empty, empty.astype(bool), empty.astype(bool), 5).tolist() == [0] * 5


@pytest.mark.parametrize("seed", range(10))
def test_codes_match_a_per_texel_loop(seed):
    rng = np.random.default_rng(seed)
    n_tex = int(rng.integers(1, 40))
    n = int(rng.integers(0, 120))
    texel = rng.integers(0, n_tex, n)
    ok = rng.random(n) < rng.uniform(0.2, 0.95)
    back = rng.random(n) < rng.uniform(0.0, 0.3)
    code = debug_codes(texel, ok, back, n_tex)
    assert code.tolist() == _reference(texel, ok, back, n_tex)
    assert not np.isin(code, [4, 7]).any()

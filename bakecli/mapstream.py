"""mapstream.py: write a bake's maps as their rows are baked, in bounded memory.

A streaming bake (`pipeline.bake` with ``keep_maps=False`` and an output folder) never
holds a whole map: each map's per-texel sums live in a `RowStore`, whose rows are
handed back to the system once written; the tiles combine their own rows as they
finish, and `MapStream` pads, encodes and appends each band of rows to the map's file
(`imagefile.stream_image`) as soon as the band and a halo of `radius` rows below it are
averaged. An 8K bake of three maps then holds a band of rows of each map instead of
three 8K float32 images, and the files are byte-identical to those written whole
(padding does not depend on the bands: `padding.pad_rows`; the scanline writers
compress the same row blocks).
"""

from __future__ import annotations

import contextlib
import mmap
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .imagefile import ImageStream, stream_image
from .padding import pad_rows, padding_groups

#: Rows padded, encoded and written at a time (a multiple of EXR's 16- and 32-row zip
#: and piz blocks; each band's padding transform also reads `radius` rows either side).
BAND_ROWS = 512
#: Rows per scanline write: each call compresses without returning to Python, so short
#: calls let the main thread's signal handlers run promptly (an interrupt stops the bake
#: within a fraction of a second, as when it waits on the tiles).
WRITE_ROWS = 32


class RowStore:
    """A zero-filled (H, W[, C]) array whose rows can be given back to the system.

    The array lives in an anonymous memory map: its pages cost memory only once
    written, and `release` drops the whole pages of rows no longer needed (they read as
    zeros afterwards). Where madvise is not available, release does nothing (the array
    then costs what np.zeros would)."""

    def __init__(self, shape: tuple[int, ...], dtype: type = np.float32) -> None:
        nbytes = max(1, int(np.prod(shape)) * np.dtype(dtype).itemsize)
        # private, not mmap's default shared mapping: MADV_DONTNEED frees private pages
        # (they read as zeros again), while shared ones would stay in memory as shmem
        flags = getattr(mmap, "MAP_PRIVATE", 0) | getattr(mmap, "MAP_ANONYMOUS", 0)
        self._map = mmap.mmap(-1, nbytes, flags=flags) if flags else mmap.mmap(-1, nbytes)
        self.array = np.frombuffer(self._map, dtype, int(np.prod(shape))).reshape(shape)
        self._row_bytes = self.array[0].nbytes if len(shape) else 0

    def release(self, row0: int, row1: int) -> None:
        """Give back the memory pages that lie wholly inside rows [row0, row1)."""
        advise = getattr(self._map, "madvise", None)
        if advise is None or row1 <= row0:
            return
        page = mmap.PAGESIZE
        start = -(-row0 * self._row_bytes // page) * page
        end = row1 * self._row_bytes // page * page
        if end > start:
            advise(mmap.MADV_DONTNEED, start, end - start)


#: encode(map name, (n, W[, C]) rows) -> (stored pixels, metadata): `mapfile.encode_map`
#: with the bake's settings bound.
Encoder = Callable[[str, np.ndarray], tuple[np.ndarray, dict[str, str]]]


class MapStream:
    """Pads, encodes and writes the maps of a streaming bake band by band, in row order.

    maps : map name -> RowStore of its averaged rows (the rows above `rows_done`'s
        argument are complete, the rest may still be baking).
    sources : map name -> (H, W) bool, the texels padding fills that map from (set with
        the averages); maps that share a mask are padded together.
    radius : padding in texels. paths : map name -> output file. encode : see `Encoder`.
    Use as a context manager inside an `atomic.atomic_batch`: every file is renamed
    into place when the batch ends, and on an exception none is.
    """

    def __init__(self, maps: dict[str, RowStore], sources: dict[str, np.ndarray],
                 radius: int, paths: dict[str, Path], encode: Encoder,
                 compression: str) -> None:
        self.maps, self.radius = maps, max(0, radius)
        self.groups = padding_groups({n: s.array for n, s in maps.items()}, sources)
        self.paths, self.encode, self.compression = paths, encode, compression
        self.height = next(iter(sources.values())).shape[0]
        self.padded = 0  # rows [0, padded) are padded and written
        self.released = 0  # rows [0, released) are given back
        self.seconds = {"padding": 0.0, "write": 0.0}
        self._files = contextlib.ExitStack()
        self._streams: dict[str, ImageStream] = {}

    def __enter__(self) -> MapStream:
        self._files.__enter__()
        return self

    def __exit__(self, *exc) -> bool | None:
        return self._files.__exit__(*exc)

    def rows_done(self, row1: int) -> None:
        """Rows [0, row1) of every map are averaged: pad and write each band whose halo
        is complete, then release the rows no later band reads (more than `radius` rows
        above the next band)."""
        import time

        limit = self.height if row1 >= self.height else row1 - self.radius
        while limit - self.padded >= BAND_ROWS or (limit == self.height
                                                   and self.padded < self.height):
            r0, r1 = self.padded, min(limit, self.padded + BAND_ROWS)
            t0 = time.perf_counter()
            for arrays, mask in self.groups:
                pad_rows(arrays, mask, self.radius, r0, r1)
            t1 = time.perf_counter()
            for name, store in self.maps.items():
                self._write(name, store.array, r0, r1)
            self.seconds["padding"] += t1 - t0
            self.seconds["write"] += time.perf_counter() - t1
            self.padded = r1
            keep = max(self.released, r1 - self.radius)
            for store in self.maps.values():
                store.release(self.released, keep)
            self.released = keep

    def _write(self, name: str, array: np.ndarray, r0: int, r1: int) -> None:
        """Encode rows [r0, r1) of map `name` and append them to its file (opened with
        the first band, whose encoding gives the file's pixel type and metadata)."""
        pixels, meta = self.encode(name, array[r0:r1])
        stream = self._streams.get(name)
        if stream is None:
            shape = (self.height,) + pixels.shape[1:]
            stream = self._files.enter_context(stream_image(
                self.paths[name], shape, pixels.dtype, meta, compression=self.compression))
            self._streams[name] = stream
        for r in range(0, len(pixels), WRITE_ROWS):
            stream.write(pixels[r: r + WRITE_ROWS])

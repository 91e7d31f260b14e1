"""imagefile.py: write and read maps with OpenImageIO, atomically, with bake metadata.

This module moves pixels and attributes; what they mean (the normal and height
encodings, ``bakecli:normal_encoding``) is decided in `bakecli.mapfile`, which encodes
and decodes every map through the functions here. PNGs are written *linear* (never
sRGB-encoded). Row 0 of every array and file is the top of the texture (v = 1).

Every write goes to a temporary file in the destination folder and is renamed over the
destination only when complete, so a reader never sees a half-written map.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import BakeFailed, InputError

IMAGE_EXTENSIONS = (".exr", ".png", ".tif", ".tiff")
#: Temp files an unfinished `atomic_path` holds, for `remove_temp_files` (signal handlers).
_live_temp_files: set[str] = set()
#: Open `atomic_batch` blocks: lists of (temp, destination) renames waiting for commit.
_batches: list[list[tuple[str, Path]]] = []
#: Temp files are named ``.<stem>.<random>.tmp<ext>``: hidden, and never a valid map name.
TEMP_GLOB = ".*.tmp*"


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike) -> Iterator[str]:
    """Yield a temp path beside `dest` (same extension); rename it onto `dest` on success.

    The temp file lives in the destination folder (a rename is atomic only within one
    file system) and is flushed to disk (fsync) before the rename, so `dest` is at every
    moment either the earlier complete file or the new complete file, even across a crash
    or a full disk (ENOSPC often surfaces only at flush time). On any exception, or an
    interrupt, the temp file is removed and `dest` is left as it was; an `OSError` while
    writing (a full disk: ENOSPC; a file size limit: EFBIG) becomes `BakeFailed` naming
    `dest`. Inside an `atomic_batch` the rename waits for the batch to end.

    The file gets the usual mode for new files (0666 less the umask), not mkstemp's 0600,
    so a build farm's other users can read the maps.

    Raises `InputError` naming the folder when it cannot be created or written.
    """
    dest = Path(dest)
    folder = dest.parent if str(dest.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.stem}.", suffix=f".tmp{dest.suffix}",
                                   dir=folder)
    except OSError as exc:
        raise InputError(f"cannot write to output folder ({exc.strerror or exc})",
                         folder) from None
    _live_temp_files.add(tmp)
    try:
        with contextlib.suppress(OSError):
            os.fchmod(fd, 0o666 & ~_umask())
        os.close(fd)
        try:
            yield tmp
            _fsync(tmp)
            if not _batches:
                os.replace(tmp, dest)
        except OSError as exc:  # ENOSPC, EFBIG, EIO...: name the destination, not the temp
            raise BakeFailed(f"{dest}: writing failed ({exc.strerror or exc})") from None
        if _batches:
            _batches[-1].append((tmp, dest))
        else:
            _live_temp_files.discard(tmp)
    except BaseException:
        _live_temp_files.discard(tmp)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_batch() -> Iterator[None]:
    """Write several files all-or-nothing: every `atomic_path` inside renames at the end.

    A bake's maps belong together; if the third map fails (full disk, interrupt) the first
    two must not replace the maps of an earlier bake either, or a build would pair a new
    normal map with an old height map. Inside the block each file is written completely to
    its temp file; the renames happen together when the block ends without an exception,
    with SIGINT/SIGTERM held back for those few system calls (a signal then arrives just
    after the commit). On an exception every temp file of the batch is removed and no
    destination is touched.
    """
    batch: list[tuple[str, Path]] = []
    _batches.append(batch)
    try:
        yield
    except BaseException:
        _batches.remove(batch)
        for tmp, _ in batch:
            _live_temp_files.discard(tmp)
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise
    _batches.remove(batch)
    pending = list(batch)
    with _signals_held():
        try:
            while pending:
                tmp, dest = pending[0]
                os.replace(tmp, dest)
                _live_temp_files.discard(tmp)
                pending.pop(0)
        except OSError as exc:  # rare (the files are written): drop what was not renamed
            for tmp, _ in pending:
                _live_temp_files.discard(tmp)
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
            raise BakeFailed(f"{pending[0][1]}: writing failed ({exc.strerror or exc})"
                             ) from None


def remove_temp_files() -> None:
    """Delete every temp file an unfinished `atomic_path` still holds (signal handlers)."""
    for tmp in list(_live_temp_files):
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        _live_temp_files.discard(tmp)


def check_output_folder(folder: str | os.PathLike) -> None:
    """Fail up front, before a long bake, when maps could not be written into `folder`.

    A folder that does not exist is fine when it can be created: the nearest existing
    ancestor must be a writable folder (nothing is created here; `atomic_path` creates the
    folder when the first map is written, so a failed bake leaves no empty folder).
    Writability is probed by creating and deleting a temp file, which, unlike
    ``os.access``, also sees read-only mounts, ACLs and full inode tables.

    Raises `InputError` naming the folder (or the file in its way).
    """
    target = Path(folder)
    probe = target  # the folder, or its nearest existing ancestor
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        where = "" if probe == target else f" ({probe} is in the way)"
        raise InputError(f"output folder is a file, not a folder{where}", target)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".bakecli-probe.", suffix=".tmp", dir=probe)
    except OSError as exc:
        what = "write to output folder" if probe == target else (
            f"create output folder in {probe}")
        raise InputError(f"cannot {what} ({exc.strerror or exc})", target) from None
    os.close(fd)
    os.unlink(tmp)


def _disk_space_hint(path: str, nbytes: int) -> str:
    """"; the disk is full (N KiB free)" when the file system of `path` has less room
    than the uncompressed pixels (OpenImageIO's errors do not carry the errno)."""
    try:
        st = os.statvfs(os.path.dirname(os.path.abspath(path)))
    except OSError:
        return ""
    free = st.f_bavail * st.f_frsize
    return f"; the disk is full ({free // 1024} KiB free)" if free < nbytes else ""


def _one_line(text: str) -> str:
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


@functools.cache
def _umask() -> int:
    """The process umask, read once (reading it means setting it and putting it back,
    which would race with threads creating files if done on every write)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync(path: str) -> None:
    """Flush a finished file to disk; a failure here (ENOSPC, EIO) fails the write."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Block SIGINT and SIGTERM around a few system calls (main thread only)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def quantize(unit: np.ndarray, bit_depth: int, scale: float = 1.0,
             offset: float = 0.0) -> np.ndarray:
    """Values ``unit * scale + offset`` in [0, 1] -> uint8 / uint16, rounded to the nearest
    code (clipped outside [0, 1]). Works in row chunks, so an 8K map needs no full-size
    float temporary."""
    top = (1 << bit_depth) - 1
    unit = np.asarray(unit)
    out = np.empty(unit.shape, np.uint8 if bit_depth == 8 else np.uint16)
    if unit.ndim == 0:
        out[()] = np.rint(np.clip(unit * scale + offset, 0.0, 1.0) * top)
        return out
    rows = max(1, (1 << 22) // max(1, unit[0].size))  # bounded temporaries for 8K maps
    for r in range(0, len(unit), rows):
        chunk = unit[r: r + rows] * np.float32(scale)
        chunk += np.float32(offset)
        np.clip(chunk, 0.0, 1.0, out=chunk)
        chunk *= top
        out[r: r + rows] = np.rint(chunk, out=chunk)
    return out


def write_image(
    path: str | os.PathLike,
    pixels: np.ndarray,
    metadata: dict[str, str] | None = None,
    *,
    compression: str = "zip",
) -> Path:
    """Write (H, W) or (H, W, C) pixels to `path` atomically; dtype picks the file type.

    uint8 / uint16 / float16 / float32 arrays are written as they are. `metadata` keys
    become image attributes (EXR header strings, PNG text chunks). `compression` is the
    EXR codec (settings.EXR_COMPRESSIONS, all lossless); PNGs are always deflated.
    """
    import OpenImageIO as oiio

    dest = Path(path)
    pix = np.ascontiguousarray(pixels if pixels.ndim == 3 else pixels[..., None])
    spec = image_spec(dest, pix.shape, pix.dtype, metadata, compression)
    with atomic_path(dest) as tmp:
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise InputError(f"cannot write images of type {dest.suffix!r}", dest)
        ok = out.open(tmp, spec) and out.write_image(pix)
        ok = out.close() and ok  # EXR and PNG writers flush (and may fail) on close
        err = out.geterror() or oiio.geterror()
        if not ok:
            raise BakeFailed(f"{dest}: writing failed ({_one_line(err) or 'unknown error'})"
                             f"{_disk_space_hint(tmp, pix.nbytes)}")
        if os.path.getsize(tmp) == 0:
            raise BakeFailed(f"{dest}: writing failed (empty file)")
    return dest


def image_spec(dest: Path, shape: tuple[int, int, int], dtype: np.dtype,
               metadata: dict[str, str] | None, compression: str):
    """The OpenImageIO ImageSpec of a map file: (H, W, C) pixels of `dtype`, channels
    RGB or Y, linear, `metadata` as attributes, `compression` the EXR codec. One place
    for `write_image` and `stream_image`, so a file streamed in row bands gets the same
    header, hence the same bytes, as one written whole."""
    import OpenImageIO as oiio

    h, w, c = shape
    type_desc = {
        np.dtype(np.uint8): oiio.UINT8, np.dtype(np.uint16): oiio.UINT16,
        np.dtype(np.float16): oiio.HALF, np.dtype(np.float32): oiio.FLOAT,
    }[np.dtype(dtype)]
    spec = oiio.ImageSpec(w, h, c, type_desc)
    if c == 3:
        spec.channelnames = ("R", "G", "B")
    elif c == 1:
        spec.channelnames = ("Y",)
    spec.attribute("oiio:ColorSpace", "Linear")
    spec.attribute("Software", "bakecli")
    # OIIO stamps EXRs with the current DateTime unless it is set; an empty value writes
    # none, so the same bake gives byte-identical files (a caller may still pass one)
    spec.attribute("DateTime", "")
    if dest.suffix.lower() == ".exr":
        spec.attribute("compression", compression)
    for key, value in (metadata or {}).items():
        spec.attribute(key, str(value))
    return spec


class ImageStream:
    """An image file being written in row bands, top to bottom (`stream_image`)."""

    def __init__(self, dest: Path, tmp: str, out, height: int) -> None:
        self.dest, self.tmp, self._out, self.height = dest, tmp, out, height
        self.rows = 0  # rows written so far

    def write(self, pixels: np.ndarray) -> None:
        """Append (n, W, C) or (n, W) pixels (the file's dtype) below the rows written.
        OpenImageIO compresses them without holding the GIL."""
        import OpenImageIO as oiio

        pix = np.ascontiguousarray(pixels if pixels.ndim == 3 else pixels[..., None])
        end = self.rows + len(pix)
        if end > self.height:
            raise ValueError(f"{self.dest}: {end} rows written to an image of {self.height}")
        if len(pix) and not self._out.write_scanlines(self.rows, end, 0, pix):
            err = self._out.geterror() or oiio.geterror()
            why = _one_line(err) or "unknown error"
            raise BakeFailed(f"{self.dest}: writing failed ({why})"
                             f"{_disk_space_hint(self.tmp, pix.nbytes)}")
        self.rows = end


@contextlib.contextmanager
def stream_image(path: str | os.PathLike, shape: tuple[int, ...], dtype: np.dtype,
                 metadata: dict[str, str] | None = None, *, compression: str = "zip"
                 ) -> Iterator[ImageStream]:
    """Write an (H, W[, C]) image band by band: yields an `ImageStream`, whose `write`
    appends rows; the file is complete, and renamed onto `path` (`atomic_path`: inside an
    `atomic_batch`, when the batch ends), only when every row was written and the block
    ends without an exception. The bytes equal `write_image`'s for the same pixels (the
    scanline writers of EXR and PNG compress the same row blocks either way), while only
    one band of the pixels need exist at a time: an 8K bake stays in bounded memory."""
    import OpenImageIO as oiio

    dest = Path(path)
    full = (shape[0], shape[1], shape[2] if len(shape) == 3 else 1)
    spec = image_spec(dest, full, dtype, metadata, compression)
    with atomic_path(dest) as tmp:
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise InputError(f"cannot write images of type {dest.suffix!r}", dest)
        if not out.open(tmp, spec):
            raise BakeFailed(f"{dest}: writing failed "
                             f"({_one_line(out.geterror() or oiio.geterror())})")
        stream = ImageStream(dest, tmp, out, full[0])
        try:
            yield stream
        except BaseException:
            out.close()
            raise
        ok = out.close()  # EXR and PNG writers flush (and may fail) on close
        if stream.rows != full[0]:
            raise BakeFailed(f"{dest}: writing failed ({stream.rows} of {full[0]} rows)")
        if not ok:
            err = out.geterror() or oiio.geterror()
            raise BakeFailed(f"{dest}: writing failed ({_one_line(err) or 'unknown error'})"
                             f"{_disk_space_hint(tmp, 0)}")
        if os.path.getsize(tmp) == 0:
            raise BakeFailed(f"{dest}: writing failed (empty file)")


def read_image(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, str], bool]:
    """Read an image: (pixels (H, W, C) in the file's own dtype, metadata, is_float).

    Raises `InputError` naming the file when it is missing or unreadable.
    """
    import OpenImageIO as oiio

    p = Path(path)
    if not p.exists():
        raise InputError("image file does not exist", p)
    if p.is_dir():
        raise InputError("is a directory, not an image", p)
    inp = oiio.ImageInput.open(str(p))
    if inp is None:
        msg = oiio.geterror().strip().splitlines()
        raise InputError(f"cannot read image ({msg[0][:160] if msg else 'unknown format'})", p)
    try:
        spec = inp.spec()
        fmt = spec.format.basetype
        is_float = fmt in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
        pixels = inp.read_image(format="float" if is_float else spec.format)
        if pixels is None:
            raise InputError(f"cannot read image ({inp.geterror()[:160]})", p)
        meta = {a.name: str(a.value) for a in spec.extra_attribs}
    finally:
        inp.close()
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    return pixels, meta, is_float


def bake_metadata(map_name: str, settings_json: str, extra: dict | None = None) -> dict[str, str]:
    """The attributes every written map carries: its kind and the bake settings."""
    meta = {"bakecli:map": map_name, "bakecli:settings": settings_json}
    for key, value in sorted((extra or {}).items()):
        meta[f"bakecli:{key}"] = value if isinstance(value, str) else json.dumps(value)
    return meta


def stored_settings(meta: dict[str, str]) -> dict:
    """The bake settings a map stores in its metadata (``bakecli:settings``), or {} when
    it has none or they do not parse."""
    raw = meta.get("bakecli:settings")
    if not raw:
        return {}
    try:
        data = json.loads(raw)
    except ValueError:
        return {}
    return data if isinstance(data, dict) else {}

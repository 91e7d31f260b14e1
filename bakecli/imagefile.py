"""imagefile.py: write and read images with OpenImageIO, with their attributes.

This module moves pixels and attributes; what they mean (the normal and height
encodings, ``bakecli:normal_encoding``) is decided in `bakecli.mapfile`, which encodes
and decodes every map through the functions here. PNGs are written *linear* (never
sRGB-encoded). Row 0 of every array and file is the top of the texture (v = 1).

Here: quantizing to 8/16-bit codes (`quantize`), the image header of a map file
(`image_spec`), writing an image whole (`write_image`) or in row bands (`stream_image`),
the read-back checks of a written image (`written_image_problem`, `png_problem`,
`exr_problem`) and
reading an image (`read_image`): its header first (`read_header`, size, channels, type
and attributes without a pixel decoded), whose decoded size is checked against the memory
this process may use (`check_decode_memory`, `system.py`'s figures, as the bake's own
memory check) before the pixels are decoded (`decode_image`), so that a small file which
declares a huge image is refused in milliseconds, naming the file (exit 2).
Where and when the file lands is `bakecli.atomic`'s:
every write goes to a temp file of an `atomic.atomic_path`, is read back and checked
(every PNG chunk's CRC and the zlib stream's exact length, every EXR chunk of its offset
table in place, `png_problem` / `exr_problem`; an image written whole also its pixels,
bit for bit, against what was meant to be written), and is renamed over the destination
only then, so a reader never sees a half-written map, even where the writer library
misses a short write (libpng under a full disk or ``ulimit -f``).
"""

from __future__ import annotations

import contextlib
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_path
from .errors import BakeFailed, InputError
from .errors import one_line as _one_line

IMAGE_EXTENSIONS = (".exr", ".png", ".tif", ".tiff")


def _disk_space_hint(path: str, nbytes: int) -> str:
    """"; the disk is full (N KiB free)" when the file system of `path` has less room
    than the uncompressed pixels (OpenImageIO's errors do not carry the errno)."""
    try:
        st = os.statvfs(os.path.dirname(os.path.abspath(path)))
    except OSError:
        return ""
    free = st.f_bavail * st.f_frsize
    return f"; the disk is full ({free // 1024} KiB free)" if free < nbytes else ""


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
            raise InputError(f"cannot write images of type {dest.suffix!r}"
                             f"{_oiio_reason()}", dest)
        ok = out.open(tmp, spec) and out.write_image(pix)
        ok = out.close() and ok  # EXR and PNG writers flush (and may fail) on close
        _fail_unless_written(dest, tmp, ok, out, pix.nbytes,
                             lambda: written_image_problem(tmp, pix))
    return dest


def _fail_unless_written(dest: Path, tmp: str, ok: bool, out: Any, nbytes: int,
                         problem: Callable[[], str | None]) -> None:
    """Raise `BakeFailed` naming `dest` when the writer `out` reported a failure (`ok`
    false) or the file at `tmp` reads back wrong (`problem()`), with a disk-space hint
    for `nbytes` of pixels (0: unknown)."""
    import OpenImageIO as oiio

    if not ok:
        err = _error_of(out) or _error_of(oiio)
        raise BakeFailed(f"{dest}: writing failed ({_one_line(err) or 'unknown error'})"
                         f"{_disk_space_hint(tmp, nbytes)}")
    why = problem()
    if why:
        raise BakeFailed(f"{dest}: writing failed (the written file {why})"
                         f"{_disk_space_hint(tmp, nbytes)}")


def _error_of(source: Any) -> str:
    """OpenImageIO's pending error message of `source` (the module, an ImageInput or an
    ImageOutput), or a stand-in when it is not UTF-8 text (a corrupt file's bytes quoted
    in it: pybind11 cannot hand it over)."""
    try:
        return source.geterror()
    except UnicodeDecodeError:
        return "an error whose message is not UTF-8 text (a corrupt file?)"


def _oiio_reason() -> str:
    """OpenImageIO's own words on why it made no writer (e.g. a plugin that could not be
    loaded under ``ulimit -v``), as " (...)", or "" when it gave none."""
    import OpenImageIO as oiio

    why = _one_line(_error_of(oiio))[:160]
    return f" ({why})" if why else ""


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
            err = _error_of(self._out) or _error_of(oiio)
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
            raise InputError(f"cannot write images of type {dest.suffix!r}"
                             f"{_oiio_reason()}", dest)
        if not out.open(tmp, spec):
            raise BakeFailed(f"{dest}: writing failed "
                             f"({_one_line(_error_of(out) or _error_of(oiio))})")
        stream = ImageStream(dest, tmp, out, full[0])
        try:
            yield stream
        except BaseException:
            out.close()
            raise
        ok = out.close()  # EXR and PNG writers flush (and may fail) on close
        if stream.rows != full[0]:
            raise BakeFailed(f"{dest}: writing failed ({stream.rows} of {full[0]} rows)")
        _fail_unless_written(dest, tmp, ok, out, 0, lambda: written_stream_problem(tmp, full))


#: Rows compared at a time when a written image is read back (bounded memory at 8K).
_VERIFY_ROWS = 256


def written_image_problem(path: str, pix: np.ndarray) -> str | None:
    """Why the image file at `path` is not exactly `pix` ((H, W, C), the dtype written),
    or None when it is: a PNG must pass `png_problem` (every chunk complete, CRCs right,
    the image data exactly as long as its header says), then any image must open with
    the right size, channels and type and read back bit for bit equal, in bands of
    `_VERIFY_ROWS` rows. Catches what libpng misses: a short write under a full disk or
    ``ulimit -f`` leaves a truncated file while every call reports success."""
    return _read_back_problem(path, pix.shape, pix)


def written_stream_problem(path: str, shape: tuple[int, int, int]) -> str | None:
    """`written_image_problem` for a streamed image, whose pixels were released band by
    band: the file's structure is checked without decoding a pixel (a PNG by
    `png_problem`, which inflates its image data; an EXR by `exr_problem`, every chunk
    of the offset table present, in order and ending at the end of the file), then its
    header must open with the right size and channels. A truncated file fails either
    check; decoding every row as well (0.1-0.4 CPU s a 2048 map) would add nothing
    against a short write, the failure this guards against."""
    if os.path.getsize(path) == 0:
        return "is empty"
    problem = png_problem(path) if path.lower().endswith(".png") else exr_problem(path)
    if problem:
        return problem
    return _read_back_problem(path, shape, None, rows=False)


def _read_back_problem(path: str, shape: tuple[int, ...], pix: np.ndarray | None, *,
                       rows: bool = True) -> str | None:
    """Why the file at `path` does not open as a (H, W, C) `shape` image, or does not
    read back as `pix` (bit for bit; None: every row must decode), or None. rows=False
    opens the header only (the caller has checked the file's structure)."""
    import OpenImageIO as oiio

    if os.path.getsize(path) == 0:
        return "is empty"
    if rows and path.lower().endswith(".png"):
        problem = png_problem(path)
        if problem:
            return problem
    h, w, c = shape
    inp = oiio.ImageInput.open(path)
    if inp is None:
        return f"cannot be read back ({_one_line(_error_of(oiio))[:160]})"
    try:
        spec = inp.spec()
        if (spec.width, spec.height, spec.nchannels) != (w, h, c):
            return (f"reads back as {spec.width}x{spec.height}x{spec.nchannels}, not "
                    f"{w}x{h}x{c}")
        bits = None if pix is None else pix.view(f"u{pix.dtype.itemsize}")
        for y0 in range(0, h if rows else 0, _VERIFY_ROWS):
            y1 = min(h, y0 + _VERIFY_ROWS)
            band = inp.read_scanlines(0, 0, y0, y1, 0, 0, c, format=spec.format)
            if band is None:
                return f"cannot be read back ({_one_line(_error_of(inp))[:160]})"
            if bits is None:
                continue
            band = np.asarray(band).reshape(y1 - y0, w, c)
            if band.dtype != pix.dtype or not np.array_equal(
                    band.view(bits.dtype), bits[y0:y1]):
                return f"does not read back as written (rows {y0}-{y1 - 1} differ)"
    finally:
        inp.close()
    return None


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Channels per PNG colour type (grey, RGB, palette, grey + alpha, RGBA).
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


#: Bit depths each PNG colour type allows, and libpng's largest width and height (its
#: default user limits: beyond them it prints "libpng error" on stderr and fails).
_PNG_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
_PNG_MAX_SIDE = 1_000_000


def _ihdr_problem(w: int, h: int, depth: int, colour: int, compression: int,
                  filtering: int, interlace: int) -> str | None:
    """What is wrong with a PNG's IHDR fields, as libpng would refuse them, or None."""
    if not (1 <= w <= _PNG_MAX_SIDE and 1 <= h <= _PNG_MAX_SIDE):
        return (f"declares a {w}x{h} image (PNG readers take 1 to {_PNG_MAX_SIDE:,} "
                "pixels a side)")
    if colour not in _PNG_DEPTHS:
        return f"declares colour type {colour}, which PNG does not define"
    if depth not in _PNG_DEPTHS[colour]:
        return f"declares {depth}-bit samples, which colour type {colour} does not allow"
    if compression or filtering or interlace not in (0, 1):
        return "declares a compression, filter or interlace method PNG does not define"
    return None


def png_problem(path: str | os.PathLike, *, header_only: bool = False) -> str | None:
    """Why the PNG file at `path` is incomplete or corrupt, or None: the signature, every
    chunk's length within the file and its CRC, IHDR first, IEND present, and the
    inflated image data exactly the length the header implies (non-interlaced:
    height x (1 + row bytes)). Reads the file once, inflating in 1 MiB pieces, without
    libpng (whose error messages go to stderr).

    header_only : check only what libpng reads when it opens the file for its header
        (the chunks before the first IDAT, which must be there): cheap, for
        `read_header`, where inflating a bomb's image data would take seconds."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if f.read(8) != _PNG_SIGNATURE:
            return "is not a PNG file (bad signature)"
        inflate = zlib.decompressobj()
        raw, header, ended = 0, None, False
        while not ended:
            head = f.read(8)
            if len(head) < 8:
                return "is truncated (it ends before the IEND chunk)"
            length, kind = struct.unpack(">I4s", head)
            name = kind.decode("latin-1")
            if length > size - f.tell() - 4:
                return f"is truncated (its {name} chunk is cut off)"
            data = f.read(length)
            crc = int.from_bytes(f.read(4), "big")
            if zlib.crc32(data, zlib.crc32(kind)) != crc:
                return f"is corrupt (its {name} chunk fails its CRC)"
            if header is None and kind != b"IHDR":
                return "is corrupt (it does not start with IHDR)"
            if kind == b"IHDR":
                if length != 13:
                    return "is corrupt (its IHDR chunk is not 13 bytes)"
                header = struct.unpack(">IIBBBBB", data)
                problem = _ihdr_problem(*header)
                if problem:
                    return f"is corrupt (its IHDR {problem})"
            elif kind == b"IDAT":
                if header_only:
                    return None
                try:
                    while data and not inflate.eof:
                        raw += len(inflate.decompress(data, 1 << 20))
                        data = inflate.unconsumed_tail
                except zlib.error:
                    return "is corrupt (its image data does not inflate)"
            ended = kind == b"IEND"
    if header_only:
        return "is corrupt (it holds no image data, IDAT)"
    w, h, depth, colour, _, _, interlace = header
    if not inflate.eof:
        return "is truncated (its image data ends early)"
    if interlace == 0 and colour in _PNG_CHANNELS:
        need = h * (1 + (w * _PNG_CHANNELS[colour] * depth + 7) // 8)
        if raw != need:
            return f"is corrupt (its image data holds {raw} bytes, its header needs {need})"
    return None


#: Scanlines per chunk of each OpenEXR compression (its header's code): none, rle, zips,
#: zip, piz, pxr24, b44, b44a, dwaa, dwab, htj2k256... (OpenEXR's ImfCompression.h).
_EXR_LINES_PER_CHUNK = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32, 5: 16, 6: 32, 7: 32, 8: 32,
                        9: 256}
_EXR_MAGIC = 20000630
#: Version field flags: tiled, deep data or several parts (not what bakecli writes).
_EXR_NOT_SCANLINE = 0x200 | 0x800 | 0x1000


def exr_problem(path: str | os.PathLike) -> str | None:
    """Why the single-part scanline OpenEXR file at `path` is incomplete, or None: its
    header must end within the file and give a data window and a compression, its
    offset table must follow, and every chunk it lists must lie where the one before it
    ended (from just after the table), hold the scanline the table's order implies and
    a payload no longer than the file, the last ending exactly at the end of the file.
    What a short write leaves (a file cut anywhere, or an offset table never filled in
    because the writer could not seek back to it) fails it, without a pixel decoded:
    the EXR counterpart of `png_problem`'s chunk walk. Damage inside a chunk's
    compressed pixels is not looked for (OpenEXR's zip chunks carry no checksum, and a
    write that reports success does not corrupt them). A tiled, deep or multi-part file
    (which bakecli does not write) returns None unchecked."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        head = f.read(8)
        if len(head) < 8 or struct.unpack("<i", head[:4])[0] != _EXR_MAGIC:
            return "is not an OpenEXR file (bad magic number)"
        if struct.unpack("<i", head[4:])[0] & _EXR_NOT_SCANLINE:
            return None
        attrs = _exr_attributes(f, size)
        if isinstance(attrs, str):
            return attrs
        window, compression = attrs.get("dataWindow"), attrs.get("compression")
        if window is None or len(window) != 16 or not compression:
            return "is corrupt (its header has no data window or compression)"
        _, y_min, _, y_max = struct.unpack("<4i", window)
        per_chunk = _EXR_LINES_PER_CHUNK.get(compression[0])
        if per_chunk is None or y_max < y_min:
            return None
        chunks = (y_max - y_min) // per_chunk + 1
        if 8 * chunks > size - f.tell():
            return "is truncated (it ends inside its offset table)"
        table = f.read(8 * chunks)
        if len(table) < 8 * chunks:
            return "is truncated (it ends inside its offset table)"
        offsets = np.frombuffer(table, "<u8")
        order = np.argsort(offsets, kind="stable")
        ends = f.tell()
        for k in order.tolist():  # file order (a decreasing-y file lists them reversed)
            if int(offsets[k]) != ends:
                return (f"is truncated (chunk {k} of {chunks} is missing from its offset "
                        "table or out of place)")
            f.seek(ends)
            chunk = f.read(8)
            if len(chunk) < 8:
                return f"is truncated (it ends before chunk {k} of {chunks})"
            y, nbytes = struct.unpack("<ii", chunk)
            if y != y_min + k * per_chunk or nbytes < 0:
                return f"is corrupt (chunk {k} of {chunks} has a wrong header)"
            ends += 8 + nbytes
            if ends > size:
                return f"is truncated (chunk {k} of {chunks} is cut off)"
        if ends != size:
            return f"is corrupt ({size - ends} bytes after its last chunk)"
    return None


def _exr_attributes(f, size: int) -> dict[str, bytes] | str:
    """The header attributes of the OpenEXR file `f` (positioned after its version
    field): name -> raw value bytes, or the one-line problem when the header runs past
    the file's `size` (the attributes end with an empty name)."""
    attrs: dict[str, bytes] = {}
    while True:
        name = _exr_string(f)
        if name is None:
            return "is truncated (it ends inside its header)"
        if not name:
            return attrs
        kind, length = _exr_string(f), f.read(4)
        if kind is None or len(length) < 4:
            return "is truncated (it ends inside its header)"
        n = struct.unpack("<i", length)[0]
        if n < 0 or n > size - f.tell():
            return "is truncated (it ends inside its header)"
        attrs[name] = f.read(n)


def _exr_string(f) -> str | None:
    """A NUL-terminated header name of at most 255 bytes (OpenEXR's long-name limit), or
    None when the file ends first."""
    raw = bytearray()
    while len(raw) <= 256:
        b = f.read(1)
        if not b:
            return None
        if b == b"\0":
            return raw.decode("latin-1")
        raw += b
    return None


@dataclass(frozen=True)
class ImageHeader:
    """What an image file's header says, read without decoding its pixels
    (`read_header`).

    width, height, channels : its size; channel_names as stored ("" names none).
    dtype : the numpy dtype `read_image` decodes it to (float32 for float files, else
        the stored integer type); `stored` OpenImageIO's name of the stored type
        ("half", "float", "uint8", "uint16"); is_float: float pixels.
    format_name : OpenImageIO's format name ("openexr", "png"); meta its attributes
        as strings; is_png: the file is a PNG (by its name or its signature).
    """

    path: str
    width: int
    height: int
    channels: int
    channel_names: tuple[str, ...]
    dtype: np.dtype
    stored: str
    is_float: bool
    format_name: str
    meta: dict[str, str]
    is_png: bool

    @property
    def texels(self) -> int:
        return self.width * self.height

    @property
    def nbytes(self) -> int:
        """Bytes of the decoded pixels (`read_image`'s array)."""
        return self.texels * self.channels * self.dtype.itemsize


def read_header(path: str | os.PathLike) -> ImageHeader:
    """The header of the image at `path` (size, channels, type, attributes) without
    decoding a pixel: what a reader checks before it decodes (`check_decode_memory`).

    Raises `InputError` naming the file when it is missing, not a regular file, not an
    image, or (a PNG) corrupt before its image data.
    """
    import OpenImageIO as oiio

    p = Path(path)
    if not p.exists():
        raise InputError("image file does not exist", p)
    if p.is_dir():
        raise InputError("is a directory, not an image", p)
    from .inputfile import MAX_IMAGE_BYTES, check_regular_file

    check_regular_file(p, "image", MAX_IMAGE_BYTES)
    is_png = p.suffix.lower() == ".png" or _has_png_signature(p)
    if is_png:
        problem = png_problem(p, header_only=True)  # before libpng, whose errors go to stderr
        if problem:
            raise InputError(f"cannot read image (the file {problem})", p)
    inp = _open_input(p)
    try:
        spec = inp.spec()
        fmt = spec.format.basetype
        is_float = fmt in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
        if is_float:
            dtype = np.dtype(np.float32)
        else:
            dtype = {oiio.UINT8: np.uint8, oiio.INT8: np.int8, oiio.UINT16: np.uint16,
                     oiio.INT16: np.int16, oiio.UINT32: np.uint32,
                     oiio.INT32: np.int32}.get(fmt)
            if dtype is None:
                raise InputError(f"cannot read image (pixels of type {spec.format} are "
                                 "not supported)", p)
            dtype = np.dtype(dtype)
        if spec.width < 1 or spec.height < 1 or spec.nchannels < 1:
            raise InputError(f"cannot read image (its header declares "
                             f"{spec.width}x{spec.height} pixels of {spec.nchannels} "
                             "channels)", p)
        return ImageHeader(
            str(p), int(spec.width), int(spec.height), int(spec.nchannels),
            tuple(str(n) for n in spec.channelnames), dtype, str(spec.format), is_float,
            str(inp.format_name()), _attributes(spec, p), is_png)
    finally:
        inp.close()


def _attributes(spec, p: Path) -> dict[str, str]:
    """The attributes of an image's `spec` as strings; `InputError` naming the file for
    one that is not UTF-8 text (a corrupt header: OpenImageIO cannot hand it over)."""
    meta = {}
    for i, attr in enumerate(spec.extra_attribs):
        try:
            name = attr.name
            meta[name] = str(attr.value)
        except UnicodeDecodeError:
            which = f"attribute {name!r}" if "name" in locals() else f"attribute {i + 1}"
            raise InputError(f"cannot read image (its {which} is not UTF-8 text; a "
                             "corrupt header?)", p) from None
    return meta


def _open_input(p: Path):
    """OpenImageIO's ImageInput of `p`, opened; `InputError` naming it when it cannot.
    A name that is not UTF-8 (OpenImageIO takes UTF-8 only) is opened by another name of
    the same file (`fsnames.library_path`)."""
    import OpenImageIO as oiio

    from .fsnames import library_path

    with library_path(p) as name:
        inp = oiio.ImageInput.open(name)
    if inp is None:
        msg = _error_of(oiio).strip().splitlines()
        raise InputError(f"cannot read image ({msg[0][:160] if msg else 'unknown format'})", p)
    return inp


#: Bytes a decoded image's reader needs per texel beyond its pixels, by default: the
#: decoded values of a map (`mapfile.read_map`: float32 vectors and their temporaries).
DECODE_BYTES_PER_TEXEL = 24
#: Bytes the readers' process needs beyond the pixels, whatever their size (the
#: decoder's buffers, numpy's temporaries of a row band).
DECODE_RESERVE = 64 * 2**20


def decode_memory_needed(header: ImageHeader, work_per_texel: int) -> int:
    """Bytes decoding the image of `header` and using it takes: its pixels, then
    `work_per_texel` bytes a texel for what the reader does with them."""
    return header.nbytes + header.texels * work_per_texel + DECODE_RESERVE


def memory_problem(need: int) -> str | None:
    """Why `need` bytes would not fit in this process (the memory available, a cgroup's
    limit included, and the address space left under ``ulimit -v``: `system.py`), or
    None when they fit."""
    from .system import address_space_left, available_cores, available_memory

    avail = available_memory()
    if avail and need > avail:
        return f"this machine has {avail / 2**30:.2f} GiB available"
    # the decoders' threads (OpenImageIO's pool) reserve address space too; a few count,
    # not one a core (at 64 cores, 4.5 GiB: no image would be read under ulimit -v 4G)
    space = address_space_left(min(4, available_cores()))
    if space is not None and need > space:
        return f"the address-space limit (ulimit -v) leaves {space / 2**30:.2f} GiB"
    return None


def check_decode_memory(header: ImageHeader, work_per_texel: int = DECODE_BYTES_PER_TEXEL
                        ) -> None:
    """Refuse, before a pixel is decoded, an image whose decoded pixels and the reader's
    `work_per_texel` would not fit in the memory this process may use
    (`memory_problem`). Raises `InputError` naming the file (exit 2): the size comes
    from its header, so a small file that declares a huge image (a decompression bomb)
    is refused in milliseconds instead of taking the machine's memory."""
    need = decode_memory_needed(header, work_per_texel)
    why = memory_problem(need)
    if why:
        raise InputError(
            f"a {header.width}x{header.height} image of {header.channels} {header.stored} "
            f"channels needs about {need / 2**30:.2f} GiB of memory to read; {why}",
            header.path)


def read_image(path: str | os.PathLike, *, work_per_texel: int = DECODE_BYTES_PER_TEXEL
               ) -> tuple[np.ndarray, dict[str, str], bool]:
    """Read an image: (pixels (H, W, C) in the file's own dtype, metadata, is_float).

    The header is read first (`read_header`), and an image whose pixels and
    `work_per_texel` bytes a texel (what the caller will do with them) would not fit in
    memory is refused before it is decoded (`check_decode_memory`).
    Raises `InputError` naming the file when it is missing, unreadable or too large.
    """
    header = read_header(path)
    check_decode_memory(header, work_per_texel)
    return decode_image(header)


def decode_image(header: ImageHeader) -> tuple[np.ndarray, dict[str, str], bool]:
    """The pixels of the image `read_header` gave `header` of: `read_image` without its
    checks of the header (the caller made them)."""
    p = Path(header.path)
    if header.is_png:
        problem = png_problem(p)  # before libpng, whose errors go to stderr
        if problem:
            raise InputError(f"cannot read image (the file {problem})", p)
    inp = _open_input(p)
    try:
        spec = inp.spec()
        if (spec.width, spec.height, spec.nchannels) != (
                header.width, header.height, header.channels):
            raise InputError("cannot read image (it changed while it was read)", p)
        try:
            pixels = inp.read_image(format="float" if header.is_float else spec.format)
        except MemoryError:
            raise InputError(f"out of memory reading a {header.width}x{header.height} "
                             "image", p) from None
        if pixels is None:
            raise InputError(f"cannot read image ({_one_line(_error_of(inp))[:160]})", p)
        meta = _attributes(spec, p)
    finally:
        inp.close()
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.shape != (header.height, header.width, header.channels):
        raise InputError(f"cannot read image (it decodes to {pixels.shape}, its header "
                         f"says {header.height}x{header.width}x{header.channels})", p)
    return pixels, meta, header.is_float


def _has_png_signature(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == _PNG_SIGNATURE

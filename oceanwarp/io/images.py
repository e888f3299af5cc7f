"""Frame files: linear half-float EXR and display PNG, through OpenImageIO.

This is the only module that imports OpenImageIO. Every write goes to a
temporary file in the destination folder, is verified whole (the writer's own error,
a non-empty file, every pixel read back with the spec that was written, `fsync`) and
only then renamed into place, so an interrupted run or a full disk never leaves a
truncated image under a final name. A failed write names the final path and the
system's reason ("no space left on device"), and leaves no temporary behind.
"""

from __future__ import annotations

import os
import signal
import tempfile
import threading
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import numpy as np

from oceanwarp.schema import ExrCompression
from oceanwarp.util import native_stderr


class ImageIOError(OSError):
    """An image could not be read or written; the message names the path."""


def _oiio():
    try:
        import OpenImageIO as oiio
    except ImportError as e:  # pragma: no cover - dependency is mandatory
        raise ImageIOError("OpenImageIO is not installed: pip install openimageio") from e
    return oiio


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_read_umask()  # what open() would give; mkstemp gives 0600


_DEFERRED = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def _signals_deferred():
    """Hold SIGINT/SIGTERM until the block ends, so a file is either whole or absent.

    A signal that arrives meanwhile is recorded and raised again as soon as the
    block is done, so the usual handler (KeyboardInterrupt, or the CLI's SIGTERM
    handler) runs right after the write. Handlers are swapped rather than the
    thread's signal mask changed: the kernel may deliver a signal to any thread
    (Warp launch threads included), and Python then handles it in the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    old = {s: signal.getsignal(s) for s in _DEFERRED}

    def hold(signum, frame):
        pending.append(signum)

    for s in _DEFERRED:
        signal.signal(s, hold)
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(pending):
            signal.raise_signal(s)


PROBE_BYTES = 1 << 16
"""Bytes appended to a failed temporary to learn why its writes failed (see `_probe`)."""


def _probe(tmp: str | Path) -> OSError | None:
    """The system's reason a write to `tmp` failed, where the writer's message lost it.

    libpng and OpenEXR report a full disk as "File output failed" or not at all; one
    more block appended to the temporary (removed right after) meets the same full disk,
    quota, file-size limit or I/O error, this time with its errno.
    """
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_APPEND)
    except OSError as e:
        return e
    try:
        os.write(fd, bytes(PROBE_BYTES))
        os.fsync(fd)
    except OSError as e:
        return e
    finally:
        os.close(fd)
    return None


def _reason(e: OSError) -> str:
    """'no space left on device': the strerror of `e`, lower case, for one-line errors."""
    text = e.strerror or (os.strerror(e.errno) if e.errno else str(e))
    return text[:1].lower() + text[1:]


def write_failed(path: str | Path, tmp: str | Path | None, detail: str) -> ImageIOError:
    """The error of a failed write of `path` (through temporary `tmp`): the system's
    reason when a probe of the temporary finds one, else the writer's `detail`."""
    if tmp is not None and os.path.exists(tmp):
        cause = _probe(tmp)
    else:  # the writer removed its file: probe a new one in the same folder
        try:
            fd, probe = tempfile.mkstemp(prefix=f".{Path(path).name}.", suffix=".tmp",
                                         dir=Path(path).parent)
        except OSError as e:
            cause = e
        else:
            os.close(fd)
            try:
                cause = _probe(probe)
            finally:
                os.unlink(probe)
    if tmp is not None:
        detail = detail.replace(str(tmp), str(path))
    return ImageIOError(f"{path}: write failed: {_reason(cause) if cause else detail}")


IMAGE_SUFFIXES = (".png", ".exr", ".tif", ".tiff", ".jpg", ".jpeg")


def _not_empty(tmp: Path) -> None:
    """The default check of `atomic_path`: the file is not empty, and an image (by its
    suffix: a copied golden, a plot) decodes whole."""
    if tmp.stat().st_size == 0:
        raise ImageIOError("the file is empty")
    if tmp.suffix.lower() in IMAGE_SUFFIXES:
        spec = _header(tmp)
        verify_image(tmp, spec.width, spec.height, spec.nchannels, str(spec.format))


def _header(path: Path):
    oiio = _oiio()
    with native_stderr.filtered(_DECODER_NOISE):
        inp = oiio.ImageInput.open(str(path))
        if inp is None:
            raise ImageIOError(f"the file does not read back: "
                               f"{oiio.geterror() or 'unreadable header'}")
        spec = inp.spec()
        inp.close()
    return spec


def _fsync(tmp: Path) -> None:
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)  # a delayed write error (NFS, a quota) is reported here
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | Path, suffix: str | None = None,
                verify: Callable[[Path], None] | None = _not_empty):
    """Yield a temporary path beside `path`; rename it onto `path` only when it is whole.

    After the block, `verify(tmp)` (default: the file is not empty) must pass and the
    data must reach the disk (`fsync`) before the rename; a failure names `path` and the
    system's reason ("no space left on device"). An exception (Ctrl-C included) inside
    the block removes the temporary; an OSError the block raises while writing (Python's
    file writes, a copy) becomes an `ImageIOError` naming `path`. SIGINT and SIGTERM are
    held while the temporary is created and while it is renamed, so an interrupted run
    leaves the finished file or nothing. Short writes (frame images) hold the signals
    for the whole write with `_signals_deferred`; long ones (a USD export) stay
    interruptible.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ImageIOError(f"{path.parent}: cannot create folder: {e.strerror}") from e
    suffix = suffix if suffix is not None else path.suffix
    with _signals_deferred():
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + suffix,
                                       dir=path.parent)
        except OSError as e:
            raise ImageIOError(f"{path}: cannot write: {_reason(e)}") from e
        os.close(fd)
    try:
        try:
            yield Path(tmp)
            if verify is not None:
                try:
                    verify(Path(tmp))
                except ImageIOError as e:
                    raise write_failed(path, tmp, str(e)) from None
            _fsync(Path(tmp))
        except ImageIOError:
            raise
        except OSError as e:
            if e.filename not in (None, tmp, str(path)):
                raise  # about another file (the source of a copy, say)
            raise write_failed(path, tmp, _reason(e)) from e
        with _signals_deferred():
            os.chmod(tmp, _FILE_MODE)
            os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _write(path: Path, pixels: np.ndarray, fmt: str, attributes: dict | None = None,
           channels: tuple[tuple[str, str], ...] | None = None):
    oiio = _oiio()
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    if channels:  # (name, format) of each channel: a layered EXR (`exr_layers`)
        spec.channelnames = tuple(name for name, _ in channels)
        spec.channelformats = tuple(oiio.TypeDesc(f) for _, f in channels)
        fmt = "float" if any(f == "float" for _, f in channels) else fmt  # as it reads back
    for key, value in (attributes or {}).items():
        if isinstance(value, TypedAttribute):
            spec.attribute(key, oiio.TypeDesc(value.type), value.values)
        else:
            spec.attribute(key, value)

    def whole(tmp: Path) -> None:
        verify_image(tmp, w, h, c, fmt)

    with _signals_deferred(), atomic_path(path, verify=whole) as tmp:
        out = oiio.ImageOutput.create(str(path))
        if out is None:
            raise ImageIOError(f"{path}: no writer for this format: {oiio.geterror()}")
        # ImageOutput.create picks the format from the final name; open the temp file.
        if not out.open(str(tmp), spec):
            raise write_failed(path, tmp, out.geterror() or "cannot open")
        closed = False
        try:
            ok = out.write_image(np.ascontiguousarray(pixels))
            err = out.geterror()
            ok = out.close() and ok
            closed = True
        finally:
            if not closed:  # close before the temporary is removed, or it may reappear
                out.close()
        if not ok:
            raise write_failed(path, tmp, err or out.geterror() or "the writer failed")


def verify_image(path: str | Path, width: int, height: int, channels: int,
                 fmt: str) -> None:
    """Raise `ImageIOError` unless `path` decodes whole: the header gives this size,
    channel count and pixel format, and every pixel reads back (a file cut short by a
    full disk fails here even where its writer said nothing: libpng does not)."""
    oiio = _oiio()
    size = os.path.getsize(path)
    if size == 0:
        raise ImageIOError("the file is empty")
    with native_stderr.filtered(_DECODER_NOISE):
        inp = oiio.ImageInput.open(str(path))
        if inp is None:
            raise ImageIOError(f"the file does not read back ({size} bytes): "
                               f"{oiio.geterror() or 'unreadable header'}")
        try:
            spec = inp.spec()
            got = (spec.width, spec.height, spec.nchannels, str(spec.format))
            if got != (width, height, channels, str(oiio.TypeDesc(fmt))):
                raise ImageIOError(f"the file reads back as {got[0]}x{got[1]}x{got[2]} "
                                   f"{got[3]}, not {width}x{height}x{channels} {fmt}")
            pixels = inp.read_image(0, 0, 0, spec.nchannels, spec.format)
            if pixels is None or inp.has_error:
                raise ImageIOError(f"the file is incomplete ({size} bytes): "
                                   f"{inp.geterror() or 'pixels do not read back'}")
        finally:
            inp.close()


_DECODER_NOISE = (b"libpng error", b"libpng warning")
"""What libpng prints on fd 2 (not through OpenImageIO's errors) reading a cut file."""


class TypedAttribute(NamedTuple):
    """An attribute of an explicit OpenImageIO type ("vector", "matrix", "float[8]")."""

    type: str
    values: tuple


EXR_STANDARD_ATTRIBUTES = frozenset({"chromaticities", "worldToCamera", "worldToNDC",
                                     "oiio:ColorSpace"})
"""Metadata keys written under their own name as OpenEXR's standard attributes
(chromaticities: 8 floats, the xy of R, G, B and white; the others 4 x 4 matrices
for row vectors, p' = p M) rather than as ``oceanwarp:<key>``. ``oiio:ColorSpace``
(the scene-linear colour space) OpenImageIO writes as OpenEXR's ``colorInteropID``."""
EXR_ONLY_ATTRIBUTES = frozenset({"chromaticities", "oiio:ColorSpace"})
"""Metadata of the scene-linear EXR that the display PNG does not carry."""


def exr_attribute(value):
    """A metadata value as an EXR attribute that keeps its numbers: an int or float as
    itself, a bool as 0/1, three numbers as a float vector (V3f), a 4 x 4 as a matrix
    (M44f), other numbers as a float array; anything else as text."""
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, np.integer | np.floating):
        return value.item()
    if isinstance(value, list | tuple | np.ndarray):
        a = np.asarray(value)
        if a.size == 0 or a.dtype.kind not in "iuf":
            return " ".join(str(x) for x in np.ravel(a))
        flat = tuple(float(x) for x in a.astype(np.float32).ravel())
        if a.shape == (4, 4):
            return TypedAttribute("matrix", flat)
        if a.shape == (3,):
            return TypedAttribute("vector", flat)
        return TypedAttribute(f"float[{a.size}]", flat)
    return value


EXR_COMPRESSIONS = tuple(m.value for m in ExrCompression)
"""OpenEXR's compression methods that `write_exr` takes: those of ``render.exr_compression``
(`schema.ExrCompression`)."""


def write_exr(path: str | Path, rgb: np.ndarray, metadata: dict | None = None,
              layers: dict | None = None, compression: str = "zip") -> None:
    """Write scene-linear RGB (H x W x 3, float) as a half-float EXR with metadata, and
    the named `layers` beside it in the same file (see `exr_layers`), compressed by one
    of `EXR_COMPRESSIONS` (``render.exr_compression``).

    `metadata` keys become `oceanwarp:<key>` attributes typed by `exr_attribute`
    (numbers stay numbers); keys in `EXR_STANDARD_ATTRIBUTES` keep their own name.
    """
    rgb = np.asarray(rgb, dtype=np.float32)
    _check_rgb(rgb, path)
    compression = str(compression)
    if compression not in EXR_COMPRESSIONS:
        raise ValueError(f"EXR compression must be one of {', '.join(EXR_COMPRESSIONS)}, "
                         f"got {compression!r}")
    attrs = {"compression": compression}
    for k, v in (metadata or {}).items():
        name = k if k in EXR_STANDARD_ATTRIBUTES else f"oceanwarp:{k}"
        attrs[name] = exr_attribute(v)
    pixels, channels = exr_layers(rgb, layers, path)
    _write(Path(path), pixels, "half", attrs, channels)


def exr_layers(rgb: np.ndarray, layers: dict | None, path) -> tuple[np.ndarray, tuple | None]:
    """The pixels and (name, format) channels of a layered EXR: the beauty as ``R G B``
    (half) first, so every reader of a plain RGB EXR still finds it, then each layer.

    `layers` maps a layer to ``(channel names, H x W x C array, "half" or "float")``, the
    names as Nuke and Blender read them (``sky.R``, ``Z``, ``P.X``, ``forward.u``). No
    layers: (rgb, None), the plain file.
    """
    if not layers:
        return rgb, None
    h, w = rgb.shape[:2]
    planes, channels = [rgb], [(c, "half") for c in "RGB"]
    for layer, (names, pixels, fmt) in layers.items():
        a = np.asarray(pixels, dtype=np.float32)
        if a.ndim == 2:
            a = a[..., None]
        if a.shape != (h, w, len(names)) or fmt not in ("half", "float"):
            raise ValueError(f"{path}: layer {layer}: expected {h} x {w} x {len(names)} "
                             f"half or float, got {a.shape} {fmt}")
        planes.append(a)
        channels += [(n, fmt) for n in names]
    taken = [n for n, _ in channels]
    if len(set(taken)) != len(taken):
        raise ValueError(f"{path}: channel names repeat: {taken}")
    return np.concatenate(planes, axis=-1), tuple(channels)


def png_text(value) -> str:
    """A metadata value as PNG text: numbers in full precision, lists space-separated."""
    if isinstance(value, list | tuple | np.ndarray):
        return " ".join(png_text(x) for x in np.ravel(np.asarray(value, dtype=object)))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


def encode_display(display: np.ndarray, bits: int) -> np.ndarray:
    """Quantise display-referred values in [0, 1] to uint8 or uint16 code values."""
    if bits not in (8, 16):
        raise ValueError(f"PNG bit depth must be 8 or 16, got {bits}")
    peak = 255 if bits == 8 else 65535
    q = np.rint(np.clip(display, 0.0, 1.0) * peak)
    return q.astype(np.uint8 if bits == 8 else np.uint16)


PNG_FILTER_SUB = 16
"""libpng's PNG_FILTER_SUB: each byte minus its left neighbour. On rendered frames it
compressed better than libpng's adaptive choice at every zlib level, several times
faster (1080p at level 1: 56 ms against 98 ms; at level 6: 275 ms, 1.29 MB against
325 ms, 1.35 MB)."""


def write_png(path: str | Path, display: np.ndarray, bits: int = 8,
              metadata: dict | None = None, compression: int = 1) -> None:
    """Write display-referred RGB in [0, 1] (already tonemapped and encoded) as PNG.

    ``compression`` is the zlib level, 0 to 9 (``render.png_compression``).
    """
    if not 0 <= int(compression) <= 9:
        raise ValueError(f"PNG compression must be a zlib level 0 to 9, got {compression}")
    display = np.asarray(display, dtype=np.float32)
    _check_rgb(display, path)
    q = encode_display(display, bits)
    attrs = {"oiio:ColorSpace": "sRGB", "png:compressionLevel": int(compression),
             "png:filter": PNG_FILTER_SUB}
    for k, v in (metadata or {}).items():
        if k not in EXR_ONLY_ATTRIBUTES:  # the PNG says sRGB already (oiio:ColorSpace)
            attrs[f"oceanwarp:{k}"] = png_text(v)
    _write(Path(path), q, "uint8" if bits == 8 else "uint16", attrs)


def _check_rgb(a: np.ndarray, path) -> None:
    if a.ndim != 3 or a.shape[2] not in (1, 3, 4):
        raise ValueError(f"{path}: expected an H x W x 3 image, got shape {a.shape}")


def read_image(path: str | Path) -> tuple[np.ndarray, dict]:
    """Read an image as float32 H x W x C (PNG code values scaled to [0, 1]) and its metadata."""
    oiio = _oiio()
    path = Path(path)
    if not path.is_file():
        raise ImageIOError(f"{path}: no such image")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ImageIOError(f"{path}: cannot read: {oiio.geterror()}")
    try:
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if pixels is None:
            raise ImageIOError(f"{path}: cannot read pixels: {inp.geterror()}")
        meta = {}
        for attr in spec.extra_attribs:
            if attr.name.startswith("oceanwarp:"):
                meta[attr.name.split(":", 1)[1]] = attr.value
    finally:
        inp.close()
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width,
                                                          spec.nchannels)
    return pixels, meta


def read_png_codes(path: str | Path) -> np.ndarray:
    """Read a PNG's integer code values exactly (uint8 or uint16), H x W x C."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ImageIOError(f"{path}: cannot read: {oiio.geterror()}")
    try:
        spec = inp.spec()
        fmt = "uint16" if spec.format == oiio.TypeDesc("uint16") else "uint8"
        pixels = inp.read_image(0, 0, 0, spec.nchannels, fmt)
    finally:
        inp.close()
    return np.asarray(pixels).reshape(spec.height, spec.width, spec.nchannels)


def image_is_complete(path: str | Path) -> bool:
    """True when the file exists and OpenImageIO reads all of its pixels."""
    try:
        read_image(path)
    except (ImageIOError, OSError, ValueError):
        return False
    return True

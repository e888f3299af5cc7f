"""Frame files: linear half-float EXR and display PNG, through OpenImageIO.

This is the only module that imports OpenImageIO. Every write goes to a
temporary file in the destination folder and is renamed into place, so an
interrupted run never leaves a truncated image under a final name.
"""

from __future__ import annotations

import os
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

import numpy as np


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


@contextmanager
def atomic_path(path: str | Path, suffix: str | None = None):
    """Yield a temporary path beside `path`; rename it onto `path` only on success.

    An exception (Ctrl-C included) inside the block removes the temporary; SIGINT
    and SIGTERM are held while the temporary is created and while it is renamed,
    so an interrupted run leaves the finished file or nothing. Short writes (frame
    images) hold the signals for the whole write with `_signals_deferred`; long ones
    (a USD export) stay interruptible.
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
            raise ImageIOError(f"{path}: cannot write: {e.strerror}") from e
        os.close(fd)
    try:
        yield Path(tmp)
        with _signals_deferred():
            os.chmod(tmp, _FILE_MODE)
            os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _write(path: Path, pixels: np.ndarray, fmt: str, attributes: dict | None = None):
    oiio = _oiio()
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    for key, value in (attributes or {}).items():
        spec.attribute(key, value)
    with _signals_deferred(), atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(path))
        if out is None:
            raise ImageIOError(f"{path}: no writer for this format: {oiio.geterror()}")
        # ImageOutput.create picks the format from the final name; open the temp file.
        if not out.open(str(tmp), spec):
            raise ImageIOError(f"{path}: cannot write: {out.geterror()}")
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
            raise ImageIOError(f"{path}: write failed: {err or out.geterror()}")
        if tmp.stat().st_size == 0:
            raise ImageIOError(f"{path}: write failed: empty file (disk full?)")


def write_exr(path: str | Path, rgb: np.ndarray, metadata: dict | None = None) -> None:
    """Write scene-linear RGB (H x W x 3, float) as a half-float EXR with metadata.

    `metadata` keys become `oceanwarp:<key>` string/float/int attributes.
    """
    rgb = np.asarray(rgb, dtype=np.float32)
    _check_rgb(rgb, path)
    attrs = {"compression": "zip"}
    for k, v in (metadata or {}).items():
        if isinstance(v, bool):
            v = int(v)
        if isinstance(v, list | tuple):
            v = " ".join(f"{x:g}" if isinstance(x, float) else str(x) for x in v)
        attrs[f"oceanwarp:{k}"] = v
    _write(Path(path), rgb, "half", attrs)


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
        attrs[f"oceanwarp:{k}"] = str(v)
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

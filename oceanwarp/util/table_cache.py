"""Tables computed once and kept between processes, beside Warp's compiled kernels.

Some start-up work gives the same arrays every time for the same inputs and library
versions: colour-science's observer tables (`render.optics`; importing colour-science
alone takes 2-2.5 s) and the OCIO display LUT of a built-in config (`render.colour`).
`kept(name, key, compute)` returns ``compute()`` -- a dict of numpy arrays -- read from
``<kernel cache>/oceanwarp-tables/<name>-<hash of key>.npz`` when that file is there,
else computed and written there atomically (a temporary file, then a rename) for the
next process (the temporary named after the process and thread, so concurrent writers
never share one). The key must hold everything the arrays depend on: library versions
and `source_digest` of the module that computes them (so that editing that code never
reads an old table). A missing, unreadable or truncated file, or a cache that cannot be
written, only means computing the arrays again; ``OCEANWARP_KERNEL_CACHE`` moves this
folder with the kernels, and deleting it is always safe.
"""

from __future__ import annotations

import functools
import hashlib
import os
import threading
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

FOLDER = "oceanwarp-tables"
"""Sub-folder of the kernel cache that holds the kept tables."""


def source_digest(module_file: str) -> str:
    """A digest of a module's source file, for the keys of the tables it computes
    ("unreadable" where the source is not a file, as in a zipped install)."""
    try:
        return hashlib.sha1(Path(module_file).read_bytes()).hexdigest()[:16]
    except OSError:
        return "unreadable"


@functools.cache
def package_digest() -> str:
    """A digest of every source file of the oceanwarp package, for the keys of tables
    computed by kernels and code spread over several modules (the renderer's: any edit
    of the package computes them again)."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha1()
    try:
        for p in sorted(root.rglob("*.py")):
            h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes())
    except OSError:
        return "unreadable"
    return h.hexdigest()[:16]


def device_key(device) -> tuple:
    """What a table computed by Warp kernels on ``device`` depends on besides its inputs:
    Warp's version and the device (CPU compiler flags, or the GPU's name and
    architecture), since other builds may differ in the last bits."""
    from oceanwarp.util import warp_runtime

    wp = warp_runtime.init()
    device = wp.get_device(device)
    if device.is_cuda:
        where = ("cuda", device.name, int(device.arch))
    else:
        where = ("cpu", warp_runtime.cpu_flags_override(), wp.config.cpu_compiler_flags
                 if hasattr(wp.config, "cpu_compiler_flags") else None)
    return (wp.config.version, *where)


def array_digest(*arrays) -> str:
    """A digest of arrays' shapes, types and bytes (numpy or Warp), for keys whose input
    is itself a computed table."""
    h = hashlib.sha1()
    for a in arrays:
        a = np.ascontiguousarray(a.numpy() if hasattr(a, "numpy") else a)
        h.update(repr((a.shape, a.dtype.str)).encode() + a.tobytes())
    return h.hexdigest()[:16]


def struct_key(value) -> tuple:
    """The field values of a Warp struct instance as a key (vectors as float tuples)."""
    out = []
    for name in value._cls.vars:
        v = getattr(value, name)
        out.append((name, tuple(float(x) for x in np.ravel(np.asarray(v)))))
    return tuple(out)


def _plain(value):
    """``value`` with numpy scalars and arrays as Python numbers and tuples: their repr
    follows numpy's print options, which a library may change (colour-science sets the
    legacy ones), and a key must name one file whatever was imported before."""
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    if isinstance(value, list | tuple):
        return tuple(_plain(v) for v in value)
    if isinstance(value, dict):
        return tuple((_plain(k), _plain(v)) for k, v in value.items())
    return value


def path_for(name: str, key: tuple) -> Path | None:
    """The file of table ``name`` for ``key``; None where Warp has no cache folder."""
    from oceanwarp.util import warp_runtime

    folder = warp_runtime.init().config.kernel_cache_dir
    if not folder:
        return None
    digest = hashlib.sha1(repr(_plain(key)).encode()).hexdigest()[:16]
    return Path(folder) / FOLDER / f"{name}-{digest}.npz"


def kept(name: str, key: tuple, compute: Callable[[], dict[str, np.ndarray]]
         ) -> dict[str, np.ndarray]:
    """``compute()``, kept in the kernel cache under ``name`` and ``key`` (module doc)."""
    path = path_for(name, key)
    if path is not None:
        try:
            with np.load(path) as f:
                return {k: f[k].copy() for k in f.files}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            pass
    arrays = compute()
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"{path.stem}.{os.getpid()}.{threading.get_ident()}.tmp.npz")
            try:
                np.savez(tmp, **arrays)
                os.replace(tmp, path)
            finally:
                tmp.unlink(missing_ok=True)
        except OSError:
            pass
    return arrays


__all__ = ["FOLDER", "array_digest", "device_key", "kept", "package_digest", "path_for",
           "source_digest", "struct_key"]

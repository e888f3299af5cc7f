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


def path_for(name: str, key: tuple) -> Path | None:
    """The file of table ``name`` for ``key``; None where Warp has no cache folder."""
    from oceanwarp.util import warp_runtime

    folder = warp_runtime.init().config.kernel_cache_dir
    if not folder:
        return None
    digest = hashlib.sha1(repr(key).encode()).hexdigest()[:16]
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


__all__ = ["FOLDER", "kept", "path_for", "source_digest"]

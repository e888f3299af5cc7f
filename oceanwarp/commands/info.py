"""`oceanwarp info`: versions of oceanwarp and its dependencies, Warp devices, the CPU
compiler flags in force, kernel cache and the tables kept beside it."""

from __future__ import annotations

import sys

from oceanwarp.commands import common
from oceanwarp.version import __version__

DISTRIBUTIONS = ("warp-lang", "numpy", "OpenImageIO", "colour-science", "scikit-image",
                 "usd-core", "PyYAML", "pydantic", "rich")


EXAMPLES = """\
examples:
  oceanwarp info
  oceanwarp info -v        also where each package is installed, and device details
"""


def setup(p) -> None:
    pass


def run(args, console: common.Console) -> int:
    from importlib import metadata

    from oceanwarp.util import warp_runtime

    print(f"oceanwarp {__version__}")
    print(f"python {sys.version.split()[0]}")
    for dist in DISTRIBUTIONS:
        try:
            v = metadata.version(dist)
        except metadata.PackageNotFoundError:
            v = "not installed"
        print(f"{dist} {v}")
        if v != "not installed":
            console.debug(f"  {dist}: {metadata.distribution(dist).locate_file('')}")
    wp = warp_runtime.init(quiet=True)
    print("warp devices:")
    for d in wp.get_devices():
        extra = f" ({d.name})" if d.is_cuda else ""
        print(f"  {d.alias}{extra}")
        if d.is_cuda:
            console.debug(f"    arch sm_{d.arch}, {d.total_memory / 2**30:.1f} GiB")
        else:
            import os

            console.debug(f"    {os.cpu_count()} CPU core(s)")
    for line in cpu_flags_lines(wp):
        print(line)
    print(f"kernel cache: {wp.config.kernel_cache_dir}")
    print(kept_tables_line(wp))
    return common.EXIT_OK


def kept_tables_line(wp) -> str:
    """Where the tables kept between processes are (`util.table_cache`), how many and
    how large: deleting that folder is always safe."""
    from pathlib import Path

    from oceanwarp.util import table_cache

    if not wp.config.kernel_cache_dir:
        return "kept tables: none (no kernel cache)"
    folder = Path(wp.config.kernel_cache_dir) / table_cache.FOLDER
    files = sorted(folder.glob("*.npz")) if folder.is_dir() else []
    size = sum(f.stat().st_size for f in files) / 1e6
    return (f"kept tables: {folder} ({len(files)} file(s), {size:.1f} MB; "
            "safe to delete)")


def cpu_flags_lines(wp) -> list[str]:
    """The CPU compiler flags every kernel module is built with, as `info` prints them:
    one line when ``OCEANWARP_CPU_FLAGS`` sets them all, else one per module group."""
    from oceanwarp.ocean import fft
    from oceanwarp.render import colour, march, renderer
    from oceanwarp.util import warp_runtime

    override = warp_runtime.cpu_flags_override()
    if override is not None:
        shown = repr(override) + (" (Warp's generic CPU target)" if not override else "")
        return [f"cpu compiler flags: {shown}, every kernel module "
                f"({warp_runtime.CPU_FLAGS_ENV})"]
    warp_default = wp.config.cpu_compiler_flags
    warp_default = "-march=native" if warp_default is None else warp_default
    return [f"cpu compiler flags ({warp_runtime.CPU_FLAGS_ENV} not set):",
            f"  march: {march.CPU_FLAGS}",
            f"  shading, passes: {renderer.CPU_FLAGS}",
            f"  display LUT: {colour.CPU_FLAGS}",
            f"  fft: {fft._cpu_compiler_flags()}",
            f"  others (Warp's default): {warp_default}"]

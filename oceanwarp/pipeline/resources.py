"""Memory a job will need, estimated before it starts, against what this machine has.

A render at 16384 x 16384 or a USD export of a 20000^2 grid used to pass validation and
then die in an allocation or under the kernel's OOM killer. Each command estimates its
job's peak memory from the constants below (measured: peak RSS growth against pixel,
texel and vertex counts, on the CPU device) and refuses, with one line giving the
estimate and the memory available, when it cannot fit.

Measured on a 2-core x86-64 machine (Python 3.11, Warp, OpenImageIO 3.2, usd-core 26),
peak RSS of one process (`resource.getrusage`):

- render, 64x36 .. 2560x1440 at ocean.resolution 64: +169 to +181 bytes per pixel
  (1920x1080: 0.73 GB; 2560x1440: 0.98 GB);
- the ocean, resolution 64 .. 2048, 1 or 3 cascades, in render and in bake: +244 to
  +265 bytes per texel and cascade (fields, foam, their pyramid, the spectrum tables
  and FFT buffers; bake's host maps included);
- export-usd, grid 1024^2 and 2048^2: +186 to +188 bytes per vertex for the first frame
  and +39.8 to +40.8 per vertex for every further frame of a single file (points,
  normals and velocities as 3 float32, foam as 1, held in the layer until Save); value
  clips hold one chunk (1 frame: +160 per vertex in all);
- the process itself, with its libraries loaded: 0.23 to 0.37 GB.

The available memory is MemAvailable of /proc/meminfo, lowered to what the cgroup
(v2 ``memory.max`` less ``memory.current``, or v1 ``memory.limit_in_bytes`` less
``memory.usage_in_bytes``) leaves, where one is set. Jobs on a remote Dask scheduler
are not checked here: their memory is the workers'.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

PROCESS_BYTES = 1_000_000_000
"""One oceanwarp process with Warp, OpenImageIO and pxr loaded [B]: 0.23-0.48 GB measured
with compiled kernels in the cache, up to about 0.95 GB while Warp compiles them (a first
run on a machine, or a new build of OCEANWARP_CPU_FLAGS)."""
PIXEL_BYTES = 80
"""A render's memory per pixel of the image at 1 sample per pixel [B]: the slope of peak
RSS over image size, measured 29-59 across runs (configs/default.yaml, 320x180 to 1280x720, this
release: the frame is written by the writer thread from the image itself)."""
SAMPLES_PIXEL_BYTES = 45
"""... and what more than one sample per pixel adds [B]: the accumulation buffer (16) and
adaptive sampling's centre image and lists (8.5), with the margin of the previous
release's 113 - 76 measured at 4 samples with a scene object (configs/buoy.yaml)."""
TEXEL_BYTES = 270
"""The ocean's memory per FFT texel and cascade [B] (measured 244-265, bake included)."""
VERTEX_BYTES = 150
"""export-usd's memory per mesh vertex, whatever the frames: the grid sampler, the
topology and its copy in the layer [B] (measured 146-148 beside the frames' 40)."""
VERTEX_FRAME_BYTES = 40
"""export-usd's memory per vertex and frame held in a layer until it is saved: points,
normals, velocities (3 float32 each) and foam (float32) [B] (measured 39.8-40.8)."""

MEMINFO = Path("/proc/meminfo")
CGROUP = Path("/sys/fs/cgroup")


class ResourceError(RuntimeError):
    """A job that cannot fit this machine; the message is one line."""


@dataclass(frozen=True)
class Estimate:
    """The peak memory of a job: `copies` workers each holding `each` bytes, plus
    `shared` bytes once (the process that holds them, or the calling process)."""

    what: str
    each: int
    copies: int = 1
    shared: int = PROCESS_BYTES

    @property
    def bytes(self) -> int:
        return self.each * self.copies + self.shared

    def describe(self) -> str:
        per = f", {self.copies} workers x {gb(self.each)}" if self.copies > 1 else ""
        return f"{self.what} needs about {gb(self.bytes)} of memory{per}"


def gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


# --------------------------------------------------------------------------- estimates


def _local_copies(plan) -> tuple[int, bool] | None:
    """(workers on this machine, whether each is its own process) for a
    `scheduler.Plan`, or None when the work runs on a remote Dask scheduler."""
    if plan is None:
        return 1, False
    if getattr(plan, "scheduler", None):
        return None
    if getattr(plan, "cluster", None):
        return int(plan.cluster), True
    workers = max(1, int(getattr(plan, "workers", 1) or 1))
    if workers == 1:
        return 1, False
    return workers, plan.backend == "processes"


def _per_worker(plan, each: int, what: str, caller: int = PROCESS_BYTES) -> Estimate | None:
    """`each` bytes per local worker; worker processes also carry a process each."""
    local = _local_copies(plan)
    if local is None:
        return None
    copies, processes = local
    if processes:
        return Estimate(what, each + PROCESS_BYTES, copies, caller)
    return Estimate(what, each, copies, caller)


def ocean_bytes(cfg) -> int:
    """The simulated ocean: resolution^2 texels per cascade."""
    return TEXEL_BYTES * int(cfg.ocean.resolution) ** 2 * int(cfg.ocean.cascades)


def pixel_bytes(cfg) -> int:
    """Memory per pixel of one frame of `cfg`: the beauty's measured figure, plus the
    render passes' buffers on the device and their host copies (about as much again)."""
    base = PIXEL_BYTES + (SAMPLES_PIXEL_BYTES if int(cfg.render.samples) > 1 else 0)
    passes = list(getattr(cfg.render, "passes", ()) or ())
    if not passes:
        return base
    from oceanwarp.render.passes import bytes_per_pixel

    return base + 2 * bytes_per_pixel(passes, int(cfg.render.samples))


def frame_bytes(cfg) -> int:
    """Memory of rendering one frame of `cfg`: its pixels and its ocean."""
    return pixel_bytes(cfg) * int(cfg.render.width) * int(cfg.render.height) + ocean_bytes(cfg)


def render_estimate(cfg, plan=None) -> Estimate | None:
    """Peak memory of rendering `cfg` with `plan` (None for a remote Dask scheduler)."""
    w, h = int(cfg.render.width), int(cfg.render.height)
    each = frame_bytes(cfg)
    return _per_worker(plan, each, f"rendering {w}x{h} (ocean {cfg.ocean.resolution}^2 x "
                                   f"{cfg.ocean.cascades})")


def bake_estimate(cfg, plan=None) -> Estimate | None:
    """Peak memory of baking `cfg`'s maps with `plan`."""
    n = int(cfg.ocean.resolution)
    return _per_worker(plan, ocean_bytes(cfg), f"baking {n}x{n} maps x {cfg.ocean.cascades}")


def usd_estimate(cfg, options, frames: int, plan=None) -> Estimate | None:
    """Peak memory of exporting `frames` frames of `options` (an `io.usd.ExportOptions`):
    a single file holds every frame until it is saved, clips one chunk."""
    vertices = int(options.grid) ** 2
    held = min(frames, int(options.clip_frames)) if options.clips else frames
    layer = (VERTEX_BYTES + VERTEX_FRAME_BYTES * held) * vertices
    sampler = VERTEX_BYTES * vertices + ocean_bytes(cfg)
    what = (f"exporting a {options.grid}x{options.grid} mesh x {held} frame(s) held "
            f"{'per clip' if options.clips else 'until the save'}")
    local = _local_copies(plan)
    if local is None or local[0] == 1 and not local[1]:  # this process samples and writes
        return Estimate(what, layer + ocean_bytes(cfg))
    copies, processes = local
    # workers sample; this process authors the layer
    return Estimate(what, sampler + (PROCESS_BYTES if processes else 0), copies,
                    PROCESS_BYTES + layer)


def regress_estimate(cfgs, jobs: int, processes: bool) -> Estimate:
    """Peak memory of `regress -j jobs` over cases of configs `cfgs`: the `jobs` largest
    renders at once (each in its own process with ``--executor process``)."""
    each = sorted(frame_bytes(c) for c in cfgs)[-max(1, jobs):]
    extra = PROCESS_BYTES if processes else 0
    return Estimate(f"regress -j {jobs} ({len(cfgs)} case(s))",
                    max(each) + extra, len(each), PROCESS_BYTES)


# --------------------------------------------------------------------------- the machine


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except (OSError, ValueError):
        return None
    return int(text) if text.isdigit() else None  # "max": no limit


def available_memory() -> tuple[int, str] | None:
    """(bytes a new job can use, where the figure comes from), or None if unknown."""
    found = []
    try:
        for line in MEMINFO.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append((int(line.split()[1]) * 1024, "MemAvailable"))
                break
    except (OSError, ValueError, IndexError):
        pass
    limit = _read_int(CGROUP / "memory.max")
    if limit is not None:
        used = _read_int(CGROUP / "memory.current") or 0
        found.append((max(0, limit - used), "the cgroup's memory.max"))
    else:
        limit = _read_int(CGROUP / "memory" / "memory.limit_in_bytes")
        if limit is not None and limit < 1 << 60:  # v1 says "no limit" as ~2^63
            used = _read_int(CGROUP / "memory" / "memory.usage_in_bytes") or 0
            found.append((max(0, limit - used), "the cgroup's memory.limit_in_bytes"))
    return min(found) if found else None


def check(estimate: Estimate | None, hint: str = "") -> None:
    """Raise `ResourceError` (one line) when `estimate` does not fit the memory available."""
    if estimate is None:
        return
    have = available_memory()
    if have is None or estimate.bytes <= have[0]:
        return
    raise ResourceError(f"{estimate.describe()}, but only {gb(have[0])} is available "
                        f"({have[1]})" + (f"; {hint}" if hint else ""))


_WARP_ALLOCATION = re.compile(r"Failed to allocate (\d+) bytes on device '([^']+)'")


def allocation_failure(e: BaseException) -> str | None:
    """One line for an allocation that failed anyway (a `MemoryError`, or Warp's
    RuntimeError "Failed to allocate N bytes on device 'cpu'"); None for any other
    error."""
    have = available_memory()
    avail = f" ({gb(have[0])} available: {have[1]})" if have else ""
    if isinstance(e, MemoryError):
        said = str(e).strip().splitlines()
        return f"out of memory: {said[0] if said else 'an allocation failed'}{avail}"
    m = _WARP_ALLOCATION.search(str(e))
    if m:
        return (f"out of memory: could not allocate {gb(int(m.group(1)))} on device "
                f"{m.group(2)}" + (avail if m.group(2) == "cpu" else ""))
    return None

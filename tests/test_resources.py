"""Memory checked up front: a job that cannot fit is refused with one line (exit 2);
an allocation that fails anyway is one line (exit 1), never a traceback."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from oceanwarp import cli, config, scheduler
from oceanwarp.pipeline import resources

from .conftest import ROOT

ENV = dict(os.environ, OCEANWARP_KERNEL_CACHE=str(ROOT / ".cache" / "warp"))
GB = 1_000_000_000


@pytest.fixture
def eight_gb(monkeypatch):
    monkeypatch.setattr(resources, "available_memory", lambda: (8 * GB, "MemAvailable"))


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_huge_render_is_refused_before_it_starts(tmp_path, eight_gb, capsys):
    """16384 x 16384 passed validation, then died in an allocation."""
    out = tmp_path / "out"
    code = cli.main(["render", "configs/default.yaml", "--set", "render.width=16384",
                     "--set", "render.height=16384", "-o", str(out)])
    line = one_line(capsys.readouterr().err)
    assert code == 2
    cfg = config.load("configs/default.yaml", ["render.width=16384", "render.height=16384"])
    need = resources.gb(resources.render_estimate(cfg, scheduler.Plan(workers=1)).bytes)
    assert need.endswith("GB") and float(need.split()[0]) > 20.0  # 268 M pixels
    assert "16384x16384" in line and f"needs about {need}" in line
    assert "8.0 GB is available" in line
    assert not out.exists()


def test_usd_and_bake_estimates_are_refused_too(tmp_path, eight_gb, capsys):
    assert cli.main(["export-usd", "configs/default.yaml", "--grid", "20000",
                     "-o", str(tmp_path / "x.usd")]) == 2
    assert "20000x20000 mesh" in one_line(capsys.readouterr().err)
    assert cli.main(["bake", "configs/default.yaml", "--set", "ocean.resolution=4096",
                     "--set", "ocean.cascades=4", "--workers", "2", "-o",
                     str(tmp_path / "maps")]) == 2
    assert "2 workers" in one_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def test_grid_100000_is_one_line_not_a_traceback(tmp_path):
    """Was a 57-line traceback (Warp failing to allocate 120 GB); no machine has the
    1.9 TB it needs, so this needs no patching."""
    proc = subprocess.run([sys.executable, "-m", "oceanwarp", "export-usd",
                           "configs/default.yaml", "--grid", "100000", "-o",
                           str(tmp_path / "big.usd")], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    line = one_line(proc.stderr)
    assert "needs about 190" in line and "GB of memory" in line and "available" in line
    assert list(tmp_path.iterdir()) == []


def test_allocation_that_fails_anyway_is_one_line(tmp_path, monkeypatch, capsys):
    """With the check out of the way, Warp's own allocation error is one line, exit 1,
    and no temporary is left."""
    monkeypatch.setattr(resources, "check", lambda *a, **k: None)
    code = cli.main(["export-usd", "configs/default.yaml", "--grid", "100000", "-o",
                     str(tmp_path / "big.usd")])
    line = one_line(capsys.readouterr().err)
    assert code == 1
    assert line.startswith("oceanwarp: error: out of memory: could not allocate")
    assert list(tmp_path.iterdir()) == []


def test_memory_error_is_one_line(monkeypatch, tmp_path, capsys):
    from oceanwarp.pipeline import render

    def boom(*a, **k):
        raise MemoryError("Unable to allocate 74.5 GiB for an array with shape (5, 5)")

    monkeypatch.setattr(render, "render_sequence", boom)
    code = cli.main(["render", "configs/default.yaml", "-o", str(tmp_path)])
    assert code == 1
    assert one_line(capsys.readouterr().err).startswith(
        "oceanwarp: error: out of memory: Unable to allocate 74.5 GiB")


def test_other_runtime_errors_are_not_hidden():
    assert resources.allocation_failure(RuntimeError("a kernel failed to compile")) is None


def test_available_memory_respects_a_cgroup_limit(tmp_path, monkeypatch):
    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal: 67108864 kB\nMemAvailable: 33554432 kB\n")
    cg = tmp_path / "cgroup"
    cg.mkdir()
    monkeypatch.setattr(resources, "MEMINFO", meminfo)
    monkeypatch.setattr(resources, "CGROUP", cg)
    assert resources.available_memory() == (32 * 1024**3, "MemAvailable")
    (cg / "memory.max").write_text("max\n")
    assert resources.available_memory() == (32 * 1024**3, "MemAvailable")
    (cg / "memory.max").write_text(f"{4 * GB}\n")
    (cg / "memory.current").write_text(f"{1 * GB}\n")
    assert resources.available_memory() == (3 * GB, "the cgroup's memory.max")


def test_estimates_scale_with_the_job():
    cfg = config.load("configs/default.yaml", ["render.width=1920", "render.height=1080"])
    serial = resources.render_estimate(cfg, scheduler.Plan(workers=1))
    procs = resources.render_estimate(cfg, scheduler.Plan(workers=4))
    threads = resources.render_estimate(cfg, scheduler.Plan(workers=4, executor="thread"))
    assert procs.bytes > threads.bytes > serial.bytes
    assert procs.copies == threads.copies == 4
    assert resources.render_estimate(cfg, scheduler.Plan(scheduler="tcp://h:1")) is None

    from oceanwarp.io.usd import ExportOptions

    single = resources.usd_estimate(cfg, ExportOptions(grid=1000, extent=(1, 1)), 100)
    clips = resources.usd_estimate(cfg, ExportOptions(grid=1000, extent=(1, 1), clips=True),
                                   100)
    # a single file holds every frame's 40 bytes per vertex until the save
    assert single.bytes - clips.bytes == 99 * 40 * 1000**2


PEAKS = """
import sys
from oceanwarp import cli

def render(w, h):
    args = ["render", "configs/default.yaml", "--set", f"render.width={w}", "--set",
            f"render.height={h}", "--workers", "1", "-q", "-o", sys.argv[1]]
    assert cli.main(args) == 0

def peak():
    with open("/proc/self/status") as f:
        return [int(l.split()[1]) * 1024 for l in f if l.startswith("VmHWM")][0]

def reset():
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # the peak RSS starts again from the current RSS

render(64, 36)  # loads (or, in a cold cache, compiles) every kernel the renders need
peaks = []
for w, h in ((320, 180), (1280, 720)):
    reset()
    render(w, h)
    peaks.append(peak())
print(*peaks)
"""


def test_render_estimate_covers_the_measured_peak(tmp_path):
    """The constants against this machine, in one process whose kernels are loaded: a
    1280x720 render's peak RSS stays below the estimate, and the part that grows with
    the image (the peak of 1280x720 less that of 320x180) is between a third and all of
    the estimate's per-pixel part."""
    if not os.access("/proc/self/clear_refs", os.W_OK):
        pytest.skip("needs Linux's /proc/self/clear_refs to reset the peak RSS")

    def estimate(w, h):
        cfg = config.load("configs/default.yaml", [f"render.width={w}", f"render.height={h}"])
        return resources.render_estimate(cfg, scheduler.Plan(workers=1)).bytes

    proc = subprocess.run([sys.executable, "-c", PEAKS, str(tmp_path)], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    small, big = map(int, proc.stdout.split())
    assert big < estimate(1280, 720)
    grown, predicted = big - small, estimate(1280, 720) - estimate(320, 180)
    # The growth measured 29-59 B per pixel across runs of the same code (a cold kernel
    # cache in a fresh clone, or a warm one: the allocator reuses pages differently), so
    # the estimate's 80 B must cover the most and stay within 3x of the least.
    assert predicted / 3 < grown < predicted, (grown, predicted)


def test_render_passes_count_in_the_estimate():
    """Passes add their buffers (device and host copy) per pixel: every pass at 1080p is
    hundreds of MB more than the beauty alone."""
    from oceanwarp.render.passes import PASSES

    base = config.load("configs/default.yaml", ["render.width=1920", "render.height=1080"])
    every = config.load("configs/default.yaml", ["render.width=1920", "render.height=1080",
                                                 f"render.passes=[{', '.join(PASSES)}]"])
    plan = scheduler.Plan(workers=1)
    extra = resources.render_estimate(every, plan).bytes - resources.render_estimate(
        base, plan).bytes
    assert extra > 300_000_000

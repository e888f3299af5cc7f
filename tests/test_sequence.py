"""Sequences in one process: the writer thread that writes frame i while frame i + 1
renders (`scheduler._run_staged`), and what it must not change: the files."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from oceanwarp import config, scheduler
from oceanwarp.io import images
from oceanwarp.pipeline.render import render_sequence

SMALL = {"ocean": {"resolution": 32, "cascades": 2, "patch_size": 80.0},
         "render": {"width": 48, "height": 27, "max_steps": 24},
         "scene": {"objects": [{"shape": "sphere", "position": [2.0, 0.0, -20.0],
                                "size": [1.5, 1.5, 1.5], "float": True}]},
         "animation": {"frames": 5, "fps": 12.0}, "output": {"name": "seq"}}


def _files(out) -> dict:
    """file name -> (pixels, metadata) read back; the byte streams differ only by the
    DateTime header OpenImageIO stamps, so pixels and every oceanwarp key are compared."""
    return {p.name: images.read_image(p) for p in sorted(out.iterdir())}


def test_a_sequence_with_the_writer_thread_equals_frames_rendered_one_by_one(tmp_path):
    cfg = config.from_dict(SMALL)
    frames = list(range(5))
    seq = render_sequence(cfg, frames, tmp_path / "seq", plan=scheduler.Plan(workers=1))
    assert [r.frame for r in seq] == frames
    for f in frames:  # each frame its own job, with a renderer built for it alone
        scheduler._WORKER_CACHE.clear()
        render_sequence(cfg, [f], tmp_path / "one", plan=scheduler.Plan(workers=1))
    a, b = _files(tmp_path / "seq"), _files(tmp_path / "one")
    assert sorted(a) == sorted(b) == sorted(
        f"seq.{f:04d}.{ext}" for f in frames for ext in ("exr", "png"))
    for name in a:
        (pa, ma), (pb, mb) = a[name], b[name]
        assert pa.dtype == pb.dtype and np.array_equal(pa, pb), name  # bit for bit
        assert ma == mb, name
    # and the frames differ from each other (the test would pass on a still otherwise)
    assert not np.array_equal(a["seq.0000.exr"][0], a["seq.0004.exr"][0])


class _Stages:
    """A staged task recording when each stage of each item runs."""

    def __init__(self, produce_wait=None, fail_finish=None, finish_s=0.0):
        self.log: list[tuple] = []
        self.lock = threading.Lock()
        self.produce_wait = produce_wait
        self.fail_finish = fail_finish
        self.finish_s = finish_s
        self.finishing = {i: threading.Event() for i in range(50)}

    def _note(self, *what):
        with self.lock:
            self.log.append((*what, threading.get_ident()))

    def produce(self, item):
        if self.produce_wait is not None and item > 0:
            # frame i + 1 is produced while frame i is being finished, or this times out
            assert self.finishing[item - 1].wait(self.produce_wait), "no overlap"
        self._note("produce", item)
        return item * 10

    def finish(self, produced):
        item = produced // 10
        self.finishing[item].set()
        self._note("finish start", item)
        time.sleep(self.finish_s)
        if item == self.fail_finish:
            raise OSError(f"disk full writing item {item}")
        self._note("finish end", item)
        return item

    def __call__(self, item):
        return self.finish(self.produce(item))


def test_finish_runs_on_one_writer_thread_overlapping_the_next_produce():
    task = _Stages(produce_wait=10.0, finish_s=0.05)
    assert isinstance(task, scheduler.Staged)
    out = list(scheduler.run(task, range(6), scheduler.Plan(workers=1)))
    assert out == list(range(6))  # every result, in item order
    producers = {t for what, _, t in task.log if what == "produce"}
    writers = {t for what, _, t in task.log if what.startswith("finish")}
    assert producers == {threading.get_ident()} and len(writers) == 1
    assert writers != producers


def test_a_failed_write_raises_and_nothing_new_is_written():
    task = _Stages(fail_finish=2, finish_s=0.02)
    with pytest.raises(OSError, match="disk full writing item 2"):
        list(scheduler.run(task, range(20), scheduler.Plan(workers=1)))
    ended = [i for what, i, _ in task.log if what == "finish end"]
    assert ended == [0, 1]  # nothing after the failed item was written
    assert len([1 for what, _, _ in task.log if what == "produce"]) <= 2 + 1 + 2


def test_an_interrupt_lets_the_write_in_progress_end_whole():
    task = _Stages(finish_s=0.2)
    with pytest.raises(KeyboardInterrupt):
        for _ in scheduler.run(task, range(20), scheduler.Plan(workers=1)):
            raise KeyboardInterrupt
    started = [i for what, i, _ in task.log if what == "finish start"]
    ended = [i for what, i, _ in task.log if what == "finish end"]
    assert started == ended  # no write was cut off: the writer ended before the raise
    assert len(started) < 20


def test_observe_times_both_stages():
    task = _Stages(finish_s=0.1)
    seen = {}
    with scheduler.observe(lambda item, s: seen.__setitem__(item, s)):
        out = list(scheduler.run(task, range(3), scheduler.Plan(workers=1)))
    assert out == [0, 1, 2]
    assert sorted(seen) == [0, 1, 2]
    assert all(s >= 0.1 for s in seen.values())  # the finish stage counts


def test_render_runs_a_sequence_in_this_process_by_default(tmp_path, capsys):
    from oceanwarp import cli

    from .test_robustness import tiny_config

    cfg = tiny_config(tmp_path, frames=3)
    assert cli.main(["render", str(cfg), "-o", str(tmp_path / "out"), "-v"]) == 0
    err = capsys.readouterr().err
    assert "plan: this process, all thread(s) per frame" in err
    assert len(list((tmp_path / "out").glob("*.exr"))) == 3

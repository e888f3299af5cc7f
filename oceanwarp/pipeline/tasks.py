"""The frame-task recipe every product shares, and the loop that runs it over frames.

A task is a frozen dataclass holding the config as plain data: picklable, so the same
object runs in this process, in a spawned worker or on a Dask cluster. Where it runs,
it validates the config again, keeps one expensive state per worker process (an
ocean, a renderer, a mesh sampler) in `scheduler.worker_cache`, and computes one
frame. Results do not depend on where a frame ran.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import ClassVar


@dataclass(frozen=True)
class FrameTask:
    """One frame of a product. Subclasses set `slot` and define `build` and `compute`."""

    config: dict
    """The resolved config as plain data (`config.to_dict`), validated again where it runs."""
    device: str = "cpu"
    """Warp device the frame is computed on."""
    threads: int | None = None
    """CPU threads within the frame (None: every core)."""

    slot: ClassVar[str] = "frame"
    """Name of the per-process state this task keeps between frames."""

    def cache_key(self, cfg) -> tuple:
        """What the kept state depends on: a worker rebuilds it when this changes."""
        from oceanwarp.config import config_hash

        return (config_hash(cfg), self.device, self.threads)

    def build(self, cfg):
        """The state kept between frames (made once per worker process)."""
        raise NotImplementedError

    def compute(self, state, cfg, frame: int):
        """The result of one frame."""
        raise NotImplementedError

    def state(self):
        """(config, the state this worker keeps for it): the config validated again, the
        state built on the first frame of this worker and kept for the next ones."""
        from oceanwarp.config import from_dict
        from oceanwarp.scheduler import worker_cache

        cfg = from_dict(self.config)
        return cfg, worker_cache(self.slot, self.cache_key(cfg), lambda: self.build(cfg))

    def __call__(self, frame: int):
        from oceanwarp.util import interrupts

        interrupts.check()  # a Ctrl-C that something swallowed stops before this frame
        cfg, state = self.state()
        return self.compute(state, cfg, frame)


def frame_threads(plan) -> int | None:
    """Threads per frame under `plan`: the cores shared among its workers, or, in this
    process, what the caller asked for (None: every core)."""
    return plan.threads_per_worker() if plan.backend != "serial" else plan.threads


def run_frames(task: Callable, frames: Iterable[int], plan, label: str, verbosity: int,
               on_result: Callable[[object], int]) -> None:
    """Run `task` over `frames` under `plan` with a progress bar; `on_result` takes each
    result as it arrives (in completion order) and returns its frame number."""
    from oceanwarp import scheduler
    from oceanwarp.util.progress import progress

    frames = list(frames)
    with progress(len(frames), label, verbosity) as bar:
        for result in scheduler.run(task, frames, plan):
            bar.advance(f"frame {on_result(result)}")

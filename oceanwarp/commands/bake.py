"""`oceanwarp bake CONFIG -o DIR [--frames A:B[:S]] [--cascade all|0..3]`: EXR maps per frame.

Frames are independent, so like `render` a sequence uses a pool of worker processes
(``--workers``, one per core by default) or a Dask cluster (``--cluster``,
``--scheduler``, ``--gather``); the maps do not depend on where a frame ran.

Like Blender's ocean bake, every frame writes three half-float EXR maps of a patch's
N x N grid into DIR:

    displacement.####.exr   RGB = (Dx, height, Dz) [m]: the texel at world (x, z) moves
                            to (x + R, G, z + B); Y is up
    normal.####.exr         RGB = the unit normal (x, y, z) of the displaced surface,
                            world Y up (a flat sea is (0, 1, 0)); not remapped to [0, 1]
    foam.####.exr           foam coverage in [0, 1], the same value in R, G and B

Pixel (row r, column c) is the texel [iz = r, ix = c] of the undisplaced world point
x = c L / N, z = r L / N (row 0 at z = 0, at the top of the image); every map tiles
with period L, the patch size, which the metadata records.

Cascades: a config with several cascades is several patches of different sizes whose
bands of wavelengths do not overlap, summed. A small patch's waves are far above a big
patch's Nyquist, so summing them on the big patch's grid would alias them away;
instead each cascade gets its own set of maps, to be layered in the DCC with its own
tiling. Cascade 0 (the largest patch) keeps the plain names above; cascade i > 0
writes `displacement_c{i}.####.exr` etc. `--cascade i` bakes only that cascade. The
normal and foam of a cascade are those of that cascade's own surface.

Metadata (`oceanwarp:` attributes): frame, time [s], patch_size [m], cascade, cascades,
resolution, seed, model, config_hash, and what the channels hold.
"""

from dataclasses import dataclass
from pathlib import Path

from oceanwarp import cli

MAPS = ("displacement", "normal", "foam")


def setup(p) -> None:
    cli.add_config_args(p)
    p.add_argument("-o", "--output", metavar="DIR", required=True, help="output folder")
    cli.add_frames_arg(p)
    cli.add_device_arg(p)
    p.add_argument("--cascade", default="all", choices=["all", "0", "1", "2", "3"],
                   help="bake every cascade (default) or only this one; cascade 0 is "
                        "the largest patch and keeps the plain file names")
    cli.add_parallel_args(p)


def map_name(kind: str, cascade: int, frame: int) -> str:
    """`displacement.0007.exr` for cascade 0, `displacement_c1.0007.exr` for cascade 1."""
    from oceanwarp.frames import frame_name

    stem = kind if cascade == 0 else f"{kind}_c{cascade}"
    return frame_name(stem, frame, "exr")


def cascade_maps(fields, foam):
    """Host images of one cascade: fields (N, N, 8) and foam (N, N) -> three H x W x 3."""
    import numpy as np

    from oceanwarp.ocean.frame import F_DX, F_DXX, F_DXZ, F_DZ, F_DZZ, F_H, F_HX, F_HZ

    f = fields.astype(np.float64)
    displacement = np.stack([f[..., F_DX], f[..., F_H], f[..., F_DZ]], axis=-1)
    # n = normalize(cross(dP/dz, dP/dx)), dP/dx = (1 + Dxx, hx, Dxz), dP/dz = (Dxz, hz, 1 + Dzz)
    tx = np.stack([1.0 + f[..., F_DXX], f[..., F_HX], f[..., F_DXZ]], axis=-1)
    tz = np.stack([f[..., F_DXZ], f[..., F_HZ], 1.0 + f[..., F_DZZ]], axis=-1)
    normal = np.cross(tz, tx)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    foam3 = np.repeat(np.asarray(foam, dtype=np.float32)[..., None], 3, axis=-1)
    return {"displacement": displacement.astype(np.float32),
            "normal": normal.astype(np.float32), "foam": foam3}


CHANNELS = {
    "displacement": "RGB = (Dx, height, Dz) [m]",
    "normal": "RGB = unit normal (x, y, z), Y up",
    "foam": "RGB = foam coverage [0, 1]",
}


@dataclass(frozen=True)
class BakeTask:
    """Bake one frame's maps; picklable, so it runs the same in a worker or on a cluster."""

    config: dict  # plain data, validated again where it runs
    out_dir: str
    cascades: tuple[int, ...]
    device: str = "cpu"
    threads: int | None = None
    gather: bool = False  # return the maps to the caller instead of writing them

    def __call__(self, frame: int):
        from oceanwarp.config import config_hash, from_dict
        from oceanwarp.ocean.simulate import make_ocean
        from oceanwarp.scheduler import worker_cache

        cfg = from_dict(self.config)
        digest = config_hash(cfg)
        # One ocean per worker process, reused by every frame it bakes.
        ocean = worker_cache("bake", (digest, self.device, self.threads),
                             lambda: make_ocean(cfg, device=self.device, threads=self.threads))
        t = cfg.frame_time(frame)
        fr = ocean.frame(t)
        fields, foam = fr.fields.numpy(), fr.foam.numpy()
        files = []
        for c in self.cascades:
            maps = cascade_maps(fields[c], foam[c])
            for kind in MAPS:
                meta = {"frame": int(frame), "time": float(t),
                        "patch_size": float(fr.patch_sizes[c]), "cascade": c,
                        "cascades": len(fr.patch_sizes), "resolution": int(fr.resolution),
                        "seed": int(cfg.seed), "model": cfg.ocean.model.value,
                        "config_hash": digest, "channels": CHANNELS[kind]}
                files.append((map_name(kind, c, frame), maps[kind], meta))
        if self.gather:
            return frame, files
        write_maps(Path(self.out_dir), files)
        return frame, None


def write_maps(out: Path, files) -> None:
    """Write (name, image, metadata) triples as half-float EXRs, each atomically."""
    import numpy as np

    from oceanwarp.io.images import write_exr

    for name, image, meta in files:
        # arrays that crossed the network can be read-only views: copy only those
        write_exr(out / name, np.require(image, np.float32, ["C", "W"]), meta)


def run(args, console: cli.Console) -> int:
    cfg = cli.load_config(args.config, args.overrides)
    frames = cli.frame_range(args, cfg)
    out = Path(args.output)
    cascades = 1 if cfg.ocean.model.value == "noise" else cfg.ocean.cascades
    if args.cascade == "all":
        chosen = list(range(cascades))
    else:
        chosen = [int(args.cascade)]
        if chosen[0] >= cascades:
            raise cli.CommandError(
                f"--cascade {chosen[0]}: the config has {cascades} cascade(s) "
                f"(0..{cascades - 1})")

    from oceanwarp import warp_runtime

    try:
        warp_runtime.check_device(args.device)
    except ValueError as e:
        raise cli.CommandError(str(e)) from None
    from oceanwarp import scheduler
    from oceanwarp.config import to_dict
    from oceanwarp.progress import progress

    plan = cli.parallel_plan(args, len(frames))
    threads = plan.threads_per_worker() if plan.backend != "serial" else plan.threads
    task = BakeTask(to_dict(cfg), str(out), tuple(chosen), args.device, threads, args.gather)
    try:
        with progress(len(frames), "bake", args.verbosity) as bar:
            for frame, files in scheduler.run(task, list(frames), plan):
                if files is not None:
                    write_maps(out, files)
                bar.advance(f"frame {frame}")
    except scheduler.SchedulerError as e:
        raise cli.CommandError(str(e), cli.EXIT_FAILED) from None
    console.info(f"baked {len(frames)} frame(s) x {len(chosen)} cascade(s) into {out}")
    return cli.EXIT_OK

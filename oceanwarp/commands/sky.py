"""`oceanwarp sky CONFIG -o FILE.exr [--size WxH] [--sun include|exclude]`: the sky HDRI.

Writes the sky of the config's sun and atmosphere as a latitude-longitude EXR in the
renderer's linear units (`pipeline.sky`), for Blender, Houdini or a USD DomeLight.
"""

from __future__ import annotations

import re
from pathlib import Path

from oceanwarp.commands import common

EXAMPLES = """\
examples:
  oceanwarp sky configs/default.yaml -o sky.exr
  oceanwarp sky configs/sunset.yaml -o sunset_sky.exr --size 2048x1024 --sun include
  oceanwarp sky configs/default.yaml -o low_sun.exr --set sun.elevation=5 -q
"""


def setup(p) -> None:
    common.add_config_args(p)
    p.add_argument("-o", "--output", required=True, metavar="FILE.exr",
                   help="the latlong EXR to write")
    p.add_argument("--size", default="4096x2048", metavar="WxH",
                   help="image size, width twice the height (default: 4096x2048)")
    p.add_argument("--sun", choices=("include", "exclude"), default="exclude",
                   help="draw the sun disk into the image, or leave it to the metadata "
                        "for a distant light (default: exclude)")
    common.add_device_arg(p)


def parse_size(text: str) -> tuple[int, int]:
    """WxH of a latlong: width = 2 x height, 2x1 .. the pipeline's MAX_SIZE."""
    from oceanwarp.pipeline.sky import MAX_SIZE

    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise common.CommandError(f"--size: expected WIDTHxHEIGHT such as 4096x2048, "
                                  f"got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if w != 2 * h or h < 1:
        raise common.CommandError(f"--size {text}: a latlong image is twice as wide as it "
                                  f"is high (360 x 180 degrees), for example {2 * max(h, 1)}"
                                  f"x{max(h, 1)}")
    if w > MAX_SIZE[0]:
        raise common.CommandError(f"--size {text}: at most {MAX_SIZE[0]}x{MAX_SIZE[1]}")
    return w, h


def run(args, console: common.Console) -> int:
    width, height = parse_size(args.size)
    out = Path(args.output)
    if out.suffix.lower() != ".exr":
        raise common.CommandError(f"-o {args.output}: the HDRI is an OpenEXR file; end the "
                                  "name in .exr")
    if out.is_dir():
        raise common.CommandError(f"-o {args.output}: is a folder; give a file name")
    if not out.parent.is_dir():
        raise common.CommandError(f"-o {args.output}: no folder {out.parent}",
                                  common.EXIT_MISSING)
    device = common.check_device(args.device)
    cfg = common.load_config(args.config, args.overrides)
    device = common.resolve_device(device)
    import time

    from oceanwarp.pipeline.sky import write_sky_hdri

    start = time.perf_counter()
    meta = write_sky_hdri(cfg, out, width, height, include_sun=args.sun == "include",
                          device=device)
    sun = meta["sun_direction"]
    console.info(f"wrote {out} ({width}x{height}, {meta['sky_model']} sky, sun "
                 f"{args.sun}d: direction ({sun[0]:.4f}, {sun[1]:.4f}, {sun[2]:.4f}), "
                 f"{meta['sun_angular_diameter_deg']:.3f} deg) in "
                 f"{time.perf_counter() - start:.1f} s")
    return common.EXIT_OK

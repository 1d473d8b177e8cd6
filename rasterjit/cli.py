"""The ``rasterjit`` command line: demo, render, info (and flash/emulate from rasterjit.hw).

Exit codes: 0 success, 1 a runtime failure (cannot write the output, a link that fails),
2 bad input (a usage error or an invalid scene); errors go to stderr, without a traceback.
"""
from __future__ import annotations

import argparse
import json
import sys

from . import __version__
from .scene import Scene, SceneError, demo_scene, load_scene, parse_size

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2


class CliError(Exception):
    """A failure to report on stderr with an exit code."""

    def __init__(self, message: str, code: int = EXIT_FAIL):
        super().__init__(message)
        self.code = code


def render_options(args: argparse.Namespace) -> dict:
    """render()'s keyword arguments from the options add_render_options() added."""
    return dict(shading=args.shading, precision=args.precision, samples=args.samples,
                lines=args.lines, shadows=args.shadows, threads=args.threads)


def _render_to_png(scene: Scene, out: str, options: dict) -> None:
    from ._startup import load_numba_registries_without_scipy_linalg
    from .render import render

    load_numba_registries_without_scipy_linalg()   # SciPy's import skipped: see _startup

    frame = render(scene, **options)
    shading = options["shading"]
    try:
        frame.save(out)
    except OSError as e:
        raise CliError(f"cannot write {out}: {e.strerror or e}") from None
    print(f"wrote {out} ({frame.width} x {frame.height}, {shading} shading)")


def _scene_arg(path: str, size: str | None) -> Scene:
    scene = load_scene(path)
    if size:
        scene = scene.with_size(*parse_size(size))
    return scene


def cmd_demo(args: argparse.Namespace) -> int:
    scene = demo_scene()
    if args.size:
        scene = scene.with_size(*parse_size(args.size))
    _render_to_png(scene, args.output, render_options(args))
    return EXIT_OK


def cmd_render(args: argparse.Namespace) -> int:
    _render_to_png(_scene_arg(args.scene, args.size), args.output, render_options(args))
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    from .info import describe, format_tables

    d = describe(_scene_arg(args.scene, args.size))
    print(json.dumps(d, indent=2) if args.json else format_tables(d))
    return EXIT_OK


def add_render_options(p: argparse.ArgumentParser, size: bool = True) -> None:
    """The rendering choices (--shading, --precision, --samples, --lines, --shadows,
    --threads) and, with size, --size WxH."""
    p.add_argument("--shading", choices=("flat", "bilinear", "perspective", "exact"),
                   default="bilinear",
                   help="flat: one value per face; bilinear: the seed's corner values "
                        "interpolated across each face (default); perspective: the same, "
                        "perspective-correct; exact: the diffuse formula at every pixel")
    p.add_argument("--precision", choices=("float32", "float64"), default="float64",
                   help="arithmetic of the kernels (default float64)")
    p.add_argument("--samples", type=int, choices=(1, 4, 16), default=1,
                   help="samples a pixel: 4 or 16 anti-alias polygon edges (default 1)")
    p.add_argument("--lines", choices=("bresenham", "wu"), default="bresenham",
                   help="line drawing: bresenham (default) or wu (anti-aliased)")
    p.add_argument("--shadows", choices=("polygon", "exact"), default="polygon",
                   help="polygon: the seed's shadow polygon on the ground (default); exact: a "
                        "shadow ray from every pixel, cubes shadow each other too")
    p.add_argument("--threads", type=int, default=None,
                   help="Numba threads for the parallel kernels (default: all)")
    if size:
        p.add_argument("--size", metavar="WxH", help="screen size in pixels, e.g. 640x480 "
                       "(overrides [screen] width and height)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rasterjit",
        description="Render tiny 3D scenes (cubes over a ground, a point light, shadows) "
                    "with the mathematics of the lecture notes, for ST7735 LCDs.")
    parser.add_argument("--version", action="version", version=f"rasterjit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("demo", help="render the seed's homework scene to a PNG",
                       description="Render the seed's homework scene: camera (200, 200, 200), "
                                   "a cube of side 100 floating 10 above the ground, light "
                                   "(-20, 110, 200), ground, axes, ray casts and the shadow.")
    p.add_argument("-o", "--output", default="demo.png", help="PNG to write (default demo.png)")
    add_render_options(p)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("render", help="render a scene file to a PNG")
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("-o", "--output", required=True, help="PNG to write")
    add_render_options(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("info", help="print T, every vertex through the pipeline, lambda, "
                       "shadow points and the diffuse value at every face corner")
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--size", metavar="WxH", help="screen size in pixels")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("bench", help="how to run the benchmarks (they are in a source checkout's "
                       "bench/, not in the installed package)",
                       description="The benchmarks are not installed with rasterjit: they run from "
                                   "the root of a source checkout, python3 -m bench.<name> "
                                   "(bench/README.md).  This command only says so.")
    p.add_argument("name", nargs="?", choices=BENCHES, help="tradeoff: speed against accuracy of "
                   "every rendering choice; peers: against OpenCV, Pillow and Mesa llvmpipe; ab: "
                   "two versions of rasterjit alternating in one process")
    p.add_argument("args", nargs=argparse.REMAINDER, help="arguments for the benchmark")
    p.set_defaults(func=cmd_bench)

    _register_optional(sub)
    return parser


BENCHES = ("tradeoff", "peers", "ab")


def cmd_bench(args: argparse.Namespace) -> int:
    """The benchmarks run from a source checkout, not from the installed package: say how."""
    names = [args.name] if args.name else list(BENCHES)
    runs = "; ".join(f"python3 -m bench.{n}" + "".join(f" {a}" for a in args.args) for n in names)
    raise CliError("the benchmarks are not part of the installed package; from the root of a "
                   f"source checkout run: {runs} (see bench/README.md)", EXIT_USAGE)


def _register_optional(sub) -> None:
    """Subcommands of the parts that live in their own packages (rasterjit.hw)."""
    try:
        from .hw import cli as hw_cli
    except ImportError:
        return
    hw_cli.register(sub)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SceneError as e:
        print(f"rasterjit: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except CliError as e:
        print(f"rasterjit: error: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print("rasterjit: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

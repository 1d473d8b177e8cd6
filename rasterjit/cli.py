"""The ``rasterjit`` command line: demo, render, info, bench, and flash/emulate (rasterjit.hw).

Exit codes: 0 success, 1 a runtime failure (cannot write the output, a link that fails),
2 bad input (a usage error or an invalid scene); errors go to stderr, without a traceback.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from . import __version__
from .hw.cli import _positive_float, _positive_int   # the argument types both CLIs share
from .scene import Scene, SceneError, demo_scene, load_scene, parse_size, save_scene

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
    from ._startup import load_numba_registries_without_scipy_linalg, resume_collection
    from .render import render

    load_numba_registries_without_scipy_linalg()   # SciPy's import skipped: see _startup
    resume_collection()                             # the imports done: see _startup

    frame = render(scene, **options)
    shading = options["shading"]
    try:
        frame.save(out)
    except OSError as e:
        raise CliError(f"cannot write {out}: {e.strerror or e}") from None
    print(f"wrote {out} ({frame.width} x {frame.height}, {shading} shading)")


def _render_animation(scene: Scene, out: str, args: argparse.Namespace) -> None:
    """--animate: the orbit of `flash --animate`, rendered into a GIF, an APNG or numbered PNGs."""
    from tqdm import tqdm

    from ._startup import resume_collection
    from .animate import animation_kind, orbit_scenes, write_animation
    from .render import render

    resume_collection()   # the imports done: see _startup

    animation_kind(out)                         # a bad name fails before any frame is rendered
    frames = args.frames or DEFAULT_FRAMES
    orbit_scenes(scene, args.animate, frames)   # and a scene that cannot orbit
    options = render_options(args)
    if scene.screen.scale is None:
        # every frame at the first one's fitted scale: a scale fitted frame by frame zooms
        # in and out as the light or the camera goes round
        fitted = render(scene, **options).scale
        scene = dataclasses.replace(scene, screen=dataclasses.replace(scene.screen, scale=fitted))
    scenes = orbit_scenes(scene, args.animate, frames)

    def rendered():
        with tqdm(total=frames, unit="frame", file=sys.stderr, disable=args.no_progress,
                  dynamic_ncols=True) as bar:
            for sc in scenes:
                yield render(sc, **options).rgb
                bar.update(1)

    try:
        written = write_animation(rendered(), out, fps=args.fps)
    except OSError as e:
        raise CliError(f"cannot write {e.filename or out}: {e.strerror or e}") from None
    where = out if len(written) == 1 else f"{written[0]} .. {written[-1]}"
    print(f"wrote {where} ({frames} frames, {args.animate} orbit, {scene.screen.width} x "
          f"{scene.screen.height}, {options['shading']} shading)")


def _write_output(scene: Scene, out: str, args: argparse.Namespace) -> None:
    if args.frames is not None and not args.animate:
        raise CliError("--frames needs --animate light|camera", EXIT_USAGE)
    if args.animate:
        _render_animation(scene, out, args)
    else:
        _render_to_png(scene, out, render_options(args))


def _sized(scene: Scene, size: str | None) -> Scene:
    return scene.with_size(*parse_size(size, "--size")) if size else scene


def _scene_arg(path: str, size: str | None) -> Scene:
    return _sized(load_scene(path), size)


def cmd_demo(args: argparse.Namespace) -> int:
    scene = _sized(demo_scene(), args.size)
    if args.scene_out:
        try:
            save_scene(scene, args.scene_out)
        except OSError as e:
            raise CliError(f"cannot write {args.scene_out}: {e.strerror or e}") from None
        print(f"wrote {args.scene_out} (the demo scene: edit it, then "
              f"rasterjit render {args.scene_out} -o out.png)")
        if args.output is None:
            return EXIT_OK
    _write_output(scene, args.output or "demo.png", args)
    return EXIT_OK


def cmd_render(args: argparse.Namespace) -> int:
    _write_output(_scene_arg(args.scene, args.size), args.output, args)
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


def add_animation_options(p: argparse.ArgumentParser) -> None:
    """--animate, --frames, --fps and --no-progress of render and demo."""
    p.add_argument("--animate", choices=("light", "camera"),
                   help="orbit the light or the camera about the z axis (the orbits of flash); -o "
                        "is then a .gif, a .png (APNG) or numbered PNGs like frame_%%03d.png")
    p.add_argument("--frames", type=_positive_int, default=None,
                   help=f"frames of the animation (default {DEFAULT_FRAMES})")
    p.add_argument("--fps", type=_positive_float, default=30.0,
                   help="frames a second the animation file plays at (default 30)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


#: Frames of an orbit when --frames is not given (flash uses the same).
DEFAULT_FRAMES = 120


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
    p.add_argument("-o", "--output", default=None,
                   help="PNG to write (default demo.png; with --scene-out, only when given)")
    p.add_argument("--scene-out", metavar="SCENE.toml",
                   help="write the demo scene as a TOML scene file to edit and render")
    add_render_options(p)
    add_animation_options(p)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("render", help="render a scene file to a PNG, or an orbit to an animation",
                       description="Render SCENE to a PNG; with --animate, the light's or the "
                                   "camera's orbit to a GIF, an APNG or numbered PNG files.")
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("-o", "--output", required=True,
                   help="PNG to write (with --animate: orbit.gif, orbit.png or frame_%%03d.png)")
    add_render_options(p)
    add_animation_options(p)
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
    """Subcommands of the parts that live in their own packages (rasterjit.hw), given what
    they share with this CLI: the rendering options and the orbits' frame count."""
    from .hw import cli as hw_cli

    hw_cli.register(sub, add_render_options=add_render_options, render_options=render_options,
                    default_frames=DEFAULT_FRAMES)


def main(argv: list[str] | None = None) -> int:
    from ._startup import pause_collection, plain_numba_messages, resume_collection
    plain_numba_messages()   # before any command imports Numba: see _startup
    pause_collection()       # while the command imports (rendering resumes it after)
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.func not in (cmd_demo, cmd_render):
            resume_collection()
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
    finally:
        resume_collection()


if __name__ == "__main__":
    sys.exit(main())

"""``rasterjit flash`` and ``rasterjit emulate`` (issue 3; docs/hw.md).

:func:`register` adds both subcommands to the main CLI's subparsers; each
handler returns the exit code: 0 ok, 1 runtime failure (link timeout, device
error), 2 bad input (bad URL, scene or arguments).  ``python -m
rasterjit.hw.cli`` runs them stand-alone.
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from rasterjit.animate import check_orbit, orbit_scenes
from rasterjit.scene import parse_size

__all__ = ["register", "main", "orbit_scenes"]


class UsageError(ValueError):
    """Bad input on the command line (exit code 2)."""


def register(subparsers: Any, *, add_render_options: Callable[..., None],
             render_options: Callable[[argparse.Namespace], dict], default_frames: int) -> None:
    """Add ``flash`` and ``emulate`` to an argparse subparsers object; the main CLI
    (rasterjit.cli) passes its rendering options and the orbits' default frame count."""
    _add_flash(subparsers, add_render_options, render_options, default_frames)
    _add_emulate(subparsers)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m rasterjit.hw.cli flash|emulate ...``: the main CLI's ``rasterjit``."""
    from rasterjit.cli import main as cli_main
    return cli_main(argv)


# ---------------------------------------------------------------------------
# flash


def _add_flash(subparsers: Any, add_render_options: Callable[..., None],
               render_options: Callable[[argparse.Namespace], dict], default_frames: int) -> None:
    p = subparsers.add_parser("flash", help="render a scene and show it on a board's LCD",
                              description="Render SCENE and send it to the board at --port "
                                          "(hw/PROTOCOL.md); --animate orbits the light or camera.")
    p.add_argument("scene", metavar="SCENE.toml", help="scene file (or 'demo' for the seed's demo scene)")
    p.add_argument("--port", required=True, metavar="URL",
                   help="pyserial URL: /dev/ttyUSB0, /dev/ttyACM0, socket://HOST:PORT, rfc2217://HOST:PORT")
    p.add_argument("--baud", type=_positive_int, default=921600, help="UART baud rate (default 921600)")
    p.add_argument("--animate", choices=("light", "camera"), help="orbit the light or the camera about the z axis")
    p.add_argument("--frames", type=_positive_int, default=None,
                   help=f"frames of the animation (default {default_frames})")
    p.add_argument("--fps", type=_positive_float, default=None, help="cap the frame rate")
    p.add_argument("--timeout", type=_positive_float, default=5.0, help="link timeout in seconds (default 5)")
    p.add_argument("--packet-size", type=_positive_int, default=None,
                   help="RECT payload bytes (default: the device's maximum, adapted to losses)")
    p.add_argument("--raw", action="store_true", help="send raw RGB565 only (no qoi565 coding)")
    p.add_argument("--stats-json", metavar="PATH", help="write the statistics of the run as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_render_options(p, size=False)  # the size is the panel's, from the handshake
    p.set_defaults(func=flash_command, render_options=render_options, default_frames=default_frames)


def flash_command(args: argparse.Namespace) -> int:
    """Handler of ``flash``."""
    try:
        return _flash(args)
    except UsageError as e:
        return _fail(str(e), 2)
    except KeyboardInterrupt:
        return _fail("interrupted", 1)
    except Exception as e:  # noqa: BLE001 - the CLI reports, never a traceback
        from rasterjit.scene import SceneError
        from .display import FrameError, LinkError
        if isinstance(e, LinkError):   # the link or the device failed, whatever the user gave
            return _fail(str(e), 1)
        return _fail(str(e), 2 if isinstance(e, (SceneError, FrameError, ValueError)) and
                     not isinstance(e, RuntimeError) else 1)


def _fail(msg: str, code: int) -> int:
    print(f"rasterjit: error: {msg}", file=sys.stderr)
    return code


def _load(path: str) -> Any:
    import rasterjit
    if path == "demo":
        return rasterjit.demo_scene()
    return rasterjit.load_scene(path)


def _renderer():
    try:
        from rasterjit import render
    except ImportError:
        raise RuntimeError("this rasterjit has no renderer (rasterjit.render) yet") from None
    return render


def _flash(args: argparse.Namespace) -> int:
    from .display import Display
    scene = _load(args.scene)
    if args.frames is not None and not args.animate:
        raise UsageError("--frames needs --animate light|camera")
    if args.animate:   # before the link opens: a scene that cannot orbit shows no progress bar
        check_orbit(scene, args.animate)
    render = functools.partial(_renderer(), **args.render_options(args))
    frames = args.frames or (args.default_frames if args.animate else 1)
    run: dict[str, Any] = {"port": args.port, "scene": args.scene, "animate": args.animate, "frames": []}
    with Display(args.port, baudrate=args.baud, timeout=args.timeout, packet_size=args.packet_size,
                 codings="raw" if args.raw else "auto") as disp:
        run["device"] = dataclasses.asdict(disp.hello)
        if (scene.screen.width, scene.screen.height) != (disp.width, disp.height):
            scene = scene.with_size(disp.width, disp.height)
        scenes = orbit_scenes(scene, args.animate, frames) if args.animate else iter([scene])
        t0 = time.monotonic()
        _send_all(disp, scenes, render, frames, args, run)
        elapsed = time.monotonic() - t0
        run["totals"] = disp.totals.as_dict()
        run["seconds"] = elapsed
        run["fps"] = frames / elapsed if elapsed > 0 else None
    if args.stats_json:
        Path(args.stats_json).write_text(json.dumps(run, indent=1))
    return 0


def _send_all(disp: Any, scenes: Iterator[Any], render: Any, frames: int,
              args: argparse.Namespace, run: dict[str, Any]) -> None:
    from tqdm import tqdm
    bar = tqdm(total=frames, unit="frame", disable=args.no_progress, file=sys.stderr, dynamic_ncols=True)
    interval = 1.0 / args.fps if args.fps else 0.0
    next_start = time.monotonic()
    try:
        for sc in scenes:
            if interval:
                delay = next_start - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                next_start = max(next_start + interval, time.monotonic() - interval)
            s = disp.show(render(sc))
            run["frames"].append(s.as_dict())
            bar.update(1)
            bar.set_postfix(bytes_per_frame=s.wire_bytes, retx=disp.totals.retransmits, refresh=False)
    finally:
        bar.close()


# ---------------------------------------------------------------------------
# emulate


def _add_emulate(subparsers: Any) -> None:
    p = subparsers.add_parser("emulate", help="run an emulated board (device protocol + ST7735 model)",
                              description="A process that behaves like the board (hw/PROTOCOL.md section 8).")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--pty", action="store_true", help="serve on a new pseudo-terminal (prints its path)")
    where.add_argument("--tcp", metavar="HOST:PORT", help="serve on a TCP port, e.g. 127.0.0.1:7735 (port 0: any)")
    p.add_argument("--baud", type=_nonneg_int, default=0, help="pace reads to baud/10 bytes a second (0: unpaced)")
    p.add_argument("--size", default="160x128", help="panel size WxH as the host sees it (default 160x128)")
    p.add_argument("--madctl", type=_byte, default=None, help="MADCTL value (default 0x60 landscape, 0xC0 portrait)")
    p.add_argument("--offsets", default="0,0", metavar="X,Y", help="column,row offsets added to CASET/RASET")
    p.add_argument("--panel-bgr", action="store_true", help="the panel has BGR colour filters (sets MADCTL BGR)")
    p.add_argument("--max-payload", type=_positive_int, default=1024, help="largest packet payload (default 1024)")
    p.add_argument("--credits", type=_positive_int, default=8, help="packets the device can hold (default 8)")
    p.add_argument("--snapshot", metavar="PATH.png", help="rewrite the panel picture at every end of frame")
    p.add_argument("--stats-json", metavar="PATH", help="rewrite device counters at every end of frame and at exit")
    p.add_argument("--corrupt", type=_probability, default=0.0, help="probability a received byte is corrupted")
    p.add_argument("--drop", type=_probability, default=0.0, help="probability a received byte is dropped")
    p.add_argument("--duplicate", type=_probability, default=0.0, help="probability a received byte arrives twice")
    p.add_argument("--garbage", type=_probability, default=0.0,
                   help="probability per received byte that a burst of 1-32 random bytes comes before it")
    p.add_argument("--both-ways", action="store_true",
                   help="the same byte faults (corrupt, drop, duplicate, garbage) on the device's answers")
    p.add_argument("--reset-prob", type=_probability, default=0.0, help="probability of a reset per received packet")
    p.add_argument("--reset-after", default="", metavar="N[,N...]",
                   help="reset once the device has received N packets (comma list)")
    p.add_argument("--stall-prob", type=_probability, default=0.0, help="probability of a stall per received packet")
    p.add_argument("--stall-ms", type=_positive_float, default=200.0, help="length of a stall (default 200 ms)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    p.add_argument("--core", choices=("python", "c", "qemu"), default="python",
                   help="device core: the Python one, the C firmware core (make -C hw/firmware host) or "
                        "the ARM firmware in qemu-system-arm (make -C hw/firmware qemu)")
    p.add_argument("--firmware", metavar="PATH", default=None,
                   help="--core qemu: the ARM image (default $RASTERJIT_QEMU_FW); "
                        "--core c: librjdev.so (default $RASTERJIT_CDEVICE_LIB)")
    p.set_defaults(func=emulate_command)


def emulate_command(args: argparse.Namespace) -> int:
    """Handler of ``emulate``."""
    from . import emulator
    try:
        _emulate_config(args)
    except (UsageError, ValueError) as e:
        return _fail(str(e), 2)
    try:
        return emulator.run(args)
    except OSError as e:
        return _fail(f"cannot serve: {e}", 2 if args.tcp else 1)
    except Exception as e:  # noqa: BLE001
        return _fail(str(e), 1)


def _emulate_config(args: argparse.Namespace) -> None:
    from .device import DeviceConfig
    from .emulator import FaultConfig
    from .st7735 import MADCTL_BGR, ST7735
    w, h = parse_size(args.size, "--size")
    madctl = args.madctl if args.madctl is not None else (0x60 if w >= h else 0xC0)
    if args.panel_bgr:
        madctl |= MADCTL_BGR
    xo, yo = _pair(args.offsets, "--offsets")
    probe = ST7735()
    probe.madctl = madctl
    probe.view6(w, h, xo, yo)   # raises ValueError naming the problem if it leaves the GRAM
    args.device_config = DeviceConfig(width=w, height=h, madctl=madctl, x_offset=xo, y_offset=yo,
                                      max_payload=args.max_payload, credits=args.credits)
    byte_faults = dict(corrupt=args.corrupt, drop=args.drop, duplicate=args.duplicate, garbage=args.garbage)
    answers = {f"answer_{k}": v for k, v in byte_faults.items()} if args.both_ways else {}
    args.faults = FaultConfig(**byte_faults, **answers, reset_prob=args.reset_prob,
                              reset_after=_counts(args.reset_after), stall_prob=args.stall_prob,
                              stall_ms=args.stall_ms, seed=args.seed)
    _check_core(args)
    if args.tcp:
        host, _, port = args.tcp.rpartition(":")
        if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise UsageError(f"--tcp must be HOST:PORT, e.g. 127.0.0.1:7735, got {args.tcp!r}")
        args.tcp_host, args.tcp_port = host, int(port)


def _check_core(args: argparse.Namespace) -> None:
    """The C library or the QEMU board and its image must be there before serving."""
    if args.core == "c":
        from .cdevice import library_path
        try:
            library_path(args.firmware)
        except FileNotFoundError as e:
            raise UsageError(str(e)) from None
    elif args.core == "qemu":
        from .qemu import QemuError, check_setup
        try:
            check_setup(args.firmware, args.max_payload)
        except QemuError as e:
            raise UsageError(str(e)) from None


# ---------------------------------------------------------------------------
# argument types


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {v}")
    return v


def _nonneg_int(text: str) -> int:
    return 0 if text.strip() == "0" else _positive_int(text)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not v > 0 or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return v


def _probability(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a probability, got {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, got {text}")
    return v


def _byte(text: str) -> int:
    try:
        v = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a byte like 0x60, got {text!r}") from None
    if not 0 <= v <= 255:
        raise argparse.ArgumentTypeError(f"must be 0..255, got {text}")
    return v


def _pair(text: str, name: str) -> tuple[int, int]:
    parts = text.split(",")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise UsageError(f"{name} must be two whole numbers like 2,1, got {text!r}")
    return int(parts[0]), int(parts[1])


def _counts(text: str) -> tuple[int, ...]:
    if not text.strip():
        return ()
    try:
        out = tuple(int(p) for p in text.split(","))
    except ValueError:
        raise UsageError(f"--reset-after must be a comma list of packet counts, got {text!r}") from None
    if any(n <= 0 for n in out):
        raise UsageError(f"--reset-after counts must be > 0, got {text!r}")
    return out


if __name__ == "__main__":
    sys.exit(main())

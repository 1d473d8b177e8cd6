"""A/B: two versions of rasterjit rendering the same frame, alternating sample by sample.

On a machine whose speed drifts from minute to minute (this VM's does, by up to 1.8x),
timing version A, then version B, compares the minutes as much as the versions.  Here each
git revision's ``rasterjit`` package is extracted under its own name, with its own Numba
cache, and warmed in a process of its own (two copies in one process are not timed alike:
see WORKER); the two processes render their samples in turn, so a drift hits both alike;
the result is the ratio of their medians.

    python3 -m bench.ab 145c763                # that commit against the working tree
    python3 -m bench.ab HEAD~3 HEAD --size 160x128 --threads 1
    python3 -m bench.ab HEAD --cubes 100 --size 640x480
    python3 -m bench.ab HEAD --cold            # start-up with an empty Numba cache instead

Run from the checkout's root (or ``python3 bench/ab.py ...``).  Exit codes: 0 done, 2 bad arguments or a revision git does
not know.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
if __package__ in (None, ""):   # run as a file (python3 bench/ab.py): the checkout first
    sys.path.insert(0, str(ROOT))

from bench import peers  # noqa: E402
WORKTREE = "worktree"


class AbError(Exception):
    """A bad argument or revision: the message says which."""


def extract(rev: str, dest: Path, name: str) -> Path:
    """The ``rasterjit`` package of `rev` (a git revision, or WORKTREE for the files as they
    are) as the package `name` under dest."""
    target = dest / name
    if rev == WORKTREE:
        shutil.copytree(ROOT / "rasterjit", target, ignore=shutil.ignore_patterns("__pycache__"))
        return target
    tmp = dest / f"_{name}"
    tmp.mkdir()
    try:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "rasterjit"],
                                 capture_output=True)
    except FileNotFoundError:
        raise AbError(f"git is needed to export rasterjit at {rev!r}, and it is not installed") from None
    if archive.returncode != 0:
        raise AbError(f"git cannot export rasterjit at {rev!r}: "
                      f"{archive.stderr.decode(errors='replace').strip()}")
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive.stdout, check=True)
    (tmp / "rasterjit").rename(target)
    tmp.rmdir()
    return target


def frame_scene(rj: ModuleType, width: int, height: int, cubes: int) -> Any:
    """The demo scene (or bench/peers.py's grid of `cubes` cubes over its ground) at width x
    height, framed as bench/peers.py frames it (the 160 x 128 fit's scale times width / 160)."""
    base = rj.demo_scene()
    if cubes:
        base = peers.grid_scene(cubes, base, rj)
    fit = rj.render(base.with_size(160, 128), shading="exact").scale
    return peers.scene_at(base, width, height, fit)


#: A version's frames in a process of its own (Numba's dispatch cache, shared by every
#: package in a process, types the second copy's records the slow way: two copies of the
#: same code in one process timed 240 and 780 us a demo frame).  Told "N" on stdin, it
#: renders N frames and prints their seconds; "" ends it.
WORKER = r"""
import sys, time
dest, name, root, shading, shadows, threads, w, h, cubes = sys.argv[1:10]
sys.path[:0] = [dest, root]
import numba
numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS))
from bench import ab
rj = __import__(name)
scene = ab.frame_scene(rj, int(w), int(h), int(cubes))
for _ in range(5):
    rj.render(scene, shading=shading, shadows=shadows)
print("ready", numba.get_num_threads(), flush=True)
for line in sys.stdin:
    if not line.strip():
        break
    t = time.perf_counter()
    for _ in range(int(line)):
        rj.render(scene, shading=shading, shadows=shadows)
    print(time.perf_counter() - t, flush=True)
"""


def _start_worker(dest: Path, name: str, args: argparse.Namespace) -> tuple[subprocess.Popen, int]:
    """A WORKER process for package `name`, its scene made and warmed; (process, threads)."""
    w, h = args.size
    env = dict(os.environ, NUMBA_CACHE_DIR=str(dest / f"cache_{name}"))
    p = subprocess.Popen([sys.executable, "-c", WORKER, str(dest), name, str(ROOT), args.shading,
                          args.shadows, str(args.threads), str(w), str(h), str(args.cubes)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)
    line = p.stdout.readline().split()
    if not line or line[0] != "ready":
        p.kill()
        err = p.stderr.read().strip().splitlines()
        raise AbError(f"{name} could not render the scene: {err[-1] if err else 'no output'}")
    return p, int(line[1])


def frames(workers: list[subprocess.Popen], rounds: int, per: int, progress: bool) -> list[list[float]]:
    """Seconds a frame, `rounds` samples of `per` frames each, A and B alternating (the
    order swapped every round), each in its own warmed process."""
    out: list[list[float]] = [[], []]
    bar = _bar(rounds, progress)
    for r in range(rounds):
        for i in ((0, 1) if r % 2 == 0 else (1, 0)):
            workers[i].stdin.write(f"{per}\n")
            workers[i].stdin.flush()
            out[i].append(float(workers[i].stdout.readline()) / per)
        if bar:
            bar.update()
    if bar:
        bar.close()
    return out


COLD = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
t = time.perf_counter()
rj = __import__(sys.argv[2])
rj.render(rj.demo_scene())
print(time.perf_counter() - t)
"""


def cold_starts(dest: Path, names: list[str], rounds: int, progress: bool) -> list[list[float]]:
    """Seconds of a fresh process importing the package and rendering the demo with an empty
    NUMBA_CACHE_DIR, A and B alternating."""
    out: list[list[float]] = [[], []]
    bar = _bar(rounds, progress)
    for r in range(rounds):
        for i in ((0, 1) if r % 2 == 0 else (1, 0)):
            with tempfile.TemporaryDirectory() as cache:
                env = dict(os.environ, NUMBA_CACHE_DIR=cache)
                p = subprocess.run([sys.executable, "-c", COLD, str(dest), names[i]], env=env,
                                   capture_output=True, text=True, check=True)
            out[i].append(float(p.stdout.strip().splitlines()[-1]))
        if bar:
            bar.update()
    if bar:
        bar.close()
    return out


def _bar(total: int, progress: bool) -> Any:
    """A tqdm bar on stderr (a dependency of rasterjit), or None without progress."""
    if not progress:
        return None
    import tqdm
    return tqdm.tqdm(total=total, file=sys.stderr, unit="round")


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WxH, got {text!r}") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    return w, h


def _positive(text: str) -> int:
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text!r}")
    return n


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python3 -m bench.ab", description=__doc__.split("\n\n")[0])
    p.add_argument("a", help=f"version A: a git revision, or {WORKTREE!r}")
    p.add_argument("b", nargs="?", default=WORKTREE,
                   help=f"version B: a git revision, or {WORKTREE!r} (default: the files as they are)")
    p.add_argument("--size", type=_size, default=(1920, 1080), metavar="WxH",
                   help="frame size (default 1920x1080)")
    p.add_argument("--cubes", type=int, default=0, metavar="N",
                   help="a grid of N cubes over the demo's ground instead of the demo scene")
    p.add_argument("--shading", default="exact", help="render() shading (default exact)")
    p.add_argument("--shadows", default="polygon", help="render() shadows (default polygon)")
    p.add_argument("--threads", type=_positive, default=2, help="Numba threads (default 2)")
    p.add_argument("--rounds", type=_positive, default=15, help="samples of each (default 15)")
    p.add_argument("--frames", type=_positive, default=5, help="frames a sample (default 5)")
    p.add_argument("--cold", action="store_true",
                   help="time fresh processes rendering the demo with an empty Numba cache")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.cubes < 0:
        print("error: --cubes must be 0 or more", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        dest = Path(tmp)
        names = ["rjab_a", "rjab_b"]
        try:
            for rev, name in zip((args.a, args.b), names):
                extract(rev, dest, name)
        except AbError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        if args.cold:
            times = cold_starts(dest, names, args.rounds, not args.no_progress)
            unit, what = 1.0, "cold start of the demo (s)"
        else:
            try:
                started = [_start_worker(dest, n, args) for n in names]
            except AbError as e:   # a scene error of either version
                print(f"error: {e}", file=sys.stderr)
                return 2
            workers = [p for p, _ in started]
            try:
                times = frames(workers, args.rounds, args.frames, not args.no_progress)
            finally:
                for p in workers:
                    p.communicate("\n", timeout=60)
            unit = 1e3
            w, h = args.size
            what = (f"{w}x{h} {'demo' if not args.cubes else f'{args.cubes} cubes'}, "
                    f"{args.shading}, shadows={args.shadows}, {started[0][1]} thread(s) (ms a frame)")
    a, b = (statistics.median(t) * unit for t in times)
    print(f"{what}: A {args.a} {a:.3f}  B {args.b} {b:.3f}  B/A {b / a:.3f} "
          f"(medians of {args.rounds} alternating samples)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The benchmark peers draw the same thing as we do (correctness only, no timing).

- Mesa llvmpipe (bench/llvmpipe.py, moderngl + headless EGL) renders the scene with the
  camera built independently from CONVENTIONS.md: its ids mask agrees with ours on >= 98 %
  of the pixels, and where both are lit (away from silhouette edges) the diffuse intensity
  agrees within a few percent.  Cameras off the x_e = y_e diagonal catch handedness errors.
- cv2.fillPoly, Pillow and scikit-image fill the benchmark triangle like our ``fill_flat``,
  up to the pixels on the edges (fill rules differ there); cv2.polylines LINE_8 draws the
  benchmark's segments on the same pixels as our ``draw_lines``.

Each part is skipped with the reason when its peer package is not installed.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import rasterjit

BENCH = Path(__file__).resolve().parents[1] / "bench"


def _load(name: str):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def gl():
    """bench/llvmpipe.py, or a skip naming what is missing."""
    if importlib.util.find_spec("moderngl") is None:
        pytest.skip("moderngl not installed (bash bench/install_peers.sh): llvmpipe peer not checked")
    lp = _load("llvmpipe")
    try:
        lp.create_context(threads=2)
    except lp.LlvmpipeUnavailable as e:
        pytest.skip(f"llvmpipe peer unavailable: {e}")
    return lp


def _explicit(scene: rasterjit.Scene, width: int, height: int) -> rasterjit.Scene:
    """``scene`` without axes and rays (the peer draws no lines) at an explicit scale."""
    s = dataclasses.replace(scene.with_size(width, height), axes=None, rays=None)
    fit = rasterjit.render(dataclasses.replace(s, screen=dataclasses.replace(s.screen, width=160, height=128)),
                           shading="exact").scale
    return dataclasses.replace(s, screen=dataclasses.replace(s.screen, scale=fit * width / 160))


def _scenes() -> dict[str, rasterjit.Scene]:
    seed = rasterjit.demo_scene()
    two = dataclasses.replace(seed, cubes=seed.cubes + (
        rasterjit.Cube(corner=(-180.0, 60.0, 0.0), size=(60.0, 90.0, 140.0), reflectivity=(0.1, 0.7, 0.3)),))
    return {
        "seed": seed,
        "off-diagonal camera": dataclasses.replace(two, camera=rasterjit.Camera(eye=(320.0, -140.0, 160.0))),
        "low camera, high light": dataclasses.replace(
            two, camera=rasterjit.Camera(eye=(-150.0, 260.0, 90.0), focal=80.0),
            light=rasterjit.Light(position=(60.0, -40.0, 320.0))),
    }


SCENES = _scenes()


@pytest.mark.parametrize("name", list(SCENES))
def test_llvmpipe_agrees_with_ours(gl, name: str) -> None:
    scene = _explicit(SCENES[name], 320, 256)
    ours = rasterjit.render(scene, shading="exact")
    r = gl.LlvmpipeRenderer(scene, scale=scene.screen.scale)
    try:
        theirs = r.render()
    finally:
        r.release()
    ids_ours = np.asarray(ours.ids)
    same = ids_ours == theirs.ids
    assert same.mean() >= 0.98, f"{name}: ids agree on only {same.mean():.2%} of pixels"
    for k in range(len(scene.cubes) + 1):  # every object is seen by both or by neither
        assert ((ids_ours == k).sum() > 0) == ((theirs.ids == k).sum() > 0), f"{name}: id {k}"

    # intensity where both are lit, away from silhouettes (3x3 neighbourhood of one id)
    pad = np.pad(ids_ours, 1, mode="edge")
    interior = np.ones_like(same)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            interior &= pad[dy:dy + ids_ours.shape[0], dx:dx + ids_ours.shape[1]] == ids_ours
    i_ours = np.nan_to_num(ours.intensity.sum(axis=2))
    i_gl = theirs.intensity.sum(axis=2).astype(np.float64)
    both = same & interior & (ids_ours >= 0) & (i_ours > 0) & (i_gl > 0) & ~np.asarray(ours.shadow)
    assert both.sum() > 0.05 * both.size, f"{name}: too few lit pixels to compare ({both.sum()})"
    rel = np.abs(i_ours[both] - i_gl[both]) / i_gl[both]
    assert np.quantile(rel, 0.99) < 0.03, f"{name}: 99th percentile relative error {np.quantile(rel, 0.99):.3%}"
    assert np.median(rel) < 0.005, f"{name}: median relative error {np.median(rel):.3%}"


# ---------------------------------------------------------------------------
# flat fill against cv2.fillPoly, Pillow, scikit-image


W, H = 1920, 1080


def _ours_fill(tri: np.ndarray) -> np.ndarray:
    from rasterjit.kernels import fill_flat

    rgb = np.zeros((H, W, 3), np.uint8)
    fill_flat(rgb, np.ascontiguousarray(tri[:, 0]), np.ascontiguousarray(tri[:, 1]),
              np.array([0, 3], np.int64), np.array([[255, 255, 255]], np.uint8))
    return rgb[..., 0] > 0


def _edge_distance(tri: np.ndarray) -> np.ndarray:
    """Distance of every pixel centre to the nearest triangle edge (pixels)."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64) + 0.5
    d = np.full((H, W), np.inf)
    for i in range(3):
        (x0, y0), (x1, y1) = tri[i], tri[(i + 1) % 3]
        ex, ey = x1 - x0, y1 - y0
        t = np.clip(((xx - x0) * ex + (yy - y0) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        d = np.minimum(d, np.hypot(xx - (x0 + t * ex), yy - (y0 + t * ey)))
    return d


def _peer_masks(tri: np.ndarray) -> dict[str, np.ndarray | str]:
    out: dict[str, np.ndarray | str] = {}
    try:
        import cv2
        img = np.zeros((H, W), np.uint8)
        cv2.fillPoly(img, [tri.astype(np.int32).reshape(-1, 1, 2)], 255)
        out["cv2.fillPoly"] = img > 0
    except ImportError:
        out["cv2.fillPoly"] = "opencv-python-headless not installed (bash bench/install_peers.sh)"
    from PIL import Image, ImageDraw
    im = Image.new("L", (W, H))
    ImageDraw.Draw(im).polygon([tuple(p) for p in tri.tolist()], fill=255)
    out["PIL ImageDraw.polygon"] = np.asarray(im) > 0
    try:
        from skimage.draw import polygon
        m = np.zeros((H, W), bool)
        rr, cc = polygon(tri[:, 1], tri[:, 0], shape=(H, W))
        m[rr, cc] = True
        out["skimage.draw.polygon"] = m
    except ImportError:
        out["skimage.draw.polygon"] = "scikit-image not installed (bash bench/install_peers.sh)"
    return out


@pytest.mark.parametrize("peer", ["cv2.fillPoly", "PIL ImageDraw.polygon", "skimage.draw.polygon"])
def test_flat_fill_agrees_with_peers(peer: str) -> None:
    tri = _load("peers").triangle(W, H)
    mask = _peer_masks(tri)[peer]
    if isinstance(mask, str):
        pytest.skip(mask)
    ours = _ours_fill(tri)
    perimeter = sum(max(abs(tri[i] - tri[(i + 1) % 3])) for i in range(3))
    n_ours, n_peer = int(ours.sum()), int(mask.sum())
    assert abs(n_ours - n_peer) <= perimeter + 3, f"{peer}: {n_ours} vs {n_peer} pixels"
    differ = ours != mask
    far = differ & (_edge_distance(tri) > 1.5)
    assert not far.any(), f"{peer}: {int(far.sum())} pixels differ away from the edges"


def test_lines_agree_with_cv2_line8() -> None:
    cv2 = pytest.importorskip("cv2", reason="opencv-python-headless not installed (bash bench/install_peers.sh)")
    from rasterjit.kernels import draw_lines

    seg = _load("peers").segments(W, H, 1000)
    c = seg + 0.5  # our pixel centres are at +0.5, OpenCV's at integers
    ours = np.zeros((H, W, 3), np.uint8)
    draw_lines(ours, c[:, 0, 0].copy(), c[:, 0, 1].copy(), c[:, 1, 0].copy(), c[:, 1, 1].copy(),
               np.full((len(seg), 3), 255, np.uint8))
    theirs = np.zeros((H, W), np.uint8)
    cv2.polylines(theirs, seg.astype(np.int32), False, 255, 1, cv2.LINE_8)
    a, b = ours[..., 0] > 0, theirs > 0
    assert abs(int(a.sum()) - int(b.sum())) <= 0.01 * b.sum(), (a.sum(), b.sum())
    iou = (a & b).sum() / (a | b).sum()
    assert iou >= 0.99, f"our lines and cv2 LINE_8 share only {iou:.2%} of their pixels"

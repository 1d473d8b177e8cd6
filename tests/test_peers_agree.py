"""The benchmark peers draw the same thing as we do (correctness only, no timing).

- Mesa llvmpipe (bench/llvmpipe.py, moderngl + headless EGL) renders the scene with the
  camera built independently from CONVENTIONS.md.  Its float target (the exact numbers):
  the ids mask agrees with ours on >= 98 % of the pixels, and where both are lit (away from
  silhouette edges) the diffuse intensity agrees within a few percent.  Its RGBA8 target
  (the timed peer, given our frame's intensity range) draws our picture: the same levels
  wherever the same object is seen outside the shadows (llvmpipe draws none).  Cameras off
  the x_e = y_e diagonal catch handedness errors.
- cv2.fillPoly, Pillow and scikit-image fill the benchmark triangle like the benchmark's
  ``fill_flat`` (bench/flat_fill.py, the product's fill rule), up to the pixels on the edges
  (fill rules differ there); cv2.polylines LINE_8 draws the benchmark's segments on the same
  pixels as our ``draw_lines``.

Each part is skipped with the reason when its peer package is not installed.
"""
from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pytest

import rasterjit
from bench import peers
from bench.flat_fill import fill_flat


@pytest.fixture(scope="module")
def gl():
    """bench/llvmpipe.py, or a skip naming what is missing."""
    if importlib.util.find_spec("moderngl") is None:
        pytest.skip("moderngl not installed (bash bench/install_peers.sh): llvmpipe peer not checked")
    from bench import llvmpipe as lp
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
    r = gl.LlvmpipeRenderer(scene, scale=scene.screen.scale, target="float")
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


@pytest.mark.parametrize("name", list(SCENES))
def test_llvmpipe_rgba8_draws_our_picture(gl, name: str) -> None:
    """The timed peer: an RGBA8 target read into a preallocated array, mapping our frame's
    intensity range to levels as our post-processing does."""
    scene = _explicit(SCENES[name], 320, 256)
    ours = rasterjit.render(scene, shading="exact")
    r = gl.LlvmpipeRenderer(scene, scale=scene.screen.scale, target="rgba8",
                            intensity_range=ours.intensity_range)
    try:
        pic = r.picture()
        raw = r.frame()
        assert raw.dtype == np.uint8 and raw.shape == (256, 320, 4)
        assert r.frame() is raw   # read into the same preallocated array every frame
    finally:
        r.release()
    ids = np.asarray(ours.ids)
    same = ids == pic.ids
    assert same.mean() >= 0.98, f"{name}: ids agree on only {same.mean():.2%} of pixels"
    seen = same & (ids >= 0) & ~np.asarray(ours.shadow)
    assert seen.sum() > 0.2 * seen.size, f"{name}: too few pixels to compare ({seen.sum()})"
    d = np.abs(ours.rgb[seen].astype(int) - pic.rgb[seen].astype(int))
    assert np.quantile(d, 0.999) <= 1, f"{name}: levels differ by up to {d.max()}"
    assert (pic.rgb[pic.ids < 0] == 0).all(), f"{name}: background not cleared"


def test_llvmpipe_rgba8_range_defaults_to_its_float_frame(gl) -> None:
    scene = _explicit(SCENES["seed"], 160, 128)
    r = gl.LlvmpipeRenderer(scene, scale=scene.screen.scale)
    f = gl.LlvmpipeRenderer(scene, scale=scene.screen.scale, target="float")
    try:
        assert r.target == "rgba8"
        pic, flt = r.picture(), f.render()
    finally:
        r.release()
        f.release()
    lit = flt.intensity[flt.ids >= 0]
    assert r.intensity_range == (float(lit.min()), float(lit.max()))
    assert (pic.ids == flt.ids).all()
    assert pic.rgb[flt.ids >= 0].max() == 255   # I_max maps to 255


def test_llvmpipe_rejects_an_unknown_target(gl) -> None:
    scene = _explicit(SCENES["seed"], 64, 48)
    with pytest.raises(ValueError, match="target"):
        gl.LlvmpipeRenderer(scene, scale=scene.screen.scale, target="rgb565")


# ---------------------------------------------------------------------------
# flat fill against cv2.fillPoly, Pillow, scikit-image


W, H = 1920, 1080


def _ours_fill(tri: np.ndarray) -> np.ndarray:
    rgb = np.zeros((H, W, 3), np.uint8)
    fill_flat(rgb, np.ascontiguousarray(tri[:, 0]), np.ascontiguousarray(tri[:, 1]),
              np.array([0, 3], np.int64), np.array([[255, 255, 255]], np.uint8), 2)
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
    tri = peers.triangle(W, H)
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

    seg = peers.segments(W, H, 1000)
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

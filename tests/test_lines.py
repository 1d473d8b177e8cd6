"""The clipped line kernel: Bresenham's pixels, safe and cheap for far-away endpoints."""
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rasterjit.kernels import draw_lines, draw_lines_wu
from rasterjit.kernels import lines as lines_mod

from helpers import hang_guard

WHITE = np.array([[255, 255, 255]], dtype=np.uint8)


def _draw(H, W, segs, colors=None):
    img = np.zeros((H, W, 3), dtype=np.uint8)
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    colors = np.repeat(WHITE, len(segs), axis=0) if colors is None else colors
    draw_lines(img, segs[:, 0].copy(), segs[:, 1].copy(), segs[:, 2].copy(), segs[:, 3].copy(), colors)
    return img[:, :, 0] > 0


def _bresenham(x0, y0, x1, y1):
    """Textbook integer Bresenham (all octants) between pixel indices."""
    pts = []
    dx, dy = abs(x1 - x0), -abs(y1 - y0)
    sx, sy = (1 if x0 < x1 else -1), (1 if y0 < y1 else -1)
    err = dx + dy
    while True:
        pts.append((x0, y0))
        if x0 == x1 and y0 == y1:
            return pts
        e2 = 2 * err
        if e2 >= dy:
            err += dy
            x0 += sx
        if e2 <= dx:
            err += dx
            y0 += sy


def _is_tie(x0, y0, x1, y1, px, py):
    """True when the exact line passes half-way between two pixels at this major coordinate."""
    if abs(x1 - x0) >= abs(y1 - y0):
        y = y0 + (px - x0) * (y1 - y0) / (x1 - x0) if x1 != x0 else y0
        return abs((y - np.floor(y)) - 0.5) < 1e-9
    x = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    return abs((x - np.floor(x)) - 0.5) < 1e-9


def test_integer_endpoints_give_bresenhams_pixels():
    rng = np.random.default_rng(7)
    for _ in range(300):
        x0, y0, x1, y1 = (int(v) for v in rng.integers(0, 40, size=4))
        got = _draw(40, 40, [x0 + 0.5, y0 + 0.5, x1 + 0.5, y1 + 0.5])
        want = np.zeros((40, 40), bool)
        for px, py in _bresenham(x0, y0, x1, y1):
            want[py, px] = True
        diff = np.argwhere(got != want)
        # Bresenham's tie-break is one of two equally good choices; only ties may differ
        assert all(_is_tie(x0, y0, x1, y1, px, py) for py, px in diff), (x0, y0, x1, y1)
        assert got.sum() == want.sum()


def test_horizontal_vertical_and_single_pixel():
    img = _draw(10, 12, [[0.5, 3.5, 11.5, 3.5], [5.5, 0.2, 5.5, 9.9], [2.5, 8.5, 2.5, 8.5]])
    assert img[3].all() and img[:, 5].all() and img[8, 2]
    assert img.sum() == 12 + 10 - 1 + 1


def test_far_endpoints_are_clipped_to_the_same_pixels():
    rng = np.random.default_rng(3)
    H, W = 48, 64
    for _ in range(200):
        a = rng.uniform([-10, -10], [W + 10, H + 10])
        b = rng.uniform([-10, -10], [W + 10, H + 10])
        d = b - a
        far = np.concatenate([a - 1e9 * d, b + 1e9 * d])
        near_img = _draw(H, W, [*(a - 1e3 * d), *(b + 1e3 * d)])
        far_img = _draw(H, W, far)
        mism = np.argwhere(near_img != far_img)
        for py, px in mism:
            # only pixels where the exact line is within 1e-6 px of a rounding tie may differ
            major_x = abs(d[0]) >= abs(d[1])
            t = (px + 0.5 - a[0]) / d[0] if major_x else (py + 0.5 - a[1]) / d[1]
            minor = a[1] + t * d[1] - 0.5 if major_x else a[0] + t * d[0] - 0.5
            assert abs(minor - np.floor(minor) - 0.5) < 1e-6


def test_endpoints_at_1e12_draw_only_on_screen():
    img = _draw(30, 40, [[-1e12, 15.5, 1e12, 15.5], [-1e12, -1e12, 1e12, 1e12],
                         [20.5, -1e12, 20.5, 1e12], [1e12, 1e12, 2e12, 2e12],
                         [-1e12, 1e12, -1e12 + 1, 1e12]])
    assert img[15].all() and img[:, 20].all()
    diag = [(k, k) for k in range(30)]
    assert all(img[r, c] for r, c in diag)
    assert img.sum() == 40 + 30 + 30 - 3


def test_non_finite_endpoints_are_skipped():
    img = _draw(10, 10, [[np.nan, 1, 5, 5], [0.5, 0.5, np.inf, 3], [1.5, 1.5, 8.5, 1.5]])
    assert img.sum() == 8


def test_a_thousand_far_lines_finish_quickly():
    # a kernel that walked the off-screen part of 1e12-long lines would never finish:
    # the subprocess timeout turns that into a failure instead of a hang
    code = textwrap.dedent("""
        import numpy as np
        from rasterjit.kernels import draw_lines
        rng = np.random.default_rng(0)
        n = 1000
        cx, cy = rng.uniform(0, 1920, n), rng.uniform(0, 1080, n)
        ang = rng.uniform(0, 2 * np.pi, n)
        dx, dy = 1e12 * np.cos(ang), 1e12 * np.sin(ang)
        x0, y0, x1, y1 = cx - dx, cy - dy, cx + dx, cy + dy
        img = np.zeros((1080, 1920, 3), np.uint8)
        draw_lines(img, x0, y0, x1, y1, np.full((n, 3), 255, np.uint8))
        print(int((img[:, :, 0] > 0).sum()))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=hang_guard(120))
    assert r.returncode == 0, r.stderr
    assert int(r.stdout) > 1000 * 500  # each crosses the screen: hundreds of pixels a line


def test_many_overlapping_segments_draw_as_one_call_per_segment_in_order():
    """The kernels deal rows to workers (t, t + workers, ...); every pixel must still end as
    if the segments were drawn one after the other (later over earlier, Wu blends in order),
    for any thread and worker count, including segments that leave the screen."""
    import numba

    from rasterjit.kernels import draw_lines_wu
    rng = np.random.default_rng(7)
    H, W, n = 61, 97, 400
    x = rng.uniform(-20, W + 20, (n, 2))
    y = rng.uniform(-20, H + 20, (n, 2))
    colors = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    for kernel in (draw_lines, draw_lines_wu):
        one_by_one = np.full((H, W, 3), 40, np.uint8)
        for i in range(n):
            kernel(one_by_one, x[i:i + 1, 0].copy(), y[i:i + 1, 0].copy(), x[i:i + 1, 1].copy(),
                   y[i:i + 1, 1].copy(), colors[i:i + 1])
        before = numba.get_num_threads()
        try:
            for threads in sorted({1, before}):
                numba.set_num_threads(threads)
                img = np.full((H, W, 3), 40, np.uint8)
                kernel(img, x[:, 0].copy(), y[:, 0].copy(), x[:, 1].copy(), y[:, 1].copy(), colors)
                assert np.array_equal(img, one_by_one), (kernel.__name__, threads)
                for workers in (1, 2, 3, 7, 60, 61, 200):
                    img = np.full((H, W, 3), 40, np.uint8)
                    kernel(img, x[:, 0].copy(), y[:, 0].copy(), x[:, 1].copy(), y[:, 1].copy(),
                           colors, workers)
                    assert np.array_equal(img, one_by_one), (kernel.__name__, threads, workers)
                    img = np.full((H, W, 3), 40, np.uint8)
                    kernel.serial(img, x[:, 0].copy(), y[:, 0].copy(), x[:, 1].copy(),
                                  y[:, 1].copy(), colors, workers)
                    assert np.array_equal(img, one_by_one), (kernel.__name__, "serial", workers)
        finally:
            numba.set_num_threads(before)


def test_wu_lines_share_each_pixel_column_between_the_two_rows_the_line_passes():
    """Xiaolin Wu's weights: a horizontal line on a row's centre covers that row alone, half
    a pixel at each end (the segment spans half of the end pixels); midway between two rows'
    centres each row gets half; the coverage of a column always sums to the span."""
    from rasterjit.kernels import draw_lines_wu

    def wu(x0, y0, x1, y1):
        img = np.zeros((20, 16, 3), np.uint8)
        draw_lines_wu(img, np.array([x0]), np.array([y0]), np.array([x1]), np.array([y1]), WHITE)
        assert (img == img[:, :, :1]).all()   # grey: the three primaries alike
        return img[:, :, 0].astype(int)

    on_row = wu(2.5, 10.5, 12.5, 10.5)
    assert (on_row[10, 3:12] == 255).all() and on_row[10, 2] == on_row[10, 12] == 128
    assert on_row.sum() == 9 * 255 + 2 * 128           # nothing outside row 10, columns 2-12
    between = wu(2.5, 11.0, 12.5, 11.0)
    assert (between[10, 3:12] == 128).all() and (between[11, 3:12] == 128).all()
    assert between[:10].sum() == between[12:].sum() == 0
    # a shallow slope: every interior column's two pixels add up to full coverage (+-1 rounding)
    slope = wu(1.5, 3.5, 14.5, 8.7)
    cols = slope[:, 2:14].sum(axis=0)
    assert (np.abs(cols - 255) <= 1).all(), cols
    assert ((slope[:, 2:14] > 0).sum(axis=0) <= 2).all()
    # steep: the same by rows
    steep = wu(3.5, 1.5, 9.1, 18.5)
    rows = steep[2:18].sum(axis=1)
    assert (np.abs(rows - 255) <= 1).all(), rows


def _simple(H, W, x0, y0, x1, y1, colors, background, wu):
    """The simple walk both kernels must equal: every major-axis pixel k of each segment's
    clipped range (lines._prepare), one segment after the other, each pixel tested against
    the screen; Bresenham's pixel floor(b + 1/2), or Wu's pair floor(b), floor(b) + 1
    blended by (1 - frac, frac) times the part of pixel k the segment spans; b = b0 +
    (k - a0) m.  NumPy float64, the kernels' arithmetic step for step."""
    img = background.copy()
    for i in range(len(x0)):
        ok, a0, b0, a1, _, nm, x_major, lo, hi, m = lines_mod._prepare(
            img, x0[i], y0[i], x1[i], y1[i], 1.0 if wu else 0.0)
        if not ok:
            continue
        k = np.arange(lo, hi + 1.0)
        b = b0 + (k - a0) * m
        if wu:
            span = np.minimum(a1, k + 0.5) - np.maximum(a0, k - 0.5)
            span = np.ones_like(k) if a1 == a0 else np.minimum(span, 1.0)
            j = np.floor(b)
            frac = b - j
            pixels = [(j, (1.0 - frac) * span), (j + 1.0, frac * span)]
            keep = span > 0.0
        else:
            pixels = [(np.floor(b + 0.5), None)]
            keep = np.ones(k.shape, bool)
        for minor, w in pixels:
            on = keep & (minor >= 0.0) & (minor <= nm - 1.0)
            kk, mm = k[on].astype(int), minor[on].astype(int)
            rr, cc = (mm, kk) if x_major else (kk, mm)
            if w is None:
                img[rr, cc] = colors[i]
            else:
                v = img[rr, cc].astype(np.float64)
                f = colors[i].astype(np.float64)
                img[rr, cc] = (v + w[on, None] * (f - v) + 0.5).astype(np.uint8)
    return img


def _band_edge_segments(H, W, rng, n):
    """Random segments plus ones that run along, across and at 45 degrees to the bands'
    edges (rows 64 g and neighbours), far off the screen, of one pixel, and at 1e12."""
    seg = [rng.uniform(-30, [W + 30, H + 30, W + 30, H + 30], (n, 4))]
    edges = np.array([r + d for r in range(0, H + 1, 64) for d in (-1.0, -0.5, 0.0, 0.5, 1.0)])
    y = rng.choice(edges, n)
    seg.append(np.stack([rng.uniform(-5, W + 5, n), y, rng.uniform(-5, W + 5, n), y], axis=1))
    seg.append(np.stack([rng.uniform(-5, W + 5, n), y, rng.uniform(-5, W + 5, n),
                         y + rng.uniform(-3, 3, n)], axis=1))
    x = rng.uniform(-2, W + 2, n)
    L = rng.uniform(-150, 150, n)
    seg.append(np.stack([x, y, x + L, y + L * rng.choice([-1.0, 1.0], n)], axis=1))
    seg.append(np.stack([x, y - 70, x + rng.uniform(-3, 3, n), y + 70], axis=1))
    seg.append(np.stack([x, y, x, y], axis=1))
    ang = rng.uniform(0, 2 * np.pi, n)
    cx, cy = rng.uniform(0, W, n), rng.uniform(0, H, n)
    seg.append(np.stack([cx - 1e12 * np.cos(ang), cy - 1e12 * np.sin(ang),
                         cx + 1e12 * np.cos(ang), cy + 1e12 * np.sin(ang)], axis=1))
    s = np.concatenate(seg)
    return s[rng.permutation(len(s))]


@pytest.mark.parametrize("H, W", [(300, 53), (70, 400), (129, 129)])
def test_both_kernels_equal_the_simple_walk_for_any_worker_count(H, W):
    """The kernels walk each band's run of a segment only; the pixels must be those of the
    simple walk over the whole segment, for workers whose bands are 64 rows (few workers,
    tall screens) down to one row, parallel and serial builds alike."""
    rng = np.random.default_rng(H * W)
    s = _band_edge_segments(H, W, rng, 60)
    x0, y0, x1, y1 = (np.ascontiguousarray(s[:, c]) for c in range(4))
    colors = rng.integers(0, 256, (len(s), 3)).astype(np.uint8)
    background = rng.integers(0, 256, (H, W, 3)).astype(np.uint8)
    for kernel, wu in ((draw_lines, False), (draw_lines_wu, True)):
        want = _simple(H, W, x0, y0, x1, y1, colors, background, wu)
        for workers in (1, 2, 3, 5, 64, H):
            for build in (kernel, kernel.serial):
                img = background.copy()
                build(img, x0, y0, x1, y1, colors, workers)
                bad = np.argwhere((img != want).any(axis=2))
                assert len(bad) == 0, (kernel.__name__, workers, build is kernel, bad[:5])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-40.0, 140.0, allow_nan=False)] * 4), min_size=1, max_size=12),
       st.integers(1, 9), st.sampled_from([(1, 1), (7, 130), (130, 7), (150, 90)]))
def test_random_segments_equal_the_simple_walk(segs, workers, size):
    H, W = size
    s = np.array(segs, np.float64)
    x0, y0, x1, y1 = (np.ascontiguousarray(s[:, c]) for c in range(4))
    colors = (np.arange(3 * len(s)).reshape(-1, 3) * 37 % 256).astype(np.uint8)
    background = np.full((H, W, 3), 90, np.uint8)
    for kernel, wu in ((draw_lines, False), (draw_lines_wu, True)):
        img = background.copy()
        kernel.serial(img, x0, y0, x1, y1, colors, workers)
        np.testing.assert_array_equal(img, _simple(H, W, x0, y0, x1, y1, colors, background, wu),
                                      err_msg=kernel.__name__)


def test_every_band_has_one_worker_and_bands_spread_over_the_workers():
    """Bands of at most BAND rows; each band drawn by exactly one worker; with at least
    as many bands as workers band g is worker g mod workers', with fewer they spread
    over the whole range of workers (the threads sharing them get alike shares)."""
    for H in (1, 5, 31, 64, 65, 100, 300, 1080):
        for workers in (1, 2, 3, 7, 32, 64, 200):
            h = lines_mod._band_rows(H, workers)
            assert 1 <= h <= lines_mod.BAND
            nb = -(-H // h)
            owner = {}
            for t in range(workers):
                g0, step = lines_mod._bands_of(t, nb, workers)
                for g in range(g0, nb, step):
                    assert g not in owner, (H, workers, g)
                    owner[g] = t
            assert sorted(owner) == list(range(nb)), (H, workers)
            if nb >= workers:
                assert all(t == g % workers for g, t in owner.items())
            else:
                half = [t < workers // 2 for t in owner.values()]
                assert abs(sum(half) - (nb - sum(half))) <= 1, (H, workers)

"""The clipped line kernel: Bresenham's pixels, safe and cheap for far-away endpoints."""
import subprocess
import sys
import textwrap

import numpy as np

from rasterjit.kernels import draw_lines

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
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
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

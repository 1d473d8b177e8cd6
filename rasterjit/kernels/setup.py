"""The per-frame set-up, compiled: the seed's pipeline from world coordinates to the
screen-space primitives the raster and line kernels take (llvmpipe's set-up stage).

For every face it transforms by T (seed Step 1, eq. 1-b), culls back faces, clips against
the near plane, projects (Step 2), maps to pixels, clips to the guard band and packs the
polygons with their depth planes and diffuse values (eq. 3); it projects the shadow
polygons on the ground and clips and projects the line segments.  Everything is float64 in
normalised units (rasterjit.pipeline.length_unit); the host casts the packed arrays to the
kernels' precision.  rasterjit.pipeline states the same mathematics in NumPy, and these
functions reproduce its numbers bit for bit, roundings included:

- T is applied as NumPy's matrix product does it here (OpenBLAS, fused multiply-adds): a
  block of points as ``fma(z, r2, fma(y, r1, x r0))``, a single point (a matrix-vector
  product) as ``fma(z, r2, fma(x, r0, y r1))`` (:func:`viewer`, :func:`viewer_point`);
- sums of three terms are taken left to right, as NumPy sums a short axis;
- edge crossings come from the edge's endpoints in a canonical (lexicographic) order, so two
  polygons sharing an edge share the clipped vertex (pipeline.clip_by_distance).

Every loop is over arrays: no Python runs per face, polygon, vertex or segment.
"""
import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.core.imputils import impl_ret_new_ref
from numba.extending import intrinsic
from numba.np.arrayobj import _empty_nd_impl, get_itemsize, populate_array

from ..constants import BOX_CORNERS, FACE_CORNERS, FACE_NORMALS, GUARD_BAND, I_LIMIT
from ._config import CACHE, ERRORS, borrow, helper


@intrinsic
def fma(typingctx, a, b, c):
    """a b + c with one rounding (LLVM's llvm.fma.f64)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType()] * 3)
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f64")
        return builder.call(fn, args)
    return sig, codegen


#: A set-up workspace (the ``ws`` of the per-frame set-up kernels) is a 1-D uint8 array whose
#: first WS_HEAD bytes hold its fill level, the offset of its first free byte (an int64).
WS_HEAD = 64


@intrinsic
def take(typingctx, ws, shape, dt):
    """An uninitialised C-contiguous array of `shape` (a tuple) and element type dt, carved from
    the workspace ws at its next 64-byte boundary (a view that holds ws), or allocated as
    np.empty does when ws has no room left; the fill level moves on by its bytes either way,
    so it counts every request and the host learns what the workspace needed.

    The set-up's arrays (a few per face) come from one workspace the host lends a frame
    (geometry.Workspace), not each from the allocator: at a thousand cubes they are
    megabytes a frame, which the C allocator hands back to the system when they are freed
    and maps fresh for the next frame, a page fault every 4 KiB (~0.5 ms a frame).  Lowered
    directly: the same in Python (a slice, ``view`` and ``reshape``, or ``np.empty`` of a
    tuple) compiled for ~2 s of a first frame's start."""
    if not (isinstance(ws, types.Array) and ws.dtype == types.uint8 and ws.ndim == 1
            and ws.layout == "C"):
        raise TypingError(f"take: the workspace must be a 1-D C-contiguous uint8 array, not {ws}")
    ndim = len(shape)
    retty = types.Array(dt.instance_type, ndim, "C")

    def codegen(context, builder, signature, args):
        wsty = signature.args[0]
        src = context.make_array(wsty)(context, builder, value=args[0])
        shapes = cgutils.unpack_tuple(builder, args[1], ndim)
        intp = context.get_value_type(types.intp)
        itemsize = get_itemsize(context, retty)
        nbytes = intp(itemsize)
        for n in shapes:
            nbytes = builder.mul(nbytes, n)
        level = builder.bitcast(src.data, intp.as_pointer())
        p = builder.and_(builder.add(builder.load(level), intp(63)), intp(-64))
        e = builder.add(p, nbytes)
        builder.store(e, level)
        out = cgutils.alloca_once(builder, context.get_value_type(retty))
        with builder.if_else(builder.icmp_signed("<=", e, src.nitems), likely=True) as (room, full):
            with room:
                view = context.make_array(retty)(context, builder)
                strides = [intp(itemsize)]
                for n in reversed(shapes[1:]):
                    strides.append(builder.mul(strides[-1], n))
                data = builder.bitcast(builder.gep(src.data, [p]),
                                       context.get_data_type(retty.dtype).as_pointer())
                populate_array(view, data=data, shape=shapes, strides=tuple(reversed(strides)),
                               itemsize=itemsize, meminfo=src.meminfo)
                context.nrt.incref(builder, wsty, args[0])   # the view holds ws
                builder.store(view._getvalue(), out)
            with full:
                builder.store(_empty_nd_impl(context, builder, retty, shapes)._getvalue(), out)
        return impl_ret_new_ref(context, builder, retty, builder.load(out))
    return retty(ws, shape, dt), codegen


@helper()
def rotate(R, x, y, z):
    """R p, rounded as NumPy's ``p @ R.T`` rounds a block of points."""
    return (fma(z, R[0, 2], fma(y, R[0, 1], fma(x, R[0, 0], 0.0))),
            fma(z, R[1, 2], fma(y, R[1, 1], fma(x, R[1, 0], 0.0))),
            fma(z, R[2, 2], fma(y, R[2, 1], fma(x, R[2, 0], 0.0))))


@helper()
def rotate_point(R, x, y, z):
    """R p, rounded as NumPy's ``p @ R.T`` rounds one point (a matrix-vector product)."""
    return (fma(z, R[0, 2], fma(x, R[0, 0], fma(y, R[0, 1], 0.0))),
            fma(z, R[1, 2], fma(x, R[1, 0], fma(y, R[1, 1], 0.0))),
            fma(z, R[2, 2], fma(x, R[2, 0], fma(y, R[2, 1], 0.0))))


# The block and the single-point rounding are two functions rather than one with a flag:
# a flag given as a constant would compile a specialisation of its own for each value.

@helper()
def viewer(R, t, x, y, z):
    """World (normalised) -> viewer coordinates, R p + t (seed eq. 1-b; R, t: T's rotation
    and translation), rounded as NumPy's ``p @ R.T + t`` for a block of points (rotate)."""
    a, b, c = rotate(R, x, y, z)
    return a + t[0], b + t[1], c + t[2]


@helper()
def viewer_point(R, t, x, y, z):
    """:func:`viewer` rounded as NumPy's ``p @ R.T + t`` for one point (rotate_point)."""
    a, b, c = rotate_point(R, x, y, z)
    return a + t[0], b + t[1], c + t[2]


@helper()
def screen(x, y, z, D, s, W, H):
    """Viewer (z_v > 0) -> pixel (u, v): x_p = D x_v / z_v (seed Step 2), u = W/2 + s x_p,
    v = H/2 - s y_p.  A point at z_v ~ 1e-310 goes to +-inf (the line kernels skip it)."""
    return (D * x / z) * s + W / 2.0, (D * y / z) * (-s) + H / 2.0


@helper()
def diffuse_factor(px, py, pz, nx, ny, nz, Ps):
    """cos(phi)/|r|^2 with r = P_s - P (seed eq. 3, K = 1), Lambert-clamped and capped at
    I_LIMIT, with pipeline.diffuse's roundings (r scaled by its largest component)."""
    rx, ry, rz = Ps[0] - px, Ps[1] - py, Ps[2] - pz
    m = max(abs(rx), max(abs(ry), abs(rz)))
    d = m if m > 0.0 else 1.0
    sx, sy, sz = rx / d, ry / d, rz / d
    nr = nx * sx + ny * sy + nz * sz
    dl = math.sqrt(sx * sx + sy * sy + sz * sz)
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    g = nr / (nn * dl * dl * dl) / m / m if nr > 0.0 and m > 0.0 else 0.0
    if math.isnan(g):
        g = 0.0
    return min(g, I_LIMIT)


@helper()
def stable_order(ws, key):
    """The indices that sort key (1-D, no NaN) ascending, equal keys in index order: what
    ``np.argsort(key, kind="stable")`` gives, by a bottom-up merge sort (Numba's own
    compiles for about a second of a cold start)."""
    n = len(key)
    a = take(ws, (n,), np.int64)
    for i in range(n):
        a[i] = i
    b = take(ws, (n,), np.int64)
    w = 1
    while w < n:
        for lo in range(0, n, 2 * w):
            mid = min(lo + w, n)
            hi = min(lo + 2 * w, n)
            i, j = lo, mid
            for k in range(lo, hi):
                # the left run's element first on a tie: stable
                if i < mid and (j >= hi or key[a[j]] >= key[a[i]]):
                    b[k] = a[i]
                    i += 1
                else:
                    b[k] = a[j]
                    j += 1
        a, b = b, a
        w *= 2
    return a


@helper()
def _clip_step(P, A, n, d, Q, B, new):
    """One Sutherland-Hodgman step: the part of the convex polygon P[:n] (attributes A[:n])
    where d >= 0 into Q, B; new marks the crossings.  A crossing is computed from its edge's
    endpoints in lexicographic order (pipeline._lerp_canonical).  Returns the count."""
    dim = P.shape[1]
    na = A.shape[1]
    m = 0
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        if d[i] >= 0.0:
            for c in range(dim):
                Q[m, c] = P[i, c]
            for c in range(na):
                B[m, c] = A[i, c]
            new[m] = False
            m += 1
        if (d[i] >= 0.0) != (d[j] >= 0.0):
            a, b = i, j
            for c in range(dim):
                if P[j, c] != P[i, c]:
                    if P[j, c] < P[i, c]:
                        a, b = j, i
                    break
            t = d[a] / (d[a] - d[b])
            for c in range(dim):
                Q[m, c] = P[a, c] + t * (P[b, c] - P[a, c])
            for c in range(na):
                B[m, c] = A[a, c] + t * (A[b, c] - A[a, c])
            new[m] = True
            m += 1
    return m


@helper()
def _meets_screen(u0, v0, u1, v1, W, H):
    return u1 > 0 and u0 < W and v1 > 0 and v0 < H


@helper()
def _bounds(uv, n):
    u0 = u1 = uv[0, 0]
    v0 = v1 = uv[0, 1]
    for i in range(1, n):
        u0 = min(u0, uv[i, 0])
        u1 = max(u1, uv[i, 0])
        v0 = min(v0, uv[i, 1])
        v1 = max(v1, uv[i, 1])
    return u0, v0, u1, v1


# The projection: near-plane clipping, projection, the screen test and guard-band clipping of
# m convex polygons in viewer coordinates (polygon i is pv[i, :counts[i]] with one per-vertex
# attribute va[i, :counts[i]], linear in viewer space; na = va.shape[2] is 0 or 1), in two
# stages: screen_bounds, then project_plain, or project_clipped when screen_bounds says some
# polygon needs clipping.  The survivors come group by group (groups nondecreasing), and inside
# a group: the ones cut by the near plane, then those reaching past the guard band, then the
# rest, each in index order (the host set-up's order, which decides depth ties); with no
# polygon clipped that is index order, project_plain's.  Both return (uv (nv, 2), attrs (nv, 3):
# the attribute I, I/z_v and 1/z_v at each vertex (linear on the screen), start (n + 1,), src
# (n,): the input polygon of each output polygon).  Clipping is compiled only into the set-up
# of frames that need it (faces_clipped, outlines_clipped); most frames, and the demo, need none.


@helper()
def screen_bounds(ws, pv, counts, near, D, s, W, H):
    """The projection's first stage (above): each polygon's nearest z_v (zmin), the screen
    bounds (u0, v0, u1, v1) of those in front of the near plane (uvb) and whether any
    polygon needs clipping (cut by the near plane, or on the screen and reaching past the
    guard band)."""
    m = pv.shape[0]
    g = GUARD_BAND * max(W, H)
    zmin = take(ws, (m,), np.float64)
    uvb = take(ws, (m, 4), np.float64)
    clip = False
    for i in range(m):
        z = pv[i, 0, 2]
        for k in range(1, counts[i]):
            z = min(z, pv[i, k, 2])
        zmin[i] = z
        if z >= near:
            u, v = screen(pv[i, 0, 0], pv[i, 0, 1], pv[i, 0, 2], D, s, W, H)
            u0 = u1 = u
            v0 = v1 = v
            for k in range(1, counts[i]):
                u, v = screen(pv[i, k, 0], pv[i, k, 1], pv[i, k, 2], D, s, W, H)
                u0 = min(u0, u)
                u1 = max(u1, u)
                v0 = min(v0, v)
                v1 = max(v1, v)
            uvb[i, 0], uvb[i, 1], uvb[i, 2], uvb[i, 3] = u0, v0, u1, v1
            if ((u0 < -g or v0 < -g or u1 > W + g or v1 > H + g)
                    and _meets_screen(u0, v0, u1, v1, W, H)):
                clip = True
        else:
            clip = True
    return zmin, uvb, clip


@helper()
def project_plain(ws, pv, counts, va, D, s, W, H, uvb):
    """The projection (above) of polygons of which none needs clipping: those on the screen,
    projected, in index order."""
    m = pv.shape[0]
    na = va.shape[2]
    nv = 0
    for i in range(m):
        nv += counts[i]
    out_uv = take(ws, (nv, 2), np.float64)
    out_at = take(ws, (nv, 3), np.float64)
    start = take(ws, (m + 1,), np.int64)
    start[0] = 0
    src = take(ws, (m,), np.int64)
    n_out = 0
    nv = 0
    for i in range(m):
        if not _meets_screen(uvb[i, 0], uvb[i, 1], uvb[i, 2], uvb[i, 3], W, H):
            continue
        for j in range(counts[i]):
            out_uv[nv, 0], out_uv[nv, 1] = screen(pv[i, j, 0], pv[i, j, 1], pv[i, j, 2], D, s, W, H)
            I = va[i, j, 0] if na else 0.0
            iz = 1.0 / pv[i, j, 2]
            out_at[nv, 0], out_at[nv, 1], out_at[nv, 2] = I, I * iz, iz
            nv += 1
        src[n_out] = i
        n_out += 1
        start[n_out] = nv
    return out_uv[:nv], out_at[:nv], start[:n_out + 1], src[:n_out]


@helper()
def project_clipped(ws, pv, counts, groups, va, near, D, s, W, H, zmin, uvb):
    """The projection (above) with near-plane and guard-band clipping (zmin, uvb:
    screen_bounds)."""
    m = pv.shape[0]
    kmax = pv.shape[1]
    cap = kmax + 5                      # the near plane adds a vertex, each of 4 sides one more
    na = va.shape[2]
    g = GUARD_BAND * max(W, H)
    box = (-g, -g, W + g, H + g)
    out_uv = take(ws, (m * cap, 2), np.float64)
    out_at = take(ws, (m * cap, 3), np.float64)
    start = take(ws, (m + 1,), np.int64)
    start[0] = 0
    src = take(ws, (m,), np.int64)
    P = np.empty((cap, 3))
    A = np.empty((cap, na))
    Q = np.empty((cap, 3))
    B = np.empty((cap, na))
    uv = np.empty((cap, 2))
    at = np.empty((cap, 3))
    uv2 = np.empty((cap, 2))
    at2 = np.empty((cap, 3))
    d = np.empty(cap)
    new = np.empty(cap, np.bool_)
    n_out = 0
    nv = 0
    g0 = 0
    while g0 < m:
        g1 = g0
        while g1 < m and groups[g1] == groups[g0]:
            g1 += 1
        for cls in range(3):            # 0 near-clipped, 1 wide, 2 narrow
            for i in range(g0, g1):
                k = counts[i]
                if cls == 0:
                    if not zmin[i] < near:
                        continue
                    for j in range(k):
                        P[j, 0], P[j, 1], P[j, 2] = pv[i, j, 0], pv[i, j, 1], pv[i, j, 2]
                        d[j] = pv[i, j, 2] - near
                        for c in range(na):
                            A[j, c] = va[i, j, c]
                    k = _clip_step(P, A, k, d, Q, B, new)
                    if k < 3:
                        continue
                    for j in range(k):
                        if new[j]:
                            Q[j, 2] = max(Q[j, 2], near)
                    src_p, src_a = Q, B
                else:
                    if zmin[i] < near:
                        continue
                    wide = (uvb[i, 0] < box[0] or uvb[i, 1] < box[1] or uvb[i, 2] > box[2]
                            or uvb[i, 3] > box[3])
                    if wide != (cls == 1):
                        continue
                    if not _meets_screen(uvb[i, 0], uvb[i, 1], uvb[i, 2], uvb[i, 3], W, H):
                        continue
                    for j in range(k):
                        P[j, 0], P[j, 1], P[j, 2] = pv[i, j, 0], pv[i, j, 1], pv[i, j, 2]
                        for c in range(na):
                            A[j, c] = va[i, j, c]
                    src_p, src_a = P, A
                for j in range(k):
                    uv[j, 0], uv[j, 1] = screen(src_p[j, 0], src_p[j, 1], src_p[j, 2], D, s, W, H)
                    I = src_a[j, 0] if na else 0.0
                    iz = 1.0 / src_p[j, 2]
                    at[j, 0], at[j, 1], at[j, 2] = I, I * iz, iz
                u0, v0, u1, v1 = _bounds(uv, k)
                if cls == 0:
                    if not _meets_screen(u0, v0, u1, v1, W, H):
                        continue
                    wide = u0 < box[0] or v0 < box[1] or u1 > box[2] or v1 > box[3]
                else:
                    wide = cls == 1
                if wide:
                    for side in range(4):
                        axis = side % 2
                        bound = box[side]
                        for j in range(k):
                            d[j] = uv[j, axis] - bound if side < 2 else bound - uv[j, axis]
                        k = _clip_step(uv, at, k, d, uv2, at2, new)
                        for j in range(k):
                            if new[j]:
                                uv2[j, axis] = bound
                            uv[j, 0], uv[j, 1] = uv2[j, 0], uv2[j, 1]
                            at[j, 0], at[j, 1], at[j, 2] = at2[j, 0], at2[j, 1], at2[j, 2]
                        if k == 0:
                            break
                    if k < 3:
                        continue
                    u0, v0, u1, v1 = _bounds(uv, k)
                    if not _meets_screen(u0, v0, u1, v1, W, H):
                        continue
                for j in range(k):
                    out_uv[nv + j, 0], out_uv[nv + j, 1] = uv[j, 0], uv[j, 1]
                    out_at[nv + j, 0], out_at[nv + j, 1], out_at[nv + j, 2] = at[j, 0], at[j, 1], at[j, 2]
                nv += k
                src[n_out] = i
                n_out += 1
                start[n_out] = nv
        g0 = g1
    return out_uv[:nv], out_at[:nv], start[:n_out + 1], src[:n_out]


@helper()
def _rows(ws, vy, start, H):
    """The row range r0:r1 each polygon may cover: rows whose centres lie in [min v, max v]
    (vy: the vertices' v), clipped to the screen (pipeline's fill rule)."""
    n = len(start) - 1
    r0 = take(ws, (n,), np.int64)
    r1 = take(ws, (n,), np.int64)
    for f in range(n):
        lo = hi = vy[start[f]]
        for i in range(start[f] + 1, start[f + 1]):
            lo = min(lo, vy[i])
            hi = max(hi, vy[i])
        r0[f] = int(min(max(np.ceil(lo - 0.5), 0.0), float(H)))
        r1[f] = int(min(max(np.ceil(hi - 0.5), 0.0), float(H)))
    return r0, r1


def setup_outlines(ws: np.ndarray, pw: np.ndarray, counts: np.ndarray, groups: np.ndarray,
                   view) -> tuple:
    """The shadow polygons on the ground (world polygons pw[i, :counts[i]], grouped by
    groups) seen through ``view`` (geometry.View), projected and clipped: (vx, vy, start,
    r0, r1) for the shadow fill, in the workspace ws (take).  One compiled call,
    outlines_plain, when no outline needs clipping; outlines_clipped when some does."""
    done, out = outlines_plain(ws, pw, counts, view)
    return out if done else outlines_clipped(ws, pw, counts, groups, view)


@njit(cache=CACHE, error_model=ERRORS)
def outlines_plain(ws, pw, counts, view):
    """setup_outlines for a frame in which no outline needs clipping: (True, the outlines);
    (False, no outlines) when some does (screen_bounds)."""
    pv, cw, va = _outlines_in_view(ws, pw, counts, view)
    zmin, uvb, clip = screen_bounds(ws, pv, cw, view.near, view.D, view.scale, view.W, view.H)
    m = 0 if clip else pv.shape[0]
    uv, at, start, src = project_plain(ws, pv[:m], cw[:m], va[:m], view.D, view.scale, view.W,
                                       view.H, uvb[:m])
    vx, vy, r0, r1 = _outline_rows(ws, uv, start, view.H)
    return not clip, (vx, vy, start, r0, r1)


@njit(cache=CACHE, error_model=ERRORS)
def outlines_clipped(ws, pw, counts, groups, view):
    """setup_outlines with near-plane and guard-band clipping (project_clipped; compiled only
    for the frames that need it)."""
    pv, cw, va = _outlines_in_view(ws, pw, counts, view)
    gw = take(ws, (len(groups),), np.int64)
    for i in range(len(groups)):
        gw[i] = groups[i]
    zmin, uvb, clip = screen_bounds(ws, pv, cw, view.near, view.D, view.scale, view.W, view.H)
    uv, at, start, src = project_clipped(ws, pv, cw, gw, va, view.near, view.D, view.scale,
                                         view.W, view.H, zmin, uvb)
    vx, vy, r0, r1 = _outline_rows(ws, uv, start, view.H)
    return vx, vy, start, r0, r1


@helper()
def _outlines_in_view(ws, pw, counts, view):
    """The outlines in viewer coordinates (outlines_in_view), their counts as a writable
    array and their (absent) vertex attributes, typed as the faces' are: the projection
    helpers are built once for both."""
    pv = outlines_in_view(ws, pw, counts, view.R, view.t)
    cw = take(ws, (len(counts),), np.int64)
    for i in range(len(counts)):
        cw[i] = counts[i]
    return pv, cw, take(ws, (pw.shape[0], pw.shape[1], 0), np.float64)


@helper()
def _outline_rows(ws, uv, start, H):
    """The projected outlines' u and v, each an array of its own (in ws), and their row
    ranges (_rows)."""
    n = uv.shape[0]
    vx = take(ws, (n,), np.float64)
    vy = take(ws, (n,), np.float64)
    for i in range(n):
        vx[i] = uv[i, 0]
        vy[i] = uv[i, 1]
    r0, r1 = _rows(ws, vy, start, H)
    return vx, vy, r0, r1


@helper()
def outlines_in_view(ws, pw, counts, R, t):
    """The world polygons pw[i, :counts[i]] in viewer coordinates (setup_outlines)."""
    pw, counts, R, t = borrow((pw, counts, R, t))
    m, kmax = pw.shape[0], pw.shape[1]
    pv = take(ws, (m, kmax, 3), np.float64)
    for i in range(m):
        for k in range(counts[i]):
            pv[i, k, 0], pv[i, k, 1], pv[i, k, 2] = viewer(R, t, pw[i, k, 0], pw[i, k, 1], pw[i, k, 2])
    return pv


def setup_faces(ws: np.ndarray, lo: np.ndarray, hi: np.ndarray, K: np.ndarray, ground: np.ndarray,
                Ps: np.ndarray, shading: int, limit: float, view) -> tuple:
    """The visible faces of the boxes [lo, hi] (n, 3) (reflectivity K by id), nearest box
    first, then the ground quad ground (g, 4, 3), g = 0 or 1, seen through ``view``
    (geometry.View), as packed screen polygons.

    Back faces (n . (E - corner) <= 0) are culled; shading 1 computes the diffuse factor at
    every corner (bilinear, perspective), 2 at the face's centre (flat), 0 none (Ps is read
    only when shading is not 0, and for n.r).  Polygons whose depth plane is not finite, or
    has a coefficient of magnitude limit or more, are left out (edge-on to the eye).
    Returns (vx, vy, start, r0, r1, plane, poly_id, refl, vI, vIz, pscale, value, n_dot_r):
    the polygons (see rasterjit.kernels.raster), the reflectivity of each, the corner
    factors (I, I/z_v times pscale), pscale = the z_v of each polygon's nearest vertex, the
    centre factor and n . (P_s - corner) (exact shading).  Three stages: faces_in_view,
    screen_bounds with project_plain or project_clipped, pack_faces; their arrays come from
    the workspace ws (take).  One compiled call, faces_plain, when no polygon needs
    clipping (most frames); faces_clipped when some does (such a frame transforms its faces
    twice, for the clipping not to be compiled into every frame's set-up).  One call instead
    of the stages' own from Python: their ~30 arrays are not boxed and unboxed in between."""
    done, packed = faces_plain(ws, lo, hi, K, ground, Ps, shading, limit, view)
    return packed if done else faces_clipped(ws, lo, hi, K, ground, Ps, shading, limit, view)


@njit(cache=CACHE, error_model=ERRORS)
def faces_plain(ws, lo, hi, K, ground, Ps, shading, limit, view):
    """setup_faces for a frame in which no polygon needs clipping: (True, the packed
    polygons); (False, no polygons) when some does (screen_bounds)."""
    R, t, near, D, s, W, H = view.R, view.t, view.near, view.D, view.scale, view.W, view.H
    pw, nrm, ids, pv, counts, groups, va, centre = faces_in_view(ws, lo, hi, ground, Ps, shading,
                                                                 R, t, view.eye)
    zmin, uvb, clip = screen_bounds(ws, pv, counts, near, D, s, W, H)
    m = 0 if clip else pv.shape[0]
    uv, at, start, src = project_plain(ws, pv[:m], counts[:m], va[:m], D, s, W, H, uvb[:m])
    return not clip, pack_faces(ws, uv, at, start, src, pw, nrm, ids, K, Ps, centre, limit, R, t,
                                D, s, W, H)


@njit(cache=CACHE, error_model=ERRORS)
def faces_clipped(ws, lo, hi, K, ground, Ps, shading, limit, view):
    """setup_faces with near-plane and guard-band clipping (project_clipped; compiled only for
    the frames that need it)."""
    R, t, near, D, s, W, H = view.R, view.t, view.near, view.D, view.scale, view.W, view.H
    pw, nrm, ids, pv, counts, groups, va, centre = faces_in_view(ws, lo, hi, ground, Ps, shading,
                                                                 R, t, view.eye)
    zmin, uvb, clip = screen_bounds(ws, pv, counts, near, D, s, W, H)
    uv, at, start, src = project_clipped(ws, pv, counts, groups, va, near, D, s, W, H, zmin, uvb)
    return pack_faces(ws, uv, at, start, src, pw, nrm, ids, K, Ps, centre, limit, R, t, D, s, W, H)


@helper()
def faces_in_view(ws, lo, hi, ground, Ps, shading, R, t, eye):
    """setup_faces's first stage: the front faces of the boxes (nearest box first) and the
    ground as world quads pw (m, 4, 3) with their normals nrm and ids, in viewer coordinates
    pv, with counts (all 4), groups (all 0), the corner factors va (m, 4, 1) and the centre
    factors."""
    lo, hi, ground, Ps, R, t, eye = borrow((lo, hi, ground, Ps, R, t, eye))   # no counts per call
    nb = lo.shape[0]
    ng = ground.shape[0]
    # the boxes by distance from the eye to the box (stable: the scene's order on ties)
    d2 = take(ws, (nb,), np.float64)
    for b in range(nb):
        gx = max(max(lo[b, 0] - eye[0], 0.0), eye[0] - hi[b, 0])
        gy = max(max(lo[b, 1] - eye[1], 0.0), eye[1] - hi[b, 1])
        gz = max(max(lo[b, 2] - eye[2], 0.0), eye[2] - hi[b, 2])
        d2[b] = gx * gx + gy * gy + gz * gz
    order = stable_order(ws, d2)
    cap = 6 * nb + ng
    pw = take(ws, (cap, 4, 3), np.float64)
    nrm = take(ws, (cap, 3), np.float64)
    ids = take(ws, (cap,), np.int64)
    verts = np.empty((8, 3))
    m = 0
    for b in order:
        for c in range(8):
            for a in range(3):
                verts[c, a] = lo[b, a] + BOX_CORNERS[c, a] * (hi[b, a] - lo[b, a])
        for f in range(6):
            q = FACE_CORNERS[f, 0]
            e = ((eye[0] - verts[q, 0]) * FACE_NORMALS[f, 0] + (eye[1] - verts[q, 1]) * FACE_NORMALS[f, 1]
                 + (eye[2] - verts[q, 2]) * FACE_NORMALS[f, 2])
            if not e > 0.0:
                continue
            for k in range(4):
                for a in range(3):
                    pw[m, k, a] = verts[FACE_CORNERS[f, k], a]
            for a in range(3):
                nrm[m, a] = FACE_NORMALS[f, a]
            ids[m] = b + 1
            m += 1
    for gi in range(ng):
        for k in range(4):
            for a in range(3):
                pw[m, k, a] = ground[gi, k, a]
        nrm[m, 0], nrm[m, 1], nrm[m, 2] = 0.0, 0.0, 1.0
        ids[m] = 0
        m += 1
    counts = take(ws, (m,), np.int64)
    groups = take(ws, (m,), np.int64)
    va = take(ws, (m, 4, 1), np.float64)
    centre = take(ws, (m,), np.float64)
    pv = take(ws, (m, 4, 3), np.float64)
    for i in range(m):
        counts[i] = 4
        groups[i] = 0
        centre[i] = 0.0
        for k in range(4):
            va[i, k, 0] = 0.0
        for k in range(4):
            pv[i, k, 0], pv[i, k, 1], pv[i, k, 2] = viewer(R, t, pw[i, k, 0], pw[i, k, 1], pw[i, k, 2])
            if shading == 1:
                va[i, k, 0] = diffuse_factor(pw[i, k, 0], pw[i, k, 1], pw[i, k, 2],
                                             nrm[i, 0], nrm[i, 1], nrm[i, 2], Ps)
        if shading == 2:
            cx = (((pw[i, 0, 0] + pw[i, 1, 0]) + pw[i, 2, 0]) + pw[i, 3, 0]) / 4.0
            cy = (((pw[i, 0, 1] + pw[i, 1, 1]) + pw[i, 2, 1]) + pw[i, 3, 1]) / 4.0
            cz = (((pw[i, 0, 2] + pw[i, 1, 2]) + pw[i, 2, 2]) + pw[i, 3, 2]) / 4.0
            centre[i] = diffuse_factor(cx, cy, cz, nrm[i, 0], nrm[i, 1], nrm[i, 2], Ps)
    return pw, nrm, ids, pv, counts, groups, va, centre


@helper()
def pack_faces(ws, uv, at, start, src, pw, nrm, ids, K, Ps, centre, limit, R, t, D, s, W, H):
    """setup_faces's last stage: the depth plane of every projected polygon, the edge-on
    ones left out, packed with their diffuse values (see setup_faces)."""
    uv, at, start, src, pw, nrm, ids, K, Ps, centre, R, t = (
        borrow((uv, at, start, src, pw, nrm, ids, K, Ps, centre, R, t)))
    n = len(src)
    # depth planes 1/z_v = A u + B v + C through each face's first corner (T as for a
    # single point when there is one polygon, as the host's matrix product does)
    single = n == 1
    sD = s * D
    plane = take(ws, (n, 3), np.float64)
    keep = take(ws, (n,), np.bool_)
    kept = 0
    for f in range(n):
        i = src[f]
        if single:
            nvx, nvy, nvz = rotate_point(R, nrm[i, 0], nrm[i, 1], nrm[i, 2])
            ax, ay, az = viewer_point(R, t, pw[i, 0, 0], pw[i, 0, 1], pw[i, 0, 2])
        else:
            nvx, nvy, nvz = rotate(R, nrm[i, 0], nrm[i, 1], nrm[i, 2])
            ax, ay, az = viewer(R, t, pw[i, 0, 0], pw[i, 0, 1], pw[i, 0, 2])
        dv = nvx * ax + nvy * ay + nvz * az
        sDd = sD * dv
        plane[f, 0] = nvx / sDd
        plane[f, 1] = -nvy / sDd
        plane[f, 2] = (nvz - nvx * W / (2 * sD) + nvy * H / (2 * sD)) / dv
        keep[f] = abs(plane[f, 0]) < limit and abs(plane[f, 1]) < limit and abs(plane[f, 2]) < limit
        if keep[f]:
            kept += 1
    nv_kept = 0
    for f in range(n):
        if keep[f]:
            nv_kept += start[f + 1] - start[f]
    vx = take(ws, (nv_kept,), np.float64)
    vy = take(ws, (nv_kept,), np.float64)
    vI = take(ws, (nv_kept,), np.float64)
    vIz = take(ws, (nv_kept,), np.float64)
    kstart = take(ws, (kept + 1,), np.int64)
    kstart[0] = 0
    kplane = take(ws, (kept, 3), np.float64)
    poly_id = take(ws, (kept,), np.int64)
    refl = take(ws, (kept, 3), np.float64)
    pscale = take(ws, (kept,), np.float64)
    value = take(ws, (kept,), np.float64)
    n_dot_r = take(ws, (kept,), np.float64)
    o = 0
    v = 0
    for f in range(n):
        if not keep[f]:
            continue
        i = src[f]
        iz = at[start[f], 2]
        for j in range(start[f] + 1, start[f + 1]):
            iz = max(iz, at[j, 2])
        ps = 1.0 / iz
        for j in range(start[f], start[f + 1]):
            vx[v], vy[v] = uv[j, 0], uv[j, 1]
            vI[v] = at[j, 0]
            vIz[v] = at[j, 1] * ps
            v += 1
        kstart[o + 1] = v
        for a in range(3):
            kplane[o, a] = plane[f, a]
            refl[o, a] = K[ids[i], a]
        poly_id[o] = ids[i]
        pscale[o] = ps
        value[o] = centre[i]
        n_dot_r[o] = (nrm[i, 0] * (Ps[0] - pw[i, 0, 0]) + nrm[i, 1] * (Ps[1] - pw[i, 0, 1])
                      + nrm[i, 2] * (Ps[2] - pw[i, 0, 2]))
        o += 1
    r0, r1 = _rows(ws, vy, kstart, H)
    return vx, vy, kstart, r0, r1, kplane, poly_id, refl, vI, vIz, pscale, value, n_dot_r


@njit(cache=CACHE, error_model=ERRORS)
def setup_segments(axes, axis_end, axis_colors, ray_a, ray_b, ray_color, Ps, marker, marker_color,
                   view):
    """The line segments seen through ``view`` (geometry.View), clipped to z_v >= near and
    projected: the three axes from the
    origin to axis_end along x, y, z (when axes) in axis_colors (3, 3), then
    the ray casts ray_a[i] -> ray_b[i] (world, normalised) in ray_color, then, when Ps has
    a row (the light) in front of the near plane, the light marker: the segments
    ``marker`` (4, 4) (du0, dv0, du1, dv1) about the centre of the light's pixel in
    marker_color.  Returns (x0, y0, x1, y1, colors)."""
    view = borrow(view)
    R, t, near, D, s, W, H = view.R, view.t, view.near, view.D, view.scale, view.W, view.H
    na = 3 if axes else 0
    n = na + ray_a.shape[0]
    nl = Ps.shape[0]
    x0 = np.empty(n + 4 * nl)
    y0 = np.empty(n + 4 * nl)
    x1 = np.empty(n + 4 * nl)
    y1 = np.empty(n + 4 * nl)
    col = np.empty((n + 4 * nl, 3), np.uint8)
    m = 0
    for i in range(n):
        if i < na:
            ax, ay, az = viewer(R, t, 0.0, 0.0, 0.0)
            bx, by, bz = viewer(R, t, axis_end if i == 0 else 0.0, axis_end if i == 1 else 0.0,
                                axis_end if i == 2 else 0.0)
        else:
            j = i - na
            ax, ay, az = viewer(R, t, ray_a[j, 0], ray_a[j, 1], ray_a[j, 2])
            bx, by, bz = viewer(R, t, ray_b[j, 0], ray_b[j, 1], ray_b[j, 2])
        da, db = az - near, bz - near
        if da < 0.0 and db < 0.0:
            continue
        if da < 0.0 or db < 0.0:    # crossing the near plane (pipeline.clip_segment_near)
            tt = da / (da - db)
            cx, cy, cz = ax + tt * (bx - ax), ay + tt * (by - ay), max(az + tt * (bz - az), near)
            if da >= 0.0:
                bx, by, bz = cx, cy, cz
            else:
                ax, ay, az = cx, cy, cz
        x0[m], y0[m] = screen(ax, ay, az, D, s, W, H)
        x1[m], y1[m] = screen(bx, by, bz, D, s, W, H)
        for c in range(3):
            col[m, c] = axis_colors[i, c] if i < na else ray_color[c]
        m += 1
    for li in range(nl):
        lx, ly, lz = viewer_point(R, t, Ps[li, 0], Ps[li, 1], Ps[li, 2])
        if lz > near:
            u, v = screen(lx, ly, lz, D, s, W, H)
            cu, cv = np.floor(u) + 0.5, np.floor(v) + 0.5   # a pixel centre: exact diagonals
            for k in range(marker.shape[0]):
                x0[m], y0[m] = cu + marker[k, 0], cv + marker[k, 1]
                x1[m], y1[m] = cu + marker[k, 2], cv + marker[k, 3]
                for c in range(3):
                    col[m, c] = marker_color[c]
                m += 1
    return x0[:m], y0[:m], x1[:m], y1[:m], col[:m]


@helper()
def _pairs():
    """The 28 pairs (i, j), i < j, of a box's 8 vertices, in numpy.triu_indices order."""
    I = np.empty(28, np.int64)
    J = np.empty(28, np.int64)
    p = 0
    for i in range(8):
        for j in range(i + 1, 8):
            I[p], J[p] = i, j
            p += 1
    return I, J


@helper()
def _cone_facets(v, I, J, nrm, facet, sign):
    """The facets of the convex cone spanned by v (8, 3) (pipeline.cone_facets): nrm (28, 3)
    the pairs' cross products; facet[p] whether pair p spans one, sign[p] its inward side
    (+1: all vertices on the positive side, -1: on the negative side)."""
    vlen = np.empty(8)
    for k in range(8):
        vlen[k] = math.sqrt(v[k, 0] * v[k, 0] + v[k, 1] * v[k, 1] + v[k, 2] * v[k, 2])
    for p in range(28):
        a, b = I[p], J[p]
        nrm[p, 0] = v[a, 1] * v[b, 2] - v[a, 2] * v[b, 1]
        nrm[p, 1] = v[a, 2] * v[b, 0] - v[a, 0] * v[b, 2]
        nrm[p, 2] = v[a, 0] * v[b, 1] - v[a, 1] * v[b, 0]
        nl = math.sqrt(nrm[p, 0] * nrm[p, 0] + nrm[p, 1] * nrm[p, 1] + nrm[p, 2] * nrm[p, 2])
        facet[p] = False
        sign[p] = 0
        if not nl > 1e-12 * vlen[a] * vlen[b]:
            continue
        pos = True
        neg = True
        for k in range(8):
            s = fma(v[k, 2], nrm[p, 2], fma(v[k, 1], nrm[p, 1], fma(v[k, 0], nrm[p, 0], 0.0)))
            tol = 1e-12 * nl * vlen[k]
            pos = pos and s >= -tol
            neg = neg and s <= tol
        if pos:
            facet[p], sign[p] = True, 1
        elif neg:
            facet[p], sign[p] = True, -1


@helper()
def _general_shadow(lo, hi, Ps, square, out):
    """pipeline.ground_shadow_polygon for a box with a vertex level with or above the light:
    the ground square clipped by the half-planes of the light's cone of directions that
    meet the box (an unbounded shadow clipped to the ground, never an infinite point).
    Writes the polygon into out (cap, 2); returns its vertex count (< 3: none)."""
    I, J = _pairs()
    v = np.empty((8, 3))
    for c in range(8):
        for a in range(3):
            v[c, a] = (hi[a] if BOX_CORNERS[c, a] > 0 else lo[a]) - Ps[a]
    nrm = np.empty((28, 3))
    facet = np.empty(28, np.bool_)
    sign = np.empty(28, np.int64)
    _cone_facets(v, I, J, nrm, facet, sign)
    # inward normals: the positive facets, then the negative ones negated, each in pair order
    fac = np.empty((28, 3))
    nf = 0
    for want in (1, -1):
        for p in range(28):
            if facet[p] and sign[p] == want:
                for a in range(3):
                    fac[nf, a] = nrm[p, a] if want > 0 else -nrm[p, a]
                nf += 1
    if nf >= 2:   # one facet per plane: the first of those with the same unit normal (9 decimals)
        key = np.empty((nf, 3))
        for f in range(nf):
            ln = math.sqrt(fac[f, 0] * fac[f, 0] + fac[f, 1] * fac[f, 1] + fac[f, 2] * fac[f, 2])
            for a in range(3):
                key[f, a] = np.rint(fac[f, a] / ln * 1e9) / 1e9
        m = 0
        for f in range(nf):
            dup = False
            for g in range(m):
                if key[g, 0] == key[f, 0] and key[g, 1] == key[f, 1] and key[g, 2] == key[f, 2]:
                    dup = True
                    break
            if not dup:
                for a in range(3):
                    fac[m, a] = fac[f, a]
                    key[m, a] = key[f, a]
                m += 1
        nf = m
    cap = out.shape[0]
    P = np.empty((cap, 2))
    Q = np.empty((cap, 2))
    A = np.empty((cap, 0))
    B = np.empty((cap, 0))
    d = np.empty(cap)
    new = np.empty(cap, np.bool_)
    k = square.shape[0]
    for j in range(k):
        P[j, 0], P[j, 1] = square[j, 0], square[j, 1]
    for f in range(nf):
        # half-plane n . (G_x - x_s, G_y - y_s, -z_s) >= 0, as n_x G_x + n_y G_y + c >= 0
        c = -fac[f, 0] * Ps[0] - fac[f, 1] * Ps[1] - fac[f, 2] * Ps[2]
        for j in range(k):
            d[j] = fma(P[j, 0], fac[f, 0], fma(P[j, 1], fac[f, 1], 0.0)) + c
        k = _clip_step(P, A, k, d, Q, B, new)
        if k < 3:
            return 0
        for j in range(k):
            P[j, 0], P[j, 1] = Q[j, 0], Q[j, 1]
    for j in range(k):
        out[j, 0], out[j, 1] = P[j, 0], P[j, 1]
    return k


@njit(cache=CACHE, error_model=ERRORS)
def ray_casts(lo, hi, Ps):
    """The ray casts a scene's ``[rays]`` draws, as world segments a -> b: the light to each
    box's four top vertices (4n, box by box), then each vertex that casts a shadow point on
    the ground to that point (pipeline.shadow_lambda and shadow_point, seed eqs. 5 and 1,
    with their roundings: lambda = n.(0 - P) / n.(P_s - P) with n the ground's normal; a
    vertex casts one when the light is strictly above it and lambda is finite and <= 0)."""
    n4 = 4 * lo.shape[0]
    ra = np.empty((2 * n4, 3))   # room for every vertex casting; the segments are the first j
    rb = np.empty((2 * n4, 3))
    j = n4
    for k in range(n4):
        b, c = k // 4, 4 + k % 4
        x = lo[b, 0] + BOX_CORNERS[c, 0] * (hi[b, 0] - lo[b, 0])
        y = lo[b, 1] + BOX_CORNERS[c, 1] * (hi[b, 1] - lo[b, 1])
        z = lo[b, 2] + BOX_CORNERS[c, 2] * (hi[b, 2] - lo[b, 2])
        ra[k, 0], ra[k, 1], ra[k, 2] = Ps[0], Ps[1], Ps[2]
        rb[k, 0], rb[k, 1], rb[k, 2] = x, y, z
        den = Ps[2] - z
        lam = (0.0 - z) / den if den != 0.0 else math.nan
        if lam <= 0.0 and Ps[2] > z and abs(lam) < math.inf:
            ra[j, 0], ra[j, 1], ra[j, 2] = x, y, z
            rb[j, 0], rb[j, 1], rb[j, 2] = x + lam * (Ps[0] - x), y + lam * (Ps[1] - y), 0.0
            j += 1
    return ra[:j], rb[:j]


def shadow_hulls(lo: np.ndarray, hi: np.ndarray, Ps: np.ndarray,
                 square: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each box's shadow on the ground square from the point light Ps
    (pipeline.ground_shadow_hulls, with its roundings): a light strictly above a box casts
    the convex hull of the vertices' shadow points (seed eqs. 1, 5), the vertices on the
    cone's facets in angular order about their mean, clipped to the square (4, 2); a box
    with a vertex level with or above the light takes the general path (_general_shadow).
    Returns the world polygons (pw (m, k, 3), counts (m,)) of the boxes that cast one, in
    order of vertex count, then of box.  Three kernels: the general path is compiled only
    for a scene that needs it (a light level with or below a cube's top)."""
    pts, counts, general = _hulls_below(lo, hi, Ps, square)
    if general.any():
        _hulls_general(lo, hi, Ps, square, general, pts, counts)
    return _pack_hulls(pts, counts)


@njit(cache=CACHE, error_model=ERRORS)
def _hulls_general(lo, hi, Ps, square, general, pts, counts):
    """The shadows of the boxes marked ``general`` (a vertex level with or above the light)
    into pts, counts (see _hulls_below), by _general_shadow."""
    blo = np.empty(3)
    for b in range(lo.shape[0]):
        if general[b]:
            blo[0], blo[1], blo[2] = lo[b, 0], lo[b, 1], max(lo[b, 2], 0.0)
            counts[b] = _general_shadow(blo, hi[b], Ps, square, pts[b])


@njit(cache=CACHE, error_model=ERRORS)
def _hulls_below(lo, hi, Ps, square):
    """The shadows of the boxes strictly below the light (shadow_hulls): box b's polygon is
    pts[b, :counts[b]] (counts < 3: none); general[b] marks the boxes above the ground with
    a vertex level with or above the light, left for _hulls_general."""
    n = lo.shape[0]
    zs = Ps[2]
    cap = 4 + 28
    pts = np.empty((n, cap, 2))
    counts = np.empty(n, np.int64)
    general = np.empty(n, np.bool_)
    for b in range(n):
        counts[b] = 0
        general[b] = False
        for j in range(cap):
            pts[b, j, 0], pts[b, j, 1] = 0.0, 0.0
    I, J = _pairs()
    xlo = min(min(square[0, 0], square[1, 0]), min(square[2, 0], square[3, 0]))
    xhi = max(max(square[0, 0], square[1, 0]), max(square[2, 0], square[3, 0]))
    ylo = min(min(square[0, 1], square[1, 1]), min(square[2, 1], square[3, 1]))
    yhi = max(max(square[0, 1], square[1, 1]), max(square[2, 1], square[3, 1]))
    box = (xlo, ylo, xhi, yhi)
    v = np.empty((8, 3))
    nrm = np.empty((28, 3))
    facet = np.empty(28, np.bool_)
    sign = np.empty(28, np.int64)
    G = np.empty((8, 2))
    member = np.empty(8, np.bool_)
    ang = np.empty(8)
    P = np.empty((cap, 2))
    Q = np.empty((cap, 2))
    A = np.empty((cap, 0))
    B = np.empty((cap, 0))
    d = np.empty(cap)
    new = np.empty(cap, np.bool_)
    blo = np.empty(3)
    for b in range(n if zs > 0.0 else 0):
        if not hi[b, 2] > 0.0:
            continue
        if not hi[b, 2] < zs:
            general[b] = True
            continue
        blo[0], blo[1], blo[2] = lo[b, 0], lo[b, 1], max(lo[b, 2], 0.0)
        for c in range(8):
            for a in range(3):
                v[c, a] = blo[a] + BOX_CORNERS[c, a] * (hi[b, a] - blo[a]) - Ps[a]
        _cone_facets(v, I, J, nrm, facet, sign)
        for c in range(8):
            member[c] = False
        for p in range(28):
            if facet[p]:
                member[I[p]] = True
                member[J[p]] = True
        cnt = 0
        cx = cy = 0.0
        for c in range(8):
            G[c, 0] = Ps[0] + zs * v[c, 0] / (-v[c, 2])
            G[c, 1] = Ps[1] + zs * v[c, 1] / (-v[c, 2])
            cx = cx + G[c, 0] * member[c] if c else G[c, 0] * member[c]
            cy = cy + G[c, 1] * member[c] if c else G[c, 1] * member[c]
            cnt += member[c]
        cx /= max(cnt, 1)
        cy /= max(cnt, 1)
        if cnt < 3:
            continue
        k = np.int64(0)   # not the literal 0: _clip_step would compile for it too
        inside = True
        for c in range(8):   # the members by angle about their mean (insertion sort)
            if not member[c]:
                continue
            a = math.atan2(G[c, 1] - cy, G[c, 0] - cx)
            j = k
            while j > 0 and ang[j - 1] > a:
                ang[j] = ang[j - 1]
                P[j, 0], P[j, 1] = P[j - 1, 0], P[j - 1, 1]
                j -= 1
            ang[j] = a
            P[j, 0], P[j, 1] = G[c, 0], G[c, 1]
            k += 1
            inside = inside and xlo <= G[c, 0] <= xhi and ylo <= G[c, 1] <= yhi
        if not inside:   # past the ground's edge: clipped to the square
            for side in range(4):
                axis = side % 2
                bound = box[side]
                if side < 2:
                    for j in range(k):
                        d[j] = P[j, axis] - bound
                else:
                    for j in range(k):
                        d[j] = bound - P[j, axis]
                k = _clip_step(P, A, k, d, Q, B, new)
                for j in range(k):
                    if new[j]:
                        Q[j, axis] = bound
                    P[j, 0], P[j, 1] = Q[j, 0], Q[j, 1]
                if k == 0:
                    break
        for j in range(k):
            pts[b, j, 0], pts[b, j, 1] = P[j, 0], P[j, 1]
        counts[b] = k
    return pts, counts, general


@njit(cache=CACHE, error_model=ERRORS)
def _pack_hulls(pts, counts):
    """The boxes' shadows pts[b, :counts[b]] that have 3 vertices or more, by vertex count
    (stable), as world polygons on z = 0: (pw (m, k, 3), counts (m,))."""
    n = pts.shape[0]
    kmax = 0
    m = 0
    for b in range(n):
        if counts[b] >= 3:
            m += 1
            kmax = max(kmax, counts[b])
    pw = np.empty((m, kmax, 3))
    for o in range(m):
        for j in range(kmax):
            pw[o, j, 0], pw[o, j, 1], pw[o, j, 2] = 0.0, 0.0, 0.0
    out_counts = np.empty(m, np.int64)
    o = 0
    for k in range(3, kmax + 1):
        for b in range(n):
            if counts[b] == k:
                for j in range(k):
                    pw[o, j, 0], pw[o, j, 1] = pts[b, j, 0], pts[b, j, 1]
                out_counts[o] = k
                o += 1
    return pw, out_counts


@njit(cache=CACHE, error_model=ERRORS)
def nearest_box(lo, hi, eye):
    """The distance from the eye to the nearest of the boxes [lo, hi] (inf for none), each
    distance scaled by its largest component first (pipeline.safe_norm), so tiny or huge
    ones neither underflow nor overflow."""
    best = np.inf
    for b in range(lo.shape[0]):
        gx = max(max(lo[b, 0] - eye[0], 0.0), eye[0] - hi[b, 0])
        gy = max(max(lo[b, 1] - eye[1], 0.0), eye[1] - hi[b, 1])
        gz = max(max(lo[b, 2] - eye[2], 0.0), eye[2] - hi[b, 2])
        m = max(abs(gx), max(abs(gy), abs(gz)))
        s = m if m > 0.0 else 1.0
        x, y, z = gx / s, gy / s, gz / s
        best = min(best, math.sqrt(x * x + y * y + z * z) * m)
    return best


@njit(cache=CACHE, error_model=ERRORS)
def fit_extent(lo, hi, extra, R, t, D, near):
    """The largest |x_p| and |y_p| (seed Step 2) of the boxes' vertices and the points extra
    (m, 3) (world, normalised) that lie in front of the near plane; (False, 0, 0) when none
    does.  What the automatic screen scale fits on the screen."""
    lo, hi, extra, R, t = borrow((lo, hi, extra, R, t))
    nb = lo.shape[0]
    single = 8 * nb + extra.shape[0] == 1
    found = False
    ex = ey = 0.0
    for i in range(8 * nb + extra.shape[0]):
        if i < 8 * nb:
            b, c = i // 8, i % 8
            x = lo[b, 0] + BOX_CORNERS[c, 0] * (hi[b, 0] - lo[b, 0])
            y = lo[b, 1] + BOX_CORNERS[c, 1] * (hi[b, 1] - lo[b, 1])
            z = lo[b, 2] + BOX_CORNERS[c, 2] * (hi[b, 2] - lo[b, 2])
        else:
            j = i - 8 * nb
            x, y, z = extra[j, 0], extra[j, 1], extra[j, 2]
        vx, vy, vz = viewer_point(R, t, x, y, z) if single else viewer(R, t, x, y, z)
        if vz > near:
            px = abs(D * vx / vz)
            py = abs(D * vy / vz)
            ex = px if not found else max(ex, px)
            ey = py if not found else max(ey, py)
            found = True
    return found, ex, ey

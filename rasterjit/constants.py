"""Numbers and tables the host set-up (rasterjit.pipeline, rasterjit.geometry) and the
kernels (rasterjit.kernels) share; this module imports neither."""
import numpy as np

#: Largest diffuse value a kernel writes (normalised units): a light on the surface itself.
I_LIMIT = 1e30

#: A box's 8 corners as offsets in units of its size, bottom four counter-clockwise from the
#: minimum corner, then the top four above them (the seed's P_1..P_8): corner i of the box
#: [lo, hi] is lo + BOX_CORNERS[i] (hi - lo).
BOX_CORNERS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                        [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.float64)
#: Names of a box's faces, in the order of FACE_CORNERS / FACE_NORMALS.
FACE_NAMES = ("top", "bottom", "+x", "-x", "+y", "-y")
#: Corner indices (into BOX_CORNERS) of each face, counter-clockwise seen from outside.
FACE_CORNERS = np.array([[4, 5, 6, 7], [0, 3, 2, 1], [1, 2, 6, 5],
                         [0, 4, 7, 3], [3, 7, 6, 2], [0, 1, 5, 4]], dtype=np.int64)
#: Outward unit normals of the faces.
FACE_NORMALS = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0],
                         [-1, 0, 0], [0, 1, 0], [0, -1, 0]], dtype=np.float64)
#: The ground's (the x_w-y_w plane's) upward normal.
GROUND_NORMAL = np.array([0.0, 0.0, 1.0])

#: Polygons are clipped to the screen grown by this many screen sizes on every side, so
#: the coordinates a kernel sees stay small enough for float32 (the near plane lets them
#: reach 1e12 and more).
GUARD_BAND = 1.0
#: Half-size of the light marker (a "+" and an "x"), in pixels.
LIGHT_MARKER = 3.0

#: Shading modes of the raster kernel (kernels.raster.rasterize) and the post-processing:
#: visibility only (no light), then one per render() shading.
IDS, FLAT, BILINEAR, PERSPECTIVE, EXACT = 0, 1, 2, 3, 4
#: Shadow modes of the raster kernel: none, the shadow polygons on the ground, shadow rays.
NO_SHADOWS, SHADOW_POLYGONS, SHADOW_RAYS = 0, 1, 2
#: Rows of a frame with at most this many runs of one polygon (kernels.raster.row_runs)
#: keep them for the post-processing, which then need not find them again.
ROW_RUNS = 32

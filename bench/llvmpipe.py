"""Mesa llvmpipe peer: the rasterjit scene rendered through OpenGL (moderngl, headless EGL).

The camera is built independently of rasterjit from CONVENTIONS.md: the world-to-viewer
matrix ``T`` of the seed (viewer frame left-handed: x right, y up, z away from the camera),
the perspective ``x_p = D x_v / z_v`` and the screen mapping ``u = W/2 + s x_p``,
``v = H/2 - s y_p``.  The GL clip matrix is written directly in viewer coordinates,
``(x_c, y_c, z_c, w_c) = (2sD/W x_v, 2sD/H y_v, a z_v + b, z_v)``, so NDC x/y are exactly the
convention's screen coordinates (GL's window y runs upwards; rows are flipped on read-back)
and no handedness flip of a GL "look-at" is involved.

The fragment shader evaluates the seed's diffuse term per pixel in world coordinates,
``I = K cos(phi) / |r|^2`` with ``r = P_s - P``, Lambert-clamped (``n . r <= 0 -> 0``); no
shadows.  Depth test on, back faces culled (cubes are closed and convex, the ground is
one-sided and faces +z).  Two colour targets:

- ``"rgba8"`` (the timed peer): what a user of llvmpipe does for an 8-bit picture like ours.
  The shader maps ``I`` linearly as rasterjit's post-processing does
  (``[I_min, I_max] -> [floor, 255]``, a fixed range given or taken from one float frame),
  into an RGBA8 renderbuffer (A = object id + 1, 0 background), read back with
  ``fbo.read_into`` into a preallocated uint8 array: 4 bytes a pixel.
- ``"float"``: 4x float32, RGB = intensity, A = object id (-1 background, 0 ground, k cube
  k), 16 bytes a pixel read back: the exact numbers, for the correctness comparison
  (tests/test_peers_agree.py) and as a labelled extra row of the benchmark.

Set ``LP_NUM_THREADS`` before the first context is created (see :func:`create_context`).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["LlvmpipeUnavailable", "view_matrix", "clip_matrix", "scene_triangles",
           "LlvmpipeRenderer", "GLFrame", "GLPicture", "TARGETS", "create_context", "gl_info"]

#: The colour targets of :class:`LlvmpipeRenderer`: bytes a pixel read back.
TARGETS = {"rgba8": 4, "float": 16}


class LlvmpipeUnavailable(RuntimeError):
    """moderngl is not installed, EGL cannot create a context, or the renderer is not llvmpipe."""


# ---------------------------------------------------------------------------
# camera (CONVENTIONS.md), independent of rasterjit's own pipeline


def view_matrix(eye: tuple[float, float, float]) -> np.ndarray:
    """The seed's world-to-viewer matrix ``T`` (4x4, float64) for a camera at ``eye``."""
    xe, ye, ze = (float(c) for c in eye)
    rho = math.sqrt(xe * xe + ye * ye + ze * ze)
    if rho == 0.0:
        raise ValueError("camera eye must not be the origin")
    h = math.hypot(xe, ye)
    st, ct = (ye / h, xe / h) if h > 0.0 else (0.0, 1.0)
    sp, cp = h / rho, ze / rho
    return np.array([[-st, ct, 0.0, 0.0],
                     [-cp * ct, -cp * st, sp, 0.0],
                     [-sp * ct, -sp * st, -cp, rho],
                     [0.0, 0.0, 0.0, 1.0]])


def clip_matrix(eye: tuple[float, float, float], focal: float, width: int, height: int,
                scale: float, near: float, far: float) -> np.ndarray:
    """World -> GL clip space (4x4 float64, row-major) reproducing the convention's screen."""
    a = (far + near) / (far - near)
    b = -2.0 * far * near / (far - near)
    p = np.array([[2.0 * scale * focal / width, 0.0, 0.0, 0.0],
                  [0.0, 2.0 * scale * focal / height, 0.0, 0.0],
                  [0.0, 0.0, a, b],
                  [0.0, 0.0, 1.0, 0.0]])
    return p @ view_matrix(eye)


# ---------------------------------------------------------------------------
# geometry

# Box faces as (outward normal, 4 corner indices CCW seen from outside); corner index bits
# are (x, y, z) -> far side.
_BOX_FACES = (
    ((-1, 0, 0), (0b000, 0b001, 0b011, 0b010)),
    ((1, 0, 0), (0b100, 0b110, 0b111, 0b101)),
    ((0, -1, 0), (0b000, 0b100, 0b101, 0b001)),
    ((0, 1, 0), (0b010, 0b011, 0b111, 0b110)),
    ((0, 0, -1), (0b000, 0b010, 0b110, 0b100)),
    ((0, 0, 1), (0b001, 0b101, 0b111, 0b011)),
)


def _quad(out: list, corners: list[tuple[float, float, float]], normal, k, ident: int) -> None:
    for i in (0, 1, 2, 0, 2, 3):
        out.append((*corners[i], *normal, *k, float(ident)))


def scene_triangles(scene: Any) -> np.ndarray:
    """Triangles of the ground and cubes of a ``rasterjit.Scene``: float32 rows
    ``(x, y, z, nx, ny, nz, Kr, Kg, Kb, id)``, 3 rows a triangle, CCW seen from outside."""
    rows: list = []
    g = scene.ground
    if g is not None:
        cx, cy = g.center
        hs = g.size / 2.0
        corners = [(cx - hs, cy - hs, 0.0), (cx + hs, cy - hs, 0.0),
                   (cx + hs, cy + hs, 0.0), (cx - hs, cy + hs, 0.0)]
        _quad(rows, corners, (0.0, 0.0, 1.0), g.reflectivity, 0)
    for k, c in enumerate(scene.cubes, start=1):
        lo = c.corner
        hi = tuple(a + s for a, s in zip(c.corner, c.size))
        pts = [(hi[0] if b & 4 else lo[0], hi[1] if b & 2 else lo[1], hi[2] if b & 1 else lo[2])
               for b in range(8)]
        for normal, idx in _BOX_FACES:
            _quad(rows, [pts[i] for i in idx], normal, c.reflectivity, k)
    return np.asarray(rows, dtype=np.float32).reshape(-1, 10)


# ---------------------------------------------------------------------------
# GL

_VERTEX = """
#version 330
uniform mat4 mvp;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_k;
in float in_id;
out vec3 v_pos;
flat out vec3 v_normal;
flat out vec3 v_k;
flat out float v_id;
void main() {
    v_pos = in_pos;
    v_normal = in_normal;
    v_k = in_k;
    v_id = in_id;
    gl_Position = mvp * vec4(in_pos, 1.0);
}
"""

_DIFFUSE = """
#version 330
uniform vec3 light;
uniform int has_light;
in vec3 v_pos;
flat in vec3 v_normal;
flat in vec3 v_k;
flat in float v_id;
out vec4 f_color;
vec3 diffuse() {
    vec3 r = light - v_pos;
    float r2 = dot(r, r);
    float c = dot(v_normal, r) / (length(v_normal) * sqrt(r2));
    return (has_light == 1 && c > 0.0) ? v_k * (c / r2) : vec3(0.0);
}
"""

#: float target: the intensity itself and the id
_FRAGMENT_FLOAT = _DIFFUSE + """
void main() {
    f_color = vec4(diffuse(), v_id);
}
"""

#: RGBA8 target: levels (floor + gain (I - i_min)) / 255, as post-processing maps them
#: (the unorm conversion rounds to the nearest of 0..255); A = id + 1 (0 is the background)
_FRAGMENT_RGBA8 = _DIFFUSE + """
uniform float i_min;
uniform float gain;
uniform float floor_level;
void main() {
    vec3 level = (floor_level + gain * (diffuse() - i_min)) / 255.0;
    f_color = vec4(clamp(level, 0.0, 1.0), min(v_id + 1.0, 255.0) / 255.0);
}
"""

_CONTEXT: Any = None


def create_context(threads: int | None = 2) -> Any:
    """The process-wide headless EGL context (created once), checked to be llvmpipe.

    ``threads`` sets ``LP_NUM_THREADS`` (llvmpipe's rasterizer threads) unless the variable
    is already set; it takes effect only before the first context of the process."""
    global _CONTEXT
    if _CONTEXT is not None:
        return _CONTEXT
    if threads is not None:
        os.environ.setdefault("LP_NUM_THREADS", str(threads))
    try:
        import moderngl
    except ImportError as e:
        raise LlvmpipeUnavailable(f"moderngl not installed ({e}); run bench/install_peers.sh") from None
    try:
        ctx = moderngl.create_context(standalone=True, backend="egl")
    except Exception as e:  # noqa: BLE001 - any EGL failure means "peer unavailable"
        raise LlvmpipeUnavailable(f"no headless EGL context ({type(e).__name__}: {e}); "
                                  "need Debian libegl1 libegl-mesa0 libgl1-mesa-dri") from None
    renderer = ctx.info.get("GL_RENDERER", "")
    if "llvmpipe" not in renderer.lower():
        raise LlvmpipeUnavailable(f"GL_RENDERER is {renderer!r}, not Mesa llvmpipe")
    _CONTEXT = ctx
    return ctx


def gl_info() -> dict[str, str]:
    """GL_RENDERER, GL_VERSION, moderngl version and LP_NUM_THREADS of the context."""
    import moderngl
    ctx = create_context()
    return {"GL_RENDERER": ctx.info["GL_RENDERER"], "GL_VERSION": ctx.info["GL_VERSION"],
            "moderngl": moderngl.__version__, "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS", "")}


@dataclass
class GLFrame:
    """One float frame: ``intensity`` (H,W,3) float32, ``ids`` (H,W) int32, rows top-first."""

    intensity: np.ndarray
    ids: np.ndarray


@dataclass
class GLPicture:
    """One RGBA8 frame: ``rgb`` (H,W,3) uint8 levels, ``ids`` (H,W) int32 (-1 background,
    254 for every id from 254 on), rows top-first."""

    rgb: np.ndarray
    ids: np.ndarray


class LlvmpipeRenderer:
    """Render one scene repeatedly; geometry, target and read-back array are made once.

    ``scale`` is pixels per projection-plane unit (required: the automatic fit is
    rasterjit's).  ``target`` is ``"rgba8"`` or ``"float"`` (see the module docstring);
    for ``"rgba8"``, ``intensity_range`` = (I_min, I_max) is mapped to (``floor``, 255), as
    rasterjit's post-processing maps its frame's range (default: the range of one float
    frame of the scene's surfaces).  :meth:`frame` is the timed unit: clear, draw, finish,
    read-back."""

    def __init__(self, scene: Any, scale: float, threads: int | None = 2, target: str = "rgba8",
                 intensity_range: tuple[float, float] | None = None, floor: float = 20.0) -> None:
        import moderngl
        if target not in TARGETS:
            raise ValueError(f"target must be one of {sorted(TARGETS)}, got {target!r}")
        if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a finite number > 0, got {scale!r}")
        self.ctx = ctx = create_context(threads)
        self.target = target
        self.width, self.height = int(scene.screen.width), int(scene.screen.height)
        tris = scene_triangles(scene)
        eye = tuple(scene.camera.eye)
        t = view_matrix(eye)
        zv = (t[2, :3] @ tris[:, :3].T.astype(np.float64) + t[2, 3]) if len(tris) else np.ones(1)
        far = max(float(zv.max()), 1.0) * 1.01 + 1.0
        near = far * 1e-4
        self._mvp = clip_matrix(eye, scene.camera.focal, self.width, self.height, scale, near, far)
        self._light = scene.light
        self.n_vertices = len(tris)
        self.vbo = ctx.buffer(tris.tobytes() if len(tris) else b"\0" * 40)
        # T is a mirror (det -1): world CCW-from-outside stays CCW in window space
        self.front_face = "ccw" if np.linalg.det(t[:3, :3]) < 0 else "cw"
        self._moderngl = moderngl
        self.prog, self.vao = self._program(_FRAGMENT_FLOAT if target == "float" else _FRAGMENT_RGBA8)
        size = (self.width, self.height)
        dtype = "f4" if target == "float" else "f1"
        self.fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, components=4, dtype=dtype)],
                                   depth_attachment=ctx.depth_renderbuffer(size))
        self._buf = np.empty((self.height, self.width, 4), np.float32 if target == "float" else np.uint8)
        self._clear = (0.0, 0.0, 0.0, -1.0) if target == "float" else (0.0, 0.0, 0.0, 0.0)
        if target == "rgba8":
            if intensity_range is None:
                intensity_range = self._float_range()
            i_min, i_max = (float(v) for v in intensity_range)
            if not (math.isfinite(i_min) and math.isfinite(i_max)):
                raise ValueError(f"intensity_range must be finite, got {intensity_range!r}")
            self.intensity_range = (i_min, i_max)
            self.prog["i_min"].value = i_min
            self.prog["gain"].value = (255.0 - floor) / (i_max - i_min) if i_max > i_min else 0.0
            self.prog["floor_level"].value = float(floor)

    def _program(self, fragment: str) -> tuple[Any, Any]:
        prog = self.ctx.program(vertex_shader=_VERTEX, fragment_shader=fragment)
        prog["mvp"].write(self._mvp.T.astype(np.float32).tobytes())  # GL is column-major
        light = self._light.position if self._light is not None else (0.0, 0.0, 0.0)
        prog["light"].value = tuple(float(c) for c in light)
        prog["has_light"].value = int(self._light is not None)
        vao = self.ctx.vertex_array(prog, [(self.vbo, "3f 3f 3f 1f", "in_pos", "in_normal", "in_k", "in_id")])
        return prog, vao

    def _draw(self, fbo: Any, vao: Any, clear: tuple[float, float, float, float]) -> None:
        ctx = self.ctx
        fbo.use()
        ctx.enable(self._moderngl.DEPTH_TEST | self._moderngl.CULL_FACE)
        ctx.front_face = self.front_face
        fbo.clear(*clear, depth=1.0)
        if self.n_vertices:
            vao.render(self._moderngl.TRIANGLES, vertices=self.n_vertices)
        ctx.finish()

    def _float_range(self) -> tuple[float, float]:
        """(I_min, I_max) over every channel of the surface pixels of one float frame."""
        ctx = self.ctx
        size = (self.width, self.height)
        prog, vao = self._program(_FRAGMENT_FLOAT)
        fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, components=4, dtype="f4")],
                              depth_attachment=ctx.depth_renderbuffer(size))
        try:
            self._draw(fbo, vao, (0.0, 0.0, 0.0, -1.0))
            buf = np.empty((self.height, self.width, 4), np.float32)
            fbo.read_into(buf, components=4, dtype="f4")
        finally:
            for obj in (vao, fbo, prog):
                obj.release()
        surface = buf[..., :3][buf[..., 3] > -0.5]
        return (float(surface.min()), float(surface.max())) if surface.size else (0.0, 0.0)

    def frame(self) -> np.ndarray:
        """Clear + draw + finish + read-back of one frame into the preallocated (H,W,4)
        array (uint8 for "rgba8", float32 for "float"; bottom row first, as GL stores it)."""
        self._draw(self.fbo, self.vao, self._clear)
        self.fbo.read_into(self._buf, components=4, dtype="f4" if self.target == "float" else "f1")
        return self._buf

    def render(self) -> GLFrame:
        """One float frame as top-row-first intensity and ids arrays (copies); "float" only."""
        if self.target != "float":
            raise ValueError("render() reads a float target; this renderer's is "
                             f"{self.target!r} (use picture())")
        buf = self.frame()[::-1]
        return GLFrame(intensity=np.ascontiguousarray(buf[..., :3]),
                       ids=np.rint(buf[..., 3]).astype(np.int32))

    def picture(self) -> GLPicture:
        """One RGBA8 frame as top-row-first levels and ids arrays (copies); "rgba8" only."""
        if self.target != "rgba8":
            raise ValueError(f"picture() reads an RGBA8 target; this renderer's is {self.target!r}")
        buf = self.frame()[::-1]
        return GLPicture(rgb=np.ascontiguousarray(buf[..., :3]), ids=buf[..., 3].astype(np.int32) - 1)

    def release(self) -> None:
        """Free the GL objects (the context stays)."""
        for obj in (self.vao, self.vbo, self.fbo, self.prog):
            obj.release()

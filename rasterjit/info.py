"""The numbers a student checks by hand: T, every vertex through the pipeline, lambda and
the shadow point of every vertex (seed eq. 5), and the diffuse value at every face corner
(seed eq. 3).  Used by ``rasterjit info``."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import pipeline as pl
from .geometry import setup_camera
from .scene import Scene


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _vec(v) -> list[float | None]:
    return [_num(x) for x in v]


def describe(scene: Scene) -> dict[str, Any]:
    """A JSON-ready description of the scene's geometry, in world units."""
    cam, _, _ = setup_camera(scene)
    s, D, W, H = cam.scale, scene.camera.focal, scene.screen.width, scene.screen.height
    T = pl.world_to_viewer(scene.camera.eye)
    ang = pl.camera_angles(scene.camera.eye)
    Ps = None if scene.light is None else np.asarray(scene.light.position, dtype=np.float64)
    eye = np.asarray(scene.camera.eye, dtype=np.float64)
    out: dict[str, Any] = {
        "camera": {"eye": list(scene.camera.eye), "focal": D, **ang._asdict()},
        "screen": {"width": W, "height": H, "scale": s},
        "light": None if Ps is None else Ps.tolist(),
        "T": T.tolist(),
        "vertices": [],
        "faces": [],
    }
    for k, cube in enumerate(scene.cubes, start=1):
        verts = pl.cube_vertices(cube.corner, cube.far_corner)
        out["vertices"].extend(_vertices(k, verts, T, D, W, H, s, Ps))
        for f, name in enumerate(pl.FACE_NAMES):
            pw = verts[pl.FACE_CORNERS[f]]
            n = pl.FACE_NORMALS[f]
            out["faces"].append(_face(pw, n, cube.reflectivity, Ps, eye) | {"cube": k, "face": name})
    if scene.ground is not None:
        g = scene.ground
        out["ground"] = _face(pl.ground_corners(g), pl.GROUND_NORMAL, g.reflectivity, Ps, eye)
    return out


def _vertices(k: int, verts: np.ndarray, T, D, W, H, s, Ps) -> list[dict[str, Any]]:
    pv = pl.to_viewer(T, verts)
    if Ps is not None:
        lam = pl.shadow_lambda(verts, Ps)
        R, casts = pl.shadow_point(verts, Ps, lam)
    rows = []
    for i in range(8):
        ahead = pv[i, 2] > 0
        pp = pl.perspective(pv[i], D) if ahead else None
        row: dict[str, Any] = {
            "cube": k, "index": i + 1, "world": verts[i].tolist(), "viewer": pv[i].tolist(),
            "projected": None if pp is None else _vec(pp),
            "pixel": None if pp is None else _vec(pl.to_screen(pp, W, H, s)),
            "lambda": None, "shadow": None,
        }
        if Ps is not None:
            row["lambda"] = _num(lam[i])
            row["shadow"] = R[i].tolist() if casts[i] else None
        rows.append(row)
    return rows


def _face(pw: np.ndarray, n: np.ndarray, K, Ps, eye: np.ndarray) -> dict[str, Any]:
    I = pl.diffuse(pw, n, K, Ps) if Ps is not None else np.zeros((len(pw), 3))
    return {
        "normal": n.tolist(),
        "visible": bool(n @ (eye - pw[0]) > 0),
        "corners": [{"world": p.tolist(), "intensity": _vec(I[i])} for i, p in enumerate(pw)],
    }


def format_tables(d: dict[str, Any]) -> str:
    """The description as readable plain-text tables."""
    def f(x, w=10, p=4):
        if x is None:
            return "-".rjust(w)
        if isinstance(x, (list, tuple)):
            return " ".join(f(v, w, p) for v in x)
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e7):
            return f"{x:{w}.{p}e}"
        return f"{x:{w}.{p}f}"

    c = d["camera"]
    lines = [f"camera E = {c['eye']}, D = {c['focal']:g}",
             f"  rho = {c['rho']:.6g}  sin(theta) = {c['sin_theta']:.6g}  cos(theta) = {c['cos_theta']:.6g}"
             f"  sin(phi) = {c['sin_phi']:.6g}  cos(phi) = {c['cos_phi']:.6g}",
             f"screen {d['screen']['width']} x {d['screen']['height']}, scale {d['screen']['scale']:.6g} px/unit",
             f"light P_s = {d['light']}", "", "T (world -> viewer):"]
    lines += ["  " + f(row, 12, 6) for row in d["T"]]
    lines += ["", "vertices:", f"{'cube':>4} {'i':>2} {'world':>32} {'viewer':>32} {'projected':>21} "
              f"{'pixel':>21} {'lambda':>10} {'shadow (x, y)':>21}"]
    for v in d["vertices"]:
        sh = v["shadow"][:2] if v["shadow"] else [None, None]
        lines.append(f"{v['cube']:>4} {v['index']:>2} {f(v['world'])} {f(v['viewer'])} "
                     f"{f(v['projected'] or [None, None])} {f(v['pixel'] or [None, None])} "
                     f"{f(v['lambda'])} {f(sh)}")
    lines += ["", "faces (diffuse I = K cos(phi) / r^2 at each corner, r, g, b):"]
    faces = list(d["faces"]) + ([dict(d["ground"], cube=0, face="ground")] if "ground" in d else [])
    for fc in faces:
        lines.append(f"  cube {fc['cube']} {fc['face']:<6} normal {fc['normal']} "
                     f"{'visible' if fc['visible'] else 'hidden'}")
        for cn in fc["corners"]:
            lines.append(f"      {f(cn['world'])}   I = {f(cn['intensity'], 11, 4)}")
    return "\n".join(lines)

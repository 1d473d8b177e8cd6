"""What a scene is: validated dataclasses and the TOML loader.

A scene is the seed's homework set-up: a virtual camera ``E`` looking at the
world origin, a screen, an optional point light ``P_s``, an optional ground
(a square on the ``x_w-y_w`` plane), any number of axis-aligned cubes, and
the optional world axes and light rays.  Everything is validated when it is
constructed, so the pipeline and the kernels only ever see finite numbers.

Cubes are numbered from 1 everywhere (error messages, ``Frame.ids``,
``rasterjit info``); the ground is 0.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "SceneError", "Camera", "Screen", "Light", "Ground", "Cube", "Axes", "Rays",
    "Scene", "load_scene", "save_scene", "scene_from_dict", "parse_size", "MAX_PIXELS_SIDE",
]

#: Largest accepted screen side in pixels.
MAX_PIXELS_SIDE = 16384
#: Largest accepted magnitude of a coordinate or length (keeps every square finite).
MAX_LENGTH = 1e100
#: Smallest accepted size of a whole scene: its largest coordinate (keeps 1/r^2 finite).
MIN_EXTENT = 1e-100
#: Smallest accepted distance from the camera to a surface, and from the camera to the
#: world origin it looks at, relative to the scene's size (closer, 1/z_v across the screen
#: spans more than float64 can hold, and |E|^2 in the scene's units underflows).
MIN_CLEARANCE = 1e-150


class SceneError(ValueError):
    """A scene (or a value meant for one) is invalid; the message names the field."""


# ---------------------------------------------------------------------------
# value checks: each returns the cleaned value or raises SceneError naming `name`


def _fmt(value: Any) -> str:
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return repr(int(value)) if not math.isinf(value) else repr(value)
    return repr(value)


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{name} must be a number, got {value!r}")
    try:
        x = float(value)
    except OverflowError:
        raise SceneError(f"{name} must be finite, got {value!r}") from None
    if not math.isfinite(x):
        raise SceneError(f"{name} must be finite, got {value!r}")
    return x + 0.0   # -0.0 is 0.0: equal parts of scenes are the same numbers (see geometry.world)


def _length(name: str, value: Any) -> float:
    x = _number(name, value)
    if abs(x) > MAX_LENGTH:
        raise SceneError(f"{name} must be within +-{MAX_LENGTH:g}, got {value!r}")
    return x


def _positive(name: str, value: Any) -> float:
    x = _length(name, value)
    if x <= 0:
        raise SceneError(f"{name} must be > 0, got {_fmt(value)}")
    return x


def _vector(name: str, value: Any, n: int, check=None) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise SceneError(f"{name} must be a list of {n} numbers, got {value!r}")
    items = list(value)
    if len(items) != n:
        raise SceneError(f"{name} must be a list of {n} numbers, got {len(items)} values: {value!r}")
    check = check or _length
    return tuple(check(f"{name}[{i}]", v) for i, v in enumerate(items))


def _reflectivity(name: str, value: Any) -> tuple[float, float, float]:
    k = _vector(name, value, 3, _number)
    for i, c in enumerate(k):
        if not 0.0 <= c <= 1.0:
            raise SceneError(f"{name}[{i}] must be in [0, 1], got {_fmt(c)}")
    return k  # type: ignore[return-value]


def _integer(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise SceneError(f"{name} must be a whole number, got {value!r}")
    if not lo <= value <= hi:
        raise SceneError(f"{name} must be between {lo} and {hi}, got {value}")
    return value


# ---------------------------------------------------------------------------
# the parts of a scene


@dataclass(frozen=True)
class Camera:
    """The virtual (pin-hole) camera at ``eye`` = E looking at the origin; ``focal`` = D."""

    eye: tuple[float, float, float] = (200.0, 200.0, 200.0)
    focal: float = 100.0

    def __post_init__(self) -> None:
        eye = _vector("camera.eye", self.eye, 3)
        if eye == (0.0, 0.0, 0.0):
            raise SceneError("camera.eye must not be the world origin (rho = |E| = 0), got [0, 0, 0]")
        object.__setattr__(self, "eye", eye)
        object.__setattr__(self, "focal", _positive("camera.focal", self.focal))


@dataclass(frozen=True)
class Screen:
    """The physical screen: ``width`` x ``height`` pixels, ``scale`` pixels per
    projection-plane unit (None: fit the scene), ``floor`` the post-processing
    lower level (seed: 20)."""

    width: int = 160
    height: int = 128
    scale: float | None = None
    floor: float = 20.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "width", _integer("screen.width", self.width, 1, MAX_PIXELS_SIDE))
        object.__setattr__(self, "height", _integer("screen.height", self.height, 1, MAX_PIXELS_SIDE))
        if self.scale is not None:
            object.__setattr__(self, "scale", _positive("screen.scale", self.scale))
        floor = _number("screen.floor", self.floor)
        if not 0.0 <= floor < 255.0:
            raise SceneError(f"screen.floor must be in [0, 255), got {_fmt(self.floor)}")
        object.__setattr__(self, "floor", floor)


@dataclass(frozen=True)
class Light:
    """A point light at ``position`` = P_s."""

    position: tuple[float, float, float] = (-20.0, 110.0, 200.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vector("light.position", self.position, 3))


@dataclass(frozen=True)
class Ground:
    """The ground: a ``size`` x ``size`` square of the x_w-y_w plane centred on ``center``.

    It is one-sided: its surface faces +z_w and is seen only from above."""

    size: float = 600.0
    center: tuple[float, float] = (0.0, 0.0)
    reflectivity: tuple[float, float, float] = (0.6, 0.6, 0.6)

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", _positive("ground.size", self.size))
        object.__setattr__(self, "center", _vector("ground.center", self.center, 2))
        object.__setattr__(self, "reflectivity", _reflectivity("ground.reflectivity", self.reflectivity))


@dataclass(frozen=True)
class Cube:
    """An axis-aligned box from ``corner`` (its minimum corner) with edge lengths ``size``."""

    corner: tuple[float, float, float] = (0.0, 0.0, 10.0)
    size: tuple[float, float, float] | float = 100.0
    reflectivity: tuple[float, float, float] = (0.8, 0.0, 0.0)
    name: str = field(default="cube", compare=False, repr=False)

    def __post_init__(self) -> None:
        n = self.name
        object.__setattr__(self, "corner", _vector(f"{n}.corner", self.corner, 3))
        size = self.size
        if isinstance(size, (int, float)) and not isinstance(size, bool):
            size = (size, size, size)
            sizes = tuple(_positive(f"{n}.size", s) for s in size)
        else:
            sizes = _vector(f"{n}.size", size, 3)
            for i, s in enumerate(sizes):
                if s <= 0:
                    raise SceneError(f"{n}.size[{i}] must be > 0, got {_fmt(s)}")
        far = tuple(c + s for c, s in zip(self.corner, sizes))
        if not all(math.isfinite(f) for f in far):
            raise SceneError(f"{n}.corner + {n}.size overflows, got {list(self.corner)} + {list(sizes)}")
        object.__setattr__(self, "size", sizes)
        object.__setattr__(self, "reflectivity", _reflectivity(f"{n}.reflectivity", self.reflectivity))
        object.__setattr__(self, "_far", far)

    @property
    def far_corner(self) -> tuple[float, float, float]:
        """The maximum corner ``corner + size``."""
        return self._far  # type: ignore[attr-defined]

    def contains(self, p: tuple[float, float, float]) -> bool:
        """True when ``p`` lies inside the box or on its boundary."""
        return all(lo <= x <= hi for lo, x, hi in zip(self.corner, p, self.far_corner))

    def face_of(self, p: tuple[float, float, float]) -> str | None:
        """For a point of the box, the plane of a face it lies on (``"z = 110"``), or None
        when it is strictly inside."""
        for axis, lo, x, hi in zip("xyz", self.corner, p, self.far_corner):
            if x == lo or x == hi:
                return f"{axis} = {_fmt(x)}"
        return None


@dataclass(frozen=True)
class Axes:
    """World axes from the origin, ``length`` long: x red, y green, z blue."""

    length: float = 50.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", _positive("axes.length", self.length))


@dataclass(frozen=True)
class Rays:
    """Draw the ray casts light -> each cube's top vertices -> their shadow points (green)."""


@dataclass(frozen=True)
class Scene:
    """A whole scene.  Construct it directly or with :func:`load_scene`."""

    camera: Camera = field(default_factory=Camera)
    screen: Screen = field(default_factory=Screen)
    light: Light | None = None
    ground: Ground | None = None
    cubes: tuple[Cube, ...] = ()
    axes: Axes | None = None
    rays: Rays | None = None

    def __post_init__(self) -> None:
        for name, value, kind in (("camera", self.camera, Camera), ("screen", self.screen, Screen)):
            if not isinstance(value, kind):
                raise SceneError(f"{name} must be a {kind.__name__}, got {value!r}")
        for name, value, kind in (("light", self.light, Light), ("ground", self.ground, Ground),
                                  ("axes", self.axes, Axes), ("rays", self.rays, Rays)):
            if value is not None and not isinstance(value, kind):
                raise SceneError(f"{name} must be a {kind.__name__} or None, got {value!r}")
        cubes = tuple(self.cubes)
        renamed = []
        for i, c in enumerate(cubes, start=1):
            if not isinstance(c, Cube):
                raise SceneError(f"cube[{i}] must be a Cube, got {c!r}")
            renamed.append(c if c.name == f"cube[{i}]" else dataclasses.replace(c, name=f"cube[{i}]"))
        # the same tuple when nothing changed (dataclasses.replace of another part): the
        # set-up shares a scene's geometry between frames that keep their cubes' tuple
        same = type(self.cubes) is tuple and all(r is c for r, c in zip(renamed, self.cubes))
        object.__setattr__(self, "cubes", self.cubes if same else tuple(renamed))
        extent = self.extent()
        if extent < MIN_EXTENT:
            raise SceneError(f"the scene is too small: its largest coordinate is {extent!r}, "
                             f"at least {MIN_EXTENT:g} is needed")
        eye = self.camera.eye
        for i, c in enumerate(self.cubes, start=1):
            if c.contains(eye):
                where = c.face_of(eye)
                place = f"on the face {where} of" if where else "inside"
                raise SceneError(f"camera.eye {list(eye)} is {place} cube[{i}] "
                                 f"(corner {list(c.corner)}, size {list(c.size)})")
        gap, what = self.clearance()
        if gap < MIN_CLEARANCE * extent:
            raise SceneError(f"camera.eye {list(self.camera.eye)} is {gap!r} from {what}, closer than "
                             f"{MIN_CLEARANCE:g} of the scene's size ({extent!r})")
        rho = math.hypot(*eye)
        if rho < MIN_CLEARANCE * extent:
            raise SceneError(f"camera.eye {list(eye)} is {rho!r} from the world origin it looks at, "
                             f"closer than {MIN_CLEARANCE:g} of the scene's size ({extent!r}): the "
                             f"view direction E/|E| and T cannot be computed that close to the origin")

    def clearance(self) -> tuple[float, str]:
        """The distance from the camera to the nearest cube or the ground plane (seen from
        above), and which one it is."""
        best, what = math.inf, "nothing"
        for i, c in enumerate(self.cubes, start=1):
            gap = [max(lo - e, 0.0, e - hi) for lo, e, hi in zip(c.corner, self.camera.eye, c.far_corner)]
            d = math.hypot(*gap)
            if d < best:
                best, what = d, f"cube[{i}]"
        if self.ground is not None and 0.0 < self.camera.eye[2] < best:
            best, what = self.camera.eye[2], "the ground"
        return best, what

    def extent(self) -> float:
        """The largest magnitude of any coordinate of the camera, light, cubes and ground."""
        return self._extent

    @functools.cached_property
    def _extent(self) -> float:
        big = [abs(c) for c in self.camera.eye]
        if self.light is not None:
            big += [abs(c) for c in self.light.position]
        for c in self.cubes:
            big += [abs(x) for x in c.corner] + [abs(x) for x in c.far_corner]
        if self.ground is not None:
            big += [abs(x) + self.ground.size / 2 for x in self.ground.center]
        return max(big)

    def to_toml(self) -> str:
        """The scene as a TOML file of the README's schema, that :func:`load_scene` reads
        back as an equal scene (whole numbers are written without a decimal point)."""
        import tomli_w

        text = tomli_w.dumps(_plain(self.to_dict()))
        # tomli-w writes one array item a line; a scene's arrays are a few numbers each
        return _ARRAY.sub(lambda m: "[" + ", ".join(m.group(1).split(",\n")).replace(" ", "")
                          .replace(",", ", ") + "]", text)

    def with_size(self, width: int, height: int) -> "Scene":
        """The same scene on a ``width`` x ``height`` screen."""
        return dataclasses.replace(self, screen=dataclasses.replace(self.screen, width=width, height=height))

    def to_dict(self) -> dict[str, Any]:
        """The scene as a TOML-shaped dict (the inverse of :func:`scene_from_dict`)."""
        d: dict[str, Any] = {
            "camera": {"eye": list(self.camera.eye), "focal": self.camera.focal},
            "screen": {k: v for k, v in dataclasses.asdict(self.screen).items() if v is not None},
        }
        if self.light:
            d["light"] = {"position": list(self.light.position)}
        if self.ground:
            g = self.ground
            d["ground"] = {"size": g.size, "center": list(g.center), "reflectivity": list(g.reflectivity)}
        if self.cubes:
            d["cube"] = [{"corner": list(c.corner), "size": list(c.size),
                          "reflectivity": list(c.reflectivity)} for c in self.cubes]
        if self.axes:
            d["axes"] = {"length": self.axes.length}
        if self.rays:
            d["rays"] = {}
        return d


# ---------------------------------------------------------------------------
# TOML


_ARRAY = re.compile(r"\[\n {4}([^\[\]]*?),\n\]")


def _plain(value: Any) -> Any:
    """`value` with every whole float within 2^53 as an int (200.0 -> 200), for files people
    edit; float() of it is the same number."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and value.is_integer() and abs(value) <= 2.0 ** 53:
        return int(value)
    return value


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write `scene` as a TOML file (:meth:`Scene.to_toml`)."""
    Path(path).write_text(scene.to_toml(), encoding="utf-8")


_TABLES = {
    "camera": (Camera, {"eye", "focal"}),
    "screen": (Screen, {"width", "height", "scale", "floor"}),
    "light": (Light, {"position"}),
    "ground": (Ground, {"size", "center", "reflectivity"}),
    "axes": (Axes, {"length"}),
    "rays": (Rays, set()),
}
_CUBE_KEYS = {"corner", "size", "reflectivity"}


def _table(name: str, value: Any, keys: set[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise SceneError(f"[{name}] must be a table, got {value!r}")
    unknown = sorted(set(value) - keys)
    if unknown:
        allowed = ", ".join(sorted(keys)) or "none"
        raise SceneError(f"unknown key {unknown[0]!r} in [{name}] (allowed: {allowed})")
    return value


def scene_from_dict(data: dict[str, Any]) -> Scene:
    """Build a :class:`Scene` from a dict of the TOML schema, validating every field."""
    if not isinstance(data, dict):
        raise SceneError(f"a scene must be a table, got {data!r}")
    unknown = sorted(set(data) - set(_TABLES) - {"cube"})
    if unknown:
        raise SceneError(f"unknown table [{unknown[0]}] (allowed: axes, camera, cube, ground, light, rays, screen)")
    parts: dict[str, Any] = {}
    for name, (kind, keys) in _TABLES.items():
        if name in data:
            parts[name] = kind(**_table(name, data[name], keys))
    cubes_raw = data.get("cube", [])
    if isinstance(cubes_raw, dict):
        cubes_raw = [cubes_raw]
    if not isinstance(cubes_raw, list):
        raise SceneError(f"[[cube]] must be an array of tables, got {cubes_raw!r}")
    cubes = []
    for i, raw in enumerate(cubes_raw, start=1):
        t = _table(f"cube[{i}]", raw, _CUBE_KEYS)
        cubes.append(Cube(**t, name=f"cube[{i}]"))
    return Scene(
        camera=parts.get("camera", Camera()),
        screen=parts.get("screen", Screen()),
        light=parts.get("light"),
        ground=parts.get("ground"),
        cubes=tuple(cubes),
        axes=parts.get("axes"),
        rays=parts.get("rays"),
    )


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file in the TOML schema of the README."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"scene file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"cannot read scene file {p}: {e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{p} is not valid TOML: {e}") from None
    return scene_from_dict(data)


def parse_size(text: str, name: str = "size") -> tuple[int, int]:
    """Parse ``"WxH"`` (e.g. ``160x128``) into ``(W, H)``; errors name `name` (the option
    or field the text came from, e.g. ``"--size"``)."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise SceneError(f"{name} must look like WIDTHxHEIGHT (e.g. 160x128), got {text!r}")
    w, h = (int(p) for p in parts)
    return (_integer(f"{name} width", w, 1, MAX_PIXELS_SIDE),
            _integer(f"{name} height", h, 1, MAX_PIXELS_SIDE))


def demo_scene() -> Scene:
    """The seed's homework scene (docs/conventions.md): camera (200, 200, 200), a cube of
    side 100 floating 10 above the ground (vertex (100, 100, 110)), light
    (-20, 110, 200), ground, axes, rays, at 160 x 128."""
    return Scene(
        camera=Camera(eye=(200.0, 200.0, 200.0), focal=100.0),
        screen=Screen(width=160, height=128),
        light=Light(position=(-20.0, 110.0, 200.0)),
        ground=Ground(size=400.0, center=(0.0, 0.0), reflectivity=(0.6, 0.6, 0.6)),
        cubes=(Cube(corner=(0.0, 0.0, 10.0), size=100.0, reflectivity=(0.8, 0.0, 0.0)),),
        axes=Axes(length=50.0),
        rays=Rays(),
    )

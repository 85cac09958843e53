"""Obstacle primitives as data: boxes, cylinders and spheres in the world frame, JSON in and out.

Each primitive is a frozen dataclass of floats (metres; orientations as unit quaternions x, y, z, w), its
`to_dict()` is plain JSON and `primitive_from_dict` takes it back with every field checked. A cylinder's
axis is its local z axis. A `Scene` is a name and a tuple of primitives; `Scene.to_dict()` is what the
env reports in `info["scene"]` and what `scene=` takes back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

QUAT_IDENTITY = (0.0, 0.0, 0.0, 1.0)


class _AsDict:
    """`to_dict()` from a primitive's own fields: {"type": kind, field: value, ...}, tuples as lists (JSON)."""

    kind = ""

    def to_dict(self) -> dict[str, Any]:
        values = {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]
        return {"type": self.kind, **{k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}}


@dataclass(frozen=True)
class Box(_AsDict):
    """A box: centre [m], half-extents along its own axes [m], orientation (x, y, z, w)."""

    centre_m: tuple[float, float, float]
    half_extents_m: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float] = QUAT_IDENTITY
    kind = "box"


@dataclass(frozen=True)
class Cylinder(_AsDict):
    """A cylinder about its local z axis: centre [m], radius [m], half its length [m], orientation (x, y, z, w)."""

    centre_m: tuple[float, float, float]
    radius_m: float
    half_length_m: float
    quat_xyzw: tuple[float, float, float, float] = QUAT_IDENTITY
    kind = "cylinder"


@dataclass(frozen=True)
class Sphere(_AsDict):
    """A sphere: centre [m], radius [m]."""

    centre_m: tuple[float, float, float]
    radius_m: float
    kind = "sphere"

    @property
    def quat_xyzw(self) -> tuple[float, float, float, float]:
        return QUAT_IDENTITY


Primitive = Box | Cylinder | Sphere
FIELDS = {
    "box": ("centre_m", "half_extents_m", "quat_xyzw"),
    "cylinder": ("centre_m", "radius_m", "half_length_m", "quat_xyzw"),
    "sphere": ("centre_m", "radius_m"),
}
"""Each primitive type's fields (quat_xyzw optional, identity by default)."""
PRIMITIVE_FEATURES = (
    *("present", "is_box", "is_cylinder", "is_sphere"),
    *("cx_m", "cy_m", "cz_m", "qx", "qy", "qz", "qw", "sx_m", "sy_m", "sz_m"),
)
"""One primitive as numbers (`primitive_features`): 1, its kind one-hot, its centre [m], its orientation (qw >= 0)
and its half-sizes along its own axes [m]: a box's half-extents, a cylinder's (r, r, half-length), a sphere's
(r, r, r). An empty slot is all zeros."""


@dataclass(frozen=True)
class Scene:
    """A named set of obstacle primitives in the world frame, and the boxes random goals are drawn in (a
    family's shelf cells, the space above its table; none: anywhere in the task's goal region)."""

    name: str
    primitives: tuple[Primitive, ...]
    goal_zones: tuple[Box, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """{"name": ..., "primitives": [primitive dicts], "goal_zones": [box dicts]}: plain JSON."""
        out = {"name": self.name, "primitives": [p.to_dict() for p in self.primitives]}
        if self.goal_zones:
            out["goal_zones"] = [zone.to_dict() for zone in self.goal_zones]
        return out

    def in_goal_zone(self, p_world: np.ndarray) -> bool:
        """Whether point p_world [m] lies in one of the goal zones (True when the scene has none)."""
        return not self.goal_zones or any(_inside(zone, p_world) for zone in self.goal_zones)


def _inside(box: Box, p_world: np.ndarray) -> bool:
    """Whether p_world [m] lies inside `box` (in its own axes)."""
    x, y, z, w = box.quat_xyzw
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    local = rotation.T @ (np.asarray(p_world, dtype=np.float64) - box.centre_m)
    return bool(np.all(np.abs(local) <= box.half_extents_m))


def scene_from_data(data: Any, name: str = "custom") -> Scene:
    """A `Scene` from its `to_dict()` form, or from a bare list of primitive dicts; ValueError naming the
    primitive and field that is wrong."""
    if isinstance(data, Scene):
        return data
    zones: tuple[Box, ...] = ()
    if isinstance(data, dict) and "primitives" in data:
        unknown = set(data) - {"name", "primitives", "goal_zones"}
        if unknown:
            raise ValueError(f"a scene dict has name, primitives and goal_zones; unknown keys {sorted(unknown)}")
        zones = tuple(_zone(item, i) for i, item in enumerate(data.get("goal_zones", ())))
        name, data = str(data.get("name", name)), data["primitives"]
    if not isinstance(data, (list, tuple)) or not data:
        raise ValueError(f"scene must be a family name, a non-empty list of primitives or a scene dict, got {data!r}")
    return Scene(name, tuple(primitive_from_dict(item, index=i) for i, item in enumerate(data)), zones)


def _zone(data: Any, index: int) -> Box:
    zone = primitive_from_dict(data, index=index)
    if not isinstance(zone, Box):
        raise ValueError(f"goal zone {index} must be a box, got {data!r}")
    return zone


def primitive_from_dict(data: Any, index: int = 0) -> Primitive:
    """The primitive whose `to_dict()` is `data`; ValueError naming what is wrong."""
    where = f"scene primitive {index}"
    if not isinstance(data, dict) or data.get("type") not in FIELDS:
        raise ValueError(f"{where} must be a dict with type one of {sorted(FIELDS)}, got {data!r}")
    kind = data["type"]
    unknown = set(data) - {"type", *FIELDS[kind]}
    if unknown:
        raise ValueError(f"{where} ({kind}) has unknown fields {sorted(unknown)}; its fields: {list(FIELDS[kind])}")
    centre = _vector(data, "centre_m", 3, where, positive=False)
    if kind == "sphere":
        return Sphere(centre, _length(data, "radius_m", where))
    quat = _quaternion(data.get("quat_xyzw", QUAT_IDENTITY), where)
    if kind == "box":
        return Box(centre, _vector(data, "half_extents_m", 3, where, positive=True), quat)
    return Cylinder(centre, _length(data, "radius_m", where), _length(data, "half_length_m", where), quat)


def _vector(data: dict, key: str, size: int, where: str, *, positive: bool) -> tuple:
    value = np.asarray(data.get(key), dtype=np.float64) if key in data else None
    if value is None or value.shape != (size,) or not np.all(np.isfinite(value)) or (positive and np.any(value <= 0)):
        requirement = f"{size} finite{' positive' if positive else ''} numbers [m]"
        raise ValueError(f"{where}: {key} must be {requirement}, got {data.get(key)!r}")
    return tuple(float(v) for v in value)


def _length(data: dict, key: str, where: str) -> float:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{where}: {key} must be a finite length > 0 [m], got {value!r}")
    return float(value)


def _quaternion(value: Any, where: str) -> tuple[float, float, float, float]:
    quat = np.asarray(value, dtype=np.float64)
    norm = float(np.linalg.norm(quat)) if quat.shape == (4,) and np.all(np.isfinite(quat)) else 0.0
    if norm < 1e-9:
        raise ValueError(f"{where}: quat_xyzw must be 4 finite numbers, not all zero (x, y, z, w), got {value!r}")
    if abs(norm - 1.0) > 1e-12:  # a unit quaternion is kept to its bits, so a scene's JSON round-trips
        quat = quat / norm
    return tuple(float(v) for v in quat)


def primitive_features(primitive: Primitive) -> list[float]:
    """The PRIMITIVE_FEATURES of one primitive (floats)."""
    kinds = [float(primitive.kind == kind) for kind in FIELDS]
    quat = [float(v) for v in primitive.quat_xyzw]
    quat = quat if quat[3] >= 0.0 else [-v for v in quat]  # q and -q are one orientation
    if isinstance(primitive, Box):
        sizes = list(primitive.half_extents_m)
    elif isinstance(primitive, Cylinder):
        sizes = [primitive.radius_m, primitive.radius_m, primitive.half_length_m]
    else:
        sizes = [primitive.radius_m] * 3
    return [1.0, *kinds, *map(float, primitive.centre_m), *quat, *map(float, sizes)]


def scene_features(scene: Scene | None, slots: int) -> list[float]:
    """A scene as `slots` rows of PRIMITIVE_FEATURES, flattened (slots * 14 floats): its primitives in order,
    then empty slots. ValueError naming `obs_scene_slots` when the scene has more primitives than slots."""
    primitives = () if scene is None else scene.primitives
    if len(primitives) > slots:
        raise ValueError(
            f"obs_scene_slots must be at least the scene's {len(primitives)} primitives ({scene.name!r}), got {slots}"
        )
    rows = [value for primitive in primitives for value in primitive_features(primitive)]
    return rows + [0.0] * (len(PRIMITIVE_FEATURES) * (slots - len(primitives)))

"""Scene families rebuilt from boxes and cylinders for the arm in use, each with seeded pose variations.

The seven families of MotionBenchMaker (table_pick, table_under_pick, box, bookshelf_small, bookshelf_tall,
bookshelf_thin, cage) are defined relative to the objects, not to a robot; here each is laid out in units of
the arm's reach R from its shoulder (`ReachSphere`), so it re-grounds to any arm: the work surface or shelf
opening sits inside the task's goal shell (0.5-0.9 R from the shoulder, above it), in front of the arm along
+x, clear of the start posture. "table" is a plain block under the front of the workspace.

Each family also names its goal zones (boxes): random goals are drawn there, as MotionBenchMaker's problems
put them on the table, under it, in the box or in a shelf's cells.

A draw varies each family with the env's generator: the whole scene turns about the base's z axis by up to
YAW_RANGE_RAD and shifts by up to SHIFT_FRACTION R, and every size scales by a factor within
1 +- SIZE_FRACTION (one factor per draw).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from iiwa_env.scenes.primitives import Box, Cylinder, Primitive, Scene

YAW_RANGE_RAD = math.radians(30.0)
SHIFT_FRACTION = 0.05
SIZE_FRACTION = 0.1
PANEL_M = 0.02
"""Half the thickness of walls, shelves and table tops [m]."""


Layout = tuple[list[Primitive], list[Box]]
"""A family's obstacles and goal zones before the draw's turn."""


def _table(reach: float, shoulder_z: float, size: float) -> Layout:
    top_z = shoulder_z - 0.05 * reach
    x, half_x, half_y = 0.62 * reach, 0.3 * reach * size, 0.45 * reach * size
    above = Box((x, 0.0, top_z + 0.15 * reach), (half_x - 0.03, half_y - 0.03, 0.12 * reach))
    return [Box((x, 0.0, top_z / 2), (half_x, half_y, top_z / 2))], [above]


def _table_pick(reach: float, shoulder_z: float, size: float) -> Layout:
    table, zones = _table(reach, shoulder_z, size)
    top_z = 2 * table[0].half_extents_m[2]
    objects: list[Primitive] = [
        Box((0.55 * reach, -0.2 * reach, top_z + 0.04 * size), (0.03 * size, 0.03 * size, 0.04 * size)),
        Cylinder((0.7 * reach, 0.15 * reach, top_z + 0.06 * size), 0.03 * size, 0.06 * size),
        Box((0.75 * reach, -0.05 * reach, top_z + 0.05 * size), (0.025 * size, 0.04 * size, 0.05 * size)),
    ]
    return table + objects, zones


def _table_under_pick(reach: float, shoulder_z: float, size: float) -> Layout:
    top_z = shoulder_z + 0.45 * reach
    x, half_x, half_y = 0.65 * reach, 0.22 * reach * size, 0.4 * reach * size
    legs = [
        Cylinder((x + sx * (half_x - 0.03), sy * (half_y - 0.03), top_z / 2), 0.025, top_z / 2)
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]
    under = Box((x, 0.0, (shoulder_z + top_z) / 2), (half_x - 0.06, half_y - 0.06, (top_z - shoulder_z) / 2 - 0.04))
    return [Box((x, 0.0, top_z + PANEL_M), (half_x, half_y, PANEL_M)), *legs], [under]


def _box(reach: float, shoulder_z: float, size: float) -> Layout:
    x, floor_z = 0.62 * reach, shoulder_z - 0.05 * reach
    half, wall = 0.22 * reach * size, 0.1 * reach * size
    walls_z = floor_z + wall
    inside = Box((x, 0.0, floor_z + 0.15 * reach), (half - 0.05, half - 0.05, 0.12 * reach))
    return [
        Box((x, 0.0, floor_z / 2), (half, half, floor_z / 2)),
        Box((x - half, 0.0, walls_z), (PANEL_M, half, wall)),
        Box((x + half, 0.0, walls_z), (PANEL_M, half, wall)),
        Box((x, -half, walls_z), (half, PANEL_M, wall)),
        Box((x, half, walls_z), (half, PANEL_M, wall)),
    ], [inside]


def _shelf(reach: float, shoulder_z: float, size: float, *, shelves: int, depth: float, width: float) -> Layout:
    """A bookshelf with its opening toward the arm: a back panel, two sides and `shelves` boards 0.3 R apart from
    just below the shoulder up; the goal zones are the front of each cell (within 0.6 of its depth)."""
    back_x, half_depth, half_width = 0.8 * reach, depth * reach * size / 2, width * reach * size / 2
    front_x = back_x - 2 * half_depth
    gap = 0.3 * reach
    bottom = shoulder_z - 0.1 * reach
    top = bottom + gap * (shelves - 1) + PANEL_M
    half_height = top / 2
    parts: list[Primitive] = [
        Box((back_x, 0.0, half_height), (PANEL_M, half_width, half_height)),
        Box((front_x + half_depth, -half_width, half_height), (half_depth, PANEL_M, half_height)),
        Box((front_x + half_depth, half_width, half_height), (half_depth, PANEL_M, half_height)),
    ]
    parts += [
        Box((front_x + half_depth, 0.0, bottom + k * gap), (half_depth, half_width, PANEL_M)) for k in range(shelves)
    ]
    cell_depth = 0.6 * half_depth
    zones = [
        Box((front_x + cell_depth, 0.0, bottom + (k + 0.5) * gap), (cell_depth, half_width - 0.05, gap / 2 - 0.05))
        for k in range(shelves - 1)
    ]
    return parts, zones


def _cage(reach: float, shoulder_z: float, size: float) -> Layout:
    corner, top_z = 0.62 * reach * size, shoulder_z + 0.95 * reach
    posts = [Cylinder((sx * corner, sy * corner, top_z / 2), 0.02, top_z / 2) for sx in (-1, 1) for sy in (-1, 1)]
    bars = [Box((0.0, sy * corner, top_z), (corner, PANEL_M, PANEL_M)) for sy in (-1, 1)]
    bars += [Box((sx * corner, 0.0, top_z), (PANEL_M, corner, PANEL_M)) for sx in (-1, 1)]
    return posts + bars, []  # the goals anywhere in the task's region: inside the cage


FAMILIES: dict[str, Callable[[float, float, float], Layout]] = {
    "table": _table,
    "table_pick": _table_pick,
    "table_under_pick": _table_under_pick,
    "box": _box,
    "bookshelf_small": lambda r, z, s: _shelf(r, z, s, shelves=3, depth=0.35, width=0.7),
    "bookshelf_tall": lambda r, z, s: _shelf(r, z, s, shelves=4, depth=0.35, width=0.6),
    "bookshelf_thin": lambda r, z, s: _shelf(r, z, s, shelves=3, depth=0.2, width=0.6),
    "cage": _cage,
}
"""Each family's layout (reach R [m], shoulder height [m], size factor) -> (obstacles, goal zones)."""


def draw_family(name: str, rng: np.random.Generator, *, reach_m: float, shoulder_z_m: float) -> Scene:
    """One seeded variation of family `name` for an arm of reach `reach_m` [m] whose shoulder is at
    `shoulder_z_m` [m] on the base's axis (see the module docstring)."""
    if name not in FAMILIES:
        raise ValueError(f"scene must be one of {', '.join(FAMILIES)}, a list of primitives or None, got {name!r}")
    yaw = rng.uniform(-YAW_RANGE_RAD, YAW_RANGE_RAD)
    shift = rng.uniform(-SHIFT_FRACTION, SHIFT_FRACTION, size=2) * reach_m
    size = 1.0 + rng.uniform(-SIZE_FRACTION, SIZE_FRACTION)
    parts, zones = FAMILIES[name](reach_m, shoulder_z_m, size)
    return Scene(name, tuple(_turned(p, yaw, shift) for p in parts), tuple(_turned(z, yaw, shift) for z in zones))


def _turned(primitive: Primitive, yaw: float, shift: np.ndarray) -> Primitive:
    """`primitive` turned by `yaw` [rad] about the world z axis, then shifted by (dx, dy) [m]."""
    c, s = math.cos(yaw), math.sin(yaw)
    x, y, z = primitive.centre_m
    centre = (c * x - s * y + float(shift[0]), s * x + c * y + float(shift[1]), z)
    qx, qy, qz, qw = primitive.quat_xyzw
    hz, hw = math.sin(yaw / 2), math.cos(yaw / 2)  # the turn's quaternion (0, 0, hz, hw) times the primitive's
    quat = (hw * qx - hz * qy, hw * qy + hz * qx, hw * qz + hz * qw, hw * qw - hz * qz)
    if isinstance(primitive, Box):
        return Box(centre, primitive.half_extents_m, quat)
    if isinstance(primitive, Cylinder):
        return Cylinder(centre, primitive.radius_m, primitive.half_length_m, quat)
    return type(primitive)(centre, primitive.radius_m)

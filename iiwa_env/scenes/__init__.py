"""The world around the arm: obstacle primitives as data, the scene families, and `resolve_scene`.

`scene=None` is the empty world (the task as it always was); a family name draws a seeded variation at
each reset (`families`); a list of primitive dicts, a scene dict or a `Scene` is used as given. Pure data:
the engines load it, the collision model (`iiwa_env.robots.collision`) measures against it, and the laws
may read it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from iiwa_env.scenes.families import FAMILIES, draw_family
from iiwa_env.scenes.primitives import (
    PRIMITIVE_FEATURES,
    Box,
    Cylinder,
    Primitive,
    Scene,
    Sphere,
    primitive_from_dict,
    scene_features,
    scene_from_data,
)

__all__ = [
    "FAMILIES",
    "PRIMITIVE_FEATURES",
    "Box",
    "Cylinder",
    "Primitive",
    "Scene",
    "SceneSpec",
    "Sphere",
    "draw_family",
    "primitive_from_dict",
    "scene_features",
    "scene_from_data",
]


class SceneSpec:
    """What `scene=` asked for: None, a family to draw at each reset, or one fixed scene.

    Raises ValueError at construction for an unknown family or a malformed primitive."""

    def __init__(self, scene: Any) -> None:
        self.family: str | None = None
        self.fixed: Scene | None = None
        if scene is None:
            return
        if isinstance(scene, str):
            if scene not in FAMILIES:
                raise ValueError(
                    f"scene must be one of {', '.join(FAMILIES)}, a list of primitives or None, got {scene!r}"
                )
            self.family = scene
        else:
            self.fixed = scene_from_data(scene)

    @property
    def empty(self) -> bool:
        """Whether there is no scene (today's task)."""
        return self.family is None and self.fixed is None

    def most_primitives(self) -> int:
        """The most primitives a reset's scene can have: the fixed scene's, or a family's (each family draws the
        same number every time; one draw counts them)."""
        if self.fixed is not None:
            return len(self.fixed.primitives)
        if self.family is None:
            return 0
        return len(draw_family(self.family, np.random.default_rng(0), reach_m=1.0, shoulder_z_m=0.3).primitives)

"""The arm's collision geometry against a scene's obstacles: distances and witness points (Pinocchio + coal).

The geometry is the URDF's own collision meshes, each replaced by its convex hull (what PyBullet collides a
moving mesh as, and 60x cheaper to query than the mesh's BVH: 5 against 298 us per pair, measured). Every
link's hull is paired with every obstacle; `clearance(q)` runs Pinocchio's `computeDistances` on the
model's kinematics at q and returns the smallest signed distance (negative: penetration) with its pair.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from iiwa_env.robots.model import RobotModel
from iiwa_env.scenes import Box, Cylinder, Primitive, Scene


class Clearance(NamedTuple):
    """The smallest arm-obstacle distance at one q: distance [m] (< 0: penetration depth), the arm's
    link and the obstacle's index in the scene, and the witness points on each [m, world frame]."""

    distance_m: float
    link: str
    obstacle: int
    p_world_link: np.ndarray
    p_world_obstacle: np.ndarray


class ArmCollision:
    """Distances between `model`'s links and `scene`'s obstacles (see the module docstring).

    Raises ValueError when the arm's URDF has no collision geometry Pinocchio can load.
    """

    def __init__(self, model: RobotModel, scene: Scene) -> None:
        import coal

        self.model = model
        urdf = model.spec.urdf_path
        arm = pin.buildGeomFromUrdf(model.model, urdf, pin.COLLISION, package_dirs=[os.path.dirname(urdf)])
        if arm.ngeoms == 0:
            raise ValueError(f"{urdf} has no collision geometry: scenes need the arm's collision shapes")
        for obj in arm.geometryObjects:
            if isinstance(obj.geometry, coal.BVHModelBase):
                obj.geometry.buildConvexHull(True, "Qt")
                obj.geometry = obj.geometry.convex
        self._arm = list(arm.geometryObjects)
        self.link_names = [obj.name.rsplit("_", 1)[0] for obj in self._arm]  # "<link>_<k>": the link's k-th shape
        self._data = model.model.createData()  # its own: the model's data serves the laws' kinematics
        self.set_scene(scene)

    def set_scene(self, scene: Scene) -> None:
        """Measure against `scene`'s obstacles from now on (the arm's hulls are kept)."""
        import coal

        geometry = pin.GeometryModel()
        for obj in self._arm:
            geometry.addGeometryObject(obj)
        for index, primitive in enumerate(scene.primitives):
            placement = pin.XYZQUATToSE3(np.array([*primitive.centre_m, *primitive.quat_xyzw]))
            obstacle = pin.GeometryObject(f"obstacle_{index}", 0, 0, placement, _coal_shape(coal, primitive))
            obstacle_id = geometry.addGeometryObject(obstacle)
            for link in range(len(self._arm)):
                geometry.addCollisionPair(pin.CollisionPair(link, obstacle_id))
        self.scene = scene
        self._n_links = len(self._arm)
        self._geometry, self._geometry_data = geometry, pin.GeometryData(geometry)
        self._margin_m = 0.0  # the collision requests' security margin

    def clearance(self, q: np.ndarray) -> Clearance:
        """The smallest distance between the arm at q [rad] and the scene, with its pair and witness points."""
        pin.computeDistances(self.model.model, self._data, self._geometry, self._geometry_data, q)
        results = self._geometry_data.distanceResults
        distances = [result.min_distance for result in results]
        best = int(np.argmin(distances))
        pair = self._geometry.collisionPairs[best]
        result = results[best]
        return Clearance(
            float(distances[best]),
            self.link_names[pair.first],
            int(pair.second) - self._n_links,
            np.array(result.getNearestPoint1()),
            np.array(result.getNearestPoint2()),
        )

    def is_free(self, q: np.ndarray, margin_m: float = 0.0) -> bool:
        """Whether every link is farther than `margin_m` [m] from every obstacle at q [rad]: coal's collision
        test with that security margin, stopping at the first pair within it (a fifth of `clearance`'s cost)."""
        if margin_m != self._margin_m:
            for request in self._geometry_data.collisionRequests:
                request.security_margin = margin_m
            self._margin_m = margin_m
        return not pin.computeCollisions(self.model.model, self._data, self._geometry, self._geometry_data, q, True)


def _coal_shape(coal, primitive: Primitive):
    """The coal shape of a primitive (coal's boxes take full sides, its cylinders the full length)."""
    if isinstance(primitive, Box):
        return coal.Box(*(2.0 * h for h in primitive.half_extents_m))
    if isinstance(primitive, Cylinder):
        return coal.Cylinder(primitive.radius_m, 2.0 * primitive.half_length_m)
    return coal.Sphere(primitive.radius_m)

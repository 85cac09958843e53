"""The arm's collision geometry against a scene's obstacles: distances and witness points (Pinocchio + coal).

The geometry is the URDF's own collision meshes, each replaced by its convex hull (what PyBullet collides a
moving mesh as, and 60x cheaper to query than the mesh's BVH: 5 against 298 us per pair, measured). Every
link's hull is paired with every obstacle; `clearance(q)` runs Pinocchio's `computeDistances` on the
model's kinematics at q and returns the smallest signed distance (negative: penetration) with its pair;
`near_pairs(q, within_m)` returns every pair closer than a distance with the rate of that distance,

    d_dot = J_d dq,   J_d = -n^T (J_v - [p]x J_w)  over the joints that carry the link,

n the unit normal from the link's witness point p to the obstacle's (coal's, p_obstacle - p_link = d n
for either sign of d), J_v, J_w the joints' twists in world axes at the world origin (Pinocchio's
`computeJointJacobians`): the obstacles are static, so d changes only by p's velocity along -n.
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


GJK_TOLERANCE_M = 1e-10
EPA_TOLERANCE_M = 1e-8
"""coal's GJK (apart) and EPA (penetrating) tolerances [m]: at their defaults a distance's finite difference
over 1e-6 rad is noise (0.2-0.4 m/rad off the rate Jacobian). At these, at the same cost, a box's or sphere's
rate agrees to 1e-9, a cylinder's (a curved support GJK converges on slowly) to 1e-4, a penetration's to 4e-3
(EPA fails now and then on a cylinder, reporting -1.8e308: such a pair is measured again at EPA's default)."""
EPA_DEFAULT_TOLERANCE_M = 1e-3
FAILED_DISTANCE_M = -1.0
"""Below it a distance is EPA's failure, not a penetration (no link is a metre thick)."""

_NEXT, _AFTER = [1, 2, 0], [2, 0, 1]
"""(a x b)_i = a_next b_after - a_after b_next: the cross product of rows (np.cross costs 30 us on a few rows)."""


class NearPairs(NamedTuple):
    """The arm-obstacle pairs closer than a distance at one q, k rows: distance [m] (k,), the rate
    Jacobian J_d (k, n) [m/rad] (d_dot = J_d dq), the link's name and the obstacle's index per row."""

    distance_m: np.ndarray
    jac_distance: np.ndarray
    links: tuple[str, ...]
    obstacles: tuple[int, ...]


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
        self.hulls: tuple[pin.GeometryObject, ...] = tuple(self._arm)
        """The arm's collision shapes (convex hulls), each on its `parentJoint` at its `placement`."""
        self.link_names = [obj.name.rsplit("_", 1)[0] for obj in self._arm]  # "<link>_<k>": the link's k-th shape
        self._data = model.model.createData()  # its own: the model's data serves the laws' kinematics
        # _carries[j, i]: joint i moves joint j's body (it supports j): the columns a link point's velocity has.
        self._carries = np.zeros((model.model.njoints, model.model.nv))
        for joint, support in enumerate(model.model.supports):
            for ancestor in list(support)[1:]:
                self._carries[joint, model.model.joints[ancestor].idx_v] = 1.0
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
        pairs = list(geometry.collisionPairs)
        self._pair_joint = np.array([self._arm[pair.first].parentJoint for pair in pairs], int)
        self._pair_link = [self.link_names[pair.first] for pair in pairs]
        self._pair_obstacle = [int(pair.second) - self._n_links for pair in pairs]
        self._geometry, self._geometry_data = geometry, pin.GeometryData(geometry)
        for request in self._geometry_data.distanceRequests:
            request.gjk_tolerance, request.epa_tolerance = GJK_TOLERANCE_M, EPA_TOLERANCE_M
        self._margin_m = 0.0  # the collision requests' security margin

    def clearance(self, q: np.ndarray) -> Clearance:
        """The smallest distance between the arm at q [rad] and the scene, with its pair and witness points."""
        every, distance_m = self._distances(q)
        best = int(np.argmin(distance_m))
        result = every[best]
        return Clearance(
            float(distance_m[best]),
            self._pair_link[best],
            self._pair_obstacle[best],
            np.array(result.getNearestPoint1()),
            np.array(result.getNearestPoint2()),
        )

    def near_pairs(self, q: np.ndarray, within_m: float) -> NearPairs:
        """Every link-obstacle pair closer than `within_m` [m] at q [rad], with its distance's rate Jacobian
        (see the module docstring); zero rows where none is."""
        model, data = self.model.model, self._data
        every, distance_m = self._distances(q)
        near = np.flatnonzero(distance_m < within_m)
        if not near.size:
            return NearPairs(np.zeros(0), np.zeros((0, model.nv)), (), ())
        results = [every[k] for k in near]
        jac_world = pin.computeJointJacobians(model, data, q)  # (6, n): each joint's twist in world axes at the origin
        p_world_link = np.array([result.getNearestPoint1() for result in results])
        normal = np.array([result.normal for result in results])
        # -n^T (J_v - [p]x J_w) over the joints that carry the link = -n^T J_v + (n x p)^T J_w
        n_cross_p = normal[:, _NEXT] * p_world_link[:, _AFTER] - normal[:, _AFTER] * p_world_link[:, _NEXT]
        jac_distance = self._carries[self._pair_joint[near]] * (n_cross_p @ jac_world[3:] - normal @ jac_world[:3])
        return NearPairs(
            distance_m[near],
            jac_distance,
            tuple(self._pair_link[k] for k in near),
            tuple(self._pair_obstacle[k] for k in near),
        )

    def _distances(self, q: np.ndarray) -> tuple[list, np.ndarray]:
        """coal's result for every pair at q [rad] and their distances [m] (EPA's failures measured again)."""
        pin.computeDistances(self.model.model, self._data, self._geometry, self._geometry_data, q)
        every = list(self._geometry_data.distanceResults)
        distance_m = np.array([result.min_distance for result in every])
        for k in np.flatnonzero(distance_m < FAILED_DISTANCE_M):
            distance_m[k] = self._measure_again(int(k))
        return every, distance_m

    def _measure_again(self, pair: int) -> float:
        """Pair `pair`'s distance [m] at the current placements, at EPA's default tolerance."""
        request = self._geometry_data.distanceRequests[pair]
        request.epa_tolerance = EPA_DEFAULT_TOLERANCE_M
        pin.computeDistance(self._geometry, self._geometry_data, pair)
        request.epa_tolerance = EPA_TOLERANCE_M
        return self._geometry_data.distanceResults[pair].min_distance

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

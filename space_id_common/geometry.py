"""Signed distance between spheres and a box, vectorised: the one contact geometry we need."""

import math
from dataclasses import dataclass

import numpy as np

# a sphere centre this close to the box surface counts as inside it
INSIDE = 1e-12


@dataclass(frozen=True)
class SphereBoxProximity:
    """Per sphere: signed distance surface-to-surface, unit normal and witness point on the box.

    Everything is in the box frame (box occupying [0, size]); the normal points from the box
    toward the sphere centre, so the sphere is pushed along +normal.
    """

    distance: np.ndarray  # (n,)
    normal: np.ndarray  # (n, 3)
    point: np.ndarray  # (n, 3) on the box surface


def sphere_box_proximity(
    centers: np.ndarray, radii: np.ndarray, size: np.ndarray
) -> SphereBoxProximity:
    """Distances of spheres (centres in the box frame) to the box [0, size].

    Outside the box the witness point is the closest surface point; a centre inside the box
    (deep penetration) is pushed out through the nearest face.
    """
    clamped = np.minimum(np.maximum(centers, 0.0), size)
    offset = centers - clamped
    gap = np.sqrt(np.einsum('ij,ij->i', offset, offset))
    if gap.min() > INSIDE:  # no centre inside: the common case, kept cheap (called every step)
        return SphereBoxProximity(gap - radii, offset / gap[:, None], clamped)
    inside = gap <= INSIDE
    normal = np.empty_like(centers)
    outside = ~inside
    normal[outside] = offset[outside] / gap[outside, None]
    point = clamped.copy()
    center_distance = gap.copy()
    c = centers[inside]
    depth = np.concatenate([c, size - c], axis=1)  # to faces -x, -y, -z, +x, +y, +z
    face = np.argmin(depth, axis=1)
    axis = face % 3
    rows = np.arange(len(c))
    n = np.zeros_like(c)
    n[rows, axis] = np.where(face < 3, -1.0, 1.0)
    p = c.copy()
    p[rows, axis] = np.where(face < 3, 0.0, size[axis])
    normal[inside] = n
    point[inside] = p
    center_distance[inside] = -depth[rows, face]
    return SphereBoxProximity(center_distance - radii, normal, point)


def sphere_box_point(
    center: tuple[float, float, float], radius: float, size: tuple[float, float, float]
) -> tuple[float, tuple[float, float, float], tuple[float, float, float]]:
    """`sphere_box_proximity` of one sphere in plain floats: (distance, normal, point).

    The simulator asks it of a few spheres every physics step, where a numpy call costs
    more than its arithmetic; `test_geometry` holds it equal to the vectorised form.
    """
    x, y, z = center
    sx, sy, sz = size
    px = 0.0 if x < 0.0 else (sx if x > sx else x)
    py = 0.0 if y < 0.0 else (sy if y > sy else y)
    pz = 0.0 if z < 0.0 else (sz if z > sz else z)
    ox, oy, oz = x - px, y - py, z - pz
    gap = math.sqrt(ox * ox + oy * oy + oz * oz)
    if gap > INSIDE:
        return gap - radius, (ox / gap, oy / gap, oz / gap), (px, py, pz)
    # inside (deep penetration): out through the nearest face
    depths = (x, y, z, sx - x, sy - y, sz - z)  # to faces -x, -y, -z, +x, +y, +z
    face = min(range(6), key=depths.__getitem__)
    axis = face % 3
    normal = [0.0, 0.0, 0.0]
    point = [x, y, z]
    normal[axis] = -1.0 if face < 3 else 1.0
    point[axis] = 0.0 if face < 3 else size[axis]
    return -depths[face] - radius, tuple(normal), tuple(point)

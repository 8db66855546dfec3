"""Signed distance between spheres and a box, vectorised: the one contact geometry we need."""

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


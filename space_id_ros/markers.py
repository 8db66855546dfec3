"""visualization_msgs/MarkerArray content, so a recorded MCAP bag can be looked at in a
standard viewer: the target box at its measured pose, the fingertips, the contact forces,
the estimated centre of mass and the box of equal inertia. All in the world frame (`world`,
or a stack's own)."""

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from space_id_ros import contract
from space_id_ros.conversions import set_stamp

FORCE_SCALE = 0.02  # m per N for contact-force arrows


def _marker(ns_name: str, ident: int, kind: int, stamp_ns: int, color,
            world: str = contract.WORLD_FRAME) -> Marker:
    m = Marker()
    set_stamp(m.header, stamp_ns, world)
    m.ns, m.id, m.type, m.action = ns_name, ident, kind, Marker.ADD
    m.color.r, m.color.g, m.color.b, m.color.a = (float(c) for c in color)
    m.pose.orientation.w = 1.0
    return m


def _pose(m: Marker, placement: pin.SE3) -> None:
    p = placement.translation
    q = pin.Quaternion(placement.rotation).coeffs()
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in p)
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in q)


def _point(values) -> Point:
    return Point(x=float(values[0]), y=float(values[1]), z=float(values[2]))


def box_marker(ns_name: str, ident: int, stamp_ns: int, placement: pin.SE3, size,
               color, world: str = contract.WORLD_FRAME) -> Marker:
    """A box of edge lengths `size` centred on `placement`."""
    m = _marker(ns_name, ident, Marker.CUBE, stamp_ns, color, world)
    _pose(m, placement)
    m.scale.x, m.scale.y, m.scale.z = (float(s) for s in size)
    return m


def sim_markers(stamp_ns: int, target: pin.SE3, size, fingertips: np.ndarray,
                radius: float, points: np.ndarray, forces: np.ndarray,
                world: str = contract.WORLD_FRAME) -> MarkerArray:
    """The measured target box (frame at a vertex), the fingertips, the contact forces."""
    size = np.asarray(size, float)
    centre = target * pin.SE3(np.eye(3), 0.5 * size)
    markers = [box_marker('target', 0, stamp_ns, centre, size, (0.6, 0.6, 0.7, 0.5), world)]
    tips = _marker('fingertips', 0, Marker.SPHERE_LIST, stamp_ns, (0.9, 0.5, 0.1, 1.0), world)
    tips.scale.x = tips.scale.y = tips.scale.z = 2.0 * radius
    tips.points = [_point(p) for p in fingertips]
    markers.append(tips)
    arrows = _marker('contact_forces', 0, Marker.LINE_LIST, stamp_ns, (0.9, 0.1, 0.1, 1.0),
                     world)
    arrows.scale.x = 0.01
    for p, f in zip(points, forces, strict=True):
        arrows.points += [_point(p), _point(p + FORCE_SCALE * f)]
    markers.append(arrows)
    return MarkerArray(markers=markers)


def equivalent_box(mass: float, inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edge lengths and axes (columns) of the homogeneous box with this mass and inertia
    about its centre; a non-physical inertia gives zero-length edges."""
    if not (np.all(np.isfinite(inertia)) and np.isfinite(mass)):
        return np.zeros(3), np.eye(3)
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    total = moments.sum()
    squares = 6.0 * (total - 2.0 * moments) / max(mass, 1e-12)
    return np.sqrt(np.maximum(squares, 0.0)), axes


def estimate_markers(stamp_ns: int, target: pin.SE3, mass: float, com,
                     inertia, world: str = contract.WORLD_FRAME) -> MarkerArray:
    """The estimated CoM (sphere) and the box of equal inertia, placed with the measured
    target pose."""
    com_world = target * pin.SE3(np.eye(3), np.asarray(com, float))
    dot = _marker('estimate_com', 0, Marker.SPHERE, stamp_ns, (0.1, 0.8, 0.2, 1.0), world)
    _pose(dot, com_world)
    dot.scale.x = dot.scale.y = dot.scale.z = 0.05
    size, axes = equivalent_box(mass, np.asarray(inertia, float))
    box_pose = target * pin.SE3(axes, np.asarray(com, float))
    box = box_marker('estimate_inertia_box', 0, stamp_ns, box_pose, size, (0.1, 0.8, 0.2, 0.3),
                     world)
    return MarkerArray(markers=[dot, box])

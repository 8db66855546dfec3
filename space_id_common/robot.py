"""Robots as pinocchio sees them: a free-flyer base and its joints.

`load_robot_model` is our space robot (six arm joints, collision spheres at four
fingertips, a `tool` frame): what the simulator and the controller are built for.
`robot_from_urdf` is any free-floating tree a stack brings as URDF XML: its root link is the
base, every other joint (one degree of freedom each) is the arm, and the estimator needs only
its dynamics and the link that touches the target.
"""

from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from space_id_common.paths import config_dir

ARM_JOINTS = ('joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6')
FINGERTIPS = ('fingertip_1', 'fingertip_2', 'fingertip_3', 'fingertip_4')
TOOL_FRAME = 'tool'
BASE_FRAME = 'base_link'

# Start pose: elbow up, wrist centre 2.4 m in front of the shoulder on the base x axis, tool
# pointing along +x. Folding the elbow to 0.9 m gives the 1.5 m of travel docs/design.md asks for.
_ELBOW_HALF_ANGLE = float(np.arccos(2.4 / 3.6))
START_JOINTS = np.array(
    [0.0, -_ELBOW_HALF_ANGLE, 2.0 * _ELBOW_HALF_ANGLE, 0.0, -_ELBOW_HALF_ANGLE, 0.0]
)


def urdf_path() -> Path:
    """Return the packaged URDF of the space robot."""
    return config_dir() / 'space_robot.urdf'


@dataclass(frozen=True)
class CollisionSpheres:
    """Contact spheres of the robot grouped for vectorised evaluation."""

    joint: np.ndarray  # (n,) pinocchio joint index carrying each sphere
    center: np.ndarray  # (n, 3) centre in that joint's frame
    radius: np.ndarray  # (n,)
    is_fingertip: np.ndarray  # (n,) bool
    names: tuple[str, ...]


@dataclass(frozen=True)
class RobotModel:
    """Pinocchio model of the robot plus the indices every core needs."""

    model: pin.Model
    spheres: CollisionSpheres
    arm_joint_ids: tuple[int, ...]
    arm_v_index: np.ndarray  # indices of the arm joints in v
    arm_q_index: np.ndarray  # indices of the arm joints in q
    tool_frame: int
    base_frame: int
    fingertip_frames: tuple[int, ...]
    last_body_joint: int

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        """Arm joint names, in v order (kept: nodes and the controller ask every step)."""
        return tuple(self.model.names[j] for j in self.arm_joint_ids)

    def start_configuration(self, joints: np.ndarray | None = None) -> np.ndarray:
        """Full configuration: base at the world origin, identity attitude, arm at `joints`."""
        q = pin.neutral(self.model)
        if len(self.arm_q_index):
            q[self.arm_q_index] = START_JOINTS if joints is None else joints
        return q

    def last_body_inertia(self) -> pin.Inertia:
        """Spatial inertia of the last body (B6) in its joint frame: the controller's M_e."""
        return self.model.inertias[self.last_body_joint].copy()


_NO_SPHERES = CollisionSpheres(np.zeros(0, int), np.zeros((0, 3)), np.zeros(0), np.zeros(0, bool),
                               ())


def robot_from_urdf(xml: str, contact_link: str | None = None,
                    source: str = 'robot_description') -> RobotModel:
    """Any free-floating robot from its URDF XML: the root link is the base (a free flyer),
    every other moving joint in pinocchio's order is the arm; `contact_link` (a link of it)
    is the one that touches the target, its parent joint carries the contact Jacobian (None:
    the last joint's body). ValueError naming `source`, a joint or the link otherwise."""
    return _from_xml(xml, contact_link, source)


def _read_xml(xml: str, source: str, geometry: bool = False) -> tuple:
    """(model, collision geometry or None) of URDF XML, free-flyer root; ValueError naming
    `source` for an empty or unreadable one."""
    if not xml.strip():
        raise ValueError(f'{source}: empty (no URDF)')
    try:
        model = pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
        return model, (pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION)
                       if geometry else None)
    except (RuntimeError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ValueError(f'{source}: not a URDF that pinocchio reads ({first})') from None


@lru_cache(maxsize=8)
def _from_xml(xml: str, contact_link: str | None, source: str) -> RobotModel:
    model, _ = _read_xml(xml, source)
    model.gravity = pin.Motion.Zero()
    arm = tuple(range(2, model.njoints))
    odd = [f'{model.names[j]} ({model.joints[j].shortname()})' for j in arm
           if model.joints[j].nq != 1 or model.joints[j].nv != 1]
    if odd:
        raise ValueError(f'{source}: joints {odd} are not one-degree-of-freedom (revolute or '
                         'prismatic with limits): not supported')
    bodies = [(i, f) for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]
    if contact_link is None:
        joint = model.njoints - 1
        frame = next(i for i, f in bodies if f.parentJoint == joint)
    else:
        links = [f.name for _, f in bodies]
        if contact_link not in links:
            raise ValueError(f'contact_link: {contact_link!r} is not a link of {source} '
                             f'(links: {links})')
        frame = model.getFrameId(contact_link, pin.FrameType.BODY)
        joint = model.frames[frame].parentJoint
    return RobotModel(
        model=model, spheres=_NO_SPHERES, arm_joint_ids=arm,
        arm_v_index=np.array([model.idx_vs[j] for j in arm], dtype=int),
        arm_q_index=np.array([model.idx_qs[j] for j in arm], dtype=int),
        tool_frame=frame, base_frame=next(i for i, f in bodies if f.parentJoint == 1),
        fingertip_frames=(), last_body_joint=joint)


def load_robot_model(path: Path | None = None, *, lock_arm: bool = False,
                     description: str = '') -> RobotModel:
    """Build the robot model from the URDF (the packaged one, the file `path`, or the XML
    `description`: a variant of this robot, with its six arm joints, fingertip spheres and
    `tool` frame), free-flyer root, zero gravity (orbital free fall); ValueError naming
    what a description lacks.

    `lock_arm` freezes every arm joint at the start pose (pinocchio's reduced model): the
    robot is then one rigid body, as when its joints are braked.
    """
    if description:
        return _load(description, lock_arm, 'robot_description')
    return _load(str(path or urdf_path()), lock_arm)


@lru_cache(maxsize=4)
def _load(urdf: str, lock_arm: bool, label: str = '') -> RobotModel:
    """`urdf` a URDF file's path, or, with `label` (where it came from), the XML itself."""
    if label:
        model, geometry = _read_xml(urdf, label, geometry=True)
    else:
        model = pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
        geometry = pin.buildGeomFromUrdf(model, urdf, pin.GeometryType.COLLISION)
    path = label or urdf  # what the errors below name
    missing = [n for n in ARM_JOINTS if not model.existJointName(n)] + \
        [n for n in (*FINGERTIPS, TOOL_FRAME, BASE_FRAME) if not model.existFrame(n)]
    if missing:
        raise ValueError(f'{path}: this robot needs the joints {list(ARM_JOINTS)} and the '
                         f'frames {[*FINGERTIPS, TOOL_FRAME, BASE_FRAME]}; missing {missing}')
    arm_names = ARM_JOINTS
    if lock_arm:
        q_ref = pin.neutral(model)
        q_ref[[model.idx_qs[model.getJointId(n)] for n in ARM_JOINTS]] = START_JOINTS
        locked = [model.getJointId(n) for n in ARM_JOINTS]
        model, geometry = pin.buildReducedModel(model, geometry, locked, q_ref)
        arm_names = ()
    model.gravity = pin.Motion.Zero()
    joints, centers, radii, tips, names = [], [], [], [], []
    for obj in geometry.geometryObjects:
        if not hasattr(obj.geometry, 'radius') or type(obj.geometry).__name__ != 'Sphere':
            raise ValueError(f'{path}: collision {obj.name} is not a sphere')
        joint = obj.parentJoint
        # placement is relative to the parent joint frame
        joints.append(joint)
        centers.append(obj.placement.translation.copy())
        radii.append(float(obj.geometry.radius))
        frame_name = model.frames[obj.parentFrame].name
        tips.append(frame_name in FINGERTIPS)
        names.append(obj.name)
    spheres = CollisionSpheres(
        np.array(joints), np.array(centers), np.array(radii), np.array(tips), tuple(names)
    )
    if spheres.is_fingertip.sum() != len(FINGERTIPS):
        raise ValueError(f'{path}: expected one collision sphere per fingertip')
    arm_ids = tuple(model.getJointId(name) for name in arm_names)  # (each there: missing)
    tool_frame = model.getFrameId(TOOL_FRAME)
    return RobotModel(
        model=model,
        spheres=spheres,
        arm_joint_ids=arm_ids,
        arm_v_index=np.array([model.idx_vs[j] for j in arm_ids], dtype=int),
        arm_q_index=np.array([model.idx_qs[j] for j in arm_ids], dtype=int),
        tool_frame=tool_frame,
        base_frame=model.getFrameId(BASE_FRAME),
        fingertip_frames=tuple(model.getFrameId(name) for name in FINGERTIPS),
        last_body_joint=model.frames[tool_frame].parentJoint,
    )

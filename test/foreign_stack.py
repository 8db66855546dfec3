"""Somebody else's servicing stack, as a bag: its own robot (a free-floating body with a
2-joint arm, URDF below, joints not named joint*), an extra joint of another mechanism in its
joint states and no efforts, its frames (map, chaser/base, client), its topic names, and a
relative navigation that fills its Odometry covariance.

The physics is pinocchio's: the arm holds the target rigidly at its pad (a grasp keeps
contact), so robot and target are one multibody, free floating; the arm's joints follow a
prescribed motion, the base control wrench is held over each period, and the base moves as
the momentum balance of the whole says (fourth-order Runge-Kutta at half the sample
period). The sensors add the white noise of a preset (the simulator's sensor model), the
navigation its own stated figures, which it writes in its covariance.
"""

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from space_id_bringup.bags.writer import BagWriter, TopicSpec
from space_id_common.measurements import TargetTruth
from space_id_common.noise import PRESETS
from space_id_common.robot import robot_from_urdf
from space_id_common.timebase import to_ns
from space_id_ros import contract
from space_id_ros.conversions import measurement_messages
from space_id_sim.sensors import SensorModel

URDF = """<?xml version="1.0"?>
<robot name="chaser">
  <link name="chaser_body">
    <inertial><origin xyz="0.02 -0.01 0.03"/><mass value="350.0"/>
      <inertia ixx="120.0" ixy="1.5" ixz="-2.0" iyy="110.0" iyz="0.8" izz="95.0"/>
    </inertial>
  </link>
  <joint name="shoulder_yaw" type="revolute">
    <parent link="chaser_body"/><child link="upper_arm"/>
    <origin xyz="0.9 0.0 0.4"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="200.0" velocity="1.0"/>
  </joint>
  <link name="upper_arm">
    <inertial><origin xyz="0.5 0.0 0.0"/><mass value="18.0"/>
      <inertia ixx="0.1" ixy="0.0" ixz="0.0" iyy="1.6" iyz="0.0" izz="1.6"/>
    </inertial>
  </link>
  <joint name="elbow_pitch" type="revolute">
    <parent link="upper_arm"/><child link="forearm"/>
    <origin xyz="1.0 0.0 0.0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="120.0" velocity="1.0"/>
  </joint>
  <link name="forearm">
    <inertial><origin xyz="0.45 0.0 0.0"/><mass value="12.0"/>
      <inertia ixx="0.06" ixy="0.0" ixz="0.0" iyy="0.9" iyz="0.0" izz="0.9"/>
    </inertial>
  </link>
  <joint name="pad_mount" type="fixed">
    <parent link="forearm"/><child link="pad"/><origin xyz="0.9 0.0 0.0"/>
  </joint>
  <link name="pad">
    <inertial><mass value="0.5"/>
      <inertia ixx="0.001" ixy="0.0" ixz="0.0" iyy="0.001" iyz="0.0" izz="0.001"/>
    </inertial>
  </link>
</robot>
"""
JOINTS = ('shoulder_yaw', 'elbow_pitch')
EXTRA_JOINT = 'mast_pan'  # another mechanism's, in the same JointState
CONTACT_LINK = 'pad'
FRAMES = contract.Frames('map', 'chaser/base', 'client')
TOPICS = {contract.JOINT_STATES: '/chaser/arm/joint_states',
          contract.BASE_ODOM: '/chaser/gnc/odometry',
          contract.BASE_WRENCH: '/chaser/gnc/wrench_applied',
          contract.TARGET_ODOM: '/chaser/relnav/client_odometry',
          contract.ROBOT_DESCRIPTION: '/chaser/robot_description'}
PARAMS = f"""/**/estimator:
  ros__parameters:
    world_frame: {FRAMES.world}
    base_frame: {FRAMES.base}
    target_frame: {FRAMES.target}
    contact_link: {CONTACT_LINK}
    sources: [base_wrench]
    noise: nominal
    control_dt: 0.01
"""
TRUTH = TargetTruth(120.0, np.array([0.05, -0.03, 0.08]),
                    np.array([[40.0, 2.0, -1.5], [2.0, 35.0, 1.0], [-1.5, 1.0, 28.0]]))
# the target's frame in the pad's: where the gripper holds it
GRASP = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.5), np.array([0.6, 0.1, -0.05]))


@dataclass(frozen=True)
class StackRun:
    duration: float = 20.0
    period: float = 0.01  # s, the robot's streams (joint states, base odometry, wrench)
    navigation_every: int = 10  # robot periods per navigation sample (10 Hz)
    noise: str = 'nominal'  # the robot's sensors (the estimator is told this preset)
    # the relative navigation's own figures (pose m, rad; twist m/s, rad/s): the covariance
    # it writes, not a preset's
    navigation_sigma: tuple = (3e-3, 3e-3, 1e-3, 1e-3)
    seed: int = 7


def _composite():
    """The robot with the held target on its pad's joint, and a frame at the target."""
    model = pin.buildModelFromXML(URDF, pin.JointModelFreeFlyer())
    model.gravity = pin.Motion.Zero()
    pad = model.getFrameId(CONTACT_LINK)
    joint = model.frames[pad].parentJoint
    placement = model.frames[pad].placement * GRASP  # the target frame in the joint's
    inertia = pin.Inertia(TRUTH.mass, TRUTH.com, TRUTH.inertia)
    model.appendBodyToJoint(joint, inertia, placement)
    frame = model.addFrame(pin.Frame(FRAMES.target, joint, pad, placement,
                                     pin.FrameType.OP_FRAME))
    return model, frame


def _arm(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arm's prescribed motion: q, rate, acceleration of the two joints."""
    amp, w, phase = np.array([0.5, 0.35]), np.array([0.31, 0.47]), np.array([0.0, 0.9])
    s, c = np.sin(w * t + phase), np.cos(w * t + phase)
    offset = np.array([0.2, 0.6])
    return offset + amp * s - amp * np.sin(phase), amp * w * c, -amp * w**2 * s


def _wrench(t: float) -> np.ndarray:
    """The base control wrench (base frame, about its origin) commanded at `t`."""
    return np.array([4.0 * np.sin(0.21 * t), -3.0 * np.sin(0.33 * t + 1.0),
                     2.5 * np.cos(0.27 * t), 1.2 * np.sin(0.41 * t),
                     -0.9 * np.cos(0.23 * t + 0.5), 1.5 * np.sin(0.37 * t + 2.0)])


class _Composite:
    """Robot and held target as one free-floating multibody, the arm's motion prescribed:
    the base's acceleration from the momentum balance of the whole."""

    def __init__(self) -> None:
        self.model, self.frame = _composite()
        self.data = self.model.createData()

    def state(self, qb: np.ndarray, vb: np.ndarray, t: float) -> tuple:
        qa, dqa, _ = _arm(t)
        return np.concatenate([qb, qa]), np.concatenate([vb, dqa])

    def derivative(self, qb, vb, t: float, wrench: np.ndarray) -> tuple:
        """(base velocity, base acceleration) under the base wrench `wrench`."""
        q, v = self.state(qb, vb, t)
        _, _, ddqa = _arm(t)
        mass = pin.crba(self.model, self.data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        bias = pin.nle(self.model, self.data, q, v)
        return vb, np.linalg.solve(mass[:6, :6], wrench - mass[:6, 6:] @ ddqa - bias[:6])

    def moved(self, qb: np.ndarray, dv: np.ndarray, h: float) -> np.ndarray:
        """The base configuration moved by the body velocity `dv` for `h` s."""
        q = np.concatenate([qb, np.zeros(len(JOINTS))])
        return pin.integrate(self.model, q, np.concatenate([dv, np.zeros(len(JOINTS))]) * h)[:7]

    def rk4(self, qb, vb, t: float, h: float, wrench: np.ndarray) -> tuple:
        k1v, k1a = self.derivative(qb, vb, t, wrench)
        k2v, k2a = self.derivative(self.moved(qb, k1v, h / 2), vb + h / 2 * k1a, t + h / 2,
                                   wrench)
        k3v, k3a = self.derivative(self.moved(qb, k2v, h / 2), vb + h / 2 * k2a, t + h / 2,
                                   wrench)
        k4v, k4a = self.derivative(self.moved(qb, k3v, h), vb + h * k3a, t + h, wrench)
        return (self.moved(qb, (k1v + 2 * k2v + 2 * k3v + k4v) / 6, h),
                vb + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a))

    def target(self, q: np.ndarray, v: np.ndarray) -> tuple:
        """The target's placement and body twist."""
        pin.forwardKinematics(self.model, self.data, q, v)
        pin.updateFramePlacements(self.model, self.data)
        return (self.data.oMf[self.frame].copy(),
                pin.getFrameVelocity(self.model, self.data, self.frame, pin.LOCAL).vector.copy())


def simulate(run: StackRun) -> list[tuple]:
    """(t, q, v, wrench held over the period ending at t, target placement, target body
    twist) at every robot period, from t = 0."""
    world = _Composite()
    qb = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    vb = np.array([0.01, -0.02, 0.005, 0.02, -0.03, 0.04])  # a tumbling start
    sub = 2
    h = run.period / sub
    steps = round(run.duration / run.period)
    out = []
    wrench = _wrench(0.0)
    for k in range(steps + 1):
        t = k * run.period
        q, v = world.state(qb, vb, t)
        out.append((t, q, v, wrench, *world.target(q, v)))
        wrench = _wrench(t + 0.5 * run.period)  # held over (t, t + period]
        for i in range(sub if k < steps else 0):
            qb, vb = world.rk4(qb, vb, t + i * h, h, wrench)
    return out


def write_stack_bag(path: str | Path, run: StackRun = StackRun()) -> dict:
    """The stack's bag at `path`; returns what was written (messages per topic)."""
    preset = replace(PRESETS[run.noise], name='stack', target_position=run.navigation_sigma[0],
                     target_attitude=run.navigation_sigma[1],
                     target_linear_velocity=run.navigation_sigma[2],
                     target_angular_velocity=run.navigation_sigma[3])
    robot = robot_from_urdf(URDF, CONTACT_LINK)
    assert robot.joint_names == JOINTS
    sensors = SensorModel(preset, run.seed, joints=len(JOINTS))
    arm_q, arm_v = robot.arm_q_index, robot.arm_v_index
    counts = dict.fromkeys(TOPICS.values(), 0)
    with BagWriter(path) as writer:
        for topic in contract.GRAPH_TOPICS:
            if topic.name in TOPICS:
                writer.add_topic(TopicSpec(TOPICS[topic.name], topic.msgtype,
                                           topic.qos.as_dict()))
        writer.write(TOPICS[contract.ROBOT_DESCRIPTION], 0,
                     serialize_message(String(data=URDF)))
        counts[TOPICS[contract.ROBOT_DESCRIPTION]] += 1
        for k, (t, q, v, wrench, target, twist) in enumerate(simulate(run)):
            m = sensors.measure(k, t, q, v, np.zeros(len(JOINTS)), wrench,
                                pin.SE3ToXYZQUAT(target), twist, arm_q, arm_v)
            ns = to_ns(t)
            msgs = measurement_messages(m, ns, JOINTS, {
                contract.JOINT_STATES: JointState(), contract.BASE_ODOM: Odometry(),
                contract.BASE_WRENCH: WrenchStamped(), contract.TARGET_ODOM: Odometry()})
            for topic, msg in msgs.items():
                if topic == contract.TARGET_ODOM and k % run.navigation_every:
                    continue
                _as_the_stack(topic, msg)
                writer.write(TOPICS[topic], ns, serialize_message(msg))
                counts[TOPICS[topic]] += 1
    return counts


def _as_the_stack(topic: str, msg) -> None:
    """The stack's frames, its extra joint first, no efforts."""
    if topic == contract.JOINT_STATES:
        msg.name = [EXTRA_JOINT, *msg.name]
        msg.position = [0.3, *msg.position]
        msg.velocity = [0.0, *msg.velocity]
        msg.effort = []
    elif topic == contract.BASE_WRENCH:
        msg.header.frame_id = FRAMES.base
    else:
        msg.header.frame_id = FRAMES.world
        msg.child_frame_id = FRAMES.base if topic == contract.BASE_ODOM else FRAMES.target

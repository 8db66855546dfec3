"""Robot + target multibody world: contact forces, pinocchio dynamics, Lie-group integration.

The robot (free-flyer base + arm) and the target (one free rigid body) are two pinocchio
models coupled only through contact forces, applied equal and opposite at the same point so
that the pair conserves momentum up to the integrator's error.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from space_id_common.geometry import sphere_box_proximity
from space_id_common.momentum import rigid_body_momentum, robot_momentum
from space_id_common.robot import RobotModel
from space_id_common.target import build_target_model
from space_id_sim.contact import ContactLaw

# Link spheres farther than this from the target at the start of a control period are skipped
# for that period (a body would need > 10 m/s to close it within 5 ms).
BROADPHASE_MARGIN = 0.05
INTEGRATORS = ('midpoint', 'rk4')


@dataclass(frozen=True)
class ContactSample:
    """Contact at one evaluation of the dynamics."""

    fingertip_distance: float  # min signed distance fingertips-target (negative: penetration)
    min_distance: float  # min over every evaluated robot sphere
    active: int  # spheres in contact
    max_depth: float
    force: np.ndarray  # total contact force on the robot, world axes
    torque: np.ndarray  # total contact torque on the robot about the world origin
    points: np.ndarray  # (k, 3) contact points, world
    forces: np.ndarray  # (k, 3) force on the robot at each point, world

    @staticmethod
    def none(fingertip_distance: float, min_distance: float) -> 'ContactSample':
        empty = np.zeros((0, 3))
        return ContactSample(fingertip_distance, min_distance, 0, 0.0, np.zeros(3), np.zeros(3),
                             empty, empty)


class World:
    """State and dynamics of robot + target; inputs are the generalized robot forces."""

    def __init__(
        self,
        robot: RobotModel,
        target_inertia: pin.Inertia,
        target_size: np.ndarray,
        law: ContactLaw,
        integrator: str = 'midpoint',
    ) -> None:
        if integrator not in INTEGRATORS:
            raise ValueError(f'integrator: must be one of {INTEGRATORS} (got {integrator!r})')
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.target_inertia = target_inertia
        self.target_model = build_target_model(target_inertia)
        self.target_data = self.target_model.createData()
        self.size = np.asarray(target_size, float)
        self.law = law
        self.integrator = integrator
        self.q = pin.neutral(self.model)
        self.v = np.zeros(self.model.nv)
        self.q_target = pin.neutral(self.target_model)
        self.v_target = np.zeros(6)
        self.time = 0.0
        spheres = robot.spheres
        self._zero = pin.Force.Zero()
        self._zero_target_tau = np.zeros(6)
        self._fext = pin.StdVec_Force()
        for _ in range(self.model.njoints):
            self._fext.append(pin.Force.Zero())
        self._fext_target = pin.StdVec_Force()
        self._fext_target.extend([pin.Force.Zero(), pin.Force.Zero()])
        self._select(np.flatnonzero(spheres.is_fingertip))

    # ------------------------------------------------------------------ state
    def set_state(self, q: np.ndarray, v: np.ndarray, q_target: np.ndarray,
                  v_target: np.ndarray, time: float = 0.0) -> None:
        """Set robot (q, v) and target (q, body twist) state."""
        self.q, self.v = np.array(q, float), np.array(v, float)
        self.q_target, self.v_target = np.array(q_target, float), np.array(v_target, float)
        self.time = float(time)

    def target_placement(self, q_target: np.ndarray | None = None) -> pin.SE3:
        """World placement of the target frame."""
        return pin.XYZQUATToSE3(self.q_target if q_target is None else q_target)

    def momenta(self) -> tuple[np.ndarray, np.ndarray]:
        """Robot and target [linear, angular] momenta about the world origin."""
        h_robot = robot_momentum(self.model, self.data, self.q, self.v)
        h_target = rigid_body_momentum(self.target_placement(), self.target_inertia,
                                       self.v_target)
        return h_robot, h_target

    def kinetic_energy(self) -> float:
        """Total kinetic energy of robot + target."""
        robot = pin.computeKineticEnergy(self.model, self.data, self.q, self.v)
        twist = pin.Motion(self.v_target)
        return robot + 0.5 * float(twist.dot(self.target_inertia * twist))

    # --------------------------------------------------------------- contact
    def _select(self, indices: np.ndarray) -> None:
        """Choose which robot spheres the contact evaluation checks, grouped by joint."""
        spheres = self.robot.spheres
        order = indices[np.argsort(spheres.joint[indices], kind='stable')]
        joints, starts = np.unique(spheres.joint[order], return_index=True)
        bounds = list(starts) + [len(order)]
        self._groups = [(int(j), spheres.center[order[a:b]], slice(a, b))
                        for j, a, b in zip(joints, bounds[:-1], bounds[1:], strict=True)]
        self._order = order
        self._radius = spheres.radius[order]
        self._tip = spheres.is_fingertip[order]
        self._owner = np.repeat(np.arange(len(joints)), np.diff(bounds))

    def _broadphase(self) -> None:
        """Keep the fingertips and every sphere within the margin of the target."""
        self._select(np.arange(len(self.robot.spheres.radius)))
        pin.forwardKinematics(self.model, self.data, self.q)
        distance = self._proximity(self.q_target).distance
        near = self._order[distance < BROADPHASE_MARGIN]
        keep = self.robot.spheres.is_fingertip.copy()
        keep[near] = True
        self._select(np.flatnonzero(keep))

    def _proximity(self, q_target: np.ndarray):
        """Proximity of the selected spheres to the target; needs forward kinematics first."""
        placements = [self.data.oMi[joint] for joint, _, _ in self._groups]
        self._placements = placements
        centers = [local @ m.rotation.T + m.translation
                   for m, (_, local, _) in zip(placements, self._groups, strict=True)]
        centers = centers[0] if len(centers) == 1 else np.concatenate(centers)
        target = pin.XYZQUATToSE3(q_target)
        self._target = target
        local = (centers - target.translation) @ target.rotation
        return sphere_box_proximity(local, self._radius, self.size)
    def _contact(self, q, v, q_target, v_target) -> ContactSample:
        """Contact forces at a state; leaves them in the external-force vectors for aba."""
        pin.forwardKinematics(self.model, self.data, q, v)
        prox = self._proximity(q_target)
        tip_distance = float(prox.distance[self._tip].min())
        for joint, _, _ in self._groups:
            self._fext[joint] = self._zero
        hit = prox.distance < 0.0
        if not hit.any():
            self._fext_target[1] = self._zero
            return ContactSample.none(tip_distance, float(prox.distance.min()))
        rt, pt = self._target.rotation, self._target.translation
        normal = prox.normal[hit] @ rt.T
        point = prox.point[hit] @ rt.T + pt
        depth = -prox.distance[hit]
        owner = self._owner[hit]
        # velocity of the robot's material point at each contact point, world axes
        robot_velocity = np.empty_like(point)
        groups = []
        for k, (joint, _, _) in enumerate(self._groups):
            mine = owner == k
            if not mine.any():
                continue
            placement = self._placements[k]
            rotation = placement.rotation
            twist = self.data.v[joint]
            lever = point[mine] - placement.translation
            robot_velocity[mine] = rotation @ twist.linear + np.cross(rotation @ twist.angular,
                                                                        lever)
            groups.append((joint, mine, rotation, lever))
        target_velocity = rt @ v_target[:3] + np.cross(rt @ v_target[3:], point - pt)
        relative = robot_velocity - target_velocity
        approach = np.einsum('ij,ij->i', relative, normal)
        normal_force = self.law.normal_force(depth, -approach)
        slip = relative - approach[:, None] * normal
        force = normal_force[:, None] * normal + self.law.friction_force(normal_force, slip)
        for joint, mine, rotation, lever in groups:
            f = force[mine]
            self._fext[joint] = pin.Force(np.concatenate(
                [f.sum(0) @ rotation, np.cross(lever, f).sum(0) @ rotation]))
        total = force.sum(0)
        about_target = np.cross(point - pt, force).sum(0)
        self._fext_target[1] = pin.Force(np.concatenate([-total @ rt, -about_target @ rt]))
        return ContactSample(
            fingertip_distance=tip_distance,
            min_distance=float(prox.distance.min()),
            active=int(depth.size),
            max_depth=float(depth.max()),
            force=total,
            torque=np.cross(point, force).sum(0),
            points=point,
            forces=force,
        )

    # -------------------------------------------------------------- dynamics
    def _accelerations(self, q, v, q_target, v_target, tau):
        sample = self._contact(q, v, q_target, v_target)
        a = pin.aba(self.model, self.data, q, v, tau, self._fext)
        a_target = pin.aba(self.target_model, self.target_data, q_target, v_target,
                           self._zero_target_tau, self._fext_target)
        return a.copy(), a_target.copy(), sample

    def _advance(self, q, v, qt, vt, dv, dvt, dt):
        return (pin.integrate(self.model, q, dv * dt), pin.integrate(self.target_model, qt,
                                                                    dvt * dt))

    def step(self, tau: np.ndarray, dt: float) -> ContactSample:
        """One physics step with generalized robot forces `tau` held; returns the contact
        evaluated at the start of the step."""
        q, v, qt, vt = self.q, self.v, self.q_target, self.v_target
        a1, at1, sample = self._accelerations(q, v, qt, vt, tau)
        if self.integrator == 'midpoint':
            v2, vt2 = v + 0.5 * dt * a1, vt + 0.5 * dt * at1
            q2, qt2 = self._advance(q, v, qt, vt, v, vt, 0.5 * dt)
            a2, at2, _ = self._accelerations(q2, v2, qt2, vt2, tau)
            self.q, self.q_target = self._advance(q, v, qt, vt, v2, vt2, dt)
            self.v, self.v_target = v + dt * a2, vt + dt * at2
        else:
            v2, vt2 = v + 0.5 * dt * a1, vt + 0.5 * dt * at1
            q2, qt2 = self._advance(q, v, qt, vt, v, vt, 0.5 * dt)
            a2, at2, _ = self._accelerations(q2, v2, qt2, vt2, tau)
            v3, vt3 = v + 0.5 * dt * a2, vt + 0.5 * dt * at2
            q3, qt3 = self._advance(q, v, qt, vt, v2, vt2, 0.5 * dt)
            a3, at3, _ = self._accelerations(q3, v3, qt3, vt3, tau)
            v4, vt4 = v + dt * a3, vt + dt * at3
            q4, qt4 = self._advance(q, v, qt, vt, v3, vt3, dt)
            a4, at4, _ = self._accelerations(q4, v4, qt4, vt4, tau)
            dq = (v + 2 * v2 + 2 * v3 + v4) / 6.0
            dqt = (vt + 2 * vt2 + 2 * vt3 + vt4) / 6.0
            self.q, self.q_target = self._advance(q, v, qt, vt, dq, dqt, dt)
            self.v = v + dt * (a1 + 2 * a2 + 2 * a3 + a4) / 6.0
            self.v_target = vt + dt * (at1 + 2 * at2 + 2 * at3 + at4) / 6.0
        self.time += dt
        return sample

    def advance_contact_only(self) -> ContactSample:
        """Contact at the current state, without stepping (for diagnostics at a period end)."""
        self._broadphase()
        return self._contact(self.q, self.v, self.q_target, self.v_target)

    def advance(self, tau: np.ndarray, dt: float, substeps: int) -> list[ContactSample]:
        """Integrate one control period: broadphase once, then `substeps` physics steps."""
        self._broadphase()
        return [self.step(tau, dt) for _ in range(substeps)]

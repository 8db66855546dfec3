"""Robot + target multibody world: contact forces, pinocchio dynamics, Lie-group integration.

The robot (free-flyer base + arm) and the target (one free rigid body) are two pinocchio
models coupled only through contact forces, applied equal and opposite at the same point so
that the pair conserves momentum up to the integrator's error.
"""

import ctypes
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from space_id_common.momentum import rigid_body_momentum, robot_momentum
from space_id_common.robot import RobotModel
from space_id_common.target import build_target_model
from space_id_sim.contact import ContactLaw
from space_id_sim.midpoint import full_stage, half_stage
from space_id_sim.narrow_phase import (
    PLACEMENT,
    ROW,
    evaluate_in_world,
    law_constants,
    pack_spheres,
)

# Link spheres farther than this from the target at the start of a control period are skipped
# for that period (a body would need > 10 m/s to close it within 5 ms).
BROADPHASE_MARGIN = 0.05
INTEGRATORS = ('midpoint', 'rk4')


_NO_POINTS = np.zeros((0, 3))
_NO_DEPTH = np.zeros(0)


def vector_view(items, width: int) -> np.ndarray:
    """(n, width) float64 array over the memory of a pinocchio std::vector of fixed-size
    objects (placements: rotation column by column, then translation; motions and forces:
    [linear, angular]), so that compiled code reads and writes them in place. The layout is
    checked against each element's own view; the vector must outlive the array and keep its
    size (no element added or removed: that may move its memory)."""
    def parts(item) -> tuple:
        if isinstance(item, pin.SE3):
            return (item.rotation, 0), (item.translation, 9)
        return ((item.vector, 0),)

    start = parts(items[0])[0][0].__array_interface__['data'][0]
    for i, item in enumerate(items):
        for part, offset in parts(item):
            if part.__array_interface__['data'][0] != start + 8 * (i * width + offset) or \
                    not part.flags.f_contiguous:
                raise RuntimeError(f'pinocchio {type(item).__name__} vector: unexpected '
                                   f'memory layout at element {i}')
    buffer = (ctypes.c_double * (len(items) * width)).from_address(start)
    return np.ctypeslib.as_array(buffer).reshape(len(items), width)


def _moment(points: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """Total moment about the origin of forces applied at points: sum of p x f, the axial
    vector of the antisymmetric part of sum f p^T (one product instead of k cross products)."""
    m = points.T @ forces
    return pin.unSkew(m.T - m)


@dataclass(slots=True)
class ContactSample:
    """Contact at one evaluation of the dynamics."""

    fingertip_distance: float  # min signed distance fingertips-target (negative: penetration)
    distances: np.ndarray  # signed distance of every evaluated robot sphere
    local_points: np.ndarray  # (k, 3) contact points, target frame
    local_forces: np.ndarray  # (k, 3) force on the robot at each point, target axes
    depths: np.ndarray  # (k,) penetration at each contact
    # the target's configuration at the evaluation (an array no one writes to)
    target_q: np.ndarray | None = None
    _placement: pin.SE3 | None = field(default=None, repr=False, compare=False)

    @property
    def target(self) -> pin.SE3 | None:
        """Target placement at the evaluation (made when first asked: few samples are)."""
        if self._placement is None and self.target_q is not None:
            self._placement = pin.XYZQUATToSE3(self.target_q)
        return self._placement

    @property
    def points(self) -> np.ndarray:
        """Contact points, world."""
        target = self.target
        if target is None:
            return _NO_POINTS
        return self.local_points @ target.rotation.T + target.translation

    @property
    def forces(self) -> np.ndarray:
        """Force on the robot at each contact point, world axes."""
        target = self.target
        if target is None:
            return _NO_POINTS
        return self.local_forces @ target.rotation.T

    @property
    def active(self) -> int:
        """Spheres in contact."""
        return len(self.depths)

    @property
    def min_distance(self) -> float:
        return float(self.distances.min())

    @property
    def force(self) -> np.ndarray:
        """Total contact force on the robot, world axes."""
        return self.forces.sum(0)

    @property
    def torque(self) -> np.ndarray:
        """Total contact torque on the robot about the world origin, world axes."""
        return _moment(self.points, self.forces)

    @staticmethod
    def none(fingertip_distance: float, distances: np.ndarray) -> 'ContactSample':
        return ContactSample(fingertip_distance, distances, _NO_POINTS, _NO_POINTS, _NO_DEPTH)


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
        self.size = np.array(target_size, float)
        self.law = law
        self._constants = np.concatenate([self.size, law_constants(law)])
        self.integrator = integrator
        # where within a physics step the returned contact sample was evaluated
        self.sample_offset = 0.5 if integrator == 'midpoint' else 0.0
        self.q = pin.neutral(self.model)
        self.v = np.zeros(self.model.nv)
        self.q_target = pin.neutral(self.target_model)
        self.v_target = np.zeros(6)
        self.time = 0.0
        spheres = robot.spheres
        self._zero_target_tau = np.zeros(6)
        self._fext = pin.StdVec_Force()
        for _ in range(self.model.njoints):
            self._fext.append(pin.Force.Zero())
        self._fext_target = pin.StdVec_Force()
        self._fext_target.extend([pin.Force.Zero(), pin.Force.Zero()])
        # what the narrow phase reads and writes, in place: pinocchio's joint placements and
        # twists (forward kinematics writes them) and the external forces aba takes
        self._placements = vector_view(self.data.oMi, PLACEMENT)
        self._twists = vector_view(self.data.v, 6)
        self._forces = vector_view(self._fext, 6)
        self._target_force = self._fext_target[1].vector
        # the broadphase's: every body and the target at rest, the forces to scratch buffers
        self._at_rest = (np.zeros_like(self._twists), np.zeros(6), np.zeros_like(self._forces),
                         np.zeros(6))
        self._selections: dict[bytes, tuple] = {}
        self._all_spheres = np.arange(len(spheres.radius))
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
        key = indices.tobytes()
        cached = self._selections.get(key)
        if cached is None:
            cached = self._selections[key] = self._grouping(indices)
        self._order, self._kernel = cached

    def _grouping(self, indices: np.ndarray) -> tuple:
        spheres = self.robot.spheres
        order = indices[np.argsort(spheres.joint[indices], kind='stable')]
        joints, starts = np.unique(spheres.joint[order], return_index=True)
        bounds = list(starts) + [len(order)]
        owner = np.repeat(np.arange(len(joints)), np.diff(bounds))
        # the narrow phase's inputs and the buffers it writes (narrow_phase.evaluate_in_world)
        n = len(order)
        spheres = pack_spheres(spheres.center[order], spheres.radius[order], owner,
                               spheres.is_fingertip[order])
        return order, (joints.astype(np.int64), spheres, np.zeros(n), np.zeros((n, ROW)))

    def _broadphase(self) -> None:
        """Keep the fingertips and every sphere within the margin of the target (the
        narrow phase's distances of every sphere, at rest, its forces to scratch buffers:
        only the distances are read)."""
        self._select(self._all_spheres)
        pin.forwardKinematics(self.model, self.data, self.q)
        joints, spheres, distances, rows = self._kernel
        twists, target_twist, forces, target_force = self._at_rest
        evaluate_in_world(self._placements, twists, forces, target_force, joints,
                          self.q_target, target_twist, spheres, self._constants, distances,
                          rows)
        near = self._order[distances < BROADPHASE_MARGIN]
        keep = self.robot.spheres.is_fingertip.copy()
        keep[near] = True
        self._select(keep.nonzero()[0])

    def _contact(self, q, v, q_target, v_target) -> ContactSample:
        """Contact forces at a state; leaves them in the external-force vectors for aba.

        Everything is computed in the target frame, about its origin: relative twist of each
        robot body, contact-point velocities, forces, and the net wrench on each side. The
        compiled narrow phase (narrow_phase.py; its cost measured in docs/benchmarks.md)
        reads the bodies' placements and twists where forward kinematics leaves them and
        writes the wrenches where aba takes them.
        """
        pin.forwardKinematics(self.model, self.data, q, v)
        joints, spheres, distances, rows = self._kernel
        hits, tip_distance = evaluate_in_world(self._placements, self._twists, self._forces,
                                               self._target_force, joints, q_target,
                                               v_target, spheres, self._constants,
                                               distances, rows)
        if not hits:
            return ContactSample.none(tip_distance, distances.copy())
        table = rows[:hits].copy()
        return ContactSample(tip_distance, distances.copy(), table[:, :3], table[:, 3:6],
                             table[:, 6], q_target)

    # -------------------------------------------------------------- dynamics
    def _accelerations(self, q, v, q_target, v_target, tau, keep: bool = True):
        """Both bodies' accelerations with the contact at this state; `keep`: copies (aba
        returns its data's buffer, which the next call overwrites)."""
        sample = self._contact(q, v, q_target, v_target)
        a = pin.aba(self.model, self.data, q, v, tau, self._fext)
        a_target = pin.aba(self.target_model, self.target_data, q_target, v_target,
                           self._zero_target_tau, self._fext_target)
        if keep:
            return a.copy(), a_target.copy(), sample
        return a, a_target, sample

    def _advance(self, q, qt, dv, dvt, dt):
        """Both configurations moved by velocities dv, dvt over dt (on the Lie group)."""
        return (pin.integrate(self.model, q, dv * dt), pin.integrate(self.target_model, qt,
                                                                    dvt * dt))

    def step(self, tau: np.ndarray, dt: float) -> ContactSample:
        """One physics step with generalized robot forces `tau` held; returns the contact
        evaluated within the step (at its midpoint, or its start for rk4)."""
        q, v, qt, vt = self.q, self.v, self.q_target, self.v_target
        if self.integrator == 'midpoint':
            # Explicit midpoint. The first stage only sets the midpoint velocity, so it may
            # use the contact forces of the previous midpoint (an O(dt) error there keeps the
            # scheme second order); the contact is evaluated once per step, at the midpoint.
            a1 = pin.aba(self.model, self.data, q, v, tau, self._fext)
            at1 = pin.aba(self.target_model, self.target_data, qt, vt, self._zero_target_tau,
                          self._fext_target)
            v2, vt2, dq, dqt = half_stage(v, a1, vt, at1, 0.5 * dt)
            q2 = pin.integrate(self.model, q, dq)
            qt2 = pin.integrate(self.target_model, qt, dqt)
            # (used before the next aba: no copies)
            a2, at2, sample = self._accelerations(q2, v2, qt2, vt2, tau, keep=False)
            dq, dqt, self.v, self.v_target = full_stage(v, a2, vt, at2, v2, vt2, dt)
            self.q = pin.integrate(self.model, q, dq)
            self.q_target = pin.integrate(self.target_model, qt, dqt)
        else:
            a1, at1, sample = self._accelerations(q, v, qt, vt, tau)
            v2, vt2 = v + 0.5 * dt * a1, vt + 0.5 * dt * at1
            q2, qt2 = self._advance(q, qt, v, vt, 0.5 * dt)
            a2, at2, _ = self._accelerations(q2, v2, qt2, vt2, tau)
            v3, vt3 = v + 0.5 * dt * a2, vt + 0.5 * dt * at2
            q3, qt3 = self._advance(q, qt, v2, vt2, 0.5 * dt)
            a3, at3, _ = self._accelerations(q3, v3, qt3, vt3, tau)
            v4, vt4 = v + dt * a3, vt + dt * at3
            q4, qt4 = self._advance(q, qt, v3, vt3, dt)
            a4, at4, _ = self._accelerations(q4, v4, qt4, vt4, tau)
            dq = (v + 2 * v2 + 2 * v3 + v4) / 6.0
            dqt = (vt + 2 * vt2 + 2 * vt3 + vt4) / 6.0
            self.q, self.q_target = self._advance(q, qt, dq, dqt, dt)
            self.v = v + dt * (a1 + 2 * a2 + 2 * a3 + a4) / 6.0
            self.v_target = vt + dt * (at1 + 2 * at2 + 2 * at3 + at4) / 6.0
        self.time += dt
        return sample

    def evaluate_contact(self) -> ContactSample:
        """Contact at the current state, without stepping (for diagnostics at a period end)."""
        self._broadphase()
        return self._contact(self.q, self.v, self.q_target, self.v_target)

    def advance(self, tau: np.ndarray, dt: float, substeps: int,
                capture=()) -> list[ContactSample]:
        """Integrate one control period: broadphase once, then `substeps` physics steps;
        the state after each physics step numbered in `capture` (from 1) is kept in
        `captured` (sensors that sample inside the period)."""
        self._broadphase()
        self.captured = {}
        if not capture:
            return [self.step(tau, dt) for _ in range(substeps)]
        out = []
        for j in range(1, substeps + 1):
            out.append(self.step(tau, dt))
            if j in capture:
                self.captured[j] = (self.q, self.v, self.q_target, self.v_target)
        return out

"""Turns a commanded end-effector twist into the pose target of differential IK."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Context, LeafSystem

from drake_sa.robot.hull import Hull, lift_above, limit_descent, lowest_point_height, support_point

#: A link near the table may come down on it no faster than an exponential approach with this
#: time constant [s]: at 2 cm, 0.2 m/s (the joystick's full speed), and slower as it gets closer.
#: Our choice: short enough not to slow a reach that passes well above, 4 control ticks.
DESCENT_TIME_CONSTANT = 0.1
#: Damping of the pseudo-inverse that maps the twist to joint velocities [rad] (it only
#: matters within a singularity, where the arm cannot follow the twist anyway).
PINV_DAMPING = 0.01


@dataclasses.dataclass(frozen=True)
class ProtectionZone:
    """What keeps the arm above the table: the hand's shapes (in E), the other links' shapes
    (each in its body's frame, by body name) and the lowest height they may reach (in A)."""

    hand: Hull
    links: dict[str, Hull]
    z_min: float


class TwistToPoseTarget(LeafSystem):
    """Integrates the commanded twist one step ahead of the commanded configuration.

    The target is ``X_AE(q_commanded)`` advanced by ``V_AE_command`` over one differential-IK
    step. Anchoring it to the commanded configuration, not to an integrated pose, means a twist
    the arm cannot follow (a joint limit, a singularity) never winds up into a target that
    runs away, and a zero twist holds the arm exactly where it was commanded.

    With a :class:`ProtectionZone` the target keeps the arm above the table (see
    :mod:`drake_sa.robot.hull`): the twist loses what would bring a link (the upper arm, the
    elbow, the wrist) down on it faster than :data:`DESCENT_TIME_CONSTANT` allows, through the
    arm's Jacobians at the commanded configuration, and the target is raised until no part of
    the hand is below the zone's height. A twist into the table slides the arm along above it.

    .. pydrake_system::

        name: TwistToPoseTarget
        input_ports:
        - V_AE_command
        - q_commanded
        output_ports:
        - X_AE_desired

    ``V_AE_command`` is [ω, v] of frame E in frame A (the robot base), about E's origin;
    ``q_commanded`` is the differential-IK integrator's ``joint_positions`` output.
    """

    def __init__(self, plant: MultibodyPlant, frame_A_name: str, frame_E_name: str,
                 time_step: float, zone: ProtectionZone | None = None, arm_joints: int = 7,
                 centering: tuple[np.ndarray, np.ndarray] | None = None):
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._frame_A = (plant.world_frame() if frame_A_name == "world"
                         else plant.GetFrameByName(frame_A_name))
        self._frame_E = plant.GetFrameByName(frame_E_name)
        self._time_step = time_step
        self._zone = zone
        self._links = ([] if zone is None else
                       [(plant.GetBodyByName(name).body_frame(), hull)
                        for name, hull in zone.links.items()])
        self._arm_joints = arm_joints
        # Differential IK's pull toward its nominal posture in the arm's null space (nominal
        # positions, per-joint gains): it moves the elbow whatever the twist.
        self._centering = centering
        self._V_AE_command_input = self.DeclareVectorInputPort("V_AE_command", 6)
        self._q_commanded_input = self.DeclareVectorInputPort("q_commanded", plant.num_positions())
        self.DeclareAbstractOutputPort(
            "X_AE_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc_target)

    def _descent_bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, 6) the map from the twist to each protected link's lowest point's vertical
        velocity under differential IK's answer (the damped pseudo-inverse of E's Jacobian
        applied to the twist, plus its null-space pull toward the nominal posture), and (K,)
        the least each may be: an exponential approach to the zone's height."""
        plant, context, A, n = self._plant, self._plant_context, self._frame_A, self._arm_joints
        J_E = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, self._frame_E,
                                                np.zeros(3), A, A)[:, :n]
        J_pinv = J_E.T @ np.linalg.inv(J_E @ J_E.T + PINV_DAMPING ** 2 * np.eye(6))
        v_null = np.zeros(n)
        if self._centering is not None:
            q_nominal, gains = self._centering
            v_null = (np.eye(n) - J_pinv @ J_E) @ (gains[:n] * (q_nominal[:n] - q[:n]))
        rows, lower = [], []
        for frame_L, hull in self._links:
            X_AL = plant.CalcRelativeTransform(context, A, frame_L)
            R_AL = X_AL.rotation().matrix()
            p_LP = support_point(hull, -R_AL[2, :])
            J_P = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV,
                                                          frame_L, p_LP, A, A)[2, :n]
            gap = float(lowest_point_height(hull, R_AL, X_AL.translation())) - self._zone.z_min
            rows.append(J_P @ J_pinv)
            lower.append(-gap / DESCENT_TIME_CONSTANT - J_P @ v_null)
        return np.array(rows).reshape(-1, 6), np.array(lower)

    def _calc_target(self, context: Context, output: AbstractValue) -> None:
        V = self._V_AE_command_input.Eval(context)
        q = self._q_commanded_input.Eval(context)
        self._plant.SetPositions(self._plant_context, q)
        X_AE = self._plant.CalcRelativeTransform(self._plant_context, self._frame_A, self._frame_E)
        if self._links:
            V = limit_descent(V, *self._descent_bounds(q))
        w_dt, v_dt = V[:3] * self._time_step, V[3:] * self._time_step
        angle = np.linalg.norm(w_dt)
        R_step = (RotationMatrix(AngleAxis(angle, w_dt / angle)) if angle > 1e-12
                  else RotationMatrix())
        R_AE = (R_step @ X_AE.rotation()).matrix()
        p_AE = X_AE.translation() + v_dt
        if self._zone is not None:
            p_AE = lift_above(self._zone.hand, R_AE, p_AE, self._zone.z_min)
        output.set_value(RigidTransform(RotationMatrix(R_AE), p_AE))

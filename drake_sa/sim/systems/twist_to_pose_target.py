"""Turns a commanded end-effector twist into the pose target of differential IK."""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, LeafSystem

from drake_sa.sim.hand_hull import HandHull, lift_above


class TwistToPoseTarget(LeafSystem):
    """Integrates the commanded twist one step ahead of the commanded configuration.

    The target is ``X_AE(q_commanded)`` advanced by ``V_AE_command`` over one differential-IK
    step. Anchoring it to the commanded configuration, not to an integrated pose, means a twist
    the arm cannot follow (a joint limit, a singularity) never winds up into a target that
    runs away, and a zero twist holds the arm exactly where it was commanded.

    With a ``floor`` (the hand's collision shapes in E, and a height in A) the target is then
    raised just enough that no part of the hand is below that height: a protection zone over
    the table, so a twist into the table slides the hand along above it instead of pressing
    it in (see :mod:`drake_sa.sim.hand_hull`).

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
                 time_step: float, floor: tuple[HandHull, float] | None = None):
        super().__init__()
        self._floor = floor
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._frame_A = (plant.world_frame() if frame_A_name == "world"
                         else plant.GetFrameByName(frame_A_name))
        self._frame_E = plant.GetFrameByName(frame_E_name)
        self._time_step = time_step
        self._V_AE_command_input = self.DeclareVectorInputPort("V_AE_command", 6)
        self._q_commanded_input = self.DeclareVectorInputPort("q_commanded", plant.num_positions())
        self.DeclareAbstractOutputPort(
            "X_AE_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc_target)

    def _calc_target(self, context: Context, output: AbstractValue) -> None:
        V = self._V_AE_command_input.Eval(context)
        q = self._q_commanded_input.Eval(context)
        self._plant.SetPositions(self._plant_context, q)
        X_AE = self._plant.CalcRelativeTransform(self._plant_context, self._frame_A, self._frame_E)
        w_dt, v_dt = V[:3] * self._time_step, V[3:] * self._time_step
        angle = np.linalg.norm(w_dt)
        R_step = (RotationMatrix(AngleAxis(angle, w_dt / angle)) if angle > 1e-12
                  else RotationMatrix())
        R_AE = (R_step @ X_AE.rotation()).matrix()
        p_AE = X_AE.translation() + v_dt
        if self._floor is not None:
            p_AE = lift_above(self._floor[0], R_AE, p_AE, self._floor[1])
        output.set_value(RigidTransform(RotationMatrix(R_AE), p_AE))

"""How likely it is that the user is looking at the gripper, frame by frame."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from drake_sa.gaze.fiducials import project_points
from drake_sa.gaze.likelihood import gripper_gaze_weight


class GripperGazeWeight(LeafSystem):
    """The gripper's image position (the hand seen by the world camera) against the gaze point.

    .. pydrake_system::

        name: GripperGazeWeight
        input_ports:
        - gaze_point
        - X_WC
        - X_WE
        output_ports:
        - robot_weight

    ``gaze_point`` is [x_px, y_px, confidence, t]; ``X_WC`` the world camera's pose (the
    localiser's estimate); ``X_WE`` the hand's. ``robot_weight`` is
    :func:`drake_sa.gaze.likelihood.gripper_gaze_weight` with ``radius_px``.
    """

    def __init__(self, K: np.ndarray, radius_px: float):
        super().__init__()
        self._K, self._radius_px = np.asarray(K, dtype=float), radius_px
        self._gaze_point_input = self.DeclareVectorInputPort("gaze_point", 4)
        self._X_WC_input = self.DeclareAbstractInputPort(
            "X_WC", AbstractValue.Make(RigidTransform()))
        self._X_WE_input = self.DeclareAbstractInputPort(
            "X_WE", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorOutputPort("robot_weight", 1, self._calc_weight)

    def _calc_weight(self, context: Context, output: BasicVector) -> None:
        X_WC = self._X_WC_input.Eval(context).GetAsMatrix4()
        p_WE = self._X_WE_input.Eval(context).translation()
        gripper_px = project_points(X_WC, self._K, p_WE[None])[0]
        output.SetAtIndex(0, gripper_gaze_weight(self._gaze_point_input.Eval(context),
                                                 gripper_px, self._radius_px))

"""Picks the end-effector pose out of the plant's body poses."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.tree import Body
from pydrake.systems.framework import BasicVector, Context, LeafSystem


class EndEffectorPose(LeafSystem):
    """The pose of one body in the world, as a RigidTransform and as a vector.

    .. pydrake_system::

        name: EndEffectorPose
        input_ports:
        - body_poses
        output_ports:
        - X_WE
        - pose

    ``body_poses`` is the plant's output of that name; ``pose`` is [x, y, z, qw, qx, qy, qz],
    the form that goes into logs and traces.
    """

    def __init__(self, body: Body):
        super().__init__()
        self._body_index = int(body.index())
        self._body_poses_input = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort(
            "X_WE", lambda: AbstractValue.Make(RigidTransform()), self._calc_transform)
        self.DeclareVectorOutputPort("pose", 7, self._calc_vector)

    def _pose(self, context: Context) -> RigidTransform:
        return self._body_poses_input.Eval(context)[self._body_index]

    def _calc_transform(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._pose(context))

    def _calc_vector(self, context: Context, output: BasicVector) -> None:
        X_WE = self._pose(context)
        output.SetFromVector(np.concatenate([X_WE.translation(),
                                             X_WE.rotation().ToQuaternion().wxyz()]))

"""Which grasp targets the arm can reach: inverse kinematics on the arm-only plant."""

from __future__ import annotations

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve

#: A target counts as reachable when IK meets it this closely (well inside the success
#: tolerance of 1 cm and π/48, so a reachable target can really be reached).
POSITION_TOLERANCE = 0.002
ANGLE_TOLERANCE = np.radians(1.0)
#: Joint limits are kept this far away [rad], so a reaching motion is not pinned on a limit.
LIMIT_MARGIN = np.radians(3.0)


def solve_target_ik(plant: MultibodyPlant, ee_frame: str, q_seed: np.ndarray,
                    p_WT: np.ndarray, R_WT: np.ndarray) -> np.ndarray | None:
    """Joint positions that put the end effector at one target pose, or None."""
    ik = InverseKinematics(plant, with_joint_limits=False)
    q = ik.q()
    lower = plant.GetPositionLowerLimits() + LIMIT_MARGIN
    upper = plant.GetPositionUpperLimits() - LIMIT_MARGIN
    ik.prog().AddBoundingBoxConstraint(lower, upper, q)
    frame_E = plant.GetFrameByName(ee_frame)
    # A box inscribed in the ball of radius POSITION_TOLERANCE: the solution lands on the box's
    # boundary (the cost pulls it toward q_seed), so a ±POSITION_TOLERANCE box would leave
    # errors up to √3·POSITION_TOLERANCE.
    half_width = POSITION_TOLERANCE / np.sqrt(3.0)
    ik.AddPositionConstraint(frame_E, np.zeros(3), plant.world_frame(),
                             p_WT - half_width, p_WT + half_width)
    ik.AddOrientationConstraint(frame_E, RotationMatrix(), plant.world_frame(),
                                RotationMatrix(R_WT), ANGLE_TOLERANCE)
    ik.prog().AddQuadraticErrorCost(np.eye(len(q_seed)), q_seed, q)
    ik.prog().SetInitialGuess(q, np.clip(q_seed, lower, upper))
    result = Solve(ik.prog())
    return result.GetSolution(q) if result.is_success() else None


def reachable_targets(plant: MultibodyPlant, ee_frame: str, q_seed: np.ndarray,
                      p_WT: np.ndarray, R_WT: np.ndarray) -> np.ndarray:
    """A (T,) bool mask of the targets for which IK from ``q_seed`` succeeds."""
    return np.array([solve_target_ik(plant, ee_frame, q_seed, p, R) is not None
                     for p, R in zip(p_WT, R_WT)], dtype=bool)

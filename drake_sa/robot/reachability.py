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


#: Answers of :func:`reachable_targets` by (arm key, frame, seed, target): a study builds each
#: scene once per user and condition, and the IK of its targets was a third of a trial's build.
_REACHABLE: dict[tuple, bool] = {}
#: Past this many answers the memo starts again (about 1 kB each).
_MAX_REMEMBERED = 100_000


def reachable_targets(plant: MultibodyPlant, ee_frame: str, q_seed: np.ndarray,
                      p_WT: np.ndarray, R_WT: np.ndarray, arm_key: tuple | None = None
                      ) -> np.ndarray:
    """A (T,) bool mask of the targets for which IK from ``q_seed`` succeeds.

    With ``arm_key``, something that identifies ``plant``'s kinematics and joint limits (its
    model file and where it is welded), each answer is remembered for this process, so the
    same arm asked about the same target again answers at once (IK is deterministic).
    """
    def reachable(p: np.ndarray, R: np.ndarray) -> bool:
        if arm_key is None:
            return solve_target_ik(plant, ee_frame, q_seed, p, R) is not None
        key = (arm_key, ee_frame, np.asarray(q_seed, float).tobytes(),
               np.asarray(p, float).tobytes(), np.asarray(R, float).tobytes())
        if key not in _REACHABLE:
            if len(_REACHABLE) >= _MAX_REMEMBERED:
                _REACHABLE.clear()
            _REACHABLE[key] = solve_target_ik(plant, ee_frame, q_seed, p, R) is not None
        return _REACHABLE[key]

    return np.array([reachable(p, R) for p, R in zip(p_WT, R_WT)], dtype=bool)

"""Where a hand heads for its goal: the best grasp target, the line-up, the proportional law (numpy).

Shared by the robot's oracle (:class:`~drake_sa.autonomy.systems.assistance_controller.
AssistanceController`) and the simulated user (:mod:`drake_sa.humans.joystick_user`), who both
steer toward a goal's best grasp target, the one with the smallest Huber cost-to-go, lining up
in front of it before moving in.
"""

from __future__ import annotations

import numpy as np

from drake_sa.autonomy.grasps import PRE_GRASP_STANDOFF, pre_grasp_positions
from drake_sa.autonomy.huber import REFERENCE_PARAMS, HuberParams, huber_value_to_targets
from drake_sa.common.rotations import axis_angle


def best_target(p: np.ndarray, R: np.ndarray, p_WT: np.ndarray, R_WT: np.ndarray,
                params: HuberParams = REFERENCE_PARAMS) -> int:
    """Index of the target with the smallest cost-to-go V(x)."""
    return int(np.argmin(huber_value_to_targets(p, R, p_WT, R_WT, params)))


#: The final approach starts once the hand is this close to the approach line and this well
#: turned [m, rad] (our choice).
APPROACH_LATERAL_TOLERANCE = 0.015
APPROACH_ANGLE_TOLERANCE = 0.2
#: How far past the target along its approach axis the hand may be and still move in [m]: a
#: hand that overshoots by a reaction time's travel comes straight back rather than retreating
#: to the pre-grasp: a person whose hand stops 1 cm low at a jar's rim does not lift it the
#: standoff's 8 cm and come down again. Our choice: the lateral tolerance.
APPROACH_OVERSHOOT_TOLERANCE = APPROACH_LATERAL_TOLERANCE


def approach_aim(p: np.ndarray, R: np.ndarray, p_T: np.ndarray, R_T: np.ndarray,
                 standoff: float = PRE_GRASP_STANDOFF,
                 lateral_tolerance: float = APPROACH_LATERAL_TOLERANCE,
                 angle_tolerance: float = APPROACH_ANGLE_TOLERANCE) -> np.ndarray:
    """Where the hand heads for: the pre-grasp point, or the grasp once lined up behind it.

    The pre-grasp is ``standoff`` back from the target along its approach axis (see
    :func:`drake_sa.autonomy.grasps.pre_grasp_positions`). Heading straight for the grasp from anywhere
    would sweep the fingers through the object; people line up first. The hand heads for the
    grasp itself when it is on the approach axis (within ``lateral_tolerance``), behind the
    target or at most :data:`APPROACH_OVERSHOOT_TOLERANCE` past it, and turned within
    ``angle_tolerance``.
    """
    z_T = R_T[:, 2]
    offset = p - p_T
    along = offset @ z_T
    lateral = np.linalg.norm(offset - along * z_T)
    lined_up = (along <= APPROACH_OVERSHOOT_TOLERANCE and lateral <= lateral_tolerance
                and axis_angle(R_T @ R.T)[1] <= angle_tolerance)
    return p_T if lined_up else pre_grasp_positions(p_T, R_T, standoff)


def desired_deflection(p: np.ndarray, R: np.ndarray, p_T: np.ndarray, R_T: np.ndarray,
                       linear_gain: float, angular_gain: float) -> np.ndarray:
    """The scripted law before saturation: [angular_gain·θ·n, linear_gain·(p_T − p)]."""
    axis, angle = axis_angle(R_T @ R.T)
    return np.concatenate([angular_gain * angle * axis, linear_gain * (p_T - p)])

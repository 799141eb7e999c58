"""The arm: its typed config (a scenario's ``robot:`` block): which model instance, its frames,
its servo gains, and how the joints are kept within their limits and above the table.
"""

# No `from __future__ import annotations` here: Drake's YAML loader reads the field types.
import dataclasses
import typing


@dataclasses.dataclass
class RobotConfig:
    """The arm: which model instance, its end-effector frame and its joint servo gains."""

    #: The arm's model instance (as named in the directives), the frame welded to the world, and
    #: the end-effector frame the hand is commanded and judged by.
    model_instance: str = "jaco"
    base_frame: str = "j2s7s300_link_base"
    ee_frame: str = "j2s7s300_end_effector"
    #: Actuator PD gains, one per actuator (7 arm joints, then the 3 fingers) [N·m/rad, N·m·s/rad].
    kp: typing.List[float] = dataclasses.field(
        default_factory=lambda: [400.0, 800.0, 400.0, 400.0, 100.0, 100.0, 100.0, 5.0, 5.0, 5.0])
    kd: typing.List[float] = dataclasses.field(
        default_factory=lambda: [40.0, 80.0, 40.0, 40.0, 10.0, 10.0, 10.0, 0.2, 0.2, 0.2])
    #: Differential IK keeps joint speeds within this fraction of their limits (the reference's).
    velocity_limit_fraction: float = 0.95
    #: When a joint lags its command by more than this [rad] (the arm is held back by contact),
    #: differential IK starts again from the measured configuration. Our choice: twice the
    #: largest following error of unobstructed reaches (0.05 rad on the default scene).
    max_following_error: float = 0.1
    #: The arm's collision geometry is kept this far above the table top [m] (a protection
    #: zone, as the JACO's firmware offers for its hand): the commanded end-effector pose is
    #: lifted where the hand would reach lower, the commanded twist loses what would bring the
    #: elbow or wrist down on the table, and grasps that would put the open fingers into it are
    #: raised. Our choice: 5 mm, so the fingers still reach 7 mm down the side of a 12 mm phone
    #: from above. null: no protection zone (the arm can be pressed into the table).
    table_clearance: typing.Optional[float] = 0.005
    #: While the arm is in contact (an object or the table pushes a joint, through the servo's
    #: damping, at more than 5% of its speed limit, and for 0.5 s after) its joints move at most
    #: at this fraction of their speed limits, as a collaborative arm slows down on a contact.
    #: Our choice, from the margin contact needs: a fingertip sliding on an object (stick-slip,
    #: 25–70 N from one 2 ms step to the next) took joints up to 0.18 of their limit past the
    #: 0.95 they were driven at, and a finger held on the cup pushed the wrist by 0.3–0.5 of its
    #: limit (at 0.75 it still reached 1.005×). null: no slowing down in contact.
    contact_speed_fraction: typing.Optional[float] = 0.5

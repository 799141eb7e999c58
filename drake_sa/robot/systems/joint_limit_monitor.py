"""The safety monitor: the arm's measured joint speeds and positions against its limits, every
control tick; past a tolerance it stops the arm."""

from __future__ import annotations

import logging

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

_log = logging.getLogger(__name__)

#: The monitor stops the arm when a joint's measured speed exceeds its limit by this factor.
#: Our choice, from the measurements in :class:`JointLimitMonitor`'s docstring: above what
#: contact alone did to the fixed servo in our runs, far below the faults it exists for.
STOP_SPEED_RATIO = 1.5


def speed_ratios(v: np.ndarray, v_max: np.ndarray) -> np.ndarray:
    """Each joint's measured speed as a multiple of its limit (NaN counts as infinitely fast)."""
    ratio = np.abs(np.asarray(v, float)) / v_max
    return np.where(np.isnan(ratio), np.inf, ratio)


def outside_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Per joint, whether it is not strictly inside its position limits (NaN counts)."""
    q = np.asarray(q, float)
    return ~((q > lower) & (q < upper))


class JointLimitMonitor(LeafSystem):
    """Measures the arm against its joint limits every control period, and stops it on a breach.

    At every tick (from t = 0) it takes the measured state and counts, per joint, the ticks at
    which the speed |v| exceeds the limit (:func:`speed_ratios`) and those at which the position
    is not strictly inside its limits (:func:`outside_limits`), and keeps each joint's largest
    speed ratio. It reads the plant's velocities, not differences of positions between ticks:
    the plant's 2 ms steps do not divide the 25 ms tick, so such a difference spans 24 or 26 ms
    and reads up to 4% off. A speed over ``stop_ratio`` times a limit is a breach: from that
    tick on the monitor passes a zero twist on (``V_WE_safe``) and sets ``stopped``, on which
    the servo's reference (:class:`~drake_sa.robot.systems.servo_reference.ServoReference`)
    brings the arm to rest from where it is measured and holds it there; one warning says
    when, which joint and how fast.

    The tolerance (:data:`STOP_SPEED_RATIO`, 1.5× the limit, as measured at the control rate):
    the servo is never asked for more than the limits, but contact can still drive a joint past
    them for a few milliseconds, which no command causes and a stop would not undo: the wrist
    pressed against the jar on the dense table reached 1.19×, random use striking the objects
    1.12×, and with the servo's inverse-dynamics feed-forward (nothing past 0.945× away from
    contact) the wrist's fingers dragged along the table 1.36× (joint 5, 300 s of soak). Faults of the command chain are far above it (the re-seed's velocity spikes this
    monitor was written against: 3 to 5× on the dense table and in long trials, 4.3× with the
    hand pushed along the table). A hand pressed onto the table edge until its fingers slip
    (hundreds of newtons) can also pass it, 1.53×: then it stops the arm. Every tick over
    1.0× is counted all the same (``speed_violations``).

    .. pydrake_system::

        name: JointLimitMonitor
        input_ports:
        - robot_state
        - V_WE_command
        output_ports:
        - V_WE_safe
        - stopped
        - speed_violations
        - max_speed_ratio
        - position_violations
        - stop_time

    ``robot_state`` is the robot's measured [q, v] (2N, its first n joints monitored);
    ``V_WE_command`` and ``V_WE_safe`` twists [ω, v] (6); ``stopped`` (1) is 0 or 1;
    ``speed_violations``, ``max_speed_ratio`` and ``position_violations`` have one entry per
    monitored joint; ``stop_time`` (1) is the time of the breach [s], NaN without one.
    """

    def __init__(self, period: float, v_max: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 num_robot_positions: int, stop_ratio: float = STOP_SPEED_RATIO,
                 joint_names: list[str] | None = None):
        """
        Args:
            period: the control period [s], at which it measures.
            v_max: (n,) the monitored joints' speed limits [rad/s].
            lower, upper: (n,) their position limits [rad] (±inf for continuous joints).
            num_robot_positions: N, the robot state's positions (≥ n; the first n monitored).
            stop_ratio: the speed, as a multiple of the limits, past which it stops the arm.
            joint_names: (n,) for the warning; "joint 1".. by default.
        """
        super().__init__()
        self._v_max = np.asarray(v_max, float)
        self._lower, self._upper = np.asarray(lower, float), np.asarray(upper, float)
        self._n, self._period, self._N = self._v_max.size, float(period), int(num_robot_positions)
        if not (np.all(self._v_max > 0) and self._lower.size == self._upper.size == self._n
                and self._N >= self._n and stop_ratio >= 1.0):
            raise ValueError("JointLimitMonitor: need positive v_max and limits for each joint, "
                             "and stop_ratio >= 1")
        self._stop_ratio = float(stop_ratio)
        self._names = joint_names or [f"joint {i + 1}" for i in range(self._n)]
        self._state_input = self.DeclareVectorInputPort("robot_state", 2 * self._N)
        self._command_input = self.DeclareVectorInputPort("V_WE_command", 6)
        n = self._n
        self._stopped = self.DeclareDiscreteState(1)
        self._speed_violations = self.DeclareDiscreteState(n)
        self._max_ratio = self.DeclareDiscreteState(n)
        self._position_violations = self.DeclareDiscreteState(n)
        self._stop_time = self.DeclareDiscreteState(np.array([np.nan]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareVectorOutputPort("V_WE_safe", 6, self._calc_safe,
                                     prerequisites_of_calc={self.xd_ticket(),
                                                            self._command_input.ticket()})
        self.DeclareStateOutputPort("stopped", self._stopped)
        self.DeclareStateOutputPort("speed_violations", self._speed_violations)
        self.DeclareStateOutputPort("max_speed_ratio", self._max_ratio)
        self.DeclareStateOutputPort("position_violations", self._position_violations)
        self.DeclareStateOutputPort("stop_time", self._stop_time)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        x = self._state_input.Eval(context)
        q, v = x[:self._n], x[self._N:self._N + self._n]
        ratio = speed_ratios(v, self._v_max)

        def value(index) -> np.ndarray:
            return context.get_discrete_state(index).value()

        state.set_value(self._speed_violations, value(self._speed_violations) + (ratio > 1.0))
        state.set_value(self._max_ratio, np.maximum(value(self._max_ratio), ratio))
        state.set_value(self._position_violations, value(self._position_violations)
                        + outside_limits(q, self._lower, self._upper))
        if value(self._stopped)[0] < 0.5 and np.max(ratio) > self._stop_ratio:
            joint = int(np.argmax(ratio))
            t = context.get_time()
            state.set_value(self._stopped, [1.0])
            state.set_value(self._stop_time, [t])
            _log.warning("safety stop at t = %.3f s: %s at %.2f× its speed limit (the stop "
                         "tolerance is %.2f×); the arm is brought to rest and held for the rest "
                         "of the trial", t, self._names[joint], ratio[joint], self._stop_ratio)

    def _calc_safe(self, context: Context, output: BasicVector) -> None:
        if context.get_discrete_state(self._stopped).value()[0] > 0.5:
            output.SetZero()
        else:
            output.SetFromVector(self._command_input.Eval(context))

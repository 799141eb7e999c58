"""The servo's desired state: differential IK's configurations as a trajectory the JACO's joints
can follow, within their speed and acceleration limits."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    LeafSystem,
    ValueProducer,
)

#: The reference accelerates each joint at most at this many times its speed limit per second:
#: from rest to full speed in 0.1 s (6.3 rad/s² for the JACO's large joints, 8.4 for the wrist).
#: Our choice: with none, a change of differential IK's joint velocities from one tick to the
#: next (every tick, with a random user) stops or starts a large joint within a few ms, and the
#: reaction whips the wrist past its limit. Over the same 20 s of random use, measured every
#: 2 ms away from contact: 1.32× without a limit, 1.06× at 20/s, 1.002× at 10/s.
ACCELERATION_PER_SPEED_LIMIT = 10.0
#: The reference closes its lag on differential IK's configuration at this rate [1/s]: after a
#: velocity it could not take at once, it catches up with a 0.1 s time constant. Our choice.
CATCH_UP_GAIN = 10.0
#: The arm is in contact when an external torque on a joint the reference moves would, through
#: the servo's damping, move it at more than this fraction of its speed limit (|τ_ext|/kd), and
#: it counts as in contact for :data:`CONTACT_HOLD_S` after the last step it was.
CONTACT_PUSH_FRACTION = 0.05
CONTACT_HOLD_S = 0.5


def reference_velocity(q0: np.ndarray, v0: np.ndarray, u: np.ndarray, w: np.ndarray,
                       period: float, v_max: np.ndarray, a_max: np.ndarray,
                       lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The reference's velocity at the end of the period that starts at [q0, v0].

    It aims at differential IK's velocity ``w`` plus :data:`CATCH_UP_GAIN` times the distance
    by which it would miss differential IK's next configuration ``u``; within ±``v_max``; slow
    enough to stop at ``a_max`` before the position limits; reached from ``v0`` at ``a_max``.
    """
    target = w + CATCH_UP_GAIN * (u - (q0 + v0 * period))
    # Where it can still stop before a limit, braking at a_max from the end of this period.
    q1 = q0 + v0 * period
    brake_up = np.sqrt(2.0 * a_max * np.maximum(upper - q1, 0.0))
    brake_down = np.sqrt(2.0 * a_max * np.maximum(q1 - lower, 0.0))
    target = np.clip(target, np.maximum(-v_max, -brake_down), np.minimum(v_max, brake_up))
    return np.clip(target, v0 - a_max * period, v0 + a_max * period)


def ramp_acceleration(v0: np.ndarray, v1: np.ndarray, period: float) -> np.ndarray:
    """The constant acceleration of a period over which the velocity ramps from ``v0`` to
    ``v1``."""
    return (np.asarray(v1, float) - v0) / period


def ramp_at(q0: np.ndarray, v0: np.ndarray, v1: np.ndarray, fraction: float, period: float
            ) -> np.ndarray:
    """The desired state [q, v] a ``fraction`` (clipped to [0, 1]) into a period over which the
    velocity ramps linearly from ``v0`` to ``v1``."""
    tau = min(max(float(fraction), 0.0), 1.0) * period
    a = ramp_acceleration(v0, v1, period)
    return np.concatenate([q0 + v0 * tau + 0.5 * a * tau ** 2, v0 + a * tau])


def stopping_point(q: np.ndarray, v: np.ndarray, a_max: np.ndarray) -> np.ndarray:
    """Where a joint at ``q`` moving at ``v`` comes to rest braking at ``a_max``."""
    return q + v * np.abs(v) / (2.0 * a_max)


def speed_limited(x_desired: np.ndarray, q: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                  v_max: np.ndarray) -> np.ndarray:
    """The desired state [q_d, v_d] the PD servo can be given so that it asks for no speed past
    ``v_max``.

    The servo's torque kp·(q_d − q) + kd·(v_d − v) drives the joint toward the speed
    v_d + (kp/kd)·(q_d − q) (with gravity compensated, inertia aside), so a desired velocity
    within the limits is not enough: a position error adds (kp/kd)·e, 10/s × e for the JACO's
    gains. v_d is clipped to ±v_max and q_d to the band around the measured ``q`` where that
    sum stays within ±v_max.
    """
    q = np.asarray(q, float)
    n = q.size
    v_d = np.clip(x_desired[n:], -v_max, v_max)
    tau = kd / kp
    q_d = np.clip(x_desired[:n], q + tau * (-v_max - v_d), q + tau * (v_max - v_d))
    return np.concatenate([q_d, v_d])


def servo_acceleration(acceleration: np.ndarray, x_desired: np.ndarray,
                       x_limited: np.ndarray) -> np.ndarray:
    """The acceleration to feed forward with the desired state the servo is given.

    Where :func:`speed_limited` clipped a joint's desired state (``x_desired`` to
    ``x_limited``), the servo drives that joint toward the bound, a constant speed, and not
    along the reference; its acceleration there is zero. Fed forward all the same, the
    reference's acceleration pushes the joint past the bound: the reference runs ahead of an
    arm held at the bound, and speeding up again it took joint 1 to 1.006× its limit (teleop,
    seed 5).
    """
    n = np.asarray(acceleration).size
    clipped = (x_limited[:n] != x_desired[:n]) | (x_limited[n:] != x_desired[n:])
    return np.where(clipped, 0.0, acceleration)


def pushed(external_torque: np.ndarray, kd: np.ndarray, v_max: np.ndarray,
           moved: np.ndarray) -> bool:
    """Whether an external torque pushes one of the ``moved`` joints hard enough to count as
    contact: |τ_ext|/kd, the speed it adds through the servo's damping, over
    :data:`CONTACT_PUSH_FRACTION` of the joint's limit."""
    push = np.abs(np.asarray(external_torque, float)) / (kd * v_max)
    return bool(np.any(moved & (push > CONTACT_PUSH_FRACTION)))


class ServoReference(LeafSystem):
    """The PD servo's desired state: differential IK's configurations followed within the
    joints' speed and acceleration limits, restarted with the guard, held on a stop.

    Differential IK gives a configuration every control period, a period ahead. Drake's
    StateInterpolatorWithDiscreteDerivative, which fed the servo before, holds it for the period
    with the velocity of the step before (the servo then overshoots when the arm turns) and
    differentiates the jump when the following-error guard moves the command back to the arm
    (a velocity spike of the jump over one period). This reference is a trajectory instead:
    over each period its velocity ramps linearly to the one :func:`reference_velocity` picks,
    at most ``v_ref`` (differential IK's own cap), accelerating at most at
    :data:`ACCELERATION_PER_SPEED_LIMIT` × ``v_max`` and braking before the position limits;
    when the guard re-seeds differential IK it starts again from the guard's restart
    configuration at the measured velocity. Last, :func:`speed_limited` clips it against the
    measured arm, so that the servo is never asked for more than ``v_ref`` either: the rest up
    to ``v_max`` (5% of the limits with differential IK's cap at 0.95) is headroom for what the
    arm does beyond the speed its PD drives toward. With the reference's acceleration fed
    forward (``desired_acceleration``, through the plant's inverse dynamics; none for a joint
    :func:`speed_limited` clips, :func:`servo_acceleration`), that excess was at
    most 1.0% of a limit away from contact over 40 s of the soak (seed 0; 0.6% on joints 1 to
    4). With gravity alone fed forward it was up to 10.3% (joint 1) and 11.5% (joints 4 and 5)
    over 300 s (seeds 0 and 1): the other joints' accelerations reach a joint through the
    inertia matrix, which the PD alone corrects only once the joint is off its speed (with the
    servo bounded at ``v_max``, joint 4 reached 1.046× and joint 1 1.002× of their limits with
    nothing touching the arm). Joints the reference holds still (a cap of 0, the fingers) keep
    ``v_max`` as the bound, so that the servo still holds them against a push. Contact is what
    the headroom does not cover: an object or the table pushing on the arm (its joint torques,
    ``external_torque``) gives the servo's damping way, and a fingertip sliding on an object
    took joints to 1.07× and 1.13× of their limits. So while the arm is in contact
    (:func:`pushed`, held :data:`CONTACT_HOLD_S`) the reference and the servo's bound come down
    to ``contact_speed_fraction`` of the limits, braking within the acceleration limits, as a
    collaborative arm slows down on a contact. Once ``stop`` is
    set it brings the arm to rest from its measured state, braking at that acceleration, and
    holds it there.

    .. pydrake_system::

        name: ServoReference
        input_ports:
        - q_commanded
        - use_robot_state
        - restart_state
        - robot_state
        - external_torque
        - stop
        output_ports:
        - desired_state
        - desired_acceleration

    ``q_commanded`` (n) is differential IK's ``joint_positions``; ``use_robot_state`` (bool) and
    ``restart_state`` (2n) are the FollowingErrorGuard's outputs of those names;
    ``robot_state`` (2n) the measured [q, v]; ``external_torque`` (n) the generalized forces of
    contact on the arm (what the JACO's joint torque sensors measure beyond the arm's own
    dynamics; the plant's, a step old); ``stop`` (1) stops the arm once > 0.5 (the
    JointLimitMonitor's ``stopped``); ``desired_state`` (2n) is the plant's desired state input;
    ``desired_acceleration`` (n) the reference's acceleration over the current period (zero
    for the joints whose desired state is clipped), for the servo's inverse-dynamics
    feed-forward.
    The reference's periods start every ``period`` from t = 0.
    """

    def __init__(self, period: float, v_max: np.ndarray, v_ref: np.ndarray, kp: np.ndarray,
                 kd: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 contact_speed_fraction: float | None = None,
                 contact_check_period: float | None = None):
        """
        Args:
            period: the control period [s].
            v_max: (n,) the joints' speed limits [rad/s].
            v_ref: (n,) the reference's own speed cap (differential IK's) [rad/s], <= v_max;
                the servo is never asked past it (:func:`speed_limited`) where it is > 0.
            kp, kd: (n,) the servo's PD gains.
            lower, upper: (n,) the position limits the reference keeps (differential IK's).
            contact_speed_fraction: in contact, the fraction of the limits the reference and
                the servo's bound come down to (``robot.contact_speed_fraction``); None: no
                slowing down in contact.
            contact_check_period: how often contact is looked for [s] (the plant's step;
                default: ``period``). A control period is too long: a fingertip that struck the
                table just after a tick pushed joint 4 to 1.024× before the next.
        """
        super().__init__()
        self._v_max, self._v_ref = np.asarray(v_max, float), np.asarray(v_ref, float)
        self._kp, self._kd = np.asarray(kp, float), np.asarray(kd, float)
        self._lower, self._upper = np.asarray(lower, float), np.asarray(upper, float)
        self._n, self._period = self._v_max.size, float(period)
        sizes = {a.size for a in (self._v_ref, self._kp, self._kd, self._lower, self._upper)}
        if not (sizes == {self._n} and np.all(self._kp > 0) and np.all(self._kd > 0)
                and np.all(self._v_max > 0) and np.all(self._v_ref <= self._v_max)
                and np.all(self._lower < self._upper)):
            raise ValueError("ServoReference: need positive v_max, kp and kd and limits, one per "
                             "joint, and v_ref <= v_max")
        self._a_max = ACCELERATION_PER_SPEED_LIMIT * self._v_max
        # The servo's bound: the reference's cap, or the limit for the joints held still.
        self._v_servo = np.where(self._v_ref > 0.0, self._v_ref, self._v_max)
        # The same two caps while the arm is in contact.
        slow = 1.0 if contact_speed_fraction is None else float(contact_speed_fraction)
        self._v_ref_contact = np.minimum(self._v_ref, slow * self._v_max)
        self._v_servo_contact = np.where(self._v_ref > 0.0, self._v_ref_contact, self._v_max)
        self._moved = self._v_ref > 0.0  # the joints whose pushes count as contact
        self._q_commanded = self.DeclareVectorInputPort("q_commanded", self._n)
        self._use_robot_state = self.DeclareAbstractInputPort("use_robot_state",
                                                              AbstractValue.Make(False))
        self._restart_state = self.DeclareVectorInputPort("restart_state", 2 * self._n)
        self._robot_state = self.DeclareVectorInputPort("robot_state", 2 * self._n)
        self._external_torque = self.DeclareVectorInputPort("external_torque", self._n)
        self._stop = self.DeclareVectorInputPort("stop", 1)
        # The start of the current period: the reference's q and v, differential IK's
        # configuration then (its next minus this, over the period, is its velocity), the time;
        # once stopped, 1 and where it comes to rest.
        n = self._n
        self._slices = dict(q=slice(0, n), v=slice(n, 2 * n), u=slice(2 * n, 3 * n),
                            t=3 * n, stopped=3 * n + 1, rest=slice(3 * n + 2, 4 * n + 2))
        self._start = self.DeclareDiscreteState(4 * n + 2)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        # Until when the arm counts as in contact, looked at every plant step.
        self._contact_until = self.DeclareDiscreteState([-np.inf])
        self.DeclarePeriodicDiscreteUpdateEvent(
            self._period if contact_check_period is None else float(contact_check_period), 0.0,
            self._check_contact)
        # Both outputs read the reference at the same instant: computed once per context.
        self._now = self.DeclareCacheEntry(
            description="reference now", value_producer=ValueProducer(
                allocate=AbstractValue.Make(object()).Clone, calc=self._calc_reference_now),
            prerequisites_of_calc={self.all_sources_ticket()})
        self.DeclareVectorOutputPort("desired_state", 2 * n, self._calc_desired_state)
        self.DeclareVectorOutputPort("desired_acceleration", n, self._calc_desired_acceleration)

    def set_initial_position(self, context: Context, q: np.ndarray) -> None:
        """Starts the reference at rest at ``q``."""
        n = self._n
        context.SetDiscreteState(self._start, np.concatenate(
            [q, np.zeros(n), q, [context.get_time(), 0.0], q]))
        context.SetDiscreteState(self._contact_until, [-np.inf])

    def _read(self, context: Context) -> dict:
        x = context.get_discrete_state(self._start).value()
        return {key: x[index] for key, index in self._slices.items()}

    def _caps(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """The speed caps now: the reference's own and the servo's (slower in contact). A change
        within a period changes the velocity the period ramps to, so the reference's velocity
        steps, by at most twice a period's acceleration (from speeding up to braking)."""
        if context.get_discrete_state(self._contact_until).GetAtIndex(0) > context.get_time():
            return self._v_ref_contact, self._v_servo_contact
        return self._v_ref, self._v_servo

    def _check_contact(self, context: Context, state: DiscreteValues) -> None:
        if pushed(self._external_torque.Eval(context), self._kd, self._v_max, self._moved):
            state.set_value(self._contact_until, [context.get_time() + CONTACT_HOLD_S])

    def _end_velocity(self, context: Context, start: dict, u: np.ndarray) -> np.ndarray:
        """The velocity at the end of the period: toward differential IK's next configuration
        ``u``, or once stopped toward where it comes to rest."""
        if start["stopped"] > 0.5:
            u, w = start["rest"], np.zeros(self._n)
        else:
            w = (u - start["u"]) / self._period
        return reference_velocity(start["q"], start["v"], u, w, self._period,
                                  self._caps(context)[0], self._a_max, self._lower,
                                  self._upper)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        start = self._read(context)
        u = self._q_commanded.Eval(context)  # the configuration this period aimed at
        stopped, rest = start["stopped"], start["rest"]
        v_cap = self._caps(context)[0]
        if stopped < 0.5 and self._stop.Eval(context)[0] > 0.5:
            x = self._robot_state.Eval(context)
            q1 = np.clip(x[:self._n], self._lower, self._upper)
            v1 = np.clip(x[self._n:], -v_cap, v_cap)
            stopped, rest = 1.0, np.clip(stopping_point(q1, v1, self._a_max), self._lower,
                                         self._upper)
        elif stopped < 0.5 and self._use_robot_state.Eval(context):
            # Differential IK integrates from the guard's restart configuration from now on.
            q1 = self._restart_state.Eval(context)[:self._n]
            v1 = np.clip(self._robot_state.Eval(context)[self._n:], -v_cap, v_cap)
            u = q1
        else:
            v1 = self._end_velocity(context, start, u)
            q1 = np.clip(ramp_at(start["q"], start["v"], v1, 1.0, self._period)[:self._n],
                         self._lower, self._upper)
        state.set_value(self._start, np.concatenate([q1, v1, u, [context.get_time(), stopped],
                                                     rest]))

    def _reference_now(self, context: Context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference's state [q, v] and acceleration now, and that state speed-limited
        against the measured arm (what the servo is given)."""
        start = self._read(context)
        v1 = self._end_velocity(context, start, self._q_commanded.Eval(context))
        x = ramp_at(start["q"], start["v"], v1, (context.get_time() - start["t"]) / self._period,
                    self._period)
        # In contact the servo's bound comes down with the reference's braking, not at once:
        # a step in the bound would brake the arm harder than its acceleration limits.
        bound = np.minimum(np.maximum(self._caps(context)[1], np.abs(x[self._n:])),
                           self._v_servo)
        limited = speed_limited(x, self._robot_state.Eval(context)[:self._n], self._kp,
                                self._kd, bound)
        return x, ramp_acceleration(start["v"], v1, self._period), limited

    def _calc_reference_now(self, context: Context, value: AbstractValue) -> None:
        value.set_value(self._reference_now(context))

    def _calc_desired_state(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._now.Eval(context)[2])

    def _calc_desired_acceleration(self, context: Context, output: BasicVector) -> None:
        x, acceleration, limited = self._now.Eval(context)
        output.SetFromVector(servo_acceleration(acceleration, x, limited))

"""The simulated user's eyes and head: a thin shell over :mod:`drake_sa.humans.eyes`."""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from drake_sa.autonomy.huber import target_distances
from drake_sa.humans.eye_params import GazeUserParams
from drake_sa.humans.eye_state import STATE_SIZE, GazeContext, GazeState, hand_speeds
from drake_sa.humans.eyes import initial_gaze_state, step_gaze
from drake_sa.humans.head_motion import head_pose
from drake_sa.humans.tracker_noise import GazeTargets, fixation_point_W, gaze_sample, sample_stream

_log = logging.getLogger(__name__)

#: Where the fallback robot points lead: the JACO's shoulder (joint 2) above a base at the world
#: origin, D1 = 0.2755 m (Kinova's DH table).
DEFAULT_SHOULDER_W = (0.0, 0.0, 0.2755)
#: The fallback robot points: these fractions of the way from the hand to the shoulder.
_FALLBACK_FRACTIONS = np.array([1.0 / 3.0, 2.0 / 3.0])


class SimulatedEyes(LeafSystem):
    """The simulated user's gaze (fixations, saccades, blinks, tracker noise) and head pose.

    .. pydrake_system::

        name: SimulatedEyes
        input_ports:
        - X_WE
        - V_WE_user
        - goal (optional)
        - body_poses (optional)
        output_ports:
        - X_WH
        - gaze_direction_H
        - gaze_confidence
        - gaze_label
        - p_W_fixation

    The eyes' :class:`~drake_sa.humans.eye_state.GazeState` (its :data:`~drake_sa.humans.eye_state.STATE_SIZE`
    floats) is discrete state, starting at :func:`~drake_sa.humans.eyes.initial_gaze_state` at
    t = 0. A periodic update from t = 0 takes :func:`~drake_sa.humans.eyes.step_gaze` from the
    eyes at the event time t_n, with what they see at t_n, to the eyes at t_n + period (Drake's
    x[n+1] = f(x[n], u[n])). So the state seen at t_n (by a logger, by another discrete system
    updated at t_n, after ``Simulator.AdvanceTo(t_n)``) is the eyes *at* t_n: the gaze is in step
    with a camera image rendered at t_n. What the update reads at t_n:

    * ``X_WE`` (RigidTransform), the hand: its distance and angle to each of the goal's grasp
      targets, at the speeds it has moved at so far (differenced with its pose at the previous
      update, the mean over the updates at which it moved faster than the params'
      ``hand_moving_speed`` / ``hand_moving_angular_speed``; kept in state), give the time to
      arrival and whether it has arrived (:func:`~drake_sa.humans.eye_state.time_to_arrival`;
      infinite until the hand has moved). The targets and tolerances should be those the
      trial's arrival is judged by (the grasp poses, the success distance and angle): the
      eyes' grasp lead is timed against that arrival. Without ``grasp_targets`` a goal's one
      target is its point in ``p_WO``, orientation ignored;
    * ``V_WE_user`` (6), the user's joystick twist: the time of its first non-zero, finite
      sample is kept in state as the first-input time (unless ``planned_first_input_time`` is
      given). Until then it is unknown, and an unknown input time makes the initial glance
      happen at once (the pure model's rule), so with an observed input time the glance is at
      the start of the trial; a planned one times it before the input;
    * ``goal`` (1, optional): the user's current goal index (JoystickUserModel's ``goal``);
      unconnected, the constructor's. An index that is not an object's keeps the last goal.

    Outputs: ``X_WH`` (RigidTransform) is :func:`~drake_sa.humans.head_motion.head_pose` at the state's
    time (so it moves at the frame rate and holds between frames), the world camera's pose (+z
    forward, +x right, +y down). ``gaze_direction_H`` (3, unit, in H of that same ``X_WH``),
    ``gaze_confidence`` (1) and ``gaze_label`` (1, the :class:`~drake_sa.humans.eye_params.GazeLabel`
    as a float) are
    :func:`~drake_sa.humans.tracker_noise.gaze_sample` of the state, its noise from
    ``sample_stream(seed, frame)``, frame = round(state.t / period): evaluating again gives the
    same sample. ``p_W_fixation`` (3) is the true 3D point of the current fixation (during a
    saccade, the one it goes to). All outputs are defined before the first update (the eyes at
    t = 0). :class:`~drake_sa.gaze.systems.gaze_camera.GazeCamera` turns the direction into the gaze
    point on the world image.

    Points on the arm (ROBOT fixations): with ``robot_bodies`` (BodyIndex values) and the
    plant's ``body_poses`` connected, those bodies' origins (e.g. elbow and wrist links);
    otherwise two points a third and two thirds of the way from the hand to ``shoulder_W``, a
    stand-in that lies on the arm only roughly (the elbow is off that line).
    """

    def __init__(self, params: GazeUserParams, goal: int, p_WO: np.ndarray,
                 table_center_W: np.ndarray, table_half_extents: np.ndarray, seed: int,
                 period: float = 1.0 / 30.0, *, robot_bodies: Sequence[int] = (),
                 shoulder_W: Sequence[float] = DEFAULT_SHOULDER_W,
                 planned_first_input_time: float | None = None, arrival_distance: float = 0.0,
                 grasp_targets: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
                 arrival_angle: float = math.pi):
        """
        Args:
            params: the eyes and head (:class:`~drake_sa.humans.eye_params.GazeUserParams`).
            goal: the user's goal at the start (object index).
            p_WO: (G, 3) the objects' centres in the world (top centres are fine); also the
                points the hand's time to arrival is measured to.
            table_center_W, table_half_extents: the table region TABLE fixations land in.
            seed: the scenario seed (an int: every random event has its own stream of it).
            period: the tracker's period [s] (Pupil Core's world camera: 30 Hz).
            robot_bodies: BodyIndex values of arm bodies whose origins are the ROBOT points.
            shoulder_W: the end of the fallback robot points' segment (see above).
            planned_first_input_time: the user's planned first input [s], if known in advance
                (a simulated user that first chooses its goal: its eyes look the objects over
                until the glance before it, :mod:`drake_sa.humans.eyes`, "Choosing the goal").
            arrival_distance: the hand has arrived within this distance of one of the goal's
                targets [m] ...
            grasp_targets: per object, its grasp targets (p_WT (T, 3), R_WT (T, 3, 3)) the hand
                arrives at (None: the object's point in ``p_WO``, any orientation).
            arrival_angle: ... and within this angle of its orientation [rad] (π: any).
        """
        super().__init__()
        self._params, self._seed, self._period = params, int(seed), float(period)
        self._p_WO = np.asarray(p_WO, dtype=float).reshape(-1, 3)
        self._table_center = np.asarray(table_center_W, dtype=float).reshape(3)
        self._table_half = np.asarray(table_half_extents, dtype=float).reshape(2)
        self._robot_bodies = [int(b) for b in robot_bodies]
        self._shoulder = np.asarray(shoulder_W, dtype=float).reshape(3)
        self._planned = planned_first_input_time
        self._arrival_distance = float(arrival_distance)
        self._arrival_angle = float(arrival_angle)
        self._warned_goal = False
        num_objects = len(self._p_WO)
        if grasp_targets is None:
            grasp_targets = [(p[None, :], np.eye(3)[None]) for p in self._p_WO]
        if len(grasp_targets) != num_objects:
            raise ValueError(f"SimulatedEyes: {len(grasp_targets)} objects' grasp targets for "
                             f"{num_objects} objects")
        self._targets_W = [(np.asarray(p_WT, dtype=float).reshape(-1, 3),
                            np.asarray(R_WT, dtype=float).reshape(-1, 3, 3))
                           for p_WT, R_WT in grasp_targets]

        self._X_WE = self.DeclareAbstractInputPort("X_WE", AbstractValue.Make(RigidTransform()))
        self._V_WE_user = self.DeclareVectorInputPort("V_WE_user", 6)
        self._goal = self.DeclareVectorInputPort("goal", 1)
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))

        x0 = initial_gaze_state(self._seed, params, num_objects, int(goal),
                                first_input_time=planned_first_input_time).to_vector()
        assert x0.size == STATE_SIZE
        self._gaze = self.DeclareDiscreteState(x0)
        # [first-input time, the hand at the last update: position (3), rotation (9, row-major),
        # NaN = none yet; the sums of its speed and angular speed over the updates at which it
        # moved, and their numbers].
        self._aux = self.DeclareDiscreteState(np.r_[np.full(13, np.nan), np.zeros(4)])
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

        state_only = {self.xd_ticket()}
        # The head is sampled with the eyes, at the frame times: SceneGraph pulls X_WH at every
        # plant step, and a pose that depends on the state alone is cached between frames.
        self.DeclareAbstractOutputPort(
            "X_WH", lambda: AbstractValue.Make(RigidTransform()),
            lambda context, out: out.set_value(RigidTransform(self._head(context))),
            prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort(
            "gaze_direction_H", 3,
            lambda context, out: out.SetFromVector(self._sample(context)[0]))
        self.DeclareVectorOutputPort(
            "gaze_confidence", 1,
            lambda context, out: out.SetAtIndex(0, self._sample(context)[1]))
        self.DeclareVectorOutputPort(
            "gaze_label", 1,
            lambda context, out: out.SetAtIndex(0, float(self._state(context).label())),
            prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("p_W_fixation", 3, self._calc_fixation)

    # --- helpers ---------------------------------------------------------------------------

    def _state(self, context: Context) -> GazeState:
        return GazeState.from_vector(context.get_discrete_state(self._gaze).value())

    def _head(self, context: Context) -> np.ndarray:
        """The head at the eyes' time (the frame time the state is for)."""
        return self.head_pose_at(self._state(context).t)

    def head_pose_at(self, t: float) -> np.ndarray:
        """X_WH (4×4) at eye time ``t``: the head (and the world camera riding on it) as
        ``X_WH`` reports it for the eyes at t. A gaze sample of time t points from its origin,
        so a logged gaze point can be turned back into a ray in the world."""
        return head_pose(float(t), self._params, seed=self._seed)

    def _targets(self, context: Context) -> GazeTargets:
        p_WE = self._X_WE.Eval(context).translation()
        robot_W = None
        if self._robot_bodies and self._body_poses.HasValue(context):
            poses = self._body_poses.Eval(context)
            robot_W = np.array([poses[b].translation() for b in self._robot_bodies])
        if robot_W is None:
            robot_W = p_WE + _FALLBACK_FRACTIONS[:, None] * (self._shoulder - p_WE)
        return GazeTargets(objects_W=self._p_WO, end_effector_W=p_WE, robot_W=robot_W,
                           table_center_W=self._table_center,
                           table_half_extents=self._table_half)

    def _sample(self, context: Context):
        """gaze_sample of the state: (direction_H, confidence, label, state)."""
        s = self._state(context)
        frame = int(round(s.t / self._period))
        d, confidence, label = gaze_sample(s, self._targets(context), self._head(context),
                                           sample_stream(self._seed, frame), self._params)
        return d, confidence, label, s

    def _current_goal(self, context: Context, s: GazeState) -> int:
        if not self._goal.HasValue(context):
            return s.goal
        value = float(self._goal.Eval(context)[0])
        goal = int(round(value)) if math.isfinite(value) else -1
        if 0 <= goal < s.num_objects:
            return goal
        if not self._warned_goal:
            self._warned_goal = True
            _log.warning("SimulatedEyes: goal input %r at t=%.3f s is not an object index; "
                         "keeping goal %d (reported once)", value, context.get_time(), s.goal)
        return s.goal

    # --- update ----------------------------------------------------------------------------

    def _update(self, context: Context, state: DiscreteValues) -> None:
        t = context.get_time()
        s = self._state(context)
        aux = context.get_discrete_state(self._aux).value().copy()
        twist = np.asarray(self._V_WE_user.Eval(context), dtype=float)
        if math.isnan(aux[0]) and np.all(np.isfinite(twist)) and np.any(twist != 0.0):
            aux[0] = t
        X_WE = self._X_WE.Eval(context)
        p_WE, R_WE = X_WE.translation(), X_WE.rotation().matrix()
        goal = self._current_goal(context, s)
        p_WT, R_WT = self._targets_W[goal]
        distances, angles = target_distances(p_WE, R_WE, p_WT, R_WT)
        if np.all(np.isfinite(aux[1:13])):
            v, w = hand_speeds(aux[1:4], aux[4:13].reshape(3, 3), p_WE, R_WE, self._period)
            if v > self._params.hand_moving_speed:
                aux[13:15] += (v, 1.0)
            if w > self._params.hand_moving_angular_speed:
                aux[15:17] += (w, 1.0)
        aux[1:4], aux[4:13] = p_WE, R_WE.reshape(9)
        speed = aux[13] / aux[14] if aux[14] > 0 else 0.0
        angular_speed = aux[15] / aux[16] if aux[16] > 0 else 0.0
        first = (self._planned if self._planned is not None
                 else None if math.isnan(aux[0]) else float(aux[0]))
        info = GazeContext.from_targets(goal, distances, angles, speed, angular_speed, first,
                                        self._arrival_distance, self._arrival_angle)
        s_next = step_gaze(s, self._seed, self._params, t, self._period, info)
        state.set_value(self._gaze, s_next.to_vector())
        state.set_value(self._aux, aux)

    # --- outputs ---------------------------------------------------------------------------

    def _calc_fixation(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(fixation_point_W(self._state(context), self._targets(context),
                                              self._params))

"""The simulated user's eyes: the fixation process (pure numpy; a LeafSystem wraps it).

What the eyes do
----------------
Gaze is a sequence of *fixations*, each preceded by a *saccade*. Every free fixation picks its
target independently from {goal, end effector, another object, a point on the table, a point on
the arm} with fixed probabilities, and lasts a gamma-distributed time. Two kinds of fixation are
*forced* onto the goal by eye-hand coordination:

* the **initial glance**: the user looks at the goal for ``initial_glance_s`` just before their
  first joystick input (the eyes land at ``first_input_time − initial_glance_s`` or up to a step
  and 20 ms earlier, and leave by ``first_input_time``). The input time is the *planned* one
  (a simulated user's start is known in advance); if it is unknown, or too soon after the start
  for a glance to fit, the glance happens at once;
* the **grasp lead**: the eyes are on the goal (landed, not in a saccade) over the last
  ``grasp_lead_s`` before the hand arrives, and stay there until it has. The trigger is the
  hand's estimated time to arrival (the caller's estimate; :meth:`GazeContext.from_targets`
  gives the remaining translation and turn to the goal's nearest grasp at the hand's usual
  speeds), not its distance, because the 0.6 s of Land & Hayhoe is a time; the estimate is only
  as good as the caller's, e.g. a hand that slows down near the goal or pauses to switch modes
  arrives later than it says, and the eyes are on the goal longer.

A "no goal fixation" trial (probability ``no_goal_fixation_trial_rate``) never fixates the goal:
its goal share is spread over the other targets in proportion to their shares, and neither the
glance nor the lead happens. If the user's goal changes (``GazeContext.goal``), a forced fixation
on the old goal ends and a new glance at the new goal follows at once.

What ``goal_fixation_share`` means
----------------------------------
It is the share of *all fixations*, over *all trials* (no-goal trials included, forced fixations
included), that are on the goal: HARMONIC's 16% counts fixations found by a fixation detector, in
every trial. The probability that a *free* fixation picks the goal,
:func:`free_goal_probability`, is derived from it so that this holds in expectation for trials of
``share_reference_trial_s`` (from the start to the hand's arrival, with one glance and one lead):
in shorter trials the forced fixations weigh more and the share is higher, in longer ones lower.
The other shares are matched exactly at any length (the free non-goal probabilities are the
shares scaled by a common factor).

Randomness and determinism
--------------------------
Nothing draws from a shared generator. Each random *event* has its own stream of the scenario
seed (:func:`drake_sa.common.seeding.random_stream`): the trial (no-goal flag, tracker bias) from
``gaze/trial``, fixation k (target, saccade and fixation durations, landing offset) from
``gaze/fixation/<k>``, blink j (gap, duration) from ``gaze/blink/<j>``; each stream always makes
the same draws in the same order. The state keeps the counters k and j and the *continuous* end
times of the current fixation and blink, and :func:`step_gaze` processes every event that falls
inside the step at its own time. So the sequence of fixations and blinks is a function of the seed
alone, and their times do not depend on the step size either, except where a trigger (glance,
lead, release, goal change) interrupts: a trigger acts at a step boundary (see
:func:`step_gaze`), so what follows it shifts with the step size by less than a step.
Stepping is a pure function of (state, seed, params, t, dt, context): stepping again from the same
state gives the same state, which is what a LeafSystem's discrete update needs.

The per-sample tracker noise is drawn by :func:`gaze_sample` from the generator it is given; pass
``sample_stream(seed, frame)`` (the stream ``gaze/sample/<frame>``) so that evaluating the output
again for the same frame gives the same sample.

How a LeafSystem uses it
------------------------
Keep ``initial_gaze_state(seed, ...).to_vector()`` as discrete state; every camera period h,
``step_gaze(GazeState.from_vector(x), seed, params, t, h, GazeContext(...))`` (the context from
the user's goal, its planned first input and the hand's time to arrival); output
``gaze_sample(state, targets, head_pose(t, params, seed=seed), sample_stream(seed, frame),
params)`` with ``frame = round(t / h)``, and the head pose for the world camera.

Frames
------
World W: the robot's, z up. Head H: the world camera's frame (the camera is rigid on the head),
in the camera convention of Drake's RgbdSensor and of Pupil's ``gaze_point_3d``: +z forward,
+x right, +y down. The gaze ray starts at H's origin (we neglect the few centimetres between the
eye and the scene camera).
"""


from __future__ import annotations

import math

import numpy as np

from drake_sa.common.seeding import random_stream
from drake_sa.humans.eye_params import (
    TARGETS,
    Forced,
    GazeLabel,
    GazeUserParams,
    fixation_probabilities,
)
from drake_sa.humans.eye_state import GazeContext, GazeState


def _object_kind(index: int, goal: int) -> int:
    return int(GazeLabel.GOAL if index == goal else GazeLabel.OTHER_OBJECT)


def _draw_fixation(seed: int, k: int, params: GazeUserParams, num_objects: int, goal: int,
                   no_goal_trial: bool) -> dict:
    """Fixation k's target, saccade and fixation durations (stream ``gaze/fixation/<k>``)."""
    rng = random_stream(seed, f"gaze/fixation/{k}")
    u = rng.random(5)  # target, object, table x, table y, arm point: always five
    saccade = params.saccade_min_s + (params.saccade_max_s - params.saccade_min_s) * rng.random()
    duration = rng.gamma(params.fixation_shape, params.fixation_mean_s / params.fixation_shape)
    offset = tuple(float(x) for x in rng.standard_normal(3))

    cumulative = np.cumsum(fixation_probabilities(params, num_objects, no_goal_trial))
    kind = int(TARGETS[min(int(np.searchsorted(cumulative, u[0], side="right")), 4)])
    index = -1
    if kind == GazeLabel.GOAL:
        index = goal
    elif kind == GazeLabel.OTHER_OBJECT:
        others = [i for i in range(num_objects) if i != goal]
        index = others[min(int(u[1] * len(others)), len(others) - 1)]
    return dict(kind=kind, index=index, offset=offset, u=(float(u[2]), float(u[3]), float(u[4])),
                saccade=float(saccade), duration=float(duration))


def _start_fixation(state: GazeState, seed: int, params: GazeUserParams, start: float,
                    forced: Forced = Forced.FREE, duration: float = 0.0) -> GazeState:
    """The next fixation (k + 1), its saccade starting at ``start``; forced ones on the goal
    for ``duration`` after they land."""
    k = state.fixation_index + 1
    draw = _draw_fixation(seed, k, params, state.num_objects, state.goal, state.no_goal_trial)
    if forced != Forced.FREE:
        draw.update(kind=int(GazeLabel.GOAL), index=state.goal, duration=duration)
    saccade_end = start + draw["saccade"]
    return state._replace(
        fixation_index=k, kind=draw["kind"], index=draw["index"], offset=draw["offset"],
        u=draw["u"], prev_kind=state.kind, prev_index=state.index, prev_offset=state.offset,
        prev_u=state.u, saccade_start=start, saccade_end=saccade_end,
        fixation_end=saccade_end + draw["duration"], forced=int(forced))


def _force_goal(state: GazeState, seed: int, params: GazeUserParams, t_prev: float,
                t: float, forced: Forced, duration: float) -> GazeState:
    """Put the eyes on the goal from t, for ``duration`` after they land.

    If they are already on (or moving to) the goal, that fixation is extended. If the current
    fixation started inside this step (after ``t_prev``, so no one saw it), it is redirected to
    the goal in place rather than followed by another: a saccade that began an instant ago
    retargets, it does not count as a fixation.
    """
    if state.kind == GazeLabel.GOAL and state.index == state.goal:
        return state._replace(forced=int(forced), fixation_end=max(
            state.fixation_end, max(t, state.saccade_end) + duration))
    if state.forced == Forced.FREE and state.saccade_start > t_prev:
        return state._replace(kind=int(GazeLabel.GOAL), index=state.goal, forced=int(forced),
                              fixation_end=state.saccade_end + duration)
    return _start_fixation(state, seed, params, t, forced, duration)


def _blink(seed: int, j: int, params: GazeUserParams, after: float) -> tuple[float, float]:
    """Blink j's start and end; it starts an exponential gap after ``after``.

    The gap's mean is 60/rate − mean duration, so blinks start at exactly ``rate`` per minute
    and the blinking fraction of time is rate·mean duration.
    """
    rng = random_stream(seed, f"gaze/blink/{j}")
    gap_mean = (60.0 / params.blink_rate_per_min - params.blink_mean_s()
                if params.blink_rate_per_min > 0 else math.inf)
    gap = rng.exponential(1.0) * gap_mean
    duration = params.blink_min_s + (params.blink_max_s - params.blink_min_s) * rng.random()
    start = after + gap
    return start, start + duration


def initial_gaze_state(seed: int, params: GazeUserParams, num_objects: int, goal: int,
                       t0: float = 0.0) -> GazeState:
    """The eyes at the start of a trial: fixation 0 in progress (free, no saccade), blink 0
    scheduled, and the trial's no-goal flag and tracker offset drawn from ``gaze/trial``.

    ``seed`` is the scenario seed (an int, not a generator: every event draws from its own
    stream of it, see the module docstring).
    """
    if not 0 <= goal < num_objects:
        raise ValueError(f"initial_gaze_state: goal {goal} is not one of {num_objects} objects")
    rng = random_stream(seed, "gaze/trial")
    no_goal_trial = bool(rng.random() < params.no_goal_fixation_trial_rate)
    bias = rng.standard_normal(2) * math.radians(params.tracker_bias_deg) / math.sqrt(2.0)
    draw = _draw_fixation(seed, 0, params, num_objects, goal, no_goal_trial)
    blink_start, blink_end = _blink(seed, 0, params, t0)
    return GazeState(
        t=t0, goal=goal, num_objects=num_objects, no_goal_trial=no_goal_trial,
        bias_x=float(bias[0]), bias_y=float(bias[1]), fixation_index=0, kind=draw["kind"],
        index=draw["index"], offset=draw["offset"], u=draw["u"], prev_kind=draw["kind"],
        prev_index=draw["index"], prev_offset=draw["offset"], prev_u=draw["u"],
        saccade_start=t0, saccade_end=t0, fixation_end=t0 + draw["duration"],
        forced=int(Forced.FREE), glance_done=params.initial_glance_s <= 0 or no_goal_trial,
        in_saccade=False, blink_index=0, blink_start=blink_start, blink_end=blink_end,
        blinking=blink_start <= t0 < blink_end)


def step_gaze(state: GazeState, seed: int, params: GazeUserParams, t: float, dt: float,
              info: GazeContext) -> GazeState:
    """The eyes at t + dt, from the eyes at t and what they see at t (``info``).

    In order: a change of goal; every fixation end and blink end inside (t, t + dt], each
    followed by the next fixation / blink at its own time; then the triggers, acting at t + dt.
    A trigger that must have the eyes *landed* on the goal by a deadline fires at the last step
    that still makes it (at the next step the slowest saccade would land too late), so the eyes
    land up to one step plus 20 ms early (two steps when the trigger redirects a saccade begun
    within the step), never late:

    * lead release: the hand arrived, or its time to arrival rose above ``grasp_lead_release_s``;
    * glance: once ``t + 2·dt + saccade_max_s > first_input_time − initial_glance_s``, or at
      once when the input time is unknown; it holds the goal for ``initial_glance_s``;
    * lead: once ``time_to_arrival − 2·dt < grasp_lead_s + saccade_max_s`` (``time_to_arrival``
      is seen at t, so the arrival is at about t + time_to_arrival); it holds the goal until
      released.

    No trigger fires in a no-goal trial.
    """
    s = state
    t_next = t + dt
    tta_next = info.time_to_arrival - dt

    if info.goal != s.goal:
        if not 0 <= info.goal < s.num_objects:
            raise ValueError(f"step_gaze: goal {info.goal} is not one of {s.num_objects} objects")
        relabel = {}
        for kind, index, name in ((s.kind, s.index, "kind"), (s.prev_kind, s.prev_index,
                                                               "prev_kind")):
            if kind in (GazeLabel.GOAL, GazeLabel.OTHER_OBJECT):
                relabel[name] = _object_kind(index, info.goal)
        was_forced = s.forced != Forced.FREE
        s = s._replace(goal=info.goal, forced=int(Forced.FREE),
                       glance_done=s.no_goal_trial or params.initial_glance_s <= 0, **relabel)
        if was_forced:
            s = s._replace(fixation_end=min(s.fixation_end, t_next))

    while s.fixation_end <= t_next:
        s = _start_fixation(s, seed, params, s.fixation_end)
    while s.blink_end <= t_next:
        start, end = _blink(seed, s.blink_index + 1, params, s.blink_end)
        s = s._replace(blink_index=s.blink_index + 1, blink_start=start, blink_end=end)

    if not s.no_goal_trial:
        if s.forced == Forced.LEAD and (info.arrived or tta_next > params.grasp_lead_release_s):
            s = _start_fixation(s, seed, params, t_next)
        if not s.glance_done and (
                info.first_input_time is None
                or t_next + dt + params.saccade_max_s
                > info.first_input_time - params.initial_glance_s):
            s = _force_goal(s, seed, params, t, t_next, Forced.GLANCE, params.initial_glance_s)
            s = s._replace(glance_done=True)
        if (params.grasp_lead_s > 0 and s.forced != Forced.LEAD and not info.arrived
                and tta_next - dt < params.grasp_lead_s + params.saccade_max_s):
            s = _force_goal(s, seed, params, t, t_next, Forced.LEAD, math.inf)

    return s._replace(t=t_next, in_saccade=t_next < s.saccade_end,
                      blinking=s.blink_start <= t_next < s.blink_end)

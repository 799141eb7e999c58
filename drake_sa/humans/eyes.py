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

Choosing the goal
-----------------
A user with a decision time (:class:`~drake_sa.humans.user_config.UserConfig`'s
``decision_time``) looks the objects over before its first input, as people choosing among
items in view do: from the trial's start until the initial glance, each free fixation lands on
the objects with probability ``choice_object_share``, evenly among them, the goal as one of them
(:func:`~drake_sa.humans.eye_params.choice_fixation_probabilities`), and the glance that ends the
choice is the first sign of which one it is: people look at the item they then choose in the
last moments before they report it (the gaze cascade, Shimojo et al. 2003; the last-fixation
bias, Krajbich et al. 2010). Accumulator models of choice produce that late bias even when
attention during the choice is random (Mullett & Stewart 2016), so the scan itself carries no
preference here. A fixation is one of the choice when the planned first input is known and the
glance is still to land after its saccade (:func:`choosing`); the choice's fixations count
toward the trial's goal share like any others, each as its goal probability, and the free
fixations after the choice make up for them. Without a planned first input (a user that pushes
at once, or a person) there is no choice phase.

A "no goal fixation" trial (probability ``no_goal_fixation_trial_rate``) never fixates the goal:
its goal share is spread over the other targets in proportion to their shares, and neither the
glance nor the lead happens. If the user's goal changes (``GazeContext.goal``), a forced fixation
on the old goal ends and a new glance at the new goal follows at once.

What ``goal_fixation_share`` means
----------------------------------
It is the share of *all fixations*, over *all trials* (no-goal trials included, forced fixations
included), that are on the goal: HARMONIC's 16% counts fixations found by a fixation detector, in
every trial. A normal trial aims at s' = s/(1 − r) (s the share, r the no-goal rate), so that
with the no-goal trials' 0 the share over all trials is s, and it does so at the trial's actual
length, whatever the layout or the user's speed. Each free fixation picks the goal with the
probability :func:`goal_probability_now` sets from what the eyes know when it starts: the
fixations so far, how many of them were on the goal, the forced ones still to come, and how many
free ones fit before them, from the hand's estimated time to arrival, the planned first input and
the mean fixation cycle; p is such that the trial's share is expected to end at s'
(:func:`~drake_sa.humans.eye_params.free_goal_probability`). Until the hand's time to arrival is
known (it has not moved) no free time is counted after the glance: the forced fixations would
then weigh as much as they can, and the eyes pick the goal only where the share so far is behind
even so, because a share pushed above s' by early goal fixations cannot come down in a short
trial, while one below it can still be made up. For the same reason the goal fixations so far
count each free fixation as its goal probability, not as where it landed: were the rule to react
to its own draws, it would make up a missing goal fixation late in a short trial but could not
undo one drawn early (p ≥ 0), and trials of 5 s would end at 0.20 instead of 0.18. The rule aims
at the eyes' own statistic (the count below), not at anything the gaze is used for. The other
shares hold at any length too (the free non-goal probabilities are the shares scaled by a common
factor).

*How fixations are counted* (the rule the simulator and the trial's counter,
:func:`drake_sa.evaluation.metrics.fixation_goal_share`, share): a fixation is a run of frames
on one target label; a saccade ends it, a blink does not. That is how Pupil's fixation detector
treats a blink: it drops the samples below its confidence threshold (a blink's) before it looks
for fixations, and has no rule about gaps in time, so the samples either side of a blink inside a
steady fixation are one fixation as long as they stay within its dispersion and duration limits.
(Its duration limit does split long fixations, and its minimum drops short ones; HARMONIC does
not say which limits its 16% was counted with, so the count here has neither: one look is one
fixation.) The eyes do not move during a blink, so a blink inside the held grasp lead leaves it
one fixation. The eyes count their fixations the same way, frame by frame
(``GazeState.fixations_seen``), so the two agree exactly, also where a label run is not one
fixation of the simulator's: two consecutive fixations on the same kind of target run together
when the saccade between them falls between two frames or inside a blink, and a fixation inside
a blink is not seen (together about 2% of the fixations at the defaults).

Randomness and determinism
--------------------------
Nothing draws from a shared generator. Each random *event* has its own stream of the scenario
seed (:func:`drake_sa.common.seeding.random_stream`): the trial (no-goal flag, tracker bias) from
``gaze/trial``, fixation k (target, saccade and fixation durations, landing offset) from
``gaze/fixation/<k>``, blink j (gap, duration) from ``gaze/blink/<j>``; each stream always makes
the same draws in the same order. The state keeps the counters k and j, the counts of fixations
and goal fixations a free fixation's goal probability is set from, and the *continuous* end times
of the current fixation and blink, and :func:`step_gaze` processes every event that falls inside
the step at its own time. So the sequence of fixations and blinks is a function of the seed and
of what the eyes are told (the goal, the first input, the hand's time to arrival) alone, and
their times do not depend on the step size either, except where a trigger (glance, lead,
release, goal change) interrupts: a trigger acts at a step boundary (see :func:`step_gaze`), so
what follows it shifts with the step size by less than a step. Their *targets* may: the goal
probability is set from the fixations counted in the frames, which depend on the frame rate
(above), and from the triggers' mean delay of half a step.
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
    choice_fixation_probabilities,
    expected_free_fixations,
    fixation_cycle,
    fixation_probabilities,
    free_goal_probability,
    normal_trial_goal_share,
)
from drake_sa.humans.eye_state import GazeContext, GazeState


def _object_kind(index: int, goal: int) -> int:
    return int(GazeLabel.GOAL if index == goal else GazeLabel.OTHER_OBJECT)


def _draw_fixation(seed: int, k: int, params: GazeUserParams, num_objects: int, goal: int,
                   probabilities: np.ndarray) -> dict:
    """Fixation k's target (by ``probabilities`` over :data:`TARGETS`), saccade and fixation
    durations (stream ``gaze/fixation/<k>``)."""
    rng = random_stream(seed, f"gaze/fixation/{k}")
    u = rng.random(5)  # target, object, table x, table y, arm point: always five
    saccade = params.saccade_min_s + (params.saccade_max_s - params.saccade_min_s) * rng.random()
    duration = rng.gamma(params.fixation_shape, params.fixation_mean_s / params.fixation_shape)
    offset = tuple(float(x) for x in rng.standard_normal(3))

    cumulative = np.cumsum(probabilities)
    kind = int(TARGETS[min(int(np.searchsorted(cumulative, u[0], side="right")), 4)])
    index = -1
    if kind == GazeLabel.GOAL:
        index = goal
    elif kind == GazeLabel.OTHER_OBJECT:
        others = [i for i in range(num_objects) if i != goal]
        index = others[min(int(u[1] * len(others)), len(others) - 1)]
    return dict(kind=kind, index=index, offset=offset, u=(float(u[2]), float(u[3]), float(u[4])),
                saccade=float(saccade), duration=float(duration))


def goal_probability_now(params: GazeUserParams, fixations: int, goal_fixations: float,
                         time_to_glance: float | None, time_to_arrival: float, dt: float
                         ) -> float:
    """The goal probability of a free fixation of a normal trial starting now, from what the
    eyes know now.

    ``fixations`` and ``goal_fixations``: the trial's so far, as :class:`GazeState` counts them;
    ``time_to_glance``: how long [s] until the initial glance's trigger (0: at once), None if
    the glance is not to come; ``time_to_arrival``: the hand's estimated time to arrival [s]
    (inf: unknown); ``dt``: the step, which times the triggers. To come are the forced goal
    fixations not yet made, the glance and the lead (until the hand has arrived), and the free
    fixations that fit in the time they leave
    (:func:`~drake_sa.humans.eye_params.expected_free_fixations`): up to the lead's trigger,
    ``grasp_lead_s + saccade_max_s + dt/2`` before the arrival on average (it acts at a step
    boundary, :func:`step_gaze`), less the glance's ``initial_glance_s + saccade_max_s``; with
    the arrival unknown (the hand has not moved yet), up to the glance. So an unknown arrival
    counts as no free time after the glance: a share that the fixations so far have pushed above
    the target cannot come down once the hand is near, while one below it can still be made up.
    :func:`~drake_sa.humans.eye_params.free_goal_probability` then sets p so that the trial's
    share is expected to end at ``goal_fixation_share/(1 − no_goal_fixation_trial_rate)``.
    """
    free_time = 0.0
    glance = time_to_glance is not None and params.initial_glance_s > 0
    lead = params.grasp_lead_s > 0 and time_to_arrival > 0
    forced = int(glance) + int(lead)
    if math.isfinite(time_to_arrival):
        free_time = time_to_arrival
        if glance:
            free_time -= params.initial_glance_s + params.saccade_max_s
        if lead:
            free_time -= params.grasp_lead_s + params.saccade_max_s + 0.5 * dt
    elif glance:
        free_time = time_to_glance
    cycle_mean, cycle_cv2 = fixation_cycle(params)
    return free_goal_probability(normal_trial_goal_share(params), fixations, goal_fixations,
                                 expected_free_fixations(free_time, cycle_mean, cycle_cv2),
                                 forced)


def choosing(params: GazeUserParams, first_input_time: float | None, start: float) -> bool:
    """Whether a fixation starting at ``start`` is one of the user's choice (module docstring,
    "Choosing the goal"): the first input is known and the glance that ends the choice, which
    lands by ``first_input_time − initial_glance_s``, is still to come after this saccade."""
    return (first_input_time is not None
            and start + params.saccade_max_s < first_input_time - params.initial_glance_s)


def _free_probabilities(state: GazeState, params: GazeUserParams, start: float,
                        info: GazeContext | None, seen_at: float, dt: float) -> np.ndarray:
    """The probabilities over :data:`TARGETS` of a free fixation starting at ``start``: those
    of the choice while the user chooses, else those whose goal probability is
    :func:`goal_probability_now` of what the eyes saw at ``seen_at`` (``info``; None: nothing
    yet)."""
    first_input = None if info is None else info.first_input_time
    if choosing(params, first_input, start):
        return choice_fixation_probabilities(params, state.num_objects, state.no_goal_trial)
    p_goal = 0.0
    if not state.no_goal_trial:
        tta = (math.inf if info is None else 0.0 if info.arrived
               else info.time_to_arrival - (start - seen_at))
        p_goal = goal_probability_now(params, state.fixations_seen,
                                      state.expected_goal_fixations,
                                      _time_to_glance(state, params, start, info, dt), tta, dt)
    return fixation_probabilities(params, state.num_objects, state.no_goal_trial, p_goal)


def _time_to_glance(state: GazeState, params: GazeUserParams, start: float,
                    info: GazeContext | None, dt: float) -> float | None:
    """From ``start``, how long until the glance's trigger fires (on average half a step
    after its deadline, :func:`step_gaze`); 0 if the input time is unknown (it fires at once),
    None if the glance is done."""
    if state.glance_done:
        return None
    if info is None or info.first_input_time is None:
        return 0.0
    return max(info.first_input_time - params.initial_glance_s - params.saccade_max_s
               - 0.5 * dt - start, 0.0)


def _start_fixation(state: GazeState, seed: int, params: GazeUserParams, start: float,
                    info: GazeContext | None = None, seen_at: float = 0.0, dt: float = 0.0,
                    forced: Forced = Forced.FREE, duration: float = 0.0) -> GazeState:
    """The next fixation (k + 1), its saccade starting at ``start``; forced ones on the goal
    for ``duration`` after they land, free ones on the goal with :func:`goal_probability_now`
    of what the eyes saw at ``seen_at`` (``info``; None: nothing yet)."""
    k = state.fixation_index + 1
    probabilities = (_free_probabilities(state, params, start, info, seen_at, dt)
                     if forced == Forced.FREE else np.eye(len(TARGETS))[GazeLabel.GOAL])
    p_goal = float(probabilities[GazeLabel.GOAL])
    draw = _draw_fixation(seed, k, params, state.num_objects, state.goal, probabilities)
    if forced != Forced.FREE:
        draw.update(kind=int(GazeLabel.GOAL), index=state.goal, duration=duration)
    saccade_end = start + draw["saccade"]
    return state._replace(
        fixation_index=k, current_goal_expectation=p_goal if forced == Forced.FREE else 1.0,
        kind=draw["kind"], index=draw["index"], offset=draw["offset"],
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
                              fixation_end=state.saccade_end + duration,
                              current_goal_expectation=1.0)
    return _start_fixation(state, seed, params, t, forced=forced, duration=duration)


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
                       t0: float = 0.0, first_input_time: float | None = None) -> GazeState:
    """The eyes at the start of a trial: fixation 0 in progress (free, no saccade), blink 0
    scheduled, and the trial's no-goal flag and tracker offset drawn from ``gaze/trial``.

    ``seed`` is the scenario seed (an int, not a generator: every event draws from its own
    stream of it, see the module docstring). ``first_input_time``: the user's planned first
    input, if known: a user that chooses its goal first starts with a fixation of its choice.
    """
    if not 0 <= goal < num_objects:
        raise ValueError(f"initial_gaze_state: goal {goal} is not one of {num_objects} objects")
    rng = random_stream(seed, "gaze/trial")
    no_goal_trial = bool(rng.random() < params.no_goal_fixation_trial_rate)
    bias = rng.standard_normal(2) * math.radians(params.tracker_bias_deg) / math.sqrt(2.0)
    glance_done = params.initial_glance_s <= 0 or no_goal_trial
    if choosing(params, first_input_time, t0):
        probabilities = choice_fixation_probabilities(params, num_objects, no_goal_trial)
    else:
        p_goal = 0.0 if no_goal_trial else goal_probability_now(
            params, 0, 0.0, None if glance_done else 0.0, math.inf, 0.0)
        probabilities = fixation_probabilities(params, num_objects, no_goal_trial, p_goal)
    p_goal = float(probabilities[GazeLabel.GOAL])
    draw = _draw_fixation(seed, 0, params, num_objects, goal, probabilities)
    blink_start, blink_end = _blink(seed, 0, params, t0)
    return _count_frame(GazeState(
        t=t0, goal=goal, num_objects=num_objects, no_goal_trial=no_goal_trial,
        bias_x=float(bias[0]), bias_y=float(bias[1]), fixation_index=0, fixations_seen=0,
        expected_goal_fixations=0.0, current_goal_expectation=p_goal, last_label=-1,
        kind=draw["kind"],
        index=draw["index"], offset=draw["offset"], u=draw["u"], prev_kind=draw["kind"],
        prev_index=draw["index"], prev_offset=draw["offset"], prev_u=draw["u"],
        saccade_start=t0, saccade_end=t0, fixation_end=t0 + draw["duration"],
        forced=int(Forced.FREE), glance_done=glance_done,
        in_saccade=False, blink_index=0, blink_start=blink_start, blink_end=blink_end,
        blinking=blink_start <= t0 < blink_end))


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
        if relabel.get("kind", s.kind) != s.kind:
            # Now surely on the goal, or surely not (the new label starts a new run when seen).
            relabel["current_goal_expectation"] = float(relabel["kind"] == GazeLabel.GOAL)
        was_forced = s.forced != Forced.FREE
        s = s._replace(goal=info.goal, forced=int(Forced.FREE),
                       glance_done=s.no_goal_trial or params.initial_glance_s <= 0, **relabel)
        if was_forced:
            s = s._replace(fixation_end=min(s.fixation_end, t_next))

    while s.fixation_end <= t_next:
        s = _start_fixation(s, seed, params, s.fixation_end, info, t, dt)
    while s.blink_end <= t_next:
        start, end = _blink(seed, s.blink_index + 1, params, s.blink_end)
        s = s._replace(blink_index=s.blink_index + 1, blink_start=start, blink_end=end)

    if not s.no_goal_trial:
        if s.forced == Forced.LEAD and (info.arrived or tta_next > params.grasp_lead_release_s):
            s = _start_fixation(s, seed, params, t_next, info, t, dt)
        if not s.glance_done and (
                info.first_input_time is None
                or t_next + dt + params.saccade_max_s
                > info.first_input_time - params.initial_glance_s):
            s = _force_goal(s, seed, params, t, t_next, Forced.GLANCE, params.initial_glance_s)
            s = s._replace(glance_done=True)
        if (params.grasp_lead_s > 0 and s.forced != Forced.LEAD and not info.arrived
                and tta_next - dt < params.grasp_lead_s + params.saccade_max_s):
            s = _force_goal(s, seed, params, t, t_next, Forced.LEAD, math.inf)

    return _count_frame(s._replace(t=t_next, in_saccade=t_next < s.saccade_end,
                                   blinking=s.blink_start <= t_next < s.blink_end))


def _count_frame(state: GazeState) -> GazeState:
    """The state with its frame (the label at ``state.t``) counted as the trial's counter counts
    it (the module docstring, "How fixations are counted"): a blink frame is skipped; a target
    label other than the last frame's starts a fixation, whose goal weight
    (``current_goal_expectation``) joins ``expected_goal_fixations``."""
    label = state.label()
    if label == GazeLabel.BLINK:
        return state
    if label in TARGETS and label != state.last_label:
        state = state._replace(
            fixations_seen=state.fixations_seen + 1,
            expected_goal_fixations=state.expected_goal_fixations
            + state.current_goal_expectation)
    return state._replace(last_label=int(label))

"""The simulated eyes' parameters and what they mean (pure numpy).

The fixation process itself, and what each parameter does in it, is :mod:`drake_sa.humans.eyes`.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np


class GazeLabel(enum.IntEnum):
    """What the eyes are doing; the first five are fixation targets."""
    GOAL = 0
    END_EFFECTOR = 1
    OTHER_OBJECT = 2
    TABLE = 3
    ROBOT = 4  # the arm, not the gripper
    SACCADE = 5
    BLINK = 6


#: The fixation targets, in the order of :func:`fixation_probabilities`.
TARGETS = (GazeLabel.GOAL, GazeLabel.END_EFFECTOR, GazeLabel.OTHER_OBJECT, GazeLabel.TABLE,
           GazeLabel.ROBOT)


class Forced(enum.IntEnum):
    """Why the current fixation is where it is."""
    FREE = 0    # drawn from the shares
    GLANCE = 1  # the initial glance at the goal
    LEAD = 2    # the eye-hand lead before the grasp



@dataclasses.dataclass(frozen=True)
class GazeUserParams:
    """Every number of the simulated eyes and head; all can be swept by a study.

    Sources: "HARMONIC" = Aronson et al., IROS 2021, real gaze during shared manipulation with a
    JACO-like arm. "ours" = our choice, where no number was given.
    """

    # --- where fixations go (shares of all fixations, sum 1; with a user that chooses its
    # goal first, the goal's share is still of all fixations, the choice's included, and the
    # other targets keep their ratios among the fixations after the choice) ---
    #: HARMONIC: 16% of fixations were on the goal object.
    goal_fixation_share: float = 0.16
    #: HARMONIC: most fixations were on the robot's end effector; 0.55 is ours ("most of the rest").
    end_effector_share: float = 0.55
    #: Ours: the other objects on the table (the distractors), split evenly among them.
    other_objects_share: float = 0.12
    #: Ours: a point on the table, uniform over the table region given with the targets.
    table_share: float = 0.07
    #: Ours: the arm (links, not the gripper).
    robot_share: float = 0.10
    #: HARMONIC: 10% of trials had no fixation on the goal at all.
    no_goal_fixation_trial_rate: float = 0.10

    #: Ours: while the user chooses its goal (before the glance that ends the choice; only for
    #: a user with a decision time), this share of the free fixations lands on the objects,
    #: evenly among them, the goal one of them; the rest on the gripper, the table and the arm
    #: in the ratio of their shares. People choosing between items in view look mostly at the
    #: items (Krajbich et al. 2010); here the resting arm and the table are in view too.
    choice_object_share: float = 0.8

    # --- fixations and saccades ---
    #: Mean fixation duration [s]. Natural-task fixations are typically 200–400 ms (Land &
    #: Hayhoe 2001; Rayner 1998 reports means of ~225 ms reading, ~275 ms search, ~330 ms scene
    #: viewing). 0.30 s is ours, in that range.
    fixation_mean_s: float = 0.30
    #: Gamma shape of the fixation duration (ours): CV = 1/√4 = 0.5, the right-skewed spread of
    #: fixation-duration distributions (sd ≈ 150 ms at a 300 ms mean).
    fixation_shape: float = 4.0
    #: Saccade duration, uniform in [min, max] [s]: 30–50 ms, the main-sequence duration of the
    #: 5–15° saccades between objects on a table (~2–3 ms/deg + ~20 ms). Gaze moves during it.
    saccade_min_s: float = 0.03
    saccade_max_s: float = 0.05
    #: Ours: std [m] (per axis) of where a fixation lands around an object's or the gripper's
    #: centre, and around a point of the arm.
    object_fixation_spread_m: float = 0.01
    robot_fixation_spread_m: float = 0.02

    # --- eye-hand coordination (0 disables) ---
    #: Glance at the goal before the first joystick input [s] (Land & Hayhoe: people "glance at the goal
    #: before starting a translation"; the duration ~0.5 s is ours).
    initial_glance_s: float = 0.5
    #: People fixate a target ~600 ms before the hand grasps it (Land & Hayhoe 2001; Hayhoe &
    #: Ballard 2005): the eyes are on the goal over the last grasp_lead_s before arrival.
    grasp_lead_s: float = 0.6
    #: Ours: the lead ends early if the estimated time to arrival rises above this [s] (the hand
    #: turned away); it starts again when the hand comes back.
    grasp_lead_release_s: float = 1.5
    #: The time to arrival the lead is timed by is the hand's remaining translation and turn to
    #: the goal's grasp at the speeds it has moved at so far in the trial: its mean translational
    #: and angular speed over the camera frames at which it moved faster than these (so that the
    #: pauses of a modal joystick's mode switches do not drag the mean down). Ours: 10% of the
    #: JACO2's rated 0.2 m/s and of the controller's 0.4 rad/s.
    hand_moving_speed: float = 0.02          # m/s
    hand_moving_angular_speed: float = 0.04  # rad/s

    # --- tracker ---
    #: RMS angular error [deg] of each sample (white), split evenly between two axes. Pupil Core's
    #: accuracy is ~0.6° (2D mode; ~1.5° in 3D mode); 1° is between them (ours).
    tracker_noise_deg: float = 1.0
    #: RMS [deg] of a constant per-trial offset (calibration error, headset slip). Pupil Core's
    #: 0.6° accuracy is mostly such an offset: its specified sample-to-sample precision is a few
    #: hundredths of a degree. So an estimator that averages samples cannot remove it.
    tracker_bias_deg: float = 0.6
    #: Blinks per minute. Spontaneous blinking is ~15–20/min at rest and drops during visual
    #: tasks (Bentivoglio et al. 1997: ~17/min at rest, ~4.5/min reading); 10/min is ours.
    blink_rate_per_min: float = 10.0
    #: Blink duration, uniform in [min, max] [s] (~0.1–0.3 s); confidence is 0 during a blink.
    #: (Pupil's blink detector reports longer ones: the 3 blinks of the export sample beside
    #: Pupil Labs' export sample last 0.38–0.45 s, its onset and offset ramps included.)
    blink_min_s: float = 0.1
    blink_max_s: float = 0.3
    #: Ours: share of the other samples whose confidence is drawn uniform below the threshold.
    #: (Pupil Labs' public 7 s Pupil Core export sample has 12% of its non-blink samples below 0.6, most
    #: next to blinks; 5% is a clean recording.)
    low_confidence_share: float = 0.05
    #: Pupil's exports usually drop confidence < 0.6.
    low_confidence_threshold: float = 0.6
    #: Ours: extra RMS angular error [deg] of low-confidence and blink samples (bad pupil fits),
    #: so that a consumer that ignores confidence is hurt as on real data.
    low_confidence_noise_deg: float = 5.0
    #: Ours: good samples have confidence uniform in [good_confidence_min, 1].
    good_confidence_min: float = 0.8

    # --- head ---
    #: The seated user beside the arm, looking at the table (world frame, robot base at 0).
    head_position_W: tuple[float, float, float] = (-0.15, 0.30, 0.50)
    head_target_W: tuple[float, float, float] = (0.55, 0.0, 0.0)
    #: Ours: small natural head motion; each rotation-vector component [deg] and each translation
    #: component [m] (head frame) is a sum of sinusoids bounded by ± these amplitudes.
    head_rotation_amplitude_deg: float = 1.5
    head_translation_amplitude_m: float = 0.01
    #: Ours: periods [s] of the sinusoids (slow postural sway), and how many per axis.
    head_min_period_s: float = 3.0
    head_max_period_s: float = 20.0
    head_num_sinusoids: int = 3

    def __post_init__(self):
        shares = self.shares()
        if np.any(shares < 0) or not math.isclose(float(shares.sum()), 1.0, abs_tol=1e-9):
            raise ValueError(f"GazeUserParams: the fixation shares must be ≥ 0 and sum to 1, "
                             f"got {shares.tolist()}")
        if not self.goal_fixation_share < 1.0:
            raise ValueError("GazeUserParams: goal_fixation_share must be < 1")
        if not 0.0 <= self.no_goal_fixation_trial_rate <= 1.0:
            raise ValueError("GazeUserParams: no_goal_fixation_trial_rate must be in [0, 1]")
        if not (self.fixation_mean_s > 0 and self.fixation_shape > 0):
            raise ValueError("GazeUserParams: the fixation duration must be positive")
        if not 0.0 <= self.saccade_min_s <= self.saccade_max_s:
            raise ValueError("GazeUserParams: need 0 ≤ saccade_min_s ≤ saccade_max_s")
        if not 0.0 <= self.blink_min_s <= self.blink_max_s:
            raise ValueError("GazeUserParams: need 0 ≤ blink_min_s ≤ blink_max_s")
        if self.blink_rate_per_min < 0 or (
                self.blink_rate_per_min > 0
                and not 60.0 / self.blink_rate_per_min > self.blink_mean_s()):
            raise ValueError("GazeUserParams: blinks would overlap (rate × duration ≥ 1)")
        for name in ("low_confidence_share", "low_confidence_threshold", "good_confidence_min",
                     "choice_object_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"GazeUserParams: {name} must be in [0, 1]")
        if self.good_confidence_min < self.low_confidence_threshold:
            raise ValueError("GazeUserParams: good samples must be above the threshold")
        for name in ("initial_glance_s", "grasp_lead_s", "hand_moving_speed",
                     "hand_moving_angular_speed", "tracker_noise_deg", "tracker_bias_deg",
                     "low_confidence_noise_deg", "head_rotation_amplitude_deg",
                     "head_translation_amplitude_m", "object_fixation_spread_m",
                     "robot_fixation_spread_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"GazeUserParams: {name} must not be negative")
        if not 0 < self.head_min_period_s <= self.head_max_period_s:
            raise ValueError("GazeUserParams: need 0 < head_min_period_s ≤ head_max_period_s")

    def shares(self) -> np.ndarray:
        """The five shares in the order of :data:`TARGETS`."""
        return np.array([self.goal_fixation_share, self.end_effector_share,
                         self.other_objects_share, self.table_share, self.robot_share])

    def saccade_mean_s(self) -> float:
        return 0.5 * (self.saccade_min_s + self.saccade_max_s)

    def blink_mean_s(self) -> float:
        return 0.5 * (self.blink_min_s + self.blink_max_s)


DEFAULT_PARAMS = GazeUserParams()


#: The largest free goal probability: just below 1, so that a free fixation is a draw that can
#: still land elsewhere (the other targets' probabilities are scaled by 1 − p).
MAX_FREE_GOAL_PROBABILITY = math.nextafter(1.0, 0.0)


def normal_trial_goal_share(params: GazeUserParams) -> float:
    """The goal share a normal (not no-goal) trial aims at: s' = s/(1 − r), s the share and r
    the no-goal rate, so that with the no-goal trials' 0 the share over all trials is s."""
    s, r = params.goal_fixation_share, params.no_goal_fixation_trial_rate
    return 0.0 if r >= 1.0 else min(s / (1.0 - r), 1.0)


def fixation_cycle(params: GazeUserParams) -> tuple[float, float]:
    """A free fixation's cycle (its saccade, then the fixation): the mean [s] and the squared
    coefficient of variation (the gamma fixation's variance mean²/shape plus the uniform
    saccade's (max − min)²/12, over the mean²)."""
    mean = params.fixation_mean_s + params.saccade_mean_s()
    variance = (params.fixation_mean_s ** 2 / params.fixation_shape
                + (params.saccade_max_s - params.saccade_min_s) ** 2 / 12.0)
    return mean, variance / mean ** 2


def expected_free_fixations(free_time_s: float, cycle_mean_s: float, cycle_cv2: float
                            ) -> float:
    """How many free fixations are expected to start in the next ``free_time_s`` [s], the one
    starting now included: N = R/c + (1 + cv²)/2, at least 1 (inf for an unbounded time).

    The fixations are a renewal process of cycle mean c (squared coefficient of variation cv²)
    started now, whose expected number of renewals in (0, R] is R/c + (cv² − 1)/2 once R is a
    cycle or two; with the one now that is the N above. (For R of less than a cycle the exact
    number is 1 + P(cycle < R), within 0.1 of N at the defaults.)
    """
    if math.isinf(free_time_s):
        return math.inf
    return max(free_time_s / cycle_mean_s + 0.5 * (1.0 + cycle_cv2), 1.0)


def free_goal_probability(target_share: float, fixations: int, goal_fixations: float,
                          free_to_come: float, forced_to_come: int) -> float:
    """Probability that the free fixation starting now picks the goal, such that the trial's
    share of fixations on the goal is expected to end at ``target_share`` (s).

    So far the trial has had n = ``fixations`` fixations, g = ``goal_fixations`` of them on the
    goal (the eyes count each free one as its goal probability, so g need not be whole:
    :mod:`drake_sa.humans.eyes`, "What goal_fixation_share means"). To come are
    N = ``free_to_come`` free fixations, this one included (at least 1), each taken to pick the
    goal with the same p, and F = ``forced_to_come`` forced ones (the glance, the grasp lead),
    on the goal; a forced fixation that finds the eyes already on the goal (probability p)
    extends that fixation rather than adding one. The share at the end is then

        f(p) = (g + p·N + F·(1 − p)) / (n + N + F·(1 − p)),

    monotone in p (its derivative's numerator, (N − F)(n + N + F) + F(g + F), does not depend on
    p). f(p) = s gives p = (s·(n + N + F) − g − F) / (N − F·(1 − s)); where no p in [0, 1]
    reaches s, p is the end of [0, 1] whose share is nearer. Then clipped to [0, 1)
    (:data:`MAX_FREE_GOAL_PROBABILITY`). N = inf (no estimate of the arrival: the rest of the
    trial unbounded, where the counts so far and the forced fixations weigh nothing) gives s.
    """
    s, n, g, N, F = target_share, fixations, goal_fixations, free_to_come, forced_to_come
    if not 0 <= g <= n or F < 0 or not N >= 1.0:
        raise ValueError(f"free_goal_probability: need 0 ≤ g ≤ n, F ≥ 0 and N ≥ 1, got "
                         f"n={n}, g={g}, N={N}, F={F}")
    if math.isinf(N):
        return float(min(max(s, 0.0), MAX_FREE_GOAL_PROBABILITY))

    def share(p: float) -> float:
        return (g + p * N + F * (1.0 - p)) / (n + N + F * (1.0 - p))

    slope = N - F * (1.0 - s)
    p = (s * (n + N + F) - g - F) / slope if slope != 0.0 else math.nan
    if not 0.0 <= p <= 1.0:  # out of reach: the nearer end (f is monotone)
        p = 0.0 if abs(share(0.0) - s) <= abs(share(1.0) - s) else 1.0
    return float(min(p, MAX_FREE_GOAL_PROBABILITY))


#: The fixation-target shares, which sum to 1.
SHARE_FIELDS = ("goal_fixation_share", "end_effector_share", "other_objects_share",
                "table_share", "robot_share")


def params_with(overrides: dict[str, float], base: GazeUserParams = DEFAULT_PARAMS
                ) -> GazeUserParams:
    """``base`` with ``overrides``; shares that are not overridden are rescaled to keep the sum 1.

    So a sweep can set ``goal_fixation_share`` alone: the other targets keep their proportions.
    """
    values = {**dataclasses.asdict(base), **overrides}
    fixed = [f for f in SHARE_FIELDS if f in overrides]
    free = [f for f in SHARE_FIELDS if f not in overrides]
    free_total = sum(values[f] for f in free)
    if fixed and free and free_total > 0:
        scale = (1.0 - sum(values[f] for f in fixed)) / free_total
        values.update({f: values[f] * scale for f in free})
    return GazeUserParams(**values)


def fixation_probabilities(params: GazeUserParams, num_objects: int, no_goal_trial: bool,
                           goal_probability: float | None = None) -> np.ndarray:
    """Probabilities (5,) that a free fixation picks each of :data:`TARGETS`.

    The goal's is ``goal_probability`` (:func:`free_goal_probability` of the trial so far; None:
    that of an unbounded trial, :func:`normal_trial_goal_share`), 0 in a no-goal trial. Non-goal
    targets share the rest in the ratios of their shares (so their shares of all fixations hold
    at any trial length); with a single object the other-objects share goes to the rest likewise.
    """
    shares = params.shares().copy()
    if num_objects < 2:
        shares[GazeLabel.OTHER_OBJECT] = 0.0
    rest = shares.copy()
    rest[GazeLabel.GOAL] = 0.0
    if rest.sum() <= 0.0:
        rest[GazeLabel.END_EFFECTOR] = 1.0
    rest /= rest.sum()
    if no_goal_trial:
        p_goal = 0.0
    elif goal_probability is None:
        p_goal = min(normal_trial_goal_share(params), MAX_FREE_GOAL_PROBABILITY)
    elif 0.0 <= goal_probability < 1.0:
        p_goal = float(goal_probability)
    else:
        raise ValueError(f"fixation_probabilities: goal probability {goal_probability} is "
                         "not in [0, 1)")
    probs = (1.0 - p_goal) * rest
    probs[GazeLabel.GOAL] = p_goal
    return probs


def choice_fixation_probabilities(params: GazeUserParams, num_objects: int,
                                  no_goal_trial: bool) -> np.ndarray:
    """Probabilities (5,) that a free fixation picks each of :data:`TARGETS` while the user
    chooses its goal: ``choice_object_share`` c on the objects, evenly (the goal c/G, the others
    c·(G − 1)/G; in a no-goal trial all of c on the others), the rest 1 − c on the gripper, the
    table and the arm in the ratio of their shares. Without an object to land on (a single
    object in a no-goal trial) c goes to the rest too."""
    rest = params.shares().copy()
    rest[[GazeLabel.GOAL, GazeLabel.OTHER_OBJECT]] = 0.0
    if rest.sum() <= 0.0:
        rest[GazeLabel.END_EFFECTOR] = 1.0
    rest /= rest.sum()
    c = params.choice_object_share
    others = num_objects - 1
    if no_goal_trial and others == 0:
        return rest
    probs = (1.0 - c) * rest
    if no_goal_trial:
        probs[GazeLabel.OTHER_OBJECT] = c
    else:
        probs[GazeLabel.GOAL] = c / num_objects
        probs[GazeLabel.OTHER_OBJECT] = c * others / num_objects
    return probs

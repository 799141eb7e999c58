"""Bayes over fixations: each fixation is evidence for the goal, as likely on it as people look
at a goal, on another object as they look at others (numpy only, vectorised over batch axes).

The attention model (:mod:`drake_sa.gaze.attention`) predicts which object a person is looking
at, which at a grasp is the object grasped; as a belief that drives the arm from the first frame
it is over-sure (one glance is most of its dwell). This filter asks instead what the gaze so far
says about the goal. Its observation model is the fixation process of people during a reach:
a fixation lands on the goal with rate λ_goal, on any one other object with rate λ_other, both
relative to "elsewhere" (the gripper, the arm, the table), so that

    p(sample | goal = g) ∝ r_else + λ_other·Σ_{j≠g} r_j + λ_goal·r_g                 (:func:`fixation_log_likelihood`)

where r_j is the sample's responsibility for object j and r_else for elsewhere
(:func:`drake_sa.gaze.attention.votes`, with the attention model's fitted σ and ρ). The rates are
per object, not a share of the candidates present, so the same numbers serve a table of 3 objects
and GAIPAT's stock of 23. Consecutive samples of one fixation are one observation, not many, so
each sample's log-likelihood counts with the weight w·min(dt, max_vote_s)/T_fix (T_fix the mean
fixation duration): a fixation of any length counts about w times. The belief is an HMM forward
filter on that evidence, with a goal-switch hazard and a floor (:func:`drake_sa.gaze.filters.hmm_step`),
from a uniform prior, so it is a posterior p(goal | gaze) whose product with the joystick's is
Bayes' rule for the two streams.

How much an object's responsibility outweighs elsewhere's follows from what elsewhere is. A
fixation on object j spreads as the kernel exp(−d_j/σ)/(2πσ²) around it; one elsewhere is, with
nothing else known, uniform over the view of area A. Their mixture with the shares above is
∝ 1/ρ + Σ_j λ_j(g)·exp(−d_j/σ) with ρ = A/(2πσ²) (:func:`uniform_elsewhere_ratio`): at an
object's centre, with λ relative to elsewhere, its odds move by nearly the full λ_goal/λ_other.
The simulation uses that ρ over the world image. Without a view (replay on GAIPAT's table plane)
ρ is the attention model's fitted one, under which even a sample at an object's centre is a
quarter elsewhere and a fixation moves its odds by at most 1.45.

Before the user's first input the goal is not yet chosen. People choosing among objects in view
look them over, and the item they look at last is the one they take (Krajbich et al. 2010), so
until the first input the filter lets the goal switch at ``choice_hazard_rate``, once per mean
fixation (1/T_fix): what the eyes looked at earlier in the choice fades within a fixation or
two, and what they look at when the user starts counts. After it, the hazard is ``hazard_rate``.
A caller that does not know when the user started (replay) never passes ``choosing``.

Defaults: HARMONIC (Aronson et al., IROS 2021, real gaze in shared manipulation): 16% of
fixations on the goal; ours: 12% on the other objects of a 4-object table (4% each, as the
simulated eyes), the other 72% elsewhere, so λ_goal = 0.16/0.72 and λ_other = 0.04/0.72: a
fixation on an object multiplies its odds against each other object by at most λ_goal/λ_other = 4.
T_fix = 0.3 s (natural-task fixations last 200–400 ms, Land & Hayhoe 2001). Hazard 0.25/s and
floor 0.01 as the HMM filter's; in the simulation the hazard is the robot belief's own goal-switch
rate (``belief.hazard_rate``, 0 by default): one goal process for both streams.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from drake_sa.gaze.attention import votes
from drake_sa.gaze.filters import hmm_step

#: HARMONIC's share of fixations on the goal, and ours on each of 3 other objects and elsewhere.
_GOAL_SHARE, _OTHER_SHARE, _ELSEWHERE_SHARE = 0.16, 0.04, 0.72
#: The mean fixation duration T_fix [s]: natural-task fixations last 200–400 ms (Land & Hayhoe
#: 2001).
_FIXATION_S = 0.3


@dataclasses.dataclass(frozen=True)
class FixationBayesParams:
    """σ (the gaze's distance unit) and ρ for the responsibilities, the fixation rates relative
    to elsewhere, the evidence weight per fixation, T_fix [s], the hazard [1/s] (and the one
    while the user chooses, module docstring) and the floor."""

    sigma: float
    elsewhere_ratio: float
    goal_rate: float = _GOAL_SHARE / _ELSEWHERE_SHARE
    other_rate: float = _OTHER_SHARE / _ELSEWHERE_SHARE
    weight: float = 1.0
    fixation_s: float = _FIXATION_S
    hazard_rate: float = 0.25
    choice_hazard_rate: float = 1.0 / _FIXATION_S
    floor: float = 0.01
    max_vote_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("sigma", "elsewhere_ratio", "goal_rate", "other_rate", "fixation_s",
                     "max_vote_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive, got {value}")
        for name in ("weight", "hazard_rate", "choice_hazard_rate", "floor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be >= 0, got {value}")


def uniform_elsewhere_ratio(sigma: float, view_area: float) -> float:
    """ρ = A/(2πσ²): an object's fixation density exp(−d/σ)/(2πσ²) at its centre over the
    density 1/A of a fixation elsewhere, uniform over a view of area A (σ and A in one unit)."""
    if not (math.isfinite(sigma) and sigma > 0.0 and math.isfinite(view_area)
            and view_area > 0.0):
        raise ValueError(f"sigma and view_area must be positive, got {sigma} and {view_area}")
    return view_area / (2.0 * math.pi * sigma**2)


def fixation_log_likelihood(responsibility: np.ndarray, goal_rate: float,
                            other_rate: float) -> np.ndarray:
    """log p(sample | goal = g) (..., G), up to a constant per sample, from the sample's
    responsibilities r (..., G) for the objects (the rest, 1 − Σ r, is elsewhere)."""
    r = np.asarray(responsibility, dtype=float)
    on_objects = r.sum(axis=-1, keepdims=True)
    baseline = (1.0 - on_objects) + other_rate * on_objects
    return np.log(baseline + (goal_rate - other_rate) * r)


def fixation_evidence(responsibility: np.ndarray, dt: np.ndarray | float,
                      params: FixationBayesParams, usable: np.ndarray | bool = True,
                      ) -> np.ndarray:
    """A sample's weighted log-likelihood w·min(dt, max_vote_s)/T_fix · log p(sample | g),
    (..., G); 0 for a sample that is not evidence (``usable`` (...,) False)."""
    weight = (params.weight * np.minimum(np.asarray(dt, dtype=float), params.max_vote_s)
              / params.fixation_s) * np.asarray(usable)
    log_lik = fixation_log_likelihood(responsibility, params.goal_rate, params.other_rate)
    return np.asarray(weight, dtype=float)[..., None] * log_lik


@dataclasses.dataclass(frozen=True)
class FixationBayesFilter:
    """The filter of the module docstring; the state is the belief (..., G)."""

    params: FixationBayesParams

    def initial_state(self, shape: int | tuple[int, ...]) -> np.ndarray:
        """The uniform belief over the last axis of ``shape``."""
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        return np.full(shape, 1.0 / shape[-1])

    def responsibilities(self, distance: np.ndarray) -> np.ndarray:
        """r (..., G) of samples at ``distance`` (..., G) from the objects (NaN: not in view)."""
        return votes(distance, self.params.sigma, self.params.elsewhere_ratio)

    def step(self, belief: np.ndarray, responsibility: np.ndarray | None,
             dt: np.ndarray | float, usable: np.ndarray | bool = True,
             choosing: bool = False) -> np.ndarray:
        """The hazard over dt (while the user is ``choosing``, the choice's), then the sample's
        evidence (None: a sample without evidence)."""
        p = self.params
        hazard = p.choice_hazard_rate if choosing else p.hazard_rate
        keep = np.exp(-hazard * np.asarray(dt, dtype=float))[..., None]
        num_goals = np.shape(belief)[-1]
        evidence = (0.0 if responsibility is None
                    else fixation_evidence(responsibility, dt, p, usable))
        return hmm_step(belief, keep, (1.0 - keep) / num_goals, evidence, p.floor)

    def distribution(self, belief: np.ndarray) -> np.ndarray:
        """p(goal | gaze so far): the state itself."""
        return np.array(belief, dtype=float)

"""The live gaze system and replay run one filter: FixationGoalLikelihood stepped frame by frame
and replay's vectorised engine over the whole recording give the same p(goal) on every sample,
for every filter (attention, hmm, kalman, last_frame, fixation_bayes, aggregate).

Tolerance 1e-12 on probabilities: both paths call the same functions of drake_sa.gaze, but the
live one normalises each frame and renormalises its belief in a slightly different order
(a − (peak + log Σ) against (a − peak) − log Σ, a floor of 1e-300 then a renormalisation), so
they agree to rounding: measured at most 2.2e-16 here. The filters forget, so this does not grow
with the recording. The samples are 1/32 s apart, so the recorded timestamps' differences equal
the live period exactly and dt adds no rounding of its own. A real change to a formula moves
these numbers by far more than 1e-12 (a tenth of a per cent of a hazard rate: ~1e-6).
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.evaluation.replay import model_params, predict, prepare
from drake_sa.gaze.systems.fixation_likelihood import FixationGoalLikelihood
from drake_sa.trackers.episodes import make_episode

PERIOD = 1.0 / 32.0
K = np.array([[829.0, 0.0, 640.0], [0.0, 800.0, 360.0], [0.0, 0.0, 1.0]])
CENTRES = np.array([[300.0, 300.0], [500.0, 320.0], [700.0, 280.0], [520.0, 500.0]])
#: replay's model name of each live filter
MODELS = {"attention": "attention", "hmm": "hmm", "kalman": "kalman", "last_frame": "none",
          "fixation_bayes": "fixation_bayes", "aggregate": "aggregate"}
TOLERANCE = 1e-12


def recording(samples: int = 320, seed: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, xy, confidence): gaze near one object, another every 2 s, with blinks (NaN, confidence
    0) and samples below the confidence threshold, which both paths must skip."""
    rng = np.random.default_rng(seed)
    t = np.arange(samples) * PERIOD
    goal = rng.integers(len(CENTRES), size=samples // 64 + 1)[np.arange(samples) // 64]
    xy = CENTRES[goal] + rng.normal(0.0, 40.0, (samples, 2))
    confidence = rng.uniform(0.3, 1.0, samples)
    blink = np.arange(samples) % 50 < 4
    xy[blink], confidence[blink] = np.nan, 0.0
    return t, xy, confidence


def online_beliefs(kind: str, t: np.ndarray, xy: np.ndarray, confidence: np.ndarray,
                   ) -> tuple[np.ndarray, float]:
    """gaze_belief (N, G) after each sample, stepping the system's periodic update; and its σ."""
    dut = FixationGoalLikelihood(len(CENTRES), K, None, DEFAULT_MIN_CONFIDENCE, kind,
                                 period=PERIOD)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("object_centres").FixValue(context, CENTRES.ravel())
    dut.GetInputPort("object_visible").FixValue(context, np.ones(len(CENTRES)))
    beliefs = np.empty((t.size, len(CENTRES)))
    for k in range(t.size):
        dut.GetInputPort("gaze_point").FixValue(context, [*xy[k], confidence[k], t[k]])
        context.SetTime(t[k])
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
        beliefs[k] = dut.GetOutputPort("gaze_belief").Eval(context)
    return beliefs, dut.sigma_px


def replay_beliefs(model: str, t: np.ndarray, xy: np.ndarray, confidence: np.ndarray,
                   sigma_px: float) -> np.ndarray:
    """replay's p(goal) (N, G) at every sample: an event at each sample's time, lead 0."""
    objects = {f"o{g}": c for g, c in enumerate(CENTRES)}
    episode = make_episode(t, xy, objects, [(float(v), "o0") for v in t],
                           gaze_confidence=confidence, units="px")
    prep = prepare([episode], [0.0], sigmas=[sigma_px])
    assert np.array_equal(prep.q_sample, np.arange(t.size))      # one query per sample
    return predict(prep, model, {**model_params(model, "px"), "sigma": None})


@pytest.mark.parametrize("kind", sorted(MODELS))
def test_the_live_system_and_replay_give_the_same_probabilities(kind):
    t, xy, confidence = recording()
    online, sigma_px = online_beliefs(kind, t, xy, confidence)
    replayed = replay_beliefs(MODELS[kind], t, xy, confidence, sigma_px)
    np.testing.assert_allclose(replayed, online, rtol=0.0, atol=TOLERANCE)
    # not trivially: the belief moves far from uniform (0.25; fixation_bayes, which counts a
    # fixation once and these samples 40 px from their object as partly elsewhere, to 0.39),
    # and blinks and low confidence occur
    assert np.max(online) > (0.35 if kind == "fixation_bayes" else 0.6)
    assert np.any(np.isnan(xy)) and np.any(confidence[np.isfinite(xy[:, 0])] < 0.6)

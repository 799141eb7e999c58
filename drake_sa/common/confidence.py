"""The tracker confidence below which a gaze sample carries no evidence.

One threshold for everyone who drops low-confidence gaze: the readers of recorded gaze
(:mod:`drake_sa.trackers`) and the models that weigh it (:mod:`drake_sa.gaze`). It lives here,
below both, because the readers come before the gaze models in the import order.
"""

#: Pupil's own tools drop gaze samples with confidence below 0.6, so a recording looks the same
#: here as in Pupil Player.
DEFAULT_MIN_CONFIDENCE = 0.6

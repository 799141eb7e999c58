"""Times FixationGoalLikelihood's periodic update (one 30 Hz frame) per filter at G objects.

    scripts/time-gaze-likelihood [G]    (this file, run in the checkout's venv; --help)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from drake_sa.gaze.filters import FilterKind
from drake_sa.gaze.systems.fixation_likelihood import FixationGoalLikelihood

K = np.array([[829.0, 0.0, 640.0], [0.0, 800.0, 360.0], [0.0, 0.0, 1.0]])


def _objects(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 1 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"must be in [1, 1000], got {value}")
    return value


def main() -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/time-gaze-likelihood",
        description="Times one 30 Hz frame of the online gaze likelihood (update and log "
        "belief) for each filter, over 3000 frames at G objects in a 1280x720 image.")
    parser.add_argument("objects", nargs="?", type=_objects, default=10, metavar="G",
                        help="the number of objects (default: %(default)s)")
    num = parser.parse_args().objects
    rng = np.random.default_rng(0)
    centres = rng.uniform([100, 100], [1180, 620], (num, 2))
    frames = 3000
    for kind in FilterKind:
        dut = FixationGoalLikelihood(num, K, 2.3, 0.6, kind, period=1 / 30)
        context = dut.CreateDefaultContext()
        dut.GetInputPort("object_centres").FixValue(context, centres.ravel())
        dut.GetInputPort("object_visible").FixValue(context, np.ones(num))
        dut.GetInputPort("robot_weight").FixValue(context, [0.1])
        gaze = centres[rng.integers(num, size=frames)] + rng.normal(0, 20, (frames, 2))
        start = time.perf_counter()
        for k in range(frames):
            dut.GetInputPort("gaze_point").FixValue(context, [*gaze[k], 0.9, k / 30])
            context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
            dut.GetOutputPort("log_gaze_belief").Eval(context)
        per_frame = (time.perf_counter() - start) / frames
        print(f"{kind:>9}: {1e3 * per_frame:.3f} ms per frame at {num} objects "
              "(update + log belief, input FixValue included)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

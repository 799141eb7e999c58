"""The time limit of a trial a person drives: it starts at their first input, and the page shows
what is left of it."""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Context, DiscreteValues, EventStatus, LeafSystem

from drake_sa.humans.systems.assistance_gate import engaged

#: The Meshcat panel's read-out of the time left in seconds (a slider the clock sets; Drake's
#: Meshcat has controls but no text element, and a slider shows its value). Short: the panel
#: cuts a label at about a dozen characters.
TIME_LEFT_SLIDER = "Time left"
#: How often the read-out is refreshed [s]: it shows tenths of a second, and each refresh is
#: a message to every page (a loaded page fell seconds behind at one per control tick).
SHOW_PERIOD = 0.1


def clock_start(start: float, t: float, V_user: np.ndarray, wait: float) -> float:
    """When the clock started: ``start`` once it has (not NaN), else now if the user's twist is
    an input (:func:`~drake_sa.humans.systems.assistance_gate.engaged`) or ``wait`` s have gone by
    without one, else NaN."""
    if not math.isnan(start):
        return start
    return t if engaged(False, V_user) or t >= wait else math.nan


def time_left(start: float, t: float, duration: float) -> float:
    """What is left of ``duration`` at ``t``: all of it before the clock started (``start``
    NaN), never below 0."""
    if math.isnan(start):
        return float(duration)
    return max(float(duration) - (t - start), 0.0)


class TrialClock(LeafSystem):
    """The trial's time limit, counted from the person's first input.

    A person at the Meshcat page needs a while to find the keys; the arm stays still until
    their first input (:class:`~drake_sa.humans.systems.assistance_gate.AssistanceGate`), and so
    does this clock: it starts at the first control tick at which the user's twist is an input,
    or after ``wait`` s without one. The trial ends once ``time_left`` reaches 0 (trial.py's
    monitor). With a ``meshcat``, every :data:`SHOW_PERIOD` it sets the panel's
    :data:`TIME_LEFT_SLIDER` to the time left (``duration`` until the clock starts).

    .. pydrake_system::

        name: TrialClock
        input_ports:
        - V_WE_user
        output_ports:
        - start_time
        - time_left

    ``V_WE_user`` is the user's twist [ω, v] (6); ``start_time`` (1) is when the clock started
    [s], NaN before; ``time_left`` (1) what is left of ``duration`` [s].
    """

    def __init__(self, duration: float, period: float, wait: float = 0.0,
                 meshcat: Meshcat | None = None):
        super().__init__()
        if not (duration > 0 and period > 0 and wait >= 0):
            raise ValueError("TrialClock: need a positive duration and period, and wait >= 0")
        self._duration, self._wait, self._meshcat = float(duration), float(wait), meshcat
        self._user = self.DeclareVectorInputPort("V_WE_user", 6)
        self._start = self.DeclareDiscreteState([math.nan])
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("start_time", self._start)
        self.DeclareVectorOutputPort("time_left", 1, self._calc_time_left,
                                     prerequisites_of_calc={self.xd_ticket(),
                                                            self.time_ticket()})
        if meshcat is not None:
            if TIME_LEFT_SLIDER in meshcat.GetSliderNames():
                meshcat.DeleteSlider(TIME_LEFT_SLIDER)
            meshcat.AddSlider(TIME_LEFT_SLIDER, 0.0, self._duration, 0.1, self._duration)
            self.DeclarePeriodicPublishEvent(SHOW_PERIOD, 0.0, self._show)
            self.DeclareForcedPublishEvent(self._show)

    def delete_controls(self) -> None:
        """Removes the read-out from the Meshcat panel."""
        if self._meshcat is not None:
            self._meshcat.DeleteSlider(TIME_LEFT_SLIDER, strict=False)

    def _start_time(self, context: Context) -> float:
        return float(context.get_discrete_state(self._start).GetAtIndex(0))

    def _update(self, context: Context, state: DiscreteValues) -> None:
        state.set_value(self._start, [clock_start(self._start_time(context), context.get_time(),
                                                  self._user.Eval(context), self._wait)])

    def _calc_time_left(self, context: Context, output) -> None:
        output.SetAtIndex(0, time_left(self._start_time(context), context.get_time(),
                                       self._duration))

    def _show(self, context: Context) -> EventStatus:
        self._meshcat.SetSliderValue(TIME_LEFT_SLIDER, round(time_left(
            self._start_time(context), context.get_time(), self._duration), 1))
        return EventStatus.Succeeded()

"""Fitting the replayed gaze models (:mod:`drake_sa.evaluation.replay`) by maximum likelihood,
and leave-one-participant-out cross-validation.

A fit maximises Σ log p_true over the chosen queries (events × leads) with a Nelder–Mead simplex
in log parameters (numpy, no SciPy): σ and, for ``kalman``, q (τ = √(r/q); r stays fixed, only
q/r matters); for ``hmm`` the hazard rate (w stays fixed: the update depends on w/σ only); for
``attention`` σ, ρ, τ_fast, τ_slow, κ and α (:data:`FIT_KEYS`). The baselines have one
calibration parameter each, fitted on a grid. Cross-validation leaves out one participant at a
time, so no person's data is both fitted and scored.

Two objectives (:data:`OBJECTIVES`): ``leads``, Σ log p_true over the lead queries (events ×
leads); ``over_time``, the belief the arm acts on all along the reach: Σ over events of each
event's mean log p_true over its over-time queries (each event once, however long its interval).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping

import numpy as np

from drake_sa.evaluation.replay import (
    BASELINES,
    DWELL_PRIORS_S,
    NEAREST_SCALES,
    Prepared,
    over_time_events,
    predict,
    predict_baseline,
    query_scores,
)

_log = logging.getLogger(__name__)


def nelder_mead(f: Callable[[np.ndarray], float], x0: np.ndarray, step: float = 0.5,
                iterations: int = 120, tol: float = 1e-4) -> tuple[np.ndarray, float]:
    """Minimises f from x0 with the Nelder–Mead simplex (standard coefficients); (x, f(x))."""
    x0 = np.asarray(x0, dtype=float)
    simplex = [x0] + [x0 + step * np.eye(x0.size)[i] for i in range(x0.size)]
    values = [f(x) for x in simplex]
    for _ in range(iterations):
        order = np.argsort(values)
        simplex, values = [simplex[i] for i in order], [values[i] for i in order]
        if abs(values[-1] - values[0]) <= tol * (1.0 + abs(values[0])):
            break
        centroid = np.mean(simplex[:-1], axis=0)
        reflected = centroid + (centroid - simplex[-1])
        f_r = f(reflected)
        if f_r < values[0]:
            expanded = centroid + 2.0 * (centroid - simplex[-1])
            f_e = f(expanded)
            simplex[-1], values[-1] = (expanded, f_e) if f_e < f_r else (reflected, f_r)
        elif f_r < values[-2]:
            simplex[-1], values[-1] = reflected, f_r
        else:
            contracted = centroid + 0.5 * (simplex[-1] - centroid)
            f_c = f(contracted)
            if f_c < values[-1]:
                simplex[-1], values[-1] = contracted, f_c
            else:  # shrink toward the best
                simplex = [simplex[0]] + [simplex[0] + 0.5 * (x - simplex[0]) for x in simplex[1:]]
                values = [values[0]] + [f(x) for x in simplex[1:]]
    best = int(np.argmin(values))
    return simplex[best], float(values[best])


OBJECTIVES = ("leads", "over_time")


def objective_terms(prep: Prepared, objective: str, train: np.ndarray | None = None,
                    ) -> tuple[Prepared, np.ndarray | None]:
    """The queries an objective sums log p_true over (``prep`` with only those, ascending) and
    their weights: ``leads``, the ``train`` lead queries, unweighted (None; the sum in the order
    it always had); ``over_time``, the ``train`` over-time queries weighted 1/(their event's
    count). A fit then predicts only the queries it scores."""
    train = np.ones(prep.num_queries, dtype=bool) if train is None else train
    if objective == "leads":
        return prep.select(train & prep.lead_queries), None
    if objective != "over_time":
        raise ValueError(f"unknown objective {objective!r}; expected one of {OBJECTIVES}")
    rows, event = over_time_events(prep)
    if not rows.size:
        raise ValueError("the over_time objective needs over-time queries (prepare's "
                         "over_time_step > 0)")
    weight = 1.0 / np.bincount(event)[event]
    keep = train[rows]
    return prep.select(rows[keep]), weight[keep]


def objective_value(log_p: np.ndarray, weight: np.ndarray | None) -> float:
    """Σ log p_true (an objective's queries', :func:`objective_terms`), weighted if so."""
    return float(np.sum(log_p) if weight is None else np.sum(log_p * weight))


#: The parameters each model's fit moves (in logs); the others stay as given.
FIT_KEYS = {"attention": ("sigma", "elsewhere_ratio", "tau_fast_s", "tau_slow_s", "kappa_slow",
                          "alpha_s"),
            "kalman": ("sigma", "q"), "hmm": ("sigma", "hazard_rate"), "none": ("sigma",),
            # The weight stays 1 (each fixation counts once) and T_fix and the floor as given:
            # the rates set how much a fixation tells.
            "fixation_bayes": ("sigma", "elsewhere_ratio", "goal_rate", "other_rate",
                               "hazard_rate"),
            # No memory or prior to fit: only where a vote lands.
            "aggregate": ("sigma", "elsewhere_ratio")}


def fit_model(prep: Prepared, model: str, start: Mapping, train: np.ndarray | None = None,
              iterations: int = 300, step: float = 0.3, objective: str = "leads",
              ) -> tuple[dict, float]:
    """Maximum likelihood: the parameters maximising the objective's Σ log p_true
    (:func:`objective_terms`) over the ``train`` queries (bool (Q,), default all), by
    Nelder–Mead in log parameters from ``start``; (params, Σ)."""
    scored, weight = objective_terms(prep, objective, train)
    keys = FIT_KEYS[model]

    def unpack(x: np.ndarray) -> dict:
        return {**start, **{k: math.exp(v) for k, v in zip(keys, x)}}

    def loss(x: np.ndarray) -> float:
        if np.any(np.abs(x) > 30):
            return math.inf
        _, log_p = query_scores(scored, predict(scored, model, unpack(x)))
        value = -objective_value(log_p, weight)
        return value if np.isfinite(value) else math.inf

    x, value = nelder_mead(loss, np.log([float(start[k]) for k in keys]), step=step,
                           iterations=iterations, tol=1e-6)
    return unpack(x), -value


def fit_baseline(prep: Prepared, name: str, train: np.ndarray | None = None,
                 objective: str = "leads") -> float:
    """The baseline's calibration parameter maximising the objective over ``train`` (a grid)."""
    scored, weight = objective_terms(prep, objective, train)
    grid = NEAREST_SCALES if name == "last_gaze_nearest" else DWELL_PRIORS_S
    totals = [objective_value(query_scores(scored, predict_baseline(scored, name, s))[1], weight)
              for s in grid]
    return float(grid[int(np.argmax(totals))])


def participant_folds(prep: Prepared) -> list[tuple[str, np.ndarray]]:
    """Leave one participant out: per participant (sorted), the mask (Q,) of its queries."""
    ids = np.array(prep.participants)[prep.q_episode]
    return [(pid, ids == pid) for pid in sorted(set(prep.participants))]


def cross_validate(prep: Prepared, model: str, start: Mapping, iterations: int = 300,
                   step: float = 0.3, objective: str = "leads",
                   ) -> tuple[dict[str, np.ndarray], list[dict]]:
    """Leave-one-participant-out predictions (Q, G) of the model and of each baseline, each fold
    fitted (to ``objective``) on the other participants from ``start`` (Nelder–Mead's first
    step ``step`` in log parameters; small when ``start`` is already a fit on all of them); and
    per fold {participant, model params, baseline params}."""
    out = {name: np.zeros(prep.candidates.shape) for name in (model,) + BASELINES}
    folds = []
    for pid, test in participant_folds(prep):
        params, _ = fit_model(prep, model, start, ~test, iterations, step, objective)
        out[model][test] = predict(prep, model, params)[test]
        record = {"participant": pid, "params": params}
        for name in BASELINES:
            scale = fit_baseline(prep, name, ~test, objective)
            out[name][test] = predict_baseline(prep, name, scale)[test]
            record[name] = scale
        folds.append(record)
        _log.info("fold %s: %s", pid, ", ".join(f"{k} {v:.4g}" for k, v in params.items()
                                                 if isinstance(v, float)))
    return out, folds

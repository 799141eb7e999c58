"""Goal belief: MaxEnt-IOC update, cap and floor, switch hazard, log-linear fusion.

Pure numpy, no Drake types. Beliefs are (G,) arrays over the goals, in log space (``log_b``) or
as probabilities (``b``) as each function states. See docs/model.md.
"""

from __future__ import annotations

import numpy as np


def logsumexp(x: np.ndarray) -> float:
    """log Σ exp(x), shifted by max(x) for stability; −inf if every entry is −inf."""
    x = np.asarray(x, dtype=float)
    peak = np.max(x)
    if not np.isfinite(peak):
        return float(peak)
    return float(peak + np.log(np.sum(np.exp(x - peak))))


def normalize_log(log_b: np.ndarray) -> np.ndarray:
    """log b − logsumexp(log b), so that Σ exp = 1. All −inf (no mass anywhere) gives uniform."""
    log_b = np.asarray(log_b, dtype=float)
    total = logsumexp(log_b)
    if total == -np.inf:
        return np.full(log_b.shape, -np.log(log_b.size))
    return log_b - total


def uniform_log(num_goals: int) -> np.ndarray:
    """log of the uniform belief over num_goals goals."""
    return np.full(num_goals, -np.log(num_goals))


def maxent_update(log_b: np.ndarray, q: np.ndarray, v: np.ndarray, dt: float,
                  dt_la: float = 0.1, beta: float = 1.0) -> np.ndarray:
    """One MaxEnt-IOC step: log b_g ← log b_g − β·(Q_g − V_g)·(dt/dt_la), normalised.

    Q_g = Q_g(x, u) is the goal's Q-value of the user's input over the look-ahead dt_la and
    V_g = V_g(x) its value; scaling by dt/dt_la makes the evidence per second independent of the
    control rate (the reference updates every tick with dt = dt_la implicitly, β = 1).
    For the "no living reward" variant pass v = Q_g(x, 0) (the Q-value of doing nothing), so an
    idle user moves no probability.
    """
    log_b = np.asarray(log_b, dtype=float)
    advantage = np.asarray(q, dtype=float) - np.asarray(v, dtype=float)
    return normalize_log(log_b - beta * advantage * (dt / dt_la))


def cap_and_floor(b: np.ndarray, cap: float = 0.99, *, floor: float,
                  spread: str = "even") -> np.ndarray:
    """Clip the largest probability at ``cap``, then raise every probability to at least ``floor``.

    Cap (as the reference's GoalPredictor.clip_prob): if max b > cap, set it to cap and hand the
    excess to the other goals. ``spread="even"`` (the reference) gives each of the G − 1 others
    the same share, (max b − cap)/(G − 1); ``spread="proportional"`` shares it in proportion to
    their mass (evenly if they have none). Only the single largest entry is capped, as there; with
    cap ≥ 1/2 it is the only one that can exceed the cap. G = 1 is returned unchanged.

    Floor (not in the reference): b ← floor + (1 − G·floor)·(b − floor)₊ / Σ(b − floor)₊, which
    lifts entries below the floor to it and shrinks the excess above the floor of all others by a
    common factor ≤ 1. It runs last but never raises any entry that was above the floor, so the
    cap still holds afterwards; both constraints hold together whenever floor ≤ 1/G ≤ cap.
    ``floor=0`` disables it. The input is renormalised first; the result sums to 1.
    """
    b = np.asarray(b, dtype=float)
    b = b / np.sum(b)
    num_goals = b.size
    if not 0.0 <= floor <= 1.0 / num_goals:
        raise ValueError(f"floor must be in [0, 1/G] = [0, {1.0 / num_goals}], got {floor}")
    if num_goals == 1:
        return b
    if cap < 1.0 / num_goals:
        raise ValueError(f"cap must be >= 1/G = {1.0 / num_goals}, got {cap}")

    out = b.copy()
    top = int(np.argmax(out))
    excess = out[top] - cap
    if excess > 0.0:
        others = np.arange(num_goals) != top
        other_mass = np.sum(out[others])
        if spread == "even" or other_mass <= 0.0:
            out[others] += excess / (num_goals - 1)
        elif spread == "proportional":
            out[others] += excess * out[others] / other_mass
        else:
            raise ValueError(f"spread must be 'even' or 'proportional', got {spread!r}")
        out[top] = cap

    if floor > 0.0:
        above = np.maximum(out - floor, 0.0)
        total_above = np.sum(above)
        if total_above <= 0.0:  # only possible when floor = 1/G: everything sits on the floor
            return np.full(num_goals, 1.0 / num_goals)
        out = floor + (1.0 - num_goals * floor) * above / total_above
    return out


def switch_hazard(b: np.ndarray, hazard_rate: float, dt: float) -> np.ndarray:
    """Mix toward uniform: b ← (1 − ε)·b + ε/G with ε = 1 − exp(−hazard_rate·dt).

    This is the prediction step of a goal that switches at rate ``hazard_rate`` [1/s] to a goal
    drawn uniformly. Because (1 − ε) = exp(−rate·dt) multiplies, two steps of dt/2 equal one of dt.
    """
    b = np.asarray(b, dtype=float)
    keep = np.exp(-hazard_rate * dt)
    return keep * b + (1.0 - keep) / b.size


def fuse_log_linear(log_ps: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted log-linear fusion of K beliefs: normalise(Σ_i w_i·log p_i), (G,) in log space.

    log_ps is (K, G), weights (K,). All weights 1 is the paper's product of experts; a weight of 0
    drops a stream entirely (even where its probability is 0).
    """
    log_ps = np.asarray(log_ps, dtype=float)
    weights = np.asarray(weights, dtype=float)
    # Drop zero-weight rows before multiplying so that 0·(−inf) cannot turn into NaN.
    used = weights != 0.0
    terms = weights[used, None] * log_ps[used]
    return normalize_log(np.sum(terms, axis=0))

"""The attention model of gaze → goal: soft votes for the objects looked at, forgotten at two
time scales, as a recursive filter (numpy only, vectorised over any leading batch axes).

Each usable gaze sample z votes for the object it probably looks at. It is on object i with
weight exp(−d_i/σ) (d_i the distance from z to the object's centre), or "elsewhere" (the gripper,
the background, an object that is no candidate) with weight 1/ρ, so its vote for i is the
responsibility

    r_i = exp(−d_i/σ) / (Σ_k exp(−d_k/σ) + 1/ρ)                                (:func:`votes`)

ρ is the ratio of the on-object peak density to the "elsewhere" density: a sample counts half for
an object and half for elsewhere where exp(−d/σ) = 1/ρ, i.e. at d = σ·ln ρ. The votes, weighted by
the sample's duration w = min(dt, ``max_vote_s``) so that the result does not depend on the frame
rate, are summed with exponential forgetting at two time scales:

    fast_i ← fast_i·exp(−dt/τ_fast) + w·r_i,     slow_i ← slow_i·exp(−dt/τ_slow) + w·r_i

(:meth:`AttentionFilter.step`; a frame without evidence only decays), and the soft dwell time is
n_i = fast_i + κ·slow_i seconds. The prediction over the candidates is the Dirichlet–multinomial
predictive with α seconds of prior dwell on each:

    p(goal = i) = (α + n_i) / Σ_k (α + n_k)                         (:meth:`AttentionFilter.distribution`)

a linear pool of the samples' votes, so the many fixations on something else (another object, the
gripper, the assembly) move probability only where they land, and a long stretch of weak evidence
does not turn into certainty as a product of likelihoods does.

Parameters (:class:`AttentionParams`) are fitted by maximum likelihood on real people's grasps
(:mod:`drake_sa.evaluation.fitting`); the package's fitted values are in ``attention_params.json``
(:func:`default_params`), with σ on the table plane in cm. Online, in a head camera, σ is an angle:
σ_deg = atan(σ_cm / D) at the viewing distance D (:func:`sigma_deg_from_cm`); ρ, the time constants,
κ and α carry over unchanged (ρ is a ratio of densities at the same σ).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

#: The fitted parameters shipped with the package.
PARAMS_FILE = Path(__file__).with_name("attention_params.json")
#: The viewing distance of the cm → degree conversion: a seated person's eyes to a block in the
#: stock of a table in front of them (eyes ~45 cm above the table and 15 cm behind its edge, the
#: block ~30 cm to the side and ~17 cm in), about 63 cm.
SEATED_VIEWING_DISTANCE_CM = 63.0


@dataclasses.dataclass(frozen=True)
class AttentionParams:
    """σ (the distance unit of the gaze), ρ (elsewhere ratio), τ_fast, τ_slow [s], κ, α [s]."""

    sigma: float
    elsewhere_ratio: float
    tau_fast_s: float
    tau_slow_s: float
    kappa_slow: float
    alpha_s: float
    max_vote_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("sigma", "elsewhere_ratio", "tau_fast_s", "tau_slow_s", "max_vote_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive, got {value}")
        for name in ("kappa_slow", "alpha_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be >= 0, got {value}")

    @property
    def half_vote_distance(self) -> float:
        """σ·ln ρ: the distance at which a lone sample counts half for an object."""
        return self.sigma * math.log(self.elsewhere_ratio)


def load_params(path: Path | str = PARAMS_FILE) -> tuple[AttentionParams, dict]:
    """(parameters, the whole JSON record) from a parameter file (``params`` holds the fields)."""
    record = json.loads(Path(path).read_text())
    return AttentionParams(**record["params"]), record


def default_params() -> AttentionParams:
    """The package's fitted parameters (σ in cm on the table plane)."""
    return load_params()[0]


#: The aggregate model's memory: e^(−60 s/τ) = 1 − 6e-8 over a minute's trial, no forgetting.
AGGREGATE_MEMORY_S = 1e9
#: The aggregate model's prior dwell per object [s].
AGGREGATE_PRIOR_S = 1e-3


def aggregate_params(params: AttentionParams | None = None) -> AttentionParams:
    """Aggregate gaze (Aronson et al., IROS 2021): the share of the votes each object has had
    so far, no forgetting and no slow term; σ and ρ are ``params``' (default: the package's
    fitted ones). The prior is a millisecond of dwell, so that an object not yet looked at has
    a finite log p; the shares are otherwise untouched. Its belief is near certain of the first
    object looked at: a benchmark of how decisive gaze is, not a belief to drive the arm with."""
    params = default_params() if params is None else params
    return dataclasses.replace(params, tau_fast_s=AGGREGATE_MEMORY_S,
                               tau_slow_s=AGGREGATE_MEMORY_S, kappa_slow=0.0,
                               alpha_s=AGGREGATE_PRIOR_S)


def sigma_deg_from_cm(sigma_cm: float, viewing_distance_cm: float = SEATED_VIEWING_DISTANCE_CM,
                      ) -> float:
    """σ on a plane facing the eye at distance D → visual angle: atan(σ_cm / D) in degrees."""
    if not (sigma_cm > 0.0 and viewing_distance_cm > 0.0):
        raise ValueError(f"sigma_cm and the distance must be positive, got {sigma_cm}, "
                         f"{viewing_distance_cm}")
    return math.degrees(math.atan(sigma_cm / viewing_distance_cm))


def votes(distance: np.ndarray, sigma: float, elsewhere_ratio: float) -> np.ndarray:
    """Responsibilities r (..., G) from distances (..., G) to the objects' centres.

    NaN (unknown position, or no such object) gets no vote and does not compete; a row whose
    distances are all NaN gives zeros. Computed as exp(m − d/σ)/(Σ exp(m − d/σ) + exp(m)/ρ) with
    m = min d/σ, so a gaze point far from everything gives votes → 0 (elsewhere), never 0/0.
    """
    scaled = np.asarray(distance, dtype=float) / sigma
    known = np.isfinite(scaled)
    nearest = np.min(np.where(known, scaled, np.inf), axis=-1, keepdims=True)
    nearest = np.where(np.isfinite(nearest), nearest, 0.0)
    kernel = np.where(known, np.exp(nearest - np.where(known, scaled, 0.0)), 0.0)
    elsewhere = np.exp(np.minimum(nearest, 700.0)) / elsewhere_ratio   # e^700: votes ~ 0 anyway
    return kernel / (kernel.sum(axis=-1, keepdims=True) + elsewhere)


@dataclasses.dataclass(frozen=True)
class AttentionState:
    """The two forgotten vote sums, fast and slow, (..., G) seconds."""

    fast: np.ndarray
    slow: np.ndarray


@dataclasses.dataclass(frozen=True)
class AttentionFilter:
    """The recursive filter of the module docstring; every array may have leading batch axes."""

    params: AttentionParams

    def initial_state(self, shape: int | tuple[int, ...]) -> AttentionState:
        """No dwell yet: zeros of ``shape`` (G or (..., G))."""
        return AttentionState(np.zeros(shape), np.zeros(shape))

    def decay(self, state: AttentionState, dt: np.ndarray | float) -> AttentionState:
        """Forgetting over dt (scalar or (...,) per batch row) without evidence."""
        dt = np.asarray(dt, dtype=float)[..., None]
        return AttentionState(state.fast * np.exp(-dt / self.params.tau_fast_s),
                              state.slow * np.exp(-dt / self.params.tau_slow_s))

    def step(self, state: AttentionState, distance: np.ndarray | None,
             dt: np.ndarray | float, usable: np.ndarray | bool = True) -> AttentionState:
        """Decay over dt, then add the frame's votes weighted by min(dt, max_vote_s).

        ``distance`` (..., G) to the objects (NaN: unknown), or None for a frame without evidence;
        ``usable`` (...,) marks the batch rows whose frame is evidence.
        """
        if distance is None:
            return self.decay(state, dt)
        return self.accumulate(state, self.weighted_votes(distance, dt, usable), dt)

    def weighted_votes(self, distance: np.ndarray, dt: np.ndarray | float,
                       usable: np.ndarray | bool = True) -> np.ndarray:
        """A frame's votes times min(dt, max_vote_s) (0 where not usable), (..., G); for many
        frames at once (..., T, G) with dt (..., T)."""
        p = self.params
        weight = np.minimum(np.asarray(dt, dtype=float), p.max_vote_s) * np.asarray(usable)
        return votes(distance, p.sigma, p.elsewhere_ratio) * np.asarray(weight, dtype=float)[..., None]

    def accumulate(self, state: AttentionState, weighted_votes: np.ndarray,
                   dt: np.ndarray | float) -> AttentionState:
        """Decay over dt, then add votes already weighted (:meth:`weighted_votes`)."""
        state = self.decay(state, dt)
        return AttentionState(state.fast + weighted_votes, state.slow + weighted_votes)

    def dwell(self, state: AttentionState) -> np.ndarray:
        """n = fast + κ·slow (..., G) seconds."""
        return state.fast + self.params.kappa_slow * state.slow

    def distribution(self, state: AttentionState, candidates: np.ndarray | None = None,
                     ) -> np.ndarray:
        """p (..., G) = (α + n)/Σ(α + n) over ``candidates`` (bool (..., G); default all), 0 elsewhere
        (all 0 for a row without candidates)."""
        n = self.dwell(state) + self.params.alpha_s
        if candidates is not None:
            n = np.where(candidates, n, 0.0)
        total = n.sum(axis=-1, keepdims=True)
        chosen = np.ones_like(n) if candidates is None else np.asarray(candidates, dtype=float)
        uniform = chosen / np.maximum(chosen.sum(axis=-1, keepdims=True), 1.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 0.0, n / total, uniform)


def params_record(params: AttentionParams, extra: Mapping) -> dict:
    """The JSON record of a parameter file: ``params`` and the provenance in ``extra``."""
    return {"params": dataclasses.asdict(params), **extra}

"""``drake-sa replay``: score the gaze goal predictor on recorded episodes (numpy only, no Drake).

The scoring itself is :mod:`drake_sa.evaluation.replay`; this module is its command line.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from drake_sa.errors import ReplayError
from drake_sa.evaluation.replay import (DEFAULT_LEADS, DEFAULT_SIGMA, FILTERS, PUPIL_WORLD_K,
                                        LastFrameFilter, filter_params, fit, make_filter,
                                        score_episode, summarize)
from drake_sa.gaze.likelihood import sigma_pixels
from drake_sa.trackers.episodes import Episode, read_episode
from drake_sa.trackers.pupil import DEFAULT_MIN_CONFIDENCE


def _leads(text: str) -> list[float]:
    try:
        leads = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated seconds, got {text!r}") from None
    if not leads or any(not (np.isfinite(L) and L >= 0) for L in leads):
        raise argparse.ArgumentTypeError(f"lead times must be >= 0 seconds, got {text!r}")
    return leads


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Registers ``drake-sa replay``."""
    p = subparsers.add_parser(
        "replay", help="score the gaze goal predictor on recorded episodes",
        description="Run the fixation-to-goal likelihood and a smoothing filter over recorded "
        "gaze episodes (folders of gaze.csv, objects.csv, events.csv, episode.json) and score the "
        "prediction of each event's goal at lead times before it.")
    p.add_argument("episodes", nargs="+", type=Path, metavar="EPISODE", help="episode folders")
    p.add_argument("--sigma", type=float, default=None,
                   help="σ of the likelihood in the episodes' units (default: episode.json's, "
                   "else per unit: " + ", ".join(f"{u} {s:.3g}" for u, s in DEFAULT_SIGMA.items())
                   + ")")
    p.add_argument("--sigma-deg", type=float, default=None,
                   help="σ in degrees, converted to pixels with --intrinsics (px episodes only)")
    p.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"),
                   default=None, help="world camera intrinsics for --sigma-deg (default: Pupil "
                   "Core's 1280x720 world camera)")
    p.add_argument("--filter", choices=FILTERS, default="hmm",
                   help="smoothing (default: %(default)s; none: the last frame)")
    p.add_argument("--q", type=float, default=None, help="kalman: process noise rate [1/s]")
    p.add_argument("--r", type=float, default=None, help="kalman: measurement noise density [s]")
    p.add_argument("--hazard-rate", type=float, default=None, help="hmm: goal switch rate [1/s]")
    p.add_argument("--likelihood-weight", type=float, default=None,
                   help="hmm: weight per second of evidence")
    p.add_argument("--floor", type=float, default=None, help="hmm: probability floor")
    p.add_argument("--min-confidence", type=float, default=DEFAULT_MIN_CONFIDENCE,
                   help="drop gaze below this confidence (default: %(default)s)")
    p.add_argument("--leads", type=_leads, default=list(DEFAULT_LEADS),
                   help="comma-separated lead times [s] (default: 0,0.25,0.5,1,2)")
    p.add_argument("--fit", action="store_true",
                   help="fit σ (and the filter's time constant or hazard rate) by maximum "
                   "likelihood on these episodes, then score with the fitted values")
    p.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the report here")
    p.set_defaults(run=run)
    return p


def _sigma_for(args: argparse.Namespace, episode: Episode) -> float:
    if args.sigma is not None:
        if not (np.isfinite(args.sigma) and args.sigma > 0):
            raise ReplayError(f"--sigma must be positive, got {args.sigma}")
        return args.sigma
    if args.sigma_deg is not None:
        if episode.units != "px":
            raise ReplayError(f"{episode.name}: --sigma-deg needs an episode in px, "
                              f"not {episode.units}")
        K = PUPIL_WORLD_K if args.intrinsics is None else np.array(
            [[args.intrinsics[0], 0, args.intrinsics[2]], [0, args.intrinsics[1], args.intrinsics[3]],
             [0, 0, 1]])
        try:
            return sigma_pixels(args.sigma_deg, K)
        except ValueError as e:
            raise ReplayError(f"--sigma-deg/--intrinsics: {e}") from None
    return episode.sigma if episode.sigma is not None else DEFAULT_SIGMA[episode.units]


def _print_table(report: dict, sigma_text: str, filter_text: str) -> None:
    print(f"{report['events']} events; sigma {sigma_text}; filter {filter_text}")
    print(f"{'lead [s]':>8}  {'accuracy':>8}  {'mean log p':>10}  {'chance':>6}  {'nearest':>7}")
    for key in report["accuracy"]:
        def fmt(v: float | None, width: int, digits: int = 3) -> str:
            return f"{'-':>{width}}" if v is None else f"{v:>{width}.{digits}f}"
        print(f"{key:>8}  {fmt(report['accuracy'][key], 8)}  "
              f"{fmt(report['mean_log_p_true'][key], 10)}  {fmt(report['chance'][key], 6)}  "
              f"{fmt(report['baselines']['last_gaze_nearest'][key], 7)}")


def run(args: argparse.Namespace) -> int:
    """The ``replay`` subcommand: reads, (fits,) scores, prints the table, writes --json."""
    episodes = [read_episode(path) for path in args.episodes]
    units = {ep.units for ep in episodes}
    try:
        goal_filter = make_filter(args.filter, q=args.q, r=args.r, hazard_rate=args.hazard_rate,
                                  likelihood_weight=args.likelihood_weight, floor=args.floor) \
            if args.filter != "none" else LastFrameFilter()
        if args.filter == "kalman" and any(v is not None for v in (args.hazard_rate,
                                                                   args.likelihood_weight, args.floor)):
            raise ValueError("--hazard-rate, --likelihood-weight and --floor are hmm options")
    except (TypeError, ValueError) as e:
        raise ReplayError(f"--filter {args.filter}: {e}") from None
    sigmas = [_sigma_for(args, ep) for ep in episodes]
    report: dict
    if args.fit:
        if len(units) > 1:
            raise ReplayError(f"--fit needs episodes in one unit, got {', '.join(sorted(units))}")
        sigma, goal_filter, log_lik = fit(episodes, args.filter, goal_filter,
                                          float(np.exp(np.mean(np.log(sigmas)))), args.leads,
                                          args.min_confidence)
        sigmas = [sigma] * len(episodes)
    scores = [score_episode(ep, s, goal_filter, args.leads, args.min_confidence)
              for ep, s in zip(episodes, sigmas)]
    report = summarize(scores, args.leads)
    report["sigma"] = {ep.name or str(path): s for ep, s, path in zip(episodes, sigmas, args.episodes)}
    report["units"] = sorted(units)
    report["filter"] = {"kind": args.filter, **filter_params(goal_filter)}
    if args.fit:
        report["fit"] = {"sigma": sigmas[0], "units": next(iter(units)),
                         "filter": report["filter"], "sum_log_p_true": log_lik}
    sigma_text = ", ".join(sorted({f"{s:.4g}" for s in sigmas})) + " " + "/".join(sorted(units))
    filter_text = args.filter + "".join(f" {k}={v:.4g}" for k, v in filter_params(goal_filter).items())
    if args.fit:
        print(f"fitted by maximum likelihood on {len(episodes)} episode(s): sigma {sigmas[0]:.4g} "
              f"{next(iter(units))}; " + filter_text)
    _print_table(report, sigma_text, filter_text)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0

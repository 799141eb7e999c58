"""``drake-sa replay``: score gaze goal models on recorded episodes (numpy only, no Drake).

The scoring itself is :mod:`drake_sa.evaluation.replay` and the fitting
:mod:`drake_sa.evaluation.fitting`; this module is their command line.

Before any work, the output paths are checked (a file name in a writable folder for --json,
--per-event and --save-params; a folder that is or can be made for --plots), so a long run
cannot end in a traceback. An episode without usable gaze (no sample with a position,
confidence at or above --min-confidence, a known object and a duration) is left out of the
scores with a warning, and the report counts it: ``warnings.episodes_without_gaze`` (and
``excluded_episodes`` names them); ``warnings.queries_without_gaze`` counts the scored
(event, lead) queries with no evidence before them, where every model gives its prior
(``over_time.queries_without_gaze`` the over-time ones). --sigma is in the episodes' units, so
it needs episodes that share one.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from drake_sa.cli.outputs import check_out_dir, check_out_file, integer, nonempty_path, number
from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.common.yaml_schema import Range
from drake_sa.errors import ReplayError
from drake_sa.evaluation.fitting import OBJECTIVES, cross_validate, fit_baseline, fit_model
from drake_sa.evaluation.replay import (
    BASELINES,
    DEFAULT_LEADS,
    DEFAULT_OVER_TIME_STEP_S,
    DEFAULT_SIGMA,
    MODELS,
    PUPIL_WORLD_K,
    Prepared,
    evidence_counts,
    model_params,
    per_event_rows,
    predict,
    predict_baseline,
    prepare,
    queries_without_gaze,
    report_for,
)
from drake_sa.gaze.attention import PARAMS_FILE, AttentionParams, params_record
from drake_sa.gaze.likelihood import sigma_pixels
from drake_sa.trackers.episodes import Episode, read_episode

_log = logging.getLogger(__name__)

#: The fit's value in the report, per objective.
OBJECTIVE_KEYS = {"leads": "sum_log_p_true", "over_time": "sum_over_events_time_averaged_log_p_true"}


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
        "replay", help="score gaze goal models on recorded episodes",
        description="Run a gaze goal model over recorded gaze episodes (folders of gaze.csv, "
        "objects.csv, events.csv, episode.json) and score its prediction of each event's goal at "
        "lead times before it, and over time (every --over-time-step from the previous grasp), "
        "with two baselines (the candidate nearest the last confident sample; the most "
        "dwelled-on candidate of the last 5 s).")
    p.add_argument("episodes", nargs="+", type=nonempty_path, metavar="EPISODE",
                   help="episode folders")
    p.add_argument("--model", choices=MODELS, default=None,
                   help="attention (default: soft dwell votes with two-time-scale forgetting, "
                   "the package's fitted parameters), kalman or hmm (the per-frame exp(-d/sigma) "
                   "likelihood smoothed), none (the last frame)")
    p.add_argument("--filter", choices=MODELS[1:], default=None, help="same as --model")
    p.add_argument("--params", type=nonempty_path, default=None, metavar="JSON",
                   help=f"attention: a parameter file (default: {PARAMS_FILE.name} in the package)")
    p.add_argument("--sigma", type=float, default=None,
                   help="sigma in the episodes' units (default: attention's fitted one; else "
                   "episode.json's, else per unit: "
                   + ", ".join(f"{u} {s:.3g}" for u, s in DEFAULT_SIGMA.items()) + ")")
    p.add_argument("--sigma-deg", type=float, default=None,
                   help="sigma in degrees, converted to pixels with --intrinsics (px episodes only)")
    p.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"),
                   default=None, help="world camera intrinsics for --sigma-deg (default: Pupil "
                   "Core's 1280x720 world camera)")
    p.add_argument("--q", type=float, default=None, help="kalman: process noise rate [1/s]")
    p.add_argument("--r", type=float, default=None, help="kalman: measurement noise density [s]")
    p.add_argument("--hazard-rate", type=float, default=None, help="hmm: goal switch rate [1/s]")
    p.add_argument("--likelihood-weight", type=float, default=None,
                   help="hmm: weight per second of evidence")
    p.add_argument("--floor", type=number(Range(0.0, 1.0, why="a probability")), default=None,
                   help="hmm: probability floor, at most 1/(the episodes' objects)")
    p.add_argument("--min-confidence", type=number(Range(0.0, 1.0, why="a tracker confidence")),
                   default=DEFAULT_MIN_CONFIDENCE,
                   help="drop gaze below this confidence (default: %(default)s)")
    p.add_argument("--leads", type=_leads, default=list(DEFAULT_LEADS),
                   help="comma-separated lead times [s] (default: 0,0.25,0.5,1,2)")
    p.add_argument("--over-time-step", type=float, default=DEFAULT_OVER_TIME_STEP_S,
                   metavar="S", help="also score the belief every S seconds from the previous "
                   "grasp (the first gaze sample for the first) up to each grasp; 0: leads only "
                   "(default: %(default)s)")
    p.add_argument("--objective", choices=OBJECTIVES, default="leads",
                   help="what --fit and --cv maximise: leads, the sum of log p(true) at the "
                   "leads; over_time, the time-averaged log p(true) per event, summed over "
                   "events (default: %(default)s)")
    p.add_argument("--fit", action="store_true",
                   help="fit the model's parameters by maximum likelihood on these episodes, then "
                   "score with them (in-sample)")
    p.add_argument("--cv", choices=("participants",), default=None,
                   help="leave one participant out: fit on the others, score the one left out "
                   "(participant from episode.json, else one per episode)")
    p.add_argument("--by", choices=("configuration",), default=None,
                   help="configuration: score the episodes of each eye-tracker configuration "
                   "(episode.json's configuration: head_mounted, remote, ...) separately, one "
                   "table each, with the same parameters: the package's (or --params), or with "
                   "--fit fitted on the first configuration only (head_mounted when present), "
                   "and the baselines calibrated on it too, so the others are transfer tests")
    p.add_argument("--iterations", type=integer(Range(1, 100_000, integer=True)), default=300,
                   metavar="N",
                   help="Nelder-Mead iterations per fit (default: %(default)s)")
    p.add_argument("--step", type=number(Range(0.0, 10.0, "in log parameters",
                                               lo_open=True)), default=0.3, metavar="S",
                   help="Nelder-Mead's first step in log parameters (default: %(default)s; "
                   "smaller when the start is already near the optimum)")
    p.add_argument("--save-params", type=nonempty_path, default=None, metavar="JSON",
                   help="with --fit and --model attention: write the fitted parameter file")
    p.add_argument("--bootstrap", type=integer(Range(1, 1_000_000, integer=True)), default=2000,
                   metavar="N",
                   help="bootstrap draws over participants for the 95%% intervals "
                   "(default: %(default)s)")
    p.add_argument("--json", type=nonempty_path, default=None, metavar="PATH",
                   help="write the report here")
    p.add_argument("--per-event", type=nonempty_path, default=None, metavar="CSV",
                   help="write episode, event, lead, true, predicted, p_true per query")
    p.add_argument("--plots", type=nonempty_path, default=None, metavar="DIR",
                   help="write accuracy_vs_lead.png, reliability.png and (over time) "
                   "reliability_over_time.png here")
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


def _write(path: Path, flag: str, write: Callable[[Path], None]) -> None:
    """Makes the folder and writes; an OS error (disk full, say) names the flag."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(path)
    except OSError as e:
        raise ReplayError(f"{flag} {path}: cannot write ({e.strerror or e})") from None


def _leave_out_without_gaze(args: argparse.Namespace, episodes: list[Episode],
                            paths: list[Path], sigmas: list[float], prep: Prepared,
                            ) -> tuple[list[Episode], list[Path], list[float], Prepared, list[str]]:
    """Drops the episodes without usable gaze (each logged) and prepares the rest again; also
    returns the names of those left out. None usable is an error."""
    counts = evidence_counts(prep)
    if np.all(counts > 0):
        return episodes, paths, sigmas, prep, []
    left_out = []
    for k in np.flatnonzero(counts == 0):
        left_out.append(episodes[k].name or str(paths[k]))
        _log.warning("%s: no usable gaze (%d samples, none with a position, confidence >= %g, "
                     "a known object and a duration); left out of the scores", paths[k],
                     episodes[k].gaze_t.size, args.min_confidence)
    keep = np.flatnonzero(counts > 0)
    if not keep.size:
        raise ReplayError(f"no episode has usable gaze (a sample with a position, confidence >= "
                          f"{args.min_confidence:g} and a known object): {', '.join(left_out)}")
    episodes, paths, sigmas = ([v[k] for k in keep] for v in (episodes, paths, sigmas))
    return episodes, paths, sigmas, prepare(episodes, args.leads, args.min_confidence, sigmas,
                                            args.over_time_step), left_out


def _start_params(args: argparse.Namespace, model: str, unit: str) -> dict:
    params = model_params(model, unit)
    if model == "attention":
        if args.params is not None:
            from drake_sa.gaze.attention import load_params
            try:
                loaded, record = load_params(args.params)
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise ReplayError(f"--params {args.params}: {e}") from None
            scale = DEFAULT_SIGMA[unit] / DEFAULT_SIGMA[record.get("units", "cm")]
            params.update({k: v for k, v in vars(loaded).items() if k != "max_vote_s"})
            params["sigma"] = loaded.sigma * scale
        if args.sigma is not None or args.sigma_deg is not None:
            params["sigma"] = None
    else:
        params["sigma"] = None                     # each episode's (see _sigma_for)
    for key, value in (("q", args.q), ("r", args.r), ("hazard_rate", args.hazard_rate),
                       ("likelihood_weight", args.likelihood_weight), ("floor", args.floor)):
        if value is not None:
            if key not in params:
                raise ReplayError(f"--{key.replace('_', '-')} is not an option of --model {model}")
            if not (np.isfinite(value) and value >= 0):
                raise ReplayError(f"--{key.replace('_', '-')} must be >= 0, got {value}")
            params[key] = value
    return params


def _fmt(v: float | None, width: int, digits: int = 3) -> str:
    return f"{'-':>{width}}" if v is None or not np.isfinite(v) else f"{v:>{width}.{digits}f}"


def _print_table(report: dict, model: str, header: str) -> None:
    print(header)
    names = [model] + list(BASELINES)
    print(f"{'lead [s]':>8}  {'chance':>6}  " + "  ".join(f"{n[:17]:>17} acc / log p" for n in names))
    for key in report["chance"]:
        cells = []
        for n in names:
            m = report["models"][n]
            cells.append(f"{_fmt(m['accuracy'][key], 11)} / {_fmt(m['mean_log_p_true'][key], 5, 2)}")
        print(f"{key:>8}  {_fmt(report['chance'][key], 6)}  " + "  ".join(cells))
    m = report["models"][model]
    ci = ", ".join(f"{k}: {_fmt(a[0], 0)}-{_fmt(a[1], 0)}" for k, a in m["accuracy_ci"].items()
                   if a[0] is not None and np.isfinite(a[0]))
    if ci:
        print(f"{model} accuracy, 95% interval over participants: {ci}")
    print(f"{model} ECE per lead: " + ", ".join(f"{k} {v:.3f}" for k, v in m["ece"].items()))
    if "over_time" in report:
        _print_over_time(report, names)


def _print_over_time(report: dict, names: list[str]) -> None:
    """The over-time figures, a row per model: log p(true) with its interval, Brier, ECE and
    accuracy, log p by quarter of the interval, and the early peak."""
    ot = report["over_time"]
    print(f"over time: every {ot['step_s']:g} s from the previous grasp to each grasp "
          f"({ot['queries']:,} queries, {ot['events']} events; per event, then over events)")
    print(f"{'model':>17}  {'log p [95%]':>21}  {'Brier':>5}  {'ECE':>5}  {'acc':>5}  "
          f"{'log p by quarter 0-25 .. 75-100%':>32}  {'peak 0.2 s mean/p90':>19}")
    for n in names:
        m = report["models"][n]["over_time"]
        ci = f"[{_fmt(m['log_p_true_ci'][0], 0, 2)}, {_fmt(m['log_p_true_ci'][1], 0, 2)}]"
        quarters = " ".join(_fmt(q["log_p_true"], 7, 2) for q in m["by_quarter"])
        print(f"{n[:17]:>17}  {_fmt(m['log_p_true'], 6, 2)} {ci:>14}  {_fmt(m['brier'], 5)}  "
              f"{_fmt(m['ece'], 5)}  {_fmt(m['accuracy'], 5)}  {quarters:>32}  "
              f"{_fmt(m['early_peak_mean'], 9)}/{_fmt(m['early_peak_p90'], 0)}")
    c = ot["chance"]
    print(f"{'chance':>17}  {_fmt(c['log_p_true'], 6, 2)} {'':>14}  {_fmt(c['brier'], 5)}  "
          f"{'':>5}  {_fmt(c['accuracy'], 5)}")


def replay_colors(names: list[str]) -> dict:
    """The replay plots' colours, none a study condition's: the gaze models the spare entries
    of the cycle, the baselines :data:`~drake_sa.evaluation.plots.BASELINE_COLORS`, chance and
    "perfect" the reference grey. Before, the series took the cycle by index, so the first
    model was drawn in teleop's blue and chance in a condition's colour."""
    from drake_sa.evaluation import plots
    from drake_sa.evaluation.replay import BASELINES
    from drake_sa.sim.conditions import CONDITIONS

    spare = plots.COLORS[len(CONDITIONS):]
    colors, models = {}, 0
    for name in names:
        if name in ("chance", "perfect"):
            colors[name] = plots.REFERENCE_COLOR
        elif name in BASELINES:
            colors[name] = plots.BASELINE_COLORS[BASELINES.index(name) % len(plots.BASELINE_COLORS)]
        else:
            colors[name] = spare[models % len(spare)]
            models += 1
    return colors


def _ordered_colors(names: list[str]) -> dict:
    """An ordered series (leads, quarters) dark to light, "perfect" the reference grey."""
    from drake_sa.evaluation import plots

    ordered = [n for n in names if n != "perfect"]
    colors = dict(zip(ordered, plots.sequential_colors(len(ordered))))
    colors["perfect"] = plots.REFERENCE_COLOR
    return colors


def _plots(folder: Path, report: dict, model: str) -> None:
    from drake_sa.evaluation.plots import errorbar_chart
    folder.mkdir(parents=True, exist_ok=True)
    leads = np.array(report["leads_s"])
    series = {}
    for name, m in report["models"].items():
        est = np.array([m["accuracy"][k] for k in m["accuracy"]])
        ci = np.array([[np.nan if v is None else v for v in m["accuracy_ci"][k]]
                       for k in m["accuracy"]])
        series[name] = (est, np.where(np.isfinite(ci[:, 0]), ci[:, 0], est),
                        np.where(np.isfinite(ci[:, 1]), ci[:, 1], est))
    chance = np.array(list(report["chance"].values()))
    series["chance"] = (chance, chance, chance)
    errorbar_chart(leads, series, title="Goal accuracy before the event (95% over participants)",
                   xlabel="lead before the event [s]", ylabel="accuracy",
                   colors=replay_colors(list(series)), path=folder / "accuracy_vs_lead.png")
    # one x for every series: each lead's accuracy per bin, at the bin centres
    diagonal = np.linspace(0.05, 0.95, 10)
    rel = {}
    for key, bins in report["models"][model]["reliability"].items():
        acc = np.array([np.nan if v is None else v for v in bins["accuracy"]])
        rel[f"lead {key} s"] = (acc, acc, acc)
    rel["perfect"] = (diagonal, diagonal, diagonal)
    errorbar_chart(diagonal, rel, title=f"Reliability of {model}: accuracy per top-probability bin",
                   xlabel="top probability (bin centre)", ylabel="accuracy",
                   zero_line=False, colors=_ordered_colors(list(rel)),
                   path=folder / "reliability.png")
    if "over_time" not in report["models"][model]:
        return
    over_time = report["models"][model]["over_time"]
    rel = {}
    for label, figures in [("all", over_time)] + [
            (f"{25 * k}-{25 * (k + 1)}%", q) for k, q in enumerate(over_time["by_quarter"])]:
        acc = np.array([np.nan if v is None else v for v in figures["reliability"]["accuracy"]])
        rel[label] = (acc, acc, acc)
    rel["perfect"] = (diagonal, diagonal, diagonal)
    errorbar_chart(diagonal, rel, title=f"Reliability of {model} over time, by quarter of the "
                   "interval", xlabel="top probability (bin centre)", ylabel="accuracy",
                   zero_line=False, colors=_ordered_colors(list(rel)),
                   path=folder / "reliability_over_time.png")


def run(args: argparse.Namespace) -> int:
    """The ``replay`` subcommand: reads, (fits or cross-validates,) scores, prints, writes."""
    if args.model is not None and args.filter is not None and args.model != args.filter:
        raise ReplayError(f"--model {args.model} and --filter {args.filter} disagree")
    model = args.model or args.filter or "attention"
    if args.cv and args.fit:
        raise ReplayError("--cv fits every fold itself; drop --fit")
    if args.bootstrap < 1:
        raise ReplayError(f"--bootstrap must be >= 1, got {args.bootstrap}")
    if not (np.isfinite(args.over_time_step) and args.over_time_step >= 0):
        raise ReplayError(f"--over-time-step must be >= 0 seconds, got {args.over_time_step}")
    if args.objective == "over_time" and not (args.fit or args.cv):
        raise ReplayError("--objective is what --fit or --cv maximises; add one of them")
    if args.objective == "over_time" and args.over_time_step == 0:
        raise ReplayError("--objective over_time needs over-time queries (--over-time-step > 0)")
    for flag, path in (("--json", args.json), ("--per-event", args.per_event),
                       ("--save-params", args.save_params)):
        if path is not None:
            check_out_file(path, flag)
    if args.plots is not None:
        check_out_dir(args.plots, "--plots")
    started = time.perf_counter()
    episodes, episode_paths, without_events = [], [], []
    for path in args.episodes:
        episode = read_episode(path)
        if episode.num_events == 0:               # nothing to score it at
            _log.warning("%s: no events in events.csv; left out of the scores", path)
            without_events.append(episode.name or str(path))
            continue
        episodes.append(episode)
        episode_paths.append(path)
    if not episodes:
        raise ReplayError("no episode has an event (a row of events.csv) to score: "
                          + ", ".join(str(p) for p in args.episodes))
    if args.by is not None:
        return _run_by_configuration(args, model, episodes, episode_paths, without_events)
    configurations = sorted({ep.configuration for ep in episodes})
    if len(configurations) > 1:
        print(f"note: these episodes come from {len(configurations)} eye-tracker "
              f"configurations ({', '.join(c or 'unspecified' for c in configurations)}), "
              "scored together here; --by configuration scores each separately")
    units = sorted({ep.units for ep in episodes})
    if (args.fit or args.cv) and len(units) > 1:
        raise ReplayError(f"--fit and --cv need episodes in one unit, got {', '.join(units)}")
    if args.sigma is not None and len(units) > 1:
        raise ReplayError(f"--sigma is in the episodes' units, and these are in {', '.join(units)}"
                          ": score each unit separately, or drop --sigma (each episode then "
                          "gets episode.json's sigma or its unit's default)")
    if args.floor is not None:
        most = max(len(ep.objects) for ep in episodes)
        if args.floor > 1.0 / most:
            # Above 1/G every goal sits on the floor: the belief would be uniform, silently.
            raise ReplayError(f"--floor {args.floor:g}: at most 1/{most} = {1.0 / most:.4g}, "
                              f"as these episodes have up to {most} objects")
    sigmas = [_sigma_for(args, ep) for ep in episodes]
    prep = prepare(episodes, args.leads, args.min_confidence, sigmas, args.over_time_step)
    episodes, paths, sigmas, prep, left_out = _leave_out_without_gaze(
        args, episodes, episode_paths, sigmas, prep)
    units = sorted({ep.units for ep in episodes})
    params = _start_params(args, model, units[0])
    if params.get("sigma") is None and (args.fit or args.cv):
        params["sigma"] = float(np.exp(np.mean(np.log(sigmas))))
    report_extra: dict = {}
    if args.cv:
        predictions, folds = cross_validate(prep, model, params, args.iterations, args.step,
                                            args.objective)
        report_extra["cv"] = {"by": "participants", "objective": args.objective, "folds": folds,
                              "spread": _spread([f["params"] for f in folds])}
    else:
        if args.fit:
            params, log_lik = fit_model(prep, model, params, iterations=args.iterations,
                                        step=args.step, objective=args.objective)
            report_extra["fit"] = {**params, "objective": args.objective,
                                   OBJECTIVE_KEYS[args.objective]: log_lik}
        predictions = {model: predict(prep, model, params)}
        for name in BASELINES:
            scale = fit_baseline(prep, name, objective=args.objective)
            predictions[name] = predict_baseline(prep, name, scale)
            report_extra.setdefault("baseline_params", {})[name] = scale
    report = report_for(prep, predictions, draws=args.bootstrap)
    report.update(report_extra)
    report["model"] = model
    report["params"] = params
    report["sigma"] = {ep.name or str(path): s for ep, s, path in zip(episodes, sigmas, paths)}
    report["units"] = units
    report["episodes"] = len(episodes)
    report["warnings"] = {"episodes_without_gaze": len(left_out),
                          "episodes_without_events": len(without_events),
                          "queries_without_gaze": queries_without_gaze(prep)}
    report["excluded_episodes"] = without_events + left_out
    report["seconds"] = time.perf_counter() - started
    # the pre-existing flat keys, for the scored model and the nearest baseline
    main = report["models"][model]
    report["accuracy"], report["mean_log_p_true"] = main["accuracy"], main["mean_log_p_true"]
    report["baselines"] = {n: report["models"][n]["accuracy"] for n in BASELINES}
    if left_out:
        print(f"warning: {len(left_out)} episode(s) without usable gaze left out: "
              f"{', '.join(left_out)}")
    if report["warnings"]["queries_without_gaze"]:
        print(f"warning: {report['warnings']['queries_without_gaze']:,} of "
              f"{int(np.sum(prep.lead_queries)):,} "
              "queries (event x lead) have no usable gaze before them; every model gives them "
              "its prior")
    if args.fit:
        print(f"fitted by maximum likelihood ({args.objective}) on {len(episodes)} episode(s): "
              + ", ".join(f"{k} {v:.4g}" for k, v in params.items() if isinstance(v, float)))
    how = "leave-one-participant-out" if args.cv else ("fitted in-sample" if args.fit else
                                                        "given parameters")
    _print_table(report, model, f"{report['events']} events, {report['participants']} "
                 f"participant(s); model {model} ({how}); {', '.join(units)}")
    if args.save_params is not None:
        _save_params(args, model, params, report)
    if args.json is not None:
        _write(args.json, "--json", lambda p: p.write_text(json.dumps(report, indent=2) + "\n"))
    if args.per_event is not None:
        rows = per_event_rows(prep, [ep.objects for ep in episodes], predictions[model])

        def write_rows(path: Path) -> None:
            with path.open("w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["episode", "event", "lead", "true", "predicted", "p_true"])
                w.writerows(rows)

        _write(args.per_event, "--per-event", write_rows)
    if args.plots is not None:
        _write(args.plots / "accuracy_vs_lead.png", "--plots",
               lambda p: _plots(args.plots, report, model))
    return 0


def configuration_groups(episodes: list[Episode]) -> dict[str, list[int]]:
    """Episode indices per configuration (episode.json's; "unspecified" without one), the
    head-mounted first (the one the package's parameters are fitted on), then by name."""
    groups: dict[str, list[int]] = {}
    for k, ep in enumerate(episodes):
        groups.setdefault(ep.configuration or "unspecified", []).append(k)
    return dict(sorted(groups.items(), key=lambda kv: (kv[0] != "head_mounted", kv[0])))


def _run_by_configuration(args: argparse.Namespace, model: str, episodes: list[Episode],
                          paths: list[Path], without_events: list[str]) -> int:
    """``--by configuration``: one table per configuration, every one scored with the same
    parameters and baseline calibration, fitted (with --fit) on the first configuration only."""
    if args.cv:
        raise ReplayError("--by configuration scores every configuration with one set of "
                          "parameters; --cv fits per fold: run it on one configuration's "
                          "episodes")
    if args.plots is not None:
        raise ReplayError("--plots draws one report; with --by configuration, plot each "
                          "configuration's episodes in a run of its own")
    units = sorted({ep.units for ep in episodes})
    if len(units) > 1:
        raise ReplayError(f"--by configuration scores every configuration with one set of "
                          f"parameters, which needs one unit; got {', '.join(units)}")
    if args.floor is not None and args.floor > 1.0 / max(len(ep.objects) for ep in episodes):
        raise ReplayError(f"--floor {args.floor:g}: above 1/(the episodes' objects)")
    started = time.perf_counter()
    groups = configuration_groups(episodes)
    prepared = {}
    for name, index in groups.items():
        eps, ps = [episodes[k] for k in index], [paths[k] for k in index]
        sigmas = [_sigma_for(args, ep) for ep in eps]
        prep = prepare(eps, args.leads, args.min_confidence, sigmas, args.over_time_step)
        prepared[name] = _leave_out_without_gaze(args, eps, ps, sigmas, prep)
    reference = next(iter(prepared))
    _, _, ref_sigmas, ref_prep, _ = prepared[reference]
    params = _start_params(args, model, units[0])
    extra: dict = {}
    if args.fit:
        if params.get("sigma") is None:
            params["sigma"] = float(np.exp(np.mean(np.log(ref_sigmas))))
        params, log_lik = fit_model(ref_prep, model, params, iterations=args.iterations,
                                    step=args.step, objective=args.objective)
        extra["fit"] = {**params, "objective": args.objective, "fitted_on": reference,
                        OBJECTIVE_KEYS[args.objective]: log_lik}
        print(f"fitted by maximum likelihood ({args.objective}) on the {reference} episodes: "
              + ", ".join(f"{k} {v:.4g}" for k, v in params.items() if isinstance(v, float)))
    scales = {name: fit_baseline(ref_prep, name, objective=args.objective) for name in BASELINES}
    how = "fitted in-sample on " + reference if args.fit else "given parameters"
    reports, rows = {}, []
    for name, (eps, ps, sigmas, prep, left_out) in prepared.items():
        predictions = {model: predict(prep, model, params)}
        predictions.update({b: predict_baseline(prep, b, scales[b]) for b in BASELINES})
        report = report_for(prep, predictions, draws=args.bootstrap)
        report.update(episodes=len(eps), excluded_episodes=left_out,
                      warnings={"episodes_without_gaze": len(left_out),
                                "queries_without_gaze": queries_without_gaze(prep)})
        reports[name] = report
        role = "" if name == reference else f"; a transfer test of {reference}'s parameters"
        if left_out:
            print(f"warning: {len(left_out)} {name} episode(s) without usable gaze left out: "
                  f"{', '.join(left_out)}")
        _print_table(report, model, f"configuration {name}: {report['events']} events, "
                     f"{report['participants']} participant(s), {len(eps)} episodes; model "
                     f"{model} ({how}; baselines calibrated on {reference}){role}; "
                     f"{units[0]}")
        if args.per_event is not None:
            rows += [[name, *row] for row in per_event_rows(prep, [ep.objects for ep in eps],
                                                             predictions[model])]
    report = {"by": "configuration", "reference": reference, "model": model, "params": params,
              "baseline_params": scales, "units": units, "configurations": reports,
              "episodes_without_events": without_events,
              "seconds": time.perf_counter() - started, **extra}
    if args.save_params is not None:
        _save_params(args, model, params, {"events": reports[reference]["events"],
                                           "participants": reports[reference]["participants"],
                                           "episodes": reports[reference]["episodes"]})
    if args.json is not None:
        _write(args.json, "--json", lambda p: p.write_text(json.dumps(report, indent=2) + "\n"))
    if args.per_event is not None:
        def write_rows(path: Path) -> None:
            with path.open("w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["configuration", "episode", "event", "lead", "true", "predicted",
                            "p_true"])
                w.writerows(rows)

        _write(args.per_event, "--per-event", write_rows)
    return 0


def _spread(fold_params: list[dict]) -> dict:
    keys = [k for k, v in fold_params[0].items() if isinstance(v, float)]
    out = {}
    for k in keys:
        values = np.array([p[k] for p in fold_params])
        out[k] = {"mean": float(values.mean()), "sd": float(values.std(ddof=1)) if values.size > 1
                  else 0.0, "min": float(values.min()), "max": float(values.max())}
    return out


def _save_params(args: argparse.Namespace, model: str, params: dict, report: dict) -> None:
    if model != "attention" or not args.fit:
        raise ReplayError("--save-params needs --fit and --model attention")
    fields = {f.name for f in dataclasses.fields(AttentionParams)}
    record = params_record(AttentionParams(**{k: v for k, v in params.items() if k in fields}), {
        "units": params["units"],
        "fitted_on": {"episodes": report.get("episodes", len(args.episodes)),
                      "events": report["events"],
                      "participants": report["participants"]},
        "command": "drake-sa import gaipat GAIPAT --out EPISODES && drake-sa replay "
                   "EPISODES/* --model attention --fit --save-params JSON",
        "date": time.strftime("%Y-%m-%d")})
    _write(args.save_params, "--save-params",
           lambda p: p.write_text(json.dumps(record, indent=2) + "\n"))

"""The study's results: trials.csv, p_true.csv, summary.json / summary.md and the PNG plots.

Everything here is computed from the trial rows alone (no wall-clock figures, no paths), so two
runs of one study give byte-identical summaries whatever ran the trials.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import zlib
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from drake_sa.common.seeding import random_stream
from drake_sa.evaluation import plots
from drake_sa.evaluation.statistics import CURVE_POINTS, Interval, bootstrap_interval, describe
from drake_sa.sim.conditions import CONDITIONS, REFERENCE_CONDITION
from drake_sa.study.plan import ACCURACY_FRACTIONS, StudyConfig

_log = logging.getLogger(__name__)

#: Continuous metrics summarised per condition (median, IQR) and compared pair by pair.
CONTINUOUS_METRICS = ("completion_time_s", "active_fraction", "input_integral",
                      "stabilization_fraction", "log_p_true_mean", "brier_mean")
#: Metrics compared with the reference condition, pair by pair (success as 0/1).
PAIRED_METRICS = ("success",) + CONTINUOUS_METRICS
#: A group's paired comparisons in summary.json: {condition: {metric: Interval.as_dict()}}.
PAIRED_KEY = f"paired_vs_{REFERENCE_CONDITION}"
#: Paired comparisons over fewer (user, scene) pairs than this are flagged as rough.
MIN_PAIRS = 10
#: The paired differences of paired_differences.png: metric -> (its name with unit, what a
#: difference below 0 means).
DIFFERENCE_METRICS = {"completion_time_s": ("completion time [s]", "faster"),
                      "input_integral": ("input integral [s]", "less input"),
                      "stabilization_fraction": ("stabilisation fraction", "earlier"),
                      "log_p_true_mean": ("mean log p(true goal) [nats]", "less on the goal")}


def metric_value(row: dict, metric: str) -> float:
    """A row's metric as a number; NaN when it has none.

    A trial whose belief never settled on its goal counts as stabilising at the very end
    (fraction 1), so that the worst outcome is not dropped from the median; a failed trial has
    no completion time (NaN), so completion times compare successful trials only.
    """
    value = row.get(metric)
    if metric == "stabilization_fraction" and value is None and not row.get("error"):
        return 1.0
    if value is None or value == "":
        return math.nan
    return float(value)


def condition_summary(rows: list[dict]) -> dict:
    """Per-condition figures: success rate, the continuous metrics' quartiles, accuracies."""
    ok = [r for r in rows if not r.get("error")]
    summary = {"trials": len(rows), "errors": len(rows) - len(ok),
               "diverged": sum(1 for r in ok if r.get("diverged")),
               "success_rate": _rate([r["success"] for r in ok])}
    for metric in CONTINUOUS_METRICS:
        summary[metric] = describe([metric_value(r, metric) for r in ok])
    summary["accuracy_at"] = {f: _rate([r[f"accuracy_at_{f}"] for r in ok])
                              for f in ACCURACY_FRACTIONS}
    summary["p_true_at"] = {f: describe([metric_value(r, f"p_true_at_{f}") for r in ok])
                            for f in ACCURACY_FRACTIONS}
    summary["p_true_final"] = describe([metric_value(r, "p_true_final") for r in ok])
    # Summarised, not paired; the first two only where there is gaze / assistance.
    for metric in ("goal_fixation_share", "overridden_fraction", "belief_peak_first_0.2s"):
        if any(metric in r for r in ok):
            summary[metric] = describe([metric_value(r, metric) for r in ok])
    return summary


def _rate(flags: list) -> float:
    return float(np.mean([bool(f) for f in flags])) if flags else math.nan


def paired_comparison(rows: list[dict], reference: list[dict], rng_name: str,
                      seed: int) -> dict[str, Interval]:
    """Mean of (condition − reference) over the (user, scene) pairs, with bootstrap 95% CIs."""
    pairs = _pairs(rows, reference)
    return {metric: bootstrap_interval(pair_differences(pairs, metric),
                                       random_stream(seed, f"{rng_name}/{metric}"))
            for metric in PAIRED_METRICS}


def _pairs(rows: list[dict], reference: list[dict]) -> list[tuple[dict, dict]]:
    """The (condition row, reference row) of each (user, scene) pair both ran without error."""
    by_pair = {(r["user"], r["scene"]): r for r in reference if not r.get("error")}
    return [(r, by_pair[(r["user"], r["scene"])]) for r in rows
            if not r.get("error") and (r["user"], r["scene"]) in by_pair]


def pair_differences(pairs: list[tuple[dict, dict]], metric: str) -> np.ndarray:
    """condition − reference of ``metric``, one per pair (NaN where either has none)."""
    return np.array([metric_value(a, metric) - metric_value(b, metric) for a, b in pairs])


def group_indices(config: StudyConfig, rows: list[dict]) -> list[tuple[float | None, list[int]]]:
    """The study's groups of rows: one without a sweep, else one per swept value, each holding
    every condition (a condition the sweep does not change lends its one run to every group)."""
    if config.sweep is None:
        return [(None, list(range(len(rows))))]
    return [(value, [i for i, r in enumerate(rows) if r["sweep_value"] in (None, value)])
            for value in config.sweep.values]


def summarize(config: StudyConfig, rows: list[dict]) -> dict:
    """summary.json's content."""
    groups = []
    for value, indices in group_indices(config, rows):
        group = [rows[i] for i in indices]
        by_condition = {c: [r for r in group if r["condition"] == c] for c in config.conditions}
        entry = {"sweep_value": value,
                 "conditions": {c: condition_summary(by_condition[c]) for c in config.conditions}}
        if REFERENCE_CONDITION in by_condition:
            entry[PAIRED_KEY] = {
                c: {m: i.as_dict() for m, i in paired_comparison(
                    by_condition[c], by_condition[REFERENCE_CONDITION],
                    f"study/bootstrap/{value}/{c}", config.seed).items()}
                for c in config.conditions if c != REFERENCE_CONDITION}
        groups.append(entry)
    _warn_if_few_pairs(groups)
    sweep = config.sweep
    return {
        "study": {"scenario": config.scenario.name, "users": config.users,
                  "scenes": config.scenes, "seed": config.seed,
                  "conditions": list(config.conditions), "reference": REFERENCE_CONDITION,
                  "localization": config.localization, "duration_s": config.duration,
                  "settings": [s.flag for s in config.settings],
                  "sweep": None if sweep is None else {"field": sweep.field, "scope": sweep.scope,
                                                       "values": list(sweep.values)},
                  "trials": len(rows),
                  "errors": sum(1 for r in rows if r.get("error")),
                  "diverged": sum(1 for r in rows if r.get("diverged"))},
        "groups": groups,
    }


def _fewest_pairs(paired: dict) -> int | None:
    """The fewest (user, scene) pairs behind one group's paired comparisons (None without any):
    the count of the success comparison, which every pair has (a completion time needs both
    trials of a pair to succeed, so its own count can be smaller and is shown in the table)."""
    counts = [metrics["success"]["n"] for metrics in paired.values()]
    return min(counts) if counts else None


def _warn_if_few_pairs(groups: list[dict]) -> None:
    """One warning for the study when some paired comparison has fewer than MIN_PAIRS pairs."""
    counts = [_fewest_pairs(g.get(PAIRED_KEY, {})) for g in groups]
    counts = [n for n in counts if n is not None]
    if counts and min(counts) < MIN_PAIRS:
        _log.warning("paired comparisons over only %d (user, scene) pairs: their bootstrap "
                     "intervals are rough; run more users or scenes", min(counts))


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------

def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_trials_csv(path: Path, rows: list[dict]) -> None:
    """One row per trial; the columns are every key any row has, in first-seen order."""
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        writer.writerows([_cell(row.get(c)) for c in columns] for row in rows)


def write_curves_csv(path: Path, rows: list[dict], curves: list[list[float] | None]) -> None:
    """p(true goal) of each trial at CURVE_POINTS fractions of its duration."""
    fractions = np.linspace(0.0, 1.0, CURVE_POINTS)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["user", "scene", "condition", "sweep_value"]
                        + [f"{x:.2f}" for x in fractions])
        for row, curve in zip(rows, curves):
            if curve is not None:
                writer.writerow([row["user"], row["scene"], row["condition"],
                                 _cell(row["sweep_value"])] + [f"{v:.6g}" for v in curve])


def _json_ready(value):
    """NaN → null (JSON has no NaN), recursively."""
    if isinstance(value, float):
        return None if math.isnan(value) else value
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_ready(v) for v in value]
    return value


def write_summary_json(path: Path, summary: dict) -> None:
    path.write_text(json.dumps(_json_ready(summary), indent=2) + "\n")


def _f(value: float | None, digits: int = 2) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) \
        else f"{value:.{digits}f}"


def _quartiles(d: dict, digits: int = 2) -> str:
    return f"{_f(d['median'], digits)} [{_f(d['q25'], digits)}, {_f(d['q75'], digits)}]"


def _interval(d: dict, digits: int = 2) -> str:
    return f"{_f(d['estimate'], digits)} [{_f(d['low'], digits)}, {_f(d['high'], digits)}]"


def summary_markdown(summary: dict) -> str:
    """summary.md: the per-condition table and the paired differences, per group."""
    study = summary["study"]
    lines = [f"# Study: {study['users']} users × {study['scenes']} scenes, seed {study['seed']}",
             "",
             f"Scenario `{study['scenario']}`"
             + "".join(f" with `{flag}`" for flag in study.get("settings", []))
             + f", gaze localisation `{study['localization']}`, "
             f"{study['trials']} trials ({study['errors']} raised errors, {study['diverged']} "
             "went NaN and were stopped). Completion time is "
             "over successful trials; a belief that never settles on the goal counts as "
             "stabilising at fraction 1. Quartiles are median [25%, 75%].", ""]
    for group in summary["groups"]:
        if study["sweep"] is not None:
            lines += [f"## {study['sweep']['field']} = {group['sweep_value']:g}", ""]
        lines += ["| condition | trials | success | completion time [s] | active fraction | "
                  "input integral [s] | stabilisation fraction | mean log p(true goal) | "
                  "mean Brier | accuracy 25/50/75% | median p(true goal) 25/50/75% |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, c in group["conditions"].items():
            accuracy = "/".join(_f(c["accuracy_at"][f]) for f in ACCURACY_FRACTIONS)
            p_true = "/".join(_f(c["p_true_at"][f]["median"]) for f in ACCURACY_FRACTIONS)
            lines.append(f"| {name} | {c['trials']} | {_f(c['success_rate'])} | "
                         f"{_quartiles(c['completion_time_s'])} | "
                         f"{_quartiles(c['active_fraction'])} | "
                         f"{_quartiles(c['input_integral'])} | "
                         f"{_quartiles(c['stabilization_fraction'])} | "
                         f"{_quartiles(c['log_p_true_mean'])} | "
                         f"{_quartiles(c['brier_mean'])} | {accuracy} | {p_true} |")
        paired = group.get(f"paired_vs_{study['reference']}")
        if paired:
            lines += ["", f"Paired differences, condition − {study['reference']}: mean over "
                      "(user, scene) pairs [bootstrap 95% interval] (n pairs).", "",
                      "| condition | success | completion time [s] | active fraction | "
                      "input integral [s] | stabilisation fraction | mean log p(true goal) | "
                      "mean Brier |",
                      "|---|---|---|---|---|---|---|---|"]
            for name, metrics in paired.items():
                cells = [f"{_interval(metrics[m])} ({metrics[m]['n']})" for m in PAIRED_METRICS]
                lines.append(f"| {name} | " + " | ".join(cells) + " |")
            lines += _few_pairs_note(paired)
        lines.append("")
    return "\n".join(lines)


def _few_pairs_note(paired: dict) -> list[str]:
    """summary.md's warning under a paired table with fewer than MIN_PAIRS pairs somewhere."""
    fewest = _fewest_pairs(paired)
    if fewest is None or fewest >= MIN_PAIRS:
        return []
    pairs = "pair" if fewest == 1 else "pairs"
    return ["", f"Only {fewest} {pairs} (the fewest in this table): the intervals are rough; "
            "run more users/scenes."]


# --------------------------------------------------------------------------------------------
# Plots
# --------------------------------------------------------------------------------------------

def condition_color(name: str) -> plots.Color:
    """The colour of condition ``name`` in every study plot, whatever conditions a study runs.

    The conditions of :data:`CONDITIONS` take the :data:`plots.COLORS` entries in that order;
    any other name takes one of the spare entries, chosen by the CRC-32 of the name (the same
    on every run, unlike ``hash``).
    """
    if name in CONDITIONS:
        return plots.COLORS[CONDITIONS.index(name) % len(plots.COLORS)]
    spare = plots.COLORS[len(CONDITIONS):] or plots.COLORS
    return spare[zlib.crc32(name.encode()) % len(spare)]


def condition_colors(names: Iterable[str]) -> dict[str, plots.Color]:
    """{name: :func:`condition_color` (name)}, the charts' ``colors`` argument."""
    return {name: condition_color(name) for name in names}


def difference_label(metric: str, reference: str) -> str:
    """The y label of a paired difference, stating the sign convention (ASCII: Hershey font).
    The panel's title names the metric and its unit: with both here, the longest label was
    drawn at half the others' size to fit a panel's height."""
    _, below = DIFFERENCE_METRICS[metric]
    return f"condition - {reference} (below 0: {below})"


def _from_zero(arrays: Iterable[np.ndarray]) -> tuple[float, float] | None:
    """(0, 1.05 × the largest finite value); None (automatic limits) without a positive one."""
    values = np.concatenate([np.ravel(a) for a in arrays] + [np.empty(0)])
    values = values[np.isfinite(values)]
    if values.size == 0 or values.max() <= 0:
        return None
    return 0.0, 1.05 * float(values.max())


def sweep_suffix(field: str, value: float) -> str:
    """The file-name suffix of a sweep value's figures, ``-FIELD_VALUE`` (``-modal_1``): no
    ``=``, which some shells, LaTeX's graphicx and URLs take for something else."""
    return f"-{field}_{value:g}"


def plot_group(out: Path, suffix: str, conditions: tuple[str, ...], rows: list[dict],
               curves: list[list[float] | None], title: str) -> list[Path]:
    """p(true goal) over normalised time and completion time (its axis from 0), per condition."""
    p_true, completion, notes = {}, {}, {}
    for c in conditions:
        picked = [(r, k) for r, k in zip(rows, curves) if r["condition"] == c and k is not None]
        p_true[c] = np.array([k for _, k in picked]).reshape(-1, CURVE_POINTS)
        completion[c] = np.array([metric_value(r, "completion_time_s") for r, _ in picked
                                  if r["success"]])
        notes[c] = f"{completion[c].size}/{len(picked)} succeeded"
    colors = condition_colors(conditions)
    p_path, c_path = out / f"p_true{suffix}.png", out / f"completion_time{suffix}.png"
    plots.band_chart(np.linspace(0.0, 1.0, CURVE_POINTS), p_true, ylim=(0.0, 1.0),
                     title=f"p(true goal), median and 25-75%{title}",
                     xlabel="normalised time", ylabel="p(true goal)", colors=colors, path=p_path)
    plots.strip_chart(completion, title=f"completion time{title}", ylabel="seconds",
                      notes=notes, ylim=_from_zero(completion.values()), colors=colors,
                      path=c_path)
    return [p_path, c_path]


def _pairs_note(n: int) -> str:
    return f"n={n}" if n >= MIN_PAIRS else f"n={n} (rough)"


#: One panel of paired_differences.png, (width, height) px: two a row make a figure of about a
#: paper column's proportions (1120 × 1040 for the four metrics), which a 4:1 row was not.
PAIRED_PANEL = (560, 520)


def plot_paired_differences(out: Path, suffix: str, group: dict, title: str,
                            rows: list[dict] | None = None) -> Path | None:
    """paired_differences{suffix}.png: per condition, the mean paired difference from the
    reference (condition − reference) with its bootstrap 95% interval, one panel per metric of
    DIFFERENCE_METRICS, n under each condition, and with the group's ``rows`` each pair's own
    difference behind them; None (no file) without paired comparisons."""
    paired = group.get(PAIRED_KEY)
    if not paired:
        return None
    colors = condition_colors(paired)
    by_condition = {c: [r for r in rows or [] if r["condition"] == c]
                    for c in [*paired, REFERENCE_CONDITION]}
    pairs = {c: _pairs(by_condition[c], by_condition[REFERENCE_CONDITION]) for c in paired}
    panels = []
    for metric, (name, _) in DIFFERENCE_METRICS.items():
        cells = {c: metrics[metric] for c, metrics in paired.items()}
        panels.append(plots.difference_chart(
            {c: tuple(_nan(cell[k]) for k in ("estimate", "low", "high"))
             for c, cell in cells.items()},
            title=f"{name}: pairs, mean, 95% interval{title}",
            ylabel=difference_label(metric, REFERENCE_CONDITION),
            notes={c: _pairs_note(cell["n"]) for c, cell in cells.items()},
            pairs={c: pair_differences(pairs[c], metric) for c in paired},
            size=PAIRED_PANEL, colors=colors))
    path = out / f"paired_differences{suffix}.png"
    # Two panels a row, so that the figure keeps a column's proportions as metrics are added.
    if len(panels) % 2:
        panels.append(np.full_like(panels[0], 255))
    plots.write_png(path, np.vstack([np.hstack(panels[i:i + 2])
                                     for i in range(0, len(panels), 2)]))
    return path


def plot_sweep(out: Path, summary: dict) -> Path:
    """Each condition's mean paired difference from the reference (condition − reference, with
    its 95% interval) against the swept parameter: stabilisation fraction and completion time."""
    study = summary["study"]
    x = np.array(study["sweep"]["values"])
    reference = study["reference"]
    names = [c for c in study["conditions"] if c != reference]
    panels = []
    for metric in ("stabilization_fraction", "completion_time_s"):
        series = {}
        for name in names:
            cells = [g[f"paired_vs_{reference}"][name][metric] for g in summary["groups"]]
            series[name] = tuple(np.array([_nan(c[k]) for c in cells])
                                 for k in ("estimate", "low", "high"))
        panels.append(plots.errorbar_chart(
            x, series, title=f"{DIFFERENCE_METRICS[metric][0]}: mean and 95% interval",
            xlabel=study["sweep"]["field"], ylabel=difference_label(metric, reference),
            ylim=plots.range_with_zero(a for triple in series.values() for a in triple),
            colors=condition_colors(names)))
    path = out / f"differences_vs_{study['sweep']['field']}.png"
    plots.write_png(path, np.hstack(panels))
    return path


def _nan(value) -> float:
    return math.nan if value is None else float(value)

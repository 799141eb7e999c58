"""The paper's comparison, big enough to trust: five conditions, both joysticks, three layouts.

One study per layout (:func:`drake_sa.study.run.run_study`): 10 simulated users × 4 scenes (40
(user, scene) pairs) under teleop, shared, shared_gaze, gaze_only and blend, each pair once with
the all-axes joystick and once with Kinova's modal one (a sweep of ``modal``). Every layout runs
HARMONIC's calibrated user (``diagrams/harmonic.yaml``'s ``user:`` block), so the layouts differ
in the table alone. The results page, :func:`comparison_page`, is made from the three studies'
``summary.json`` and nothing else: the paired differences with their bootstrap intervals are the
studies' own. (Drake is imported only to run, so that ``drake-sa compare --help`` stays quick.)
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import platform
import time
from pathlib import Path

from drake_sa.common.paths import DIAGRAMS_DIR
from drake_sa.sim.conditions import REFERENCE_CONDITION

#: The paper's three conditions, the eyes alone and linear blending.
CONDITIONS = ("teleop", "shared", "shared_gaze", "gaze_only", "blend")
#: The shipped layouts, in the page's order.
LAYOUTS = ("harmonic", "default", "dense")
#: The layout whose ``user:`` block every layout runs: the user calibrated to HARMONIC's people.
USER_LAYOUT = "harmonic"
#: The all-axes joystick (0) and Kinova's modal one (1), each pair under both.
JOYSTICKS = "modal=0,1"
JOYSTICK_NAMES = {0.0: "all-axes joystick", 1.0: "modal joystick"}
#: The study seed of the published page: one no model choice was ever measured on.
SEED = 1225
#: The metrics of the page's tables: summary.json's key, its heading, digits.
METRICS = (("completion_time_s", "completion [s]", 2), ("input_integral", "input [s]", 2),
           ("stabilization_fraction", "stabilisation", 2),
           ("log_p_true_mean", "mean log p(true goal)", 2))
#: The packages whose versions the page states (with Python's).
PACKAGES = ("drake", "numpy", "opencv-python-headless")


def layout_config(layout: str, out: Path, users: int = 10, scenes: int = 4, seed: int = SEED,
                  duration: float | None = None,
                  conditions: tuple[str, ...] = CONDITIONS):
    """The study of one layout; a layout other than :data:`USER_LAYOUT` runs that one's user,
    from a merged scenario written into ``out`` (``<layout>+user-of-harmonic.yaml``)."""
    from drake_sa.study.calibrate import scenario_with_user_of
    from drake_sa.study.plan import StudyConfig, parse_sweep

    scenario = DIAGRAMS_DIR / f"{layout}.yaml"
    if not scenario.is_file():
        raise ValueError(f"unknown layout '{layout}' (known: {', '.join(LAYOUTS)})")
    if layout != USER_LAYOUT:
        out.mkdir(parents=True, exist_ok=True)
        scenario = scenario_with_user_of(scenario, DIAGRAMS_DIR / f"{USER_LAYOUT}.yaml",
                                         out / f"{layout}+user-of-{USER_LAYOUT}.yaml")
    return StudyConfig(scenario=scenario, users=users, scenes=scenes, conditions=conditions,
                       seed=seed, sweep=parse_sweep(JOYSTICKS), duration=duration)


def run_comparison(out: Path, layouts: tuple[str, ...] = LAYOUTS, users: int = 10,
                   scenes: int = 4, seed: int = SEED, jobs: int = 1,
                   duration: float | None = None, resume: bool = False, progress: bool = True,
                   conditions: tuple[str, ...] = CONDITIONS, command: str = "") -> dict:
    """Runs one study per layout into ``out/<layout>/`` and writes ``out/comparison.md`` and
    ``out/comparison.json``; returns the studies' summaries by layout. With ``resume`` a layout
    whose folder holds an interrupted run goes on from it (:func:`~drake_sa.study.run.run_study`;
    its wall time on the page is then this run's part). Every layout's scenario is checked
    before the first trial runs."""
    from drake_sa.study.plan import check_study
    from drake_sa.study.run import JOURNAL, run_study

    configs = {layout: layout_config(layout, out / layout, users, scenes, seed, duration,
                                     conditions) for layout in layouts}
    for config in configs.values():
        check_study(config)
    summaries, walls = {}, {}
    for layout, config in configs.items():
        start = time.perf_counter()
        summaries[layout] = run_study(config, out / layout, jobs, progress=progress,
                                      resume=resume and (out / layout / JOURNAL).is_file())
        walls[layout] = time.perf_counter() - start
    about = run_about(command, jobs, walls)
    (out / "comparison.md").write_text(comparison_page(summaries, about))
    (out / "comparison.json").write_text(json.dumps({"about": about, "layouts": {
        layout: str((out / layout / "summary.json").relative_to(out)) for layout in summaries}},
        indent=2) + "\n")
    return summaries


def run_about(command: str, jobs: int, walls: dict[str, float]) -> dict:
    """What the page says of its own run: the date, the command, the machine and package set,
    each layout's wall time (the only figures that are not the studies')."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return {"date": datetime.date.today().isoformat(), "command": command, "jobs": jobs,
            "python": platform.python_version(), "machine": _cpu_name(),
            "packages": versions, "wall_time_s": walls}


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# --------------------------------------------------------------------------------------------
# The page
# --------------------------------------------------------------------------------------------

def _median(figure: dict, digits: int) -> str:
    if not figure or figure.get("n", 0) == 0:
        return "–"
    return (f"{figure['median']:.{digits}f} [{figure['q25']:.{digits}f}, "
            f"{figure['q75']:.{digits}f}]")


def _difference(interval: dict | None, digits: int) -> str:
    if not interval or interval.get("n", 0) == 0:
        return "–"
    return (f"{interval['estimate']:+.{digits}f} [{interval['low']:+.{digits}f}, "
            f"{interval['high']:+.{digits}f}]")


def _gaze_effect_rows(summaries: dict[str, dict]) -> list[str]:
    """One row per (layout, joystick): shared_gaze − shared, pair by pair."""
    rows = []
    for layout, summary in summaries.items():
        for group in summary["groups"]:
            paired = group.get(f"paired_vs_{REFERENCE_CONDITION}", {}).get("shared_gaze")
            if paired is None:
                continue
            cells = [_difference(paired[key], digits) for key, _, digits in METRICS]
            n = paired["log_p_true_mean"]["n"]
            rows.append(f"| {layout} | {JOYSTICK_NAMES.get(group['sweep_value'], '?')} | "
                        + " | ".join(cells) + f" | {n} |")
    return rows


def comparison_page(summaries: dict[str, dict], about: dict) -> str:
    """The results page: how it was made, gaze's effect at a glance, then per layout and
    joystick every condition's figures and its paired differences from ``shared``."""
    first = next(iter(summaries.values()))["study"]
    packages = ", ".join(f"{name} {version}" for name, version in about["packages"].items())
    walls = ", ".join(f"{layout} {about['wall_time_s'].get(layout, float('nan')) / 60:.1f} min"
                      for layout in summaries)
    lines = [
        "# drake-sa manual: The comparison", "",
        "[Back to the README](../README.md) · [the manual](README.md)", "",
        "## How this page was made", "",
        (f"Written on {about['date']} by `{about['command'] or 'drake-sa compare'}` (this page "
        "is that command's output, not edited), with Python "
        f"{about['python']} and {packages}, on {about['machine']} with {about['jobs']} "
        f"process(es): {walls} of wall time."), "",
        (f"Each layout: {first['users']} simulated users × {first['scenes']} scenes at study "
        f"seed {first['seed']}, every (user, scene) pair under each condition "
        f"({', '.join(f'`{c}`' for c in first['conditions'])}) with the all-axes and with the "
        f"modal joystick; every layout runs the user calibrated on HARMONIC "
        f"(`diagrams/{USER_LAYOUT}.yaml`'s `user:` block). Gaze is simulated (the eyes of "
        "`drake_sa/humans/eyes.py`), located by projection. Figures are medians [25%, 75%] "
        "over the trials; completion time counts successful trials; a belief that never "
        "settles on the goal stabilises at 1. Differences are condition − `shared`, the mean "
        "over the pairs [bootstrap 95% interval]: below 0 is faster, less input, earlier "
        "stabilisation; above 0 in log p(true goal) is more belief on the goal."), "",
        "## What gaze does: `shared_gaze` − `shared`", "",
        "| layout | joystick | " + " | ".join(name for _, name, _ in METRICS) + " | pairs |",
        "|---|---|" + "---|" * len(METRICS) + "---|",
        *_gaze_effect_rows(summaries), ""]
    for layout, summary in summaries.items():
        study = summary["study"]
        lines += [f"## {layout}", "",
                  (f"`{study['scenario']}`: {study['trials']} trials, {study['errors']} raised "
                  f"errors, {study['diverged']} went NaN."), ""]
        for group in summary["groups"]:
            lines += [f"### {layout}, {JOYSTICK_NAMES.get(group['sweep_value'], '?')}", "",
                      "| condition | success | " + " | ".join(n for _, n, _ in METRICS) + " |",
                      "|---|---|" + "---|" * len(METRICS)]
            for name, c in group["conditions"].items():
                lines.append(f"| `{name}` | {c['success_rate']:.2f} | " + " | ".join(
                    _median(c[key], digits) for key, _, digits in METRICS) + " |")
            paired = group.get(f"paired_vs_{REFERENCE_CONDITION}", {})
            if paired:
                lines += ["", f"Paired, condition − `{REFERENCE_CONDITION}`:", "",
                          "| condition | success | " + " | ".join(
                              n for _, n, _ in METRICS) + " | pairs |",
                          "|---|---|" + "---|" * len(METRICS) + "---|"]
                for name, metrics in paired.items():
                    lines.append(f"| `{name}` | {_difference(metrics['success'], 2)} | "
                                 + " | ".join(_difference(metrics[key], digits)
                                              for key, _, digits in METRICS)
                                 + f" | {metrics['success']['n']} |")
            lines.append("")
    return "\n".join(lines)


__all__ = ["CONDITIONS", "LAYOUTS", "SEED", "comparison_page", "layout_config",
           "run_comparison"]

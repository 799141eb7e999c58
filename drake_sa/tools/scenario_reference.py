"""The scenario reference (docs/scenario.md), generated from the typed configs.

Every key a scenario file may hold, with its default, its range and unit (the checker's
:data:`~drake_sa.sim.scenario.RANGES`), its choices (``MODES``, ``CHOICES``) and what it means
(the ``#:`` comment above the field in the config's source). Nothing here is written by hand:
a test compares the page with what this module writes, so a field added, renamed or re-ranged
shows up in the docs or fails the suite.

    python -m drake_sa.tools.scenario_reference [--check]
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import math
import re
import sys
import typing
from pathlib import Path

from drake_sa.humans.eye_params import GazeUserParams
from drake_sa.sim import scenario as sc

#: Where the page lives in a checkout.
PAGE = Path(__file__).resolve().parents[2] / "docs" / "scenario.md"

#: The page's sections: (YAML key prefix, the config class, its heading).
SECTIONS = (("", sc.Scenario, "Top level"), ("goals[].", sc.GoalConfig, "`goals:` (a list)"),
            ("layout.", sc.LayoutConfig, "`layout:`"), ("robot.", sc.RobotConfig, "`robot:`"),
            ("user.", sc.UserConfig, "`user:`"), ("controller.", sc.ControllerConfig,
                                                   "`controller:`"),
            ("belief.", sc.BeliefConfig, "`belief:`"), ("gaze.", sc.GazeConfig, "`gaze:`"),
            ("gaze.live.", sc.LiveGazeConfig, "`gaze.live:`"),
            ("gaze.user.", GazeUserParams, "`gaze.user:` (the simulated eyes)"))
#: Fields that hold a section of their own, or Drake's own structures.
NESTED = {"goals", "layout", "robot", "user", "controller", "belief", "gaze", "live",
          "plant_config", "directives"}
_FIELD = re.compile(r"^    (\w+): ")


def field_comments(cls: type) -> dict[str, str]:
    """Each field's ``#:`` comment in ``cls``'s source, joined into one line; a field right
    below another without a comment of its own shares that one's (``width``, ``height``)."""
    comments, pending, shared, after_field = {}, [], "", False
    for line in inspect.getsource(cls).splitlines():
        stripped = line.strip()
        match = _FIELD.match(line)
        if stripped.startswith("#:"):
            pending.append(stripped[2:].strip())
            after_field = False
        elif match:
            shared = " ".join(pending) if pending else shared if after_field else ""
            comments[match.group(1)] = shared
            pending, after_field = [], True
        elif not line.startswith(" " * 8) or not after_field:  # not a field's continuation
            pending, after_field = [], False
    return comments


def _value(value: typing.Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, float):
        return ".inf" if value == math.inf else f"{value:g}"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}" if not value else str(value)
    return str(value)


def _allowed(key: str) -> str:
    if key in sc.RANGES:
        return str(sc.RANGES[key]).replace("|", "\\|")
    if key + "[]" in sc.RANGES:
        return f"each in {sc.RANGES[key + '[]']}"
    if key in sc.MODES:
        return ", ".join(f"`{name}`" for name in sc.MODES[key].names())
    if key in sc.CHOICES:
        return ", ".join(f"`{name}`" for name in sc.CHOICES[key])
    if key.startswith("gaze.user.") and key.removeprefix("gaze.user.") in sc.EYE_RANGES:
        return str(sc.EYE_RANGES[key.removeprefix("gaze.user.")])
    return ""


def _rows(prefix: str, cls: type, defaults: typing.Any) -> list[str]:
    comments = field_comments(cls)
    rows = []
    for f in dataclasses.fields(cls):
        if f.name in NESTED and cls is not GazeUserParams:
            continue
        key = prefix + f.name
        meaning = comments.get(f.name, "").replace("|", "\\|")
        rows.append(f"| `{key.removeprefix(prefix)}` | `{_value(getattr(defaults, f.name))}` | "
                    f"{_allowed(key)} | {meaning} |")
    return rows


def reference_page() -> str:
    """docs/scenario.md's text."""
    defaults = {"": sc.Scenario(), "goals[].": sc.GoalConfig(), "layout.": sc.LayoutConfig(),
                "robot.": sc.RobotConfig(), "user.": sc.UserConfig(),
                "controller.": sc.ControllerConfig(), "belief.": sc.BeliefConfig(),
                "gaze.": sc.GazeConfig(), "gaze.live.": sc.LiveGazeConfig(),
                "gaze.user.": GazeUserParams()}
    lines = ["# drake-sa manual: Scenario reference", "",
             "[Back to the README](../README.md) · [the manual](README.md)", "",
             "## Scenario reference", "",
             "Every key a scenario file may hold (`diagrams/*.yaml`), with the default a file "
             "that leaves it out gets, the range or choices the checker holds it to, and what "
             "it means. This page is generated from the typed configs "
             "(`python -m drake_sa.tools.scenario_reference` in the checkout's environment "
             "rewrites it; a test keeps it current). "
             "Any key can also be set for one run with `--set KEY=VALUE` on `simulate` and "
             "`study` (the value is YAML: `--set user.modal=true`, "
             "`--set gaze.user.goal_fixation_share=0.3`), checked as the file's values are.", "",
             "`plant_config` is Drake's `MultibodyPlantConfig` (shipped: "
             f"`time_step: {sc.Scenario().plant_config.time_step:g}`; the checked keys: "
             + ", ".join(f"`{k.removeprefix('plant_config.')}` {_allowed(k)}"
                         for k in (*sc.RANGES, *sc.CHOICES) if k.startswith("plant_config."))
             + "), and `directives` are Drake's model directives (the table, the objects, the "
             "arm).", ""]
    for prefix, cls, heading in SECTIONS:
        lines += [f"### {heading}", "", "| key | default | allowed | meaning |",
                  "|---|---|---|---|", *_rows(prefix, cls, defaults[prefix]), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write docs/scenario.md from the configs.")
    parser.add_argument("--check", action="store_true",
                        help="only say whether docs/scenario.md is current (exit 1 if not)")
    args = parser.parse_args(argv)
    page = reference_page()
    if args.check:
        current = PAGE.is_file() and PAGE.read_text(encoding="utf-8") == page
        print(f"{PAGE}: {'current' if current else 'out of date'}")
        return 0 if current else 1
    PAGE.write_text(page, encoding="utf-8")
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

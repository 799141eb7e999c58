"""Renders the system graphs of the assembled diagrams into ``diagrams/``.

``scripts/render-diagrams`` (:mod:`drake_sa.cli.render_diagrams`) writes them. Each diagram is written as Graphviz ``.dot`` (with the
process-dependent system ids renumbered, so the files only change when the wiring does) and as
``.svg`` when Graphviz's ``dot`` is installed. A test compares the checked-in ``.dot`` files with
the code, so a change of wiring that is not re-rendered fails.
"""

from __future__ import annotations

import re

from pydrake.systems.framework import Diagram

from drake_sa.common.paths import DEFAULT_SCENARIO
from drake_sa.sim.scenario import load_scenario

_ID = re.compile(r"\b(_|clusters|cluster|s)(\d+)")


def normalized_graphviz(diagram: Diagram, max_depth: int) -> str:
    """The diagram's Graphviz text, made reproducible.

    System ids are renumbered in order of appearance, and each run of edges is sorted (Drake
    lists them in the order of an unordered map, which changes from process to process).
    """
    ids: dict[str, int] = {}

    def renumber(match: re.Match) -> str:
        return f"{match.group(1)}{ids.setdefault(match.group(2), len(ids))}"

    lines = _ID.sub(renumber, diagram.GetGraphvizString(max_depth=max_depth)).splitlines()
    out: list[str] = []
    edges: list[str] = []
    for line in lines + [""]:
        if " -> " in line:
            edges.append(line)
            continue
        out.extend(sorted(edges))
        edges = []
        out.append(line)
    return "\n".join(out[:-1]) + "\n"


def current_graphs() -> dict[str, str]:
    """File name → normalised Graphviz text of every diagram drake-sa assembles."""
    from drake_sa.sim.conditions import CONDITIONS
    from drake_sa.sim.diagram import build_diagram

    scenario = load_scenario(DEFAULT_SCENARIO)
    graphs = {}
    for condition in CONDITIONS:
        trial = build_diagram(scenario, condition)
        graphs[f"{condition}.dot"] = normalized_graphviz(trial.diagram, max_depth=1)
    graphs["station.dot"] = normalized_graphviz(trial.station.diagram, max_depth=1)
    return graphs

"""The checked-in system graphs in diagrams/ match the diagrams the code builds."""

import logging

from drake_sa.sim.graphs import current_graphs
from drake_sa.sim.scenario import DIAGRAMS_DIR


def test_checked_in_graphs_match_the_code():
    logging.disable(logging.WARNING)
    try:
        graphs = current_graphs()
    finally:
        logging.disable(logging.NOTSET)
    stale = [name for name, text in graphs.items()
             if not (DIAGRAMS_DIR / name).exists() or (DIAGRAMS_DIR / name).read_text() != text]
    assert not stale, f"re-render with scripts/render-diagrams: {stale} no longer match the code"
    # The graphs show the wiring that matters: the one command input and the servo chain.
    assert "V_WE_command" in graphs["station.dot"]
    for name in ("diff_ik", "twist_to_pose", "inverse_dynamics", "desired_state"):
        assert f"name={name}" in graphs["station.dot"]
    for name in ("user", "joystick", "station"):
        assert f"name={name}" in graphs["teleop.dot"]

"""Fixtures shared by the test modules."""

import pytest
from pydrake.geometry import Meshcat


@pytest.fixture(scope="module")
def shared_meshcat():
    """One Meshcat server per test module (each starts a web server)."""
    return Meshcat()


@pytest.fixture
def meshcat(shared_meshcat):
    """That Meshcat, emptied: no scene and no recording left from an earlier test."""
    shared_meshcat.Delete()
    shared_meshcat.DeleteRecording()
    return shared_meshcat


#: The slowest test files, slowest first (their seconds on 2 cores, from ``--durations``): they
#: are collected first, so that scripts/test's two workers, which take one file at a time
#: (``--dist loadfile``), start on the long ones and end together instead of one of them
#: starting a 70 s file when the other is nearly done. The rest keep their order.
SLOW_FILES_FIRST = (
    "tests/study/test_study.py",                 # ~70 s: small studies end to end
    "tests/sim/test_shipped_scenarios.py",       # ~40 s: every shipped scenario, two seeds
    "tests/sim/test_gaze_trial.py",              # ~30 s
    "tests/sim/test_shared_autonomy.py",         # ~27 s
    "tests/test_readme_commands.py",             # ~20 s
    "tests/viz/test_live_view.py",               # ~19 s: a person at the keys, in Chromium
    "tests/sim/test_teleop.py",                  # ~19 s
    "tests/sim/test_meshcat_browser.py",         # ~18 s
    "tests/tools/test_soak.py",                  # ~16 s
    "tests/test_packaging.py",                   # ~16 s: a wheel built and run
    "tests/tools/test_bench.py",                 # ~13 s
)


def pytest_collection_modifyitems(config, items):
    rank = {path: i for i, path in enumerate(SLOW_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))

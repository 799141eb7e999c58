"""Helpers shared by the test modules: paths, a headless-Chromium driver, a Meshcat msgpack reader."""

from pathlib import Path

#: The checkout.
REPO = Path(__file__).resolve().parents[2]
#: Data that is not the project's own (real people's gaze, a Pupil export): read in place beside
#: the checkout, never copied into it; tests that need it skip when it is absent.
SHARED_DATA = REPO.parent / "shared" / "data"

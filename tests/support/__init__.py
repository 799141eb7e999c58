"""Helpers shared by the test modules: paths, a headless-Chromium driver, a Meshcat msgpack reader."""

from pathlib import Path

#: The checkout.
REPO = Path(__file__).resolve().parents[2]
#: Data that is not the project's own (real people's gaze, a Pupil export): read in place beside
#: the checkout, never copied into it; tests that need it skip when it is absent.
SHARED_DATA = REPO.parent / "shared" / "data"
#: The project's text for people: the README (the guide) and docs/ (the manual).
MANUAL_FILES = (REPO / "README.md", *sorted((REPO / "docs").glob("*.md")))


def manual_text() -> str:
    """The README and every docs/ page, one after the other (each page keeps its sections'
    ``## `` headings, so a section is found by its heading whichever file holds it)."""
    return "\n".join(path.read_text() for path in MANUAL_FILES)

"""docs/scenario.md is generated from the configs and kept current."""

import dataclasses

from drake_sa.humans.eye_params import GazeUserParams
from drake_sa.sim import scenario as sc
from drake_sa.tools.scenario_reference import PAGE, field_comments, main, reference_page


def test_the_page_is_current():
    # If this fails after a config change: python -m drake_sa.tools.scenario_reference
    assert PAGE.read_text(encoding="utf-8") == reference_page()
    assert main(["--check"]) == 0


def _leaf_keys(cls, prefix=""):
    for f in dataclasses.fields(cls):
        default = getattr(cls(), f.name)
        if f.name in ("plant_config", "directives"):
            continue
        if f.name == "goals":
            yield from _leaf_keys(sc.GoalConfig, "goals[].")
        elif f.name == "user" and cls is sc.GazeConfig:
            yield from (f"gaze.user.{g.name}" for g in dataclasses.fields(GazeUserParams))
        elif dataclasses.is_dataclass(default):
            yield from _leaf_keys(type(default), f"{prefix}{f.name}.")
        else:
            yield prefix + f.name


def test_every_key_of_a_scenario_has_its_row_with_a_meaning_and_its_range():
    page = reference_page()
    sections = {}
    for block in page.split("\n### ")[1:]:
        heading, _, body = block.partition("\n")
        sections[heading] = {line.split("|")[1].strip().strip("`"): line.split("|")[4].strip()
                             for line in body.splitlines() if line.startswith("| `")}
    keys = list(_leaf_keys(sc.Scenario))
    assert len(keys) > 90
    prefixes = {"goals[].": "`goals:` (a list)", "layout.": "`layout:`", "robot.": "`robot:`",
                "user.": "`user:`", "controller.": "`controller:`", "belief.": "`belief:`",
                "gaze.live.": "`gaze.live:`", "gaze.user.": "`gaze.user:` (the simulated eyes)",
                "gaze.": "`gaze:`"}
    for key in keys:
        prefix = next((p for p in prefixes if key.startswith(p)), "")
        heading = prefixes.get(prefix, "Top level")
        name = key.removeprefix(prefix)
        assert name in sections[heading], key
        assert sections[heading][name], f"{key} has no #: comment in its config"
    # Each range the checker holds a key to is on the page, with its unit.
    assert "| `reaction_time` | `0.25` | [0, 2] s |" in page
    assert "| `port` | `50020` | [1, 65535] |" in page
    assert "| `filter` | `\"fixation_bayes\"` | `kalman`, `hmm`," in page


def test_a_comment_covers_the_fields_right_below_it_and_no_further():
    comments = field_comments(sc.GazeConfig)
    assert comments["width"] == comments["height"] == comments["fps"]
    assert comments["width"].startswith("The world camera: Pupil Core's 1280×720")
    assert comments["sigma_deg"].startswith("Scale of the likelihood")
    # recording_intrinsics' default spans two lines; the field after it has its own comment.
    assert comments["recording_intrinsics"].startswith("The recording's world camera")
    assert comments["localization"].startswith('"detected": render')

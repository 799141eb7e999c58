"""The string enumerations: one spelling each, checked in one place."""

import json

import pytest

from drake_sa.common.modes import Mode
from drake_sa.sim.conditions import Condition


class Colour(Mode):
    RED = "red"
    GREEN = "green"


def test_a_mode_is_its_spelling_everywhere():
    assert Colour.parse("red") is Colour.RED and Colour.parse(Colour.GREEN) is Colour.GREEN
    assert Colour.RED == "red" and str(Colour.RED) == "red" and f"{Colour.RED:>5}" == "  red"
    assert json.dumps({"c": Colour.GREEN}) == '{"c": "green"}'
    assert Colour.names() == ("red", "green")


def test_a_bad_spelling_names_the_field_and_the_choices():
    with pytest.raises(ValueError, match=r"^colour: 'blue' is not one of red, green$"):
        Colour.parse("blue", "colour")
    with pytest.raises(ValueError, match=r"^'blue' is not one of red, green$"):
        Colour.parse("blue")


def test_conditions_know_their_gaze_and_policy():
    assert [c.value for c in Condition if c.uses_gaze] == ["shared_gaze", "gaze_only"]
    assert Condition.TELEOP.policy is None
    assert Condition.BLEND.policy == "predict_then_act" and Condition.ORACLE.policy == "oracle"

"""The belief display: its pure geometry and colours, and what it sends to a real Meshcat."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import MeshcatVisualizer, SceneGraph
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_sa.viz.display_math import (
    NUMBER_PLACES,
    arrow_parts,
    arrow_rotation,
    bar_height,
    belief_color,
    belief_digits,
    srgb_to_linear,
)
from drake_sa.viz.systems.belief_display import BAR_GAP, BAR_WIDTH, HEAD_LENGTH, BeliefDisplay
from tests.support.meshcat_msgpack import animations as _animations
from tests.support.meshcat_msgpack import property_of, transform_of

NAMES = ["mug", "bowl", "can"]
P_WO = np.array([[0.5, 0.0, 0.10], [0.5, 0.2, 0.12], [0.5, -0.2, 0.08]])


# --- pure functions ----------------------------------------------------------------------------

@pytest.mark.parametrize("p, height", [(0.0, 0.0), (0.5, 0.075), (1.0, 0.15), (0.2, 0.03),
                                       (1.5, 0.15), (-0.1, 0.0), (float("nan"), 0.0)])
def test_bar_height(p, height):
    assert bar_height(p) == pytest.approx(height, abs=1e-15)


def test_bar_height_custom_maximum():
    assert bar_height(0.25, max_height=0.4) == pytest.approx(0.1)


@pytest.mark.parametrize("p, rgba", [(0.0, [0.45, 0.55, 0.80, 1.0]),
                                     (0.5, [0.675, 0.325, 0.45, 1.0]),
                                     (1.0, [0.90, 0.10, 0.10, 1.0]),
                                     (2.0, [0.90, 0.10, 0.10, 1.0]),
                                     (float("nan"), [0.45, 0.55, 0.80, 1.0])])
def test_belief_color(p, rgba):
    np.testing.assert_allclose(belief_color(p), rgba, atol=1e-15)


def test_srgb_to_linear():
    # 0.5: ((0.5 + 0.055) / 1.055) ** 2.4 = 0.526066 ** 2.4 = 0.214041; at the knee 0.04045
    # the linear segment gives 0.04045 / 12.92 = 0.0031308.
    np.testing.assert_allclose(srgb_to_linear([0.0, 0.04045, 0.5, 1.0]),
                               [0.0, 0.0031308, 0.214041, 1.0], atol=1e-6)


def _check_rotation(R, direction):
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R @ [0, 0, 1], direction / np.linalg.norm(direction), atol=1e-12)


def test_arrow_rotation_along_plus_z_is_identity():
    R, length = arrow_rotation([0.0, 0.0, 0.3])
    np.testing.assert_array_equal(R, np.eye(3))
    assert length == pytest.approx(0.3)


def test_arrow_rotation_along_minus_z_is_half_turn_about_x():
    R, length = arrow_rotation([0.0, 0.0, -2.0])
    np.testing.assert_allclose(R, np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    assert length == pytest.approx(2.0)


def test_arrow_rotation_along_x():
    # d = +x uses the helper y: x_A = y, y_A = d × x_A = z, z_A = d.
    R, length = arrow_rotation([0.5, 0.0, 0.0])
    np.testing.assert_allclose(R, [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-15)
    assert length == pytest.approx(0.5)


@pytest.mark.parametrize("v", [[0, 0.1, 0], [-1, 0, 0], [1, 1, 1], [0.3, -0.4, 1.2],
                               [1e-12, 0, -1], [-1e-12, 1e-13, 1], [0.9, 0.1, 0]])
def test_arrow_rotation_maps_z_onto_direction(v):
    R, length = arrow_rotation(v)
    _check_rotation(R, np.asarray(v, dtype=float))
    assert length == pytest.approx(np.linalg.norm(v))


@pytest.mark.parametrize("v", [[0, 0, 0], [1e-12, 0, 0], [np.nan, 0, 1], [np.inf, 0, 0]])
def test_arrow_rotation_of_zero_or_bad_vector(v):
    R, length = arrow_rotation(v)
    np.testing.assert_array_equal(R, np.eye(3))
    assert length == 0.0


@pytest.mark.parametrize("length, parts", [(0.1, (0.07, 1.0)), (0.03, (0.0, 1.0)),
                                           (0.015, (0.0, 0.5)), (0.0, (0.0, 0.0)),
                                           (-1.0, (0.0, 0.0))])
def test_arrow_parts(length, parts):
    assert arrow_parts(length, 0.03) == pytest.approx(parts)


# --- the system with a real Meshcat -------------------------------------------------------------



def _publish(dut, belief, p_WE, v_user, v_assist):
    context = dut.CreateDefaultContext()
    dut.GetInputPort("belief").FixValue(context, belief)
    dut.GetInputPort("X_WE").FixValue(context, RigidTransform(p_WE))
    dut.GetInputPort("V_WE_user").FixValue(context, np.concatenate([[0.3, 0, 0], v_user]))
    dut.GetInputPort("V_WE_assist").FixValue(context, np.concatenate([[0, 0, -0.2], v_assist]))
    dut.ForcedPublish(context)


def test_ports(meshcat):
    dut = BeliefDisplay(meshcat, NAMES, P_WO)
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "belief", "X_WE", "V_WE_user", "V_WE_assist"]
    assert dut.GetInputPort("belief").size() == 3
    assert dut.GetInputPort("V_WE_user").size() == dut.GetInputPort("V_WE_assist").size() == 6
    assert dut.num_output_ports() == 0


@pytest.mark.parametrize("names, p_WO", [(["a", "b"], P_WO), (["a", "a", "b"], P_WO),
                                         (["a", "b/c", "d"], P_WO), ([], np.zeros((0, 3)))])
def test_rejects_bad_goals(meshcat, names, p_WO):
    with pytest.raises(ValueError):
        BeliefDisplay(meshcat, names, p_WO)


def test_bars_follow_the_belief(meshcat):
    dut = BeliefDisplay(meshcat, NAMES, P_WO)
    belief = [0.2, 0.7, 0.1]
    _publish(dut, belief, [0.3, 0.0, 0.4], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0])
    heights = []
    for i, p in enumerate(belief):
        assert meshcat.HasPath(f"belief/bars/{NAMES[i]}/bar/box")
        np.testing.assert_allclose(transform_of(meshcat, f"belief/bars/{NAMES[i]}")[:3, 3],
                                   P_WO[i] + [0, 0, BAR_GAP])
        scale = property_of(meshcat, f"belief/bars/{NAMES[i]}/bar", "scale")
        assert scale[:2] == [1.0, 1.0]
        heights.append(scale[2])
        mesh = f"belief/bars/{NAMES[i]}/bar/box/<object>"
        colour = [property_of(meshcat, mesh, f"material.color[{c}]") for c in "rgb"]
        np.testing.assert_allclose(colour, srgb_to_linear(belief_color(p)[:3]))
    assert int(np.argmax(heights)) == 1
    np.testing.assert_allclose(heights, [0.03, 0.105, 0.015])
    # The box is unit height with its base on the scaled node, so the top is at base + height.
    np.testing.assert_allclose(transform_of(meshcat, "belief/bars/bowl/bar/box")[:3, 3],
                               [0, 0, 0.5])


def test_zero_probability_keeps_a_sliver(meshcat):
    dut = BeliefDisplay(meshcat, NAMES, P_WO)
    _publish(dut, [1.0, 0.0, 0.0], [0.3, 0.0, 0.4], [0, 0, 0], [0, 0, 0])
    assert property_of(meshcat, "belief/bars/mug/bar", "scale")[2] == pytest.approx(0.15)
    assert 0 < property_of(meshcat, "belief/bars/bowl/bar", "scale")[2] <= 1e-3


@pytest.mark.parametrize("which, v", [("V_WE_user", [0.1, 0.0, 0.0]),
                                      ("V_WE_assist", [0.0, 0.0, -0.2]),
                                      ("V_WE_user", [0.03, -0.04, 0.12]),
                                      ("V_WE_assist", [0.0, 0.0, 0.01])])
def test_arrows_point_along_the_commands(meshcat, which, v):
    scale = 0.5
    dut = BeliefDisplay(meshcat, NAMES, P_WO, arrow_scale=scale)
    p_WE = np.array([0.3, 0.1, 0.4])
    other = np.array([0.0, 0.05, 0.0])
    commands = {"V_WE_user": other, "V_WE_assist": other, which: np.asarray(v)}
    _publish(dut, [0.2, 0.7, 0.1], p_WE, commands["V_WE_user"], commands["V_WE_assist"])
    path = f"belief/{which}"
    assert property_of(meshcat, path, "visible") is True
    X = transform_of(meshcat, path)
    np.testing.assert_allclose(X[:3, 3], p_WE)
    np.testing.assert_allclose(X[:3, 2], np.asarray(v) / np.linalg.norm(v), atol=1e-12)
    length = scale * np.linalg.norm(v)
    # The tip (the head's apex) is at the arrow's length along +z; the shaft fills the rest.
    np.testing.assert_allclose(transform_of(meshcat, f"{path}/head")[:3, 3], [0, 0, length])
    shaft, head_scale = arrow_parts(length, HEAD_LENGTH)
    assert property_of(meshcat, f"{path}/shaft", "scale")[2] == pytest.approx(max(shaft, 1e-3))
    assert property_of(meshcat, f"{path}/head/cone", "scale") == pytest.approx([head_scale] * 3)


def test_still_command_hides_its_arrow(meshcat):
    dut = BeliefDisplay(meshcat, NAMES, P_WO)
    _publish(dut, [0.2, 0.7, 0.1], [0.3, 0.0, 0.4], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert property_of(meshcat, "belief/V_WE_user", "visible") is True
    assert property_of(meshcat, "belief/V_WE_assist", "visible") is False
    _publish(dut, [0.2, 0.7, 0.1], [0.3, 0.0, 0.4], [1e-4, 0.0, 0.0], [np.nan, 0.0, 0.0])
    assert property_of(meshcat, "belief/V_WE_user", "visible") is False
    assert property_of(meshcat, "belief/V_WE_assist", "visible") is False


@pytest.mark.parametrize("p, digits", [(0.42, ("0", "4", "2")), (1.0, ("1", "0", "0")),
                                       (0.999, ("1", "0", "0")), (-0.1, ("0", "0", "0")),
                                       (0.05, ("0", "0", "5")), (np.nan, None)])
def test_belief_digits(p, digits):
    assert belief_digits(p) == digits


def test_labels_name_each_bar_and_write_its_probability(meshcat):
    dut = BeliefDisplay(meshcat, NAMES, P_WO)
    _publish(dut, [0.2, 0.7, 0.1], [0.3, 0.0, 0.4], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0])
    for goal, shown in enumerate(("0.20", "0.70", "0.10")):
        assert meshcat.HasPath(f"{dut.label_path(goal)}/name")
        for place, characters in enumerate(NUMBER_PLACES):
            for character in characters:
                visible = property_of(meshcat, dut.glyph_path(goal, place, character),
                                      "visible")
                assert visible is (character == shown[[0, 2, 3][place]]), (goal, place)
    # Beside the bar (to its right as the camera sees it), a little above the bar's base.
    label = transform_of(meshcat, dut.label_path(1))
    bar = P_WO[1] + [0, 0, BAR_GAP]
    assert 0.02 < label[2, 3] - bar[2] < 0.06
    assert np.linalg.norm(label[:2, 3] - bar[:2]) > BAR_WIDTH / 2 + 0.01
    assert not meshcat.HasPath("nolabels/labels")
    BeliefDisplay(meshcat, NAMES, P_WO, prefix="nolabels", labels=False)
    assert meshcat.HasPath("nolabels/bars") and not meshcat.HasPath("nolabels/labels")


def test_custom_prefix(meshcat):
    dut = BeliefDisplay(meshcat, NAMES, P_WO, prefix="shared/belief")
    _publish(dut, [0.2, 0.7, 0.1], [0.3, 0.0, 0.4], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert meshcat.HasPath("/drake/shared/belief/bars/can/bar/box")
    assert meshcat.HasPath("shared/belief/V_WE_user/head/cone")
    assert not meshcat.HasPath("belief")


def test_animates_in_a_visualizer_recording(meshcat):
    """Recorded through MeshcatVisualizer.StartRecording, as drake-sa's trials are."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    dut = builder.AddSystem(BeliefDisplay(meshcat, NAMES, P_WO, period=0.05))
    # The belief moves from the mug to the bowl over 0.2 s.
    belief = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, 0.2], np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))))
    pose = builder.AddSystem(ConstantValueSource(AbstractValue.Make(RigidTransform([0.3, 0, 0.4]))))
    user = builder.AddSystem(ConstantVectorSource([0, 0, 0, 0.1, 0, 0]))
    assist = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
    builder.Connect(belief.get_output_port(), dut.GetInputPort("belief"))
    builder.Connect(pose.get_output_port(), dut.GetInputPort("X_WE"))
    builder.Connect(user.get_output_port(), dut.GetInputPort("V_WE_user"))
    builder.Connect(assist.get_output_port(), dut.GetInputPort("V_WE_assist"))
    simulator = Simulator(builder.Build())
    visualizer.StartRecording()
    simulator.Initialize()
    simulator.AdvanceTo(0.2)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    tracks = _animations(meshcat.StaticHtml())

    fps = meshcat.get_mutable_recording().frames_per_second()
    mug = tracks["/drake/belief/bars/mug/bar"][".scale"]
    bowl = tracks["/drake/belief/bars/bowl/bar"][".scale"]
    times = np.arange(0.0, 0.2 + 1e-9, 0.05)
    assert [frame for frame, _ in mug] == [int(np.floor(t * fps + 1e-9)) for t in times]
    np.testing.assert_allclose([value[2] for _, value in mug],
                               np.maximum(0.15 * (1 - times / 0.2), 1e-3), atol=1e-12)
    np.testing.assert_allclose([value[2] for _, value in bowl],
                               np.maximum(0.15 * times / 0.2, 1e-3), atol=1e-12)
    red = tracks["/drake/belief/bars/bowl/bar/box/<object>"][".material.color[r]"]
    assert red[0][1] < red[-1][1]
    assert [v for _, v in tracks["/drake/belief/V_WE_user"][".visible"]] == [True] * len(times)
    assert [v for _, v in tracks["/drake/belief/V_WE_assist"][".visible"]] == [False] * len(times)
    assert ".position" in tracks["/drake/belief/V_WE_user"]
    # The mug's label counts down 1.00, 0.75, 0.50, 0.25, 0.00; a glyph's visibility has a
    # keyframe where it changes only (and at the start).
    def visible(place, character):
        return tracks[f"/drake/belief/labels/mug/digit{place}/{character}"][".visible"]

    def at(*changes):
        return [(int(np.floor(t * fps + 1e-9)), value) for t, value in changes]
    assert visible(0, "1") == at((0.0, True), (0.05, False))
    assert visible(2, "5") == at((0.0, False), (0.05, True), (0.1, False), (0.15, True),
                                 (0.2, False))
    assert visible(1, "9") == at((0.0, False))

"""The gaze heat map (pure), the heat-map video recorder, and the Meshcat gaze display."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource, TrajectorySource
from pydrake.systems.sensors import ImageRgba8U
from pydrake.trajectories import PiecewisePolynomial

from drake_sa.gaze.heatmap import (
    GAZE_COLOR,
    LOW_CONFIDENCE_COLOR,
    auto_downsample,
    draw_gaze,
    draw_labels,
    goal_probability_heatmap,
    overlay_heatmap,
    render_gaze_overlay,
)
from drake_sa.viz.display_math import belief_color, srgb_to_linear
from drake_sa.viz.systems.gaze_display import MAX_OPACITY, MIN_OPACITY, GazeDisplay, tint_opacity
from drake_sa.viz.systems.gaze_heatmap_recorder import GazeHeatmapRecorder
from tests.support.meshcat_msgpack import animations, property_of, transform_of

SHAPE = (120, 160)
CENTRES = np.array([[40.0, 50.0], [110.0, 70.0], [80.0, 20.0]])


def _at(field, xy):
    return field[int(round(xy[1])), int(round(xy[0]))]


# --- the heat map field -------------------------------------------------------------------------

def test_peak_is_at_the_most_probable_visible_object():
    field = goal_probability_heatmap(SHAPE, CENTRES, [1, 1, 1], [0.2, 0.7, 0.1], 8.0,
                                     downsample=1)
    row, col = np.unravel_index(np.argmax(field), field.shape)
    assert (col, row) == (110, 70)
    # Absolute units: with the blobs apart, each centre shows exactly its own probability.
    for xy, p in zip(CENTRES, [0.2, 0.7, 0.1]):
        assert _at(field, xy) == pytest.approx(p, abs=1e-6)
    assert field.dtype == np.float32 and field.shape == SHAPE


def test_downsampled_field_matches_the_exact_one():
    args = (SHAPE, CENTRES.ravel(), [1, 1, 1], [0.2, 0.7, 0.1], 24.0)
    assert auto_downsample(24.0) == 6
    exact = goal_probability_heatmap(*args, downsample=1)
    coarse = goal_probability_heatmap(*args)
    assert np.max(np.abs(coarse - exact)) < 0.02
    row, col = np.unravel_index(np.argmax(coarse), coarse.shape)
    assert np.hypot(col - 110, row - 70) <= 3


def test_invisible_objects_contribute_nothing():
    p = [0.3, 0.6, 0.1]
    hidden = goal_probability_heatmap(SHAPE, CENTRES, [1, 0, 1], p, 8.0)
    nan_visible = goal_probability_heatmap(SHAPE, CENTRES, [1, np.nan, 1], p, 8.0)
    without = goal_probability_heatmap(SHAPE, CENTRES[[0, 2]], [1, 1], [0.3, 0.1], 8.0)
    np.testing.assert_array_equal(hidden, without)
    np.testing.assert_array_equal(nan_visible, without)
    assert _at(hidden, CENTRES[1]) < 1e-6
    # A visible object with a NaN centre is skipped too.
    centres = CENTRES.copy()
    centres[1] = np.nan
    np.testing.assert_array_equal(goal_probability_heatmap(SHAPE, centres, [1, 1, 1], p, 8.0),
                                  without)


@pytest.mark.parametrize("visible, p", [([1, 1, 1], [0, 0, 0]), ([0, 0, 0], [0.2, 0.7, 0.1]),
                                        ([1, 1, 1], [np.nan, -1.0, 0.0])])
def test_nothing_to_show_gives_zeros(visible, p):
    field = goal_probability_heatmap(SHAPE, CENTRES, visible, p, 8.0)
    np.testing.assert_array_equal(field, np.zeros(SHAPE, dtype=np.float32))


def test_values_stay_in_unit_interval():
    # Unnormalised and overlapping: a probability of 3 is clipped to 1, overlaps do not add.
    centres = np.array([[50.0, 50.0], [54.0, 50.0], [58.0, 52.0]])
    field = goal_probability_heatmap(SHAPE, centres, [1, 1, 1], [3.0, 0.9, 0.8], 10.0)
    assert field.min() >= 0.0 and field.max() <= 1.0
    assert field.max() == pytest.approx(1.0, abs=0.01)
    field = goal_probability_heatmap(SHAPE, centres, [1, 1, 1], [0.5, 0.5, 0.5], 10.0,
                                     downsample=1)
    assert field.max() == pytest.approx(0.5, abs=1e-6)  # a sum would give ~1.4 here


def test_bad_arguments():
    with pytest.raises(ValueError):
        goal_probability_heatmap(SHAPE, CENTRES, [1, 1], [0.5, 0.5, 0.0], 8.0)
    with pytest.raises(ValueError):
        goal_probability_heatmap(SHAPE, CENTRES, [1, 1, 1], [0.5, 0.5, 0.0], 0.0)


# --- overlay and markers ----------------------------------------------------------------------

def _grey(shape=SHAPE, level=128):
    return np.full((*shape, 3), level, dtype=np.uint8)


def test_overlay_keeps_the_image_where_the_field_is_zero():
    rng = np.random.default_rng(3)
    image = rng.integers(0, 256, (*SHAPE, 3), dtype=np.uint8)
    field = goal_probability_heatmap(SHAPE, CENTRES[:1], [1], [1.0], 6.0)
    out = overlay_heatmap(image, field, alpha=0.5)
    assert out.shape == image.shape and out.dtype == np.uint8
    untouched = field < 0.02
    assert untouched.mean() > 0.8
    np.testing.assert_array_equal(out[untouched], image[untouched])
    assert not np.array_equal(out[50, 40], image[50, 40])
    np.testing.assert_array_equal(overlay_heatmap(image, np.zeros(SHAPE)), image)


def test_overlay_is_rgb_and_blends_the_colour_map():
    field = np.zeros(SHAPE, dtype=np.float32)
    field[10, 10], field[20, 20] = 1.0, 0.1
    rgba = np.dstack([_grey(), np.full(SHAPE, 255, np.uint8)])
    out = overlay_heatmap(rgba, field, alpha=1.0)
    # JET's top entry is dark red: BGR (0, 0, 128), so RGB (128, 0, 0).
    np.testing.assert_array_equal(out[10, 10], [128, 0, 0])
    jet = cv2.applyColorMap(np.array([[26]], np.uint8), cv2.COLORMAP_JET)[0, 0, ::-1]
    np.testing.assert_array_equal(out[20, 20], jet)
    half = overlay_heatmap(rgba, field, alpha=0.5)
    np.testing.assert_allclose(half[10, 10], [128, 64, 64], atol=1)


def test_draw_gaze_marker():
    frame = draw_gaze(_grey(), [80, 60], 0.9)
    greens = np.all(frame == GAZE_COLOR, axis=2)
    assert greens.sum() > 20 and greens[60, 80]  # the crosshair goes through the point
    assert np.array_equal(frame[5, 5], [128, 128, 128])

    low = draw_gaze(_grey(), [80, 60], 0.3)
    ring = np.any(low != 128, axis=2)
    assert ring.sum() > 40 and np.all(np.all(low == LOW_CONFIDENCE_COLOR, axis=2)[59:62, 92])
    assert np.all(low[ring].min(axis=1) == low[ring].max(axis=1))  # all grey
    assert not np.any(np.all(low == GAZE_COLOR, axis=2))
    np.testing.assert_array_equal(low[60, 80], [128, 128, 128])  # hollow

    for xy, confidence in (([np.nan, np.nan], 0.9), ([80, 60], np.nan), ([1e9, 60], 1.0)):
        frame = draw_gaze(_grey(), xy, confidence)
        if np.isnan(confidence):  # a NaN confidence is a low one: a grey ring
            assert not np.any(np.all(frame == GAZE_COLOR, axis=2))
        else:
            np.testing.assert_array_equal(frame, _grey())


def test_draw_labels_only_at_visible_objects():
    frame = draw_labels(_grey(), CENTRES, [1, 0, 0], [0.62, 0.3, 0.08], ["mug", "bowl", "can"])
    changed = np.any(frame != 128, axis=2)
    rows, cols = np.nonzero(changed)
    assert changed[50, 40]
    assert rows.max() <= 54 and cols.min() >= 36  # "mug 0.62" above-right of the mug
    assert not changed[70, 110] and not changed[20, 80]


def test_render_gaze_overlay_composes_all():
    out = render_gaze_overlay(_grey(), [100, 75, 0.95, 0.0], CENTRES, [1, 1, 1],
                              [0.2, 0.7, 0.1], 8.0, names=["a", "b", "c"])
    assert np.all(out[75, 100] == GAZE_COLOR)
    assert np.all(out[70, 110] == 255)  # the label dot on top of the heat
    assert out[50, 35, 0] != 128  # heat beside object a


# --- the video recorder -------------------------------------------------------------------------

FPS = 30.0
W, H = 160, 120


def _recorder_diagram(path, distribution, gaze=(110.0, 70.0, 0.95, 0.0)):
    builder = DiagramBuilder()
    names = ["mug", "bowl", "can"]
    dut = builder.AddSystem(GazeHeatmapRecorder(path, FPS, W, H, names, sigma_px=16.0))
    image = ImageRgba8U(W, H)
    image.mutable_data[:] = [128, 128, 128, 255]
    sources = {
        "image": ConstantValueSource(AbstractValue.Make(image)),
        "gaze_point": ConstantVectorSource(np.array(gaze)),
        "object_centres": ConstantVectorSource(CENTRES.ravel()),
        "object_visible": ConstantVectorSource(np.ones(3)),
        "gaze_distribution": distribution,
    }
    for name, source in sources.items():
        builder.Connect(builder.AddSystem(source).get_output_port(), dut.GetInputPort(name))
    return builder.Build(), dut


def _read_video(path):
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened()
    reported = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame[:, :, ::-1])  # BGR -> RGB
    capture.release()
    return frames, reported


def test_recorder_writes_one_frame_per_period(tmp_path):
    path = tmp_path / "gaze.mp4"
    # The mug's probability ramps 0 -> 1 over the second, so frame order shows in the colour.
    ramp = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, 1.0], [1.0, 0.0],
                                                                    [0.0, 0.0]]))
    diagram, dut = _recorder_diagram(path, TrajectorySource(ramp))
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "image", "gaze_point", "object_centres", "object_visible", "gaze_distribution"]
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(1.0)
    diagram.ForcedPublish(simulator.get_context())  # the recorder has no forced publish
    simulator.Initialize()  # publishes again at t = 1: skipped, not a second copy
    render_ref = dut.render(dut.GetMyContextFromRoot(simulator.get_context()))
    dut.close()
    dut.close()

    # 31 frames: the periodic publish (offset 0) fires at t = k/30 for k = 0 ... 30. Initialize
    # handles the t = 0 event and AdvanceTo(1.0) ends with the one at exactly t = 1.
    assert dut.frames_written == 31
    np.testing.assert_allclose(dut.frame_times, np.arange(31) / FPS, atol=1e-12)
    assert dut.path.suffix in (".mp4", ".webm")  # H.264, or the VP9 fallback
    frames, reported = _read_video(dut.path)
    assert len(frames) == reported == 31
    assert all(f.shape == (H, W, 3) for f in frames)

    # The last frame is what render() gives at t = 1 (up to the codec), and its heat is red
    # beside the mug (p = 1), the grey background left alone far from every object.
    last = frames[-1].astype(int)
    patch = (slice(52, 60), slice(30, 38))  # below-left of the mug's centre (40, 50)
    assert np.abs(last[patch].mean((0, 1)) - render_ref[patch].mean((0, 1))).max() < 12
    red, _, blue = last[patch].mean((0, 1))
    assert red > 150 and blue < 100
    np.testing.assert_allclose(last[112:118, 4:10].mean((0, 1)), [128, 128, 128], atol=6)
    # In order, each frame once: frame k is closest to what render() draws at t = k/30.
    context = diagram.CreateDefaultContext()
    references = []
    for k in range(31):
        context.SetTime(k / FPS)
        references.append(dut.render(dut.GetMyContextFromRoot(context)).astype(int))
    for k, frame in enumerate(frames):
        errors = [np.abs(frame.astype(int) - ref).mean() for ref in references]
        assert int(np.argmin(errors)) == k


def test_recorder_with_half_period_offset_writes_30_frames(tmp_path):
    # Publishes at 1/60 + k/30 for k = 0 ... 29: t = 0 is not a publish time, and the next one
    # after 59/60 is beyond 1 s.
    dut = GazeHeatmapRecorder(tmp_path / "offset.mp4", FPS, W, H, ["a", "b", "c"], 16.0,
                              offset=0.5 / FPS)
    context = dut.CreateDefaultContext()
    for name, value in (("image", ImageRgba8U(W, H)), ("gaze_point", [np.nan] * 4),
                        ("object_centres", CENTRES.ravel()), ("object_visible", np.ones(3)),
                        ("gaze_distribution", [0.2, 0.7, 0.1])):
        dut.GetInputPort(name).FixValue(context, value)
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(1.0)
    dut.close()
    np.testing.assert_allclose(dut.frame_times, (np.arange(30) + 0.5) / FPS, atol=1e-12)
    assert len(_read_video(dut.path)[0]) == 30


def test_recorder_refuses_to_go_back_in_time(tmp_path):
    diagram, dut = _recorder_diagram(tmp_path / "back.avi",
                                     ConstantVectorSource(np.array([0.2, 0.7, 0.1])))
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.1)
    assert dut.frames_written == 4
    simulator.get_mutable_context().SetTime(0.0)
    with pytest.raises(RuntimeError, match="back in time"):
        simulator.Initialize()
    dut.close()
    frames, _ = _read_video(tmp_path / "back.avi")  # the MJPG fallback container works too
    assert len(frames) == 4


def test_recorder_close_without_frames_and_bad_input(tmp_path):
    dut = GazeHeatmapRecorder(tmp_path / "never.mp4", FPS, W, H, ["a"], 10.0)
    dut.close()
    dut.close()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError):
        GazeHeatmapRecorder(tmp_path / "x.mkv", FPS, W, H, ["a"], 10.0)

    diagram, dut = _recorder_diagram(tmp_path / "small.avi",
                                     ConstantVectorSource(np.array([0.2, 0.7, 0.1])))
    context = diagram.CreateDefaultContext()
    image = ImageRgba8U(W // 2, H)
    dut.GetInputPort("image").FixValue(dut.GetMyContextFromRoot(context), image)
    with pytest.raises(ValueError, match="80x120"):
        dut.render(dut.GetMyContextFromRoot(context))


# --- the Meshcat gaze display -------------------------------------------------------------------

NAMES = ["mug", "bowl", "can"]
P_WO = np.array([[0.5, 0.0, 0.10], [0.5, 0.2, 0.12], [0.5, -0.2, 0.08]])
# The head beside the table looking down at it (camera +z forward).
X_WH = RigidTransform(RollPitchYaw(-2.2, 0.0, -1.57), [0.1, 0.6, 0.55])




def _publish(dut, p_W_fixation, distribution, X=X_WH):
    context = dut.CreateDefaultContext()
    dut.GetInputPort("X_WH").FixValue(context, X)
    dut.GetInputPort("p_W_fixation").FixValue(context, np.asarray(p_W_fixation, dtype=float))
    dut.GetInputPort("gaze_distribution").FixValue(context, np.asarray(distribution))
    dut.ForcedPublish(context)


def test_display_ports(meshcat):
    dut = GazeDisplay(meshcat, NAMES, P_WO)
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "X_WH", "p_W_fixation", "gaze_distribution"]
    assert dut.GetInputPort("p_W_fixation").size() == 3
    assert dut.GetInputPort("gaze_distribution").size() == 3
    assert dut.num_output_ports() == 0
    with pytest.raises(ValueError):
        GazeDisplay(meshcat, ["a", "a", "b"], P_WO)


def test_ray_runs_from_the_head_to_the_fixation(meshcat):
    dut = GazeDisplay(meshcat, NAMES, P_WO)
    p_WF = P_WO[1] + [0.01, -0.02, 0.0]
    _publish(dut, p_WF, [0.2, 0.7, 0.1])
    for path in ("gaze/ray/shaft/cylinder", "gaze/fixation/sphere", "gaze/head/frustum",
                 "gaze/objects/bowl/disc"):
        assert meshcat.HasPath(path), path
    assert property_of(meshcat, "gaze/ray", "visible") is True
    assert property_of(meshcat, "gaze/fixation", "visible") is True
    np.testing.assert_allclose(transform_of(meshcat, "gaze/head"), X_WH.GetAsMatrix4(),
                               atol=1e-12)
    X_WR = transform_of(meshcat, "gaze/ray")
    p_WH = X_WH.translation()
    np.testing.assert_allclose(X_WR[:3, 3], p_WH, atol=1e-12)
    length = np.linalg.norm(p_WF - p_WH)
    np.testing.assert_allclose(X_WR[:3, 2], (p_WF - p_WH) / length, atol=1e-12)
    assert property_of(meshcat, "gaze/ray/shaft", "scale") == pytest.approx([1, 1, length])
    # The unit cylinder spans z in [0, 1] on the scaled node: its tip lands on the fixation.
    np.testing.assert_allclose(transform_of(meshcat, "gaze/ray/shaft/cylinder")[:3, 3],
                               [0, 0, 0.5])
    tip = X_WR[:3, :3] @ [0, 0, length] + X_WR[:3, 3]
    np.testing.assert_allclose(tip, p_WF, atol=1e-12)
    np.testing.assert_allclose(transform_of(meshcat, "gaze/fixation")[:3, 3], p_WF,
                               atol=1e-12)


def test_no_fixation_hides_ray_and_point(meshcat):
    dut = GazeDisplay(meshcat, NAMES, P_WO)
    _publish(dut, P_WO[0], [1 / 3] * 3)
    assert property_of(meshcat, "gaze/ray", "visible") is True
    _publish(dut, [np.nan, np.nan, np.nan], [1 / 3] * 3)
    assert property_of(meshcat, "gaze/ray", "visible") is False
    assert property_of(meshcat, "gaze/fixation", "visible") is False
    # A fixation at the head itself has no direction: no ray, but the point shows.
    _publish(dut, X_WH.translation(), [1 / 3] * 3)
    assert property_of(meshcat, "gaze/ray", "visible") is False
    assert property_of(meshcat, "gaze/fixation", "visible") is True


def test_objects_are_tinted_by_probability(meshcat):
    dut = GazeDisplay(meshcat, NAMES, P_WO, prefix="shared/gaze")
    probabilities = [0.2, 0.7, 0.1]
    _publish(dut, P_WO[1], probabilities)
    opacities = []
    for i, p in enumerate(probabilities):
        mesh = f"shared/gaze/objects/{NAMES[i]}/disc/<object>"
        colour = [property_of(meshcat, mesh, f"material.color[{c}]") for c in "rgb"]
        np.testing.assert_allclose(colour, srgb_to_linear(belief_color(p)[:3]))
        opacities.append(property_of(meshcat, mesh, "material.opacity"))
        assert transform_of(meshcat, f"shared/gaze/objects/{NAMES[i]}/disc")[2, 3] > P_WO[i, 2]
    np.testing.assert_allclose(opacities, [tint_opacity(p) for p in probabilities])
    assert int(np.argmax(opacities)) == 1
    assert tint_opacity(0.0) == MIN_OPACITY and tint_opacity(1.0) == MAX_OPACITY
    assert tint_opacity(np.nan) == MIN_OPACITY and tint_opacity(2.0) == MAX_OPACITY
    assert not meshcat.HasPath("gaze")


def test_display_animates_in_a_recording(meshcat):
    builder = DiagramBuilder()
    dut = builder.AddSystem(GazeDisplay(meshcat, NAMES, P_WO, period=0.05))
    shift = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, 0.2], np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))))
    head = builder.AddSystem(ConstantValueSource(AbstractValue.Make(X_WH)))
    fixation = builder.AddSystem(ConstantVectorSource(P_WO[1]))
    builder.Connect(shift.get_output_port(), dut.GetInputPort("gaze_distribution"))
    builder.Connect(head.get_output_port(), dut.GetInputPort("X_WH"))
    builder.Connect(fixation.get_output_port(), dut.GetInputPort("p_W_fixation"))
    simulator = Simulator(builder.Build())
    meshcat.StartRecording(frames_per_second=20.0)
    simulator.Initialize()
    simulator.AdvanceTo(0.2)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    tracks = animations(meshcat.StaticHtml())
    bowl = [v for _, v in tracks["/drake/gaze/objects/bowl/disc/<object>"][".material.opacity"]]
    np.testing.assert_allclose(bowl, [tint_opacity(t / 0.2) for t in np.arange(0, 0.21, 0.05)])
    assert {v for _, v in tracks["/drake/gaze/ray"][".visible"]} == {True}
    assert ".position" in tracks["/drake/gaze/ray"]


def test_a_frame_says_when_what_and_which_is_the_goal():
    plain = render_gaze_overlay(_grey(), [np.nan] * 4, CENTRES, [1, 1, 1], [0.2, 0.7, 0.1], 16.0,
                                names=["mug", "bowl", "can"])
    frame = render_gaze_overlay(_grey(), [np.nan] * 4, CENTRES, [1, 1, 1], [0.2, 0.7, 0.1], 16.0,
                                names=["mug", "bowl", "can"], true_goal=0,
                                caption="t =   1.25 s   gaze belief", scale_title="p(goal)")
    diff = np.abs(frame.astype(int) - plain.astype(int)).sum(axis=2) > 0
    # The caption: white text in the top-left corner.
    corner = frame[:30, :120]
    assert np.any(np.all(corner > 240, axis=2)) and diff[:30, :120].any()
    # The colour scale at the right edge, on a 640x480 frame: the bar spans x 578-592 and
    # y 96-312; red-ish at its top (p = 1), blue-ish at its bottom (p = 0).
    big = render_gaze_overlay(_grey((480, 640)), [np.nan] * 4, CENTRES, [1, 1, 1],
                              [0.2, 0.7, 0.1], 16.0, scale_title="p(goal)")
    top, bottom = big[100, 585].astype(int), big[308, 585].astype(int)
    assert top[0] > top[2] + 40 and bottom[2] > bottom[0] + 40, (top, bottom)
    # A yellow ring around the goal (the mug), none around the others.
    def yellow_near(centre):
        x, y = int(centre[0]), int(centre[1])
        patch = frame[max(y - 20, 0):y + 21, max(x - 20, 0):x + 21].astype(int)
        return np.any((patch[..., 0] > 200) & (patch[..., 1] > 180) & (patch[..., 2] < 80))
    assert yellow_near(CENTRES[0]) and not yellow_near(CENTRES[2])


LONG_TITLE = "gaze belief p(goal | gaze), attention"


def _dark_and_light_columns(frame, rows):
    """The columns of ``rows`` with outline (near black) and with text (near white) pixels."""
    band = frame[rows].astype(int)
    dark = np.flatnonzero(np.any(np.all(band < 40, axis=2), axis=0))
    light = np.flatnonzero(np.any(np.all(band > 215, axis=2), axis=0))
    return dark, light


def test_the_caption_is_one_title_its_outline_around_its_letters():
    # Drawn as the text at thickness 3 under it at 1, the outline ran 10 px (a letter) past
    # the text's end on a 1280x720 frame: an offset dark copy ("attentionn").
    frame = render_gaze_overlay(_grey((720, 1280)), [np.nan] * 4, CENTRES, [0, 0, 0],
                                [0.2, 0.7, 0.1], 16.0, caption=f"t =   1.00 s   {LONG_TITLE}")
    dark, light = _dark_and_light_columns(frame, slice(0, 40))
    assert light.size and dark.size
    assert light.min() - 2 <= dark.min() and dark.max() <= light.max() + 2, \
        (dark.min(), dark.max(), light.min(), light.max())


@pytest.mark.parametrize("shape", [(720, 1280), (480, 640)])
def test_the_colour_scale_title_is_whole_inside_the_frame(shape):
    from drake_sa.common.text import text_size

    frame = render_gaze_overlay(_grey(shape), [np.nan] * 4, CENTRES, [0, 0, 0],
                                [0.2, 0.7, 0.1], 16.0, scale_title=LONG_TITLE)
    h, w = shape
    y0 = int(0.2 * h)  # the bar's top: the title sits just above it
    dark, light = _dark_and_light_columns(frame, slice(y0 - 30, y0 - 2))
    # The text and its outline end inside the right edge (the offset dark copy ran into it and
    # was cut there), and the text is as wide as the whole title at the size it was drawn
    # (the largest that fits, 0.6 here at 1280 wide).
    assert light.max() <= w - 4 and dark.max() <= w - 3, (light.max(), dark.max())
    scale = max(min(h, w) / 480.0, 0.5) * 0.4
    while text_size(LONG_TITLE, scale)[0] > w - 8:
        scale -= 0.05
    assert light.max() - light.min() >= text_size(LONG_TITLE, scale)[0] - 4


def _yellow_near(frame, centre, radius=20):
    x, y = int(centre[0]), int(centre[1])
    patch = frame[max(y - radius, 0):y + radius + 1, max(x - radius, 0):x + radius + 1]
    patch = patch.astype(int)
    return np.any((patch[..., 0] > 200) & (patch[..., 1] > 180) & (patch[..., 2] < 80))


def test_a_hidden_goal_keeps_its_ring_and_label_where_it_projects():
    # The mug's markers hidden (the arm in front): not visible, no centre from its markers.
    centres = CENTRES.copy()
    centres[0] = np.nan
    hidden = render_gaze_overlay(_grey(), [np.nan] * 4, centres, [0, 1, 1], [0.2, 0.7, 0.1],
                                 16.0, names=["mug", "bowl", "can"], true_goal=0)
    kept = render_gaze_overlay(_grey(), [np.nan] * 4, centres, [0, 1, 1], [0.2, 0.7, 0.1],
                               16.0, names=["mug", "bowl", "can"], true_goal=0,
                               goal_xy=CENTRES[0])
    assert not _yellow_near(hidden, CENTRES[0]) and _yellow_near(kept, CENTRES[0])
    # And its label, "mug (goal) 0.20", above-right of it: white text over the grey.
    x, y = CENTRES[0].astype(int)
    assert np.any(np.all(kept[y - 20:y - 4, x + 6:x + 80] > 215, axis=2))
    # A visible goal stays at its own centre, whatever the projection says.
    shown = render_gaze_overlay(_grey(), [np.nan] * 4, CENTRES, [1, 1, 1], [0.2, 0.7, 0.1],
                                16.0, true_goal=0, goal_xy=[150.0, 110.0])
    assert _yellow_near(shown, CENTRES[0]) and not _yellow_near(shown, [150, 110], 10)


def test_the_recorder_rings_a_hidden_goal_at_its_markers_projection(tmp_path):
    K = np.array([[100.0, 0.0, 80.0], [0.0, 100.0, 60.0], [0.0, 0.0, 1.0]])
    # The camera at the origin looking along +z: a marker at (0.3, 0.1, 1) m is at pixel
    # (80 + 30, 60 + 10) = (110, 70).
    dut = GazeHeatmapRecorder(tmp_path / "v.avi", FPS, W, H, ["mug", "bowl", "can"], 16.0,
                              true_goal=1, goal_marker_W=np.array([0.3, 0.1, 1.0]), K=K)
    context = dut.CreateDefaultContext()
    image = ImageRgba8U(W, H)
    image.mutable_data[:] = [128, 128, 128, 255]
    dut.GetInputPort("image").FixValue(context, image)
    dut.GetInputPort("gaze_point").FixValue(context, [np.nan] * 4)
    dut.GetInputPort("object_centres").FixValue(context, np.full(6, np.nan))
    dut.GetInputPort("object_visible").FixValue(context, np.zeros(3))  # all hidden
    dut.GetInputPort("gaze_distribution").FixValue(context, [0.2, 0.7, 0.1])
    dut.GetInputPort("X_WC").FixValue(context, RigidTransform())
    valid = dut.GetInputPort("camera_pose_valid").FixValue(context, [1.0])
    assert _yellow_near(dut.render(context), [110, 70])
    valid.GetMutableData().set_value([0.0])  # no pose yet: nowhere to put it
    assert not _yellow_near(dut.render(context), [110, 70])


def test_an_mp4_is_h264_or_falls_back_to_vp9_webm(tmp_path):
    from drake_sa.viz.systems.gaze_heatmap_recorder import open_video_writer

    writer, path, fourcc = open_video_writer(tmp_path / "clip.mp4", 30.0, 64, 48)
    for k in range(5):
        writer.write(np.full((48, 64, 3), 40 * k, np.uint8))
    writer.release()
    assert (fourcc, path.suffix) in (("avc1", ".mp4"), ("VP90", ".webm"))
    capture = cv2.VideoCapture(str(path))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 5
    written = int(capture.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode().lower()
    assert written in ("avc1", "h264", "vp90")  # never MPEG-4 Part 2, which Chromium cannot play

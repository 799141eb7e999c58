"""The gaze half of the diagram: eyes → world camera → fiducials → fixation likelihood.

Wires the paper's pipeline between a built station (with its head and, in
``detected`` mode, its world camera) and the goal belief estimator, from the scenario's
``gaze`` settings. The systems are drake_sa.systems' own; this module only connects them.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import DiagramBuilder, OutputPort

from drake_sa.gaze.fiducials import (
    load_marker_table,
    marker_corners_in_world,
    marker_poses_in_world,
    object_marker_map,
    table_marker_ids,
)
from drake_sa.gaze.filters import VOTE_FILTERS, FilterKind
from drake_sa.gaze.likelihood import sigma_pixels
from drake_sa.gaze.systems.fiducial_localizer import FiducialLocalizer
from drake_sa.gaze.systems.fixation_likelihood import FixationGoalLikelihood
from drake_sa.gaze.systems.gaze_camera import GazeCamera
from drake_sa.gaze.systems.gripper_gaze_weight import GripperGazeWeight
from drake_sa.humans.eye_params import params_with
from drake_sa.humans.systems.simulated_eyes import SimulatedEyes
from drake_sa.robot.protection_zone import table_top
from drake_sa.sim.scenario import Scenario
from drake_sa.sim.station import Station
from drake_sa.trackers.pupil_network import PupilGazeClient
from drake_sa.trackers.systems.live_gaze import LiveGaze
from drake_sa.trackers.systems.recorded_gaze import RecordedPupilGaze
from drake_sa.viz.systems.gaze_display import GazeDisplay
from drake_sa.viz.systems.gaze_heatmap_recorder import GazeHeatmapRecorder

#: Arm links whose origins stand for "the robot" when the eyes fixate the arm.
ARM_FIXATION_LINKS = ("j2s7s300_link_3", "j2s7s300_link_4", "j2s7s300_link_5")


@dataclasses.dataclass
class GazePorts:
    """What the rest of the trial diagram uses from the gaze pipeline."""

    log_gaze_belief: OutputPort
    gaze_belief: OutputPort
    gaze_label: OutputPort | None  # the simulated eyes' fixation labels (None for recordings)
    rejected_frames: OutputPort
    unknown_markers: OutputPort
    recorder: GazeHeatmapRecorder | None
    #: What the likelihood sees each frame: [x_px, y_px, confidence, t], the objects' image
    #: centres (2G) and visibility (G), and its σ in pixels (for exporting an episode).
    gaze_point: OutputPort | None = None
    object_centres: OutputPort | None = None
    object_visible: OutputPort | None = None
    sigma_px: float | None = None
    #: The live tracker's system (gaze.source live), whose client counts the degradation.
    live: LiveGaze | None = None


@dataclasses.dataclass
class _GazeSource:
    """Where the gaze and the world image come from: the simulated head, a recording, or a live
    tracker in the simulated head's world camera."""

    gaze_point: OutputPort
    image: OutputPort | None       # None: projected fiducials, nothing rendered
    X_WC_true: OutputPort | None   # the true camera pose, known only in simulation
    K: np.ndarray
    width: int
    height: int
    period: float
    eyes: SimulatedEyes | None
    live: LiveGaze | None = None


def planned_first_input(scenario: Scenario) -> float | None:
    """When a simulated user that first chooses its goal gives its first input [s]: its
    decision time and the joystick's one period to pass it on; None for a user that pushes at
    once (its first input is then observed) and for a person."""
    user = scenario.user
    return (user.decision_time + scenario.controller.control_period if user.chooses_first
            else None)


def _simulated_source(builder: DiagramBuilder, scenario: Scenario, station: Station,
                      X_WE: OutputPort, user_twist: OutputPort, user_goal: OutputPort | None,
                      true_goal: int, p_WO: np.ndarray) -> _GazeSource:
    """The simulated eyes on the head, and the gaze camera that reads them."""
    gaze, plant, station_diagram = scenario.gaze, station.plant, station.diagram
    period, K = 1.0 / gaze.fps, station.camera_K
    center, half = table_top(station.plant, station.scene_graph)
    arm = [int(plant.GetBodyByName(link, station.robot).index()) for link in ARM_FIXATION_LINKS]
    eyes = builder.AddNamedSystem("eyes", SimulatedEyes(
        params_with(dict(gaze.user)), true_goal, p_WO, center, half, scenario.seed, period,
        robot_bodies=arm, planned_first_input_time=planned_first_input(scenario),
        # The grasp lead is timed against the arrival the trial ends at: a grasp pose of the
        # goal, within the success distance and angle.
        grasp_targets=[(g.p_WT, g.R_WT) for g in station.goals],
        arrival_distance=scenario.success_distance, arrival_angle=scenario.success_angle))
    builder.Connect(X_WE, eyes.GetInputPort("X_WE"))
    builder.Connect(user_twist, eyes.GetInputPort("V_WE_user"))
    builder.Connect(station_diagram.GetOutputPort("body_poses"), eyes.GetInputPort("body_poses"))
    if user_goal is not None:
        builder.Connect(user_goal, eyes.GetInputPort("goal"))
    builder.Connect(eyes.GetOutputPort("X_WH"), station_diagram.GetInputPort("X_WH"))
    camera = builder.AddNamedSystem("gaze_camera", GazeCamera(K, gaze.width, gaze.height,
                                                              period))
    builder.Connect(eyes.GetOutputPort("gaze_direction_H"),
                    camera.GetInputPort("gaze_direction_C"))
    builder.Connect(eyes.GetOutputPort("gaze_confidence"), camera.GetInputPort("gaze_confidence"))
    image = (station_diagram.GetOutputPort("world_image") if gaze.localization == "detected"
             else None)
    return _GazeSource(camera.GetOutputPort("gaze_point"), image, eyes.GetOutputPort("X_WH"), K,
                       gaze.width, gaze.height, period, eyes)


def _recorded_source(builder: DiagramBuilder, scenario: Scenario) -> _GazeSource:
    """A Pupil recording's world video and gaze, in place of the simulated head."""
    gaze = scenario.gaze
    fx, fy, cx, cy = gaze.recording_intrinsics
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    recording = builder.AddNamedSystem("recording", RecordedPupilGaze(
        gaze.recording, K, min_confidence=gaze.min_confidence))
    return _GazeSource(recording.GetOutputPort("gaze_point"),
                       recording.GetOutputPort("color_image"), None, K, recording.width,
                       recording.height, recording.period, None)


def _live_source(builder: DiagramBuilder, scenario: Scenario, station: Station,
                 X_WE: OutputPort, user_twist: OutputPort, user_goal: OutputPort | None,
                 true_goal: int, p_WO: np.ndarray) -> _GazeSource:
    """A live tracker's gaze (Pupil Capture's network API) in the simulated head's world camera
    image: the head and its camera stay simulated (they place the objects in the image), the
    simulated eyes' gaze is not used, and neither are their fixation labels."""
    head = _simulated_source(builder, scenario, station, X_WE, user_twist, user_goal, true_goal,
                             p_WO)
    live = scenario.gaze.live
    client = PupilGazeClient(live.host, live.port, timeout_s=live.timeout_s,
                             stall_s=live.stall_s, surface=live.surface or None)
    system = builder.AddNamedSystem("live_gaze", LiveGaze(client, head.width, head.height,
                                                          head.period, live.max_age_s))
    return dataclasses.replace(head, gaze_point=system.GetOutputPort("gaze_point"), eyes=None,
                               live=system)


def add_gaze_pipeline(builder: DiagramBuilder, scenario: Scenario, station: Station,
                      X_WE: OutputPort, user_twist: OutputPort, user_goal: OutputPort | None,
                      true_goal: int, meshcat: Meshcat | None = None,
                      video_path: Path | None = None) -> GazePorts:
    """Adds the gaze source (simulated eyes, a recording or a live tracker), the localiser and
    the likelihood."""
    gaze, plant = scenario.gaze, station.plant
    names = [g.name for g in station.goals]
    p_WO = np.array([[*g.geometry.p_WG[:2], g.geometry.top_z] for g in station.goals])
    if gaze.source == "recording":
        source = _recorded_source(builder, scenario)
    elif gaze.source == "live":
        source = _live_source(builder, scenario, station, X_WE, user_twist, user_goal,
                              true_goal, p_WO)
    else:
        source = _simulated_source(builder, scenario, station, X_WE, user_twist, user_goal,
                                   true_goal, p_WO)
    K, period = source.K, source.period

    # Where the tags are: the table's localise the camera, each object's marks its centre.
    context = plant.CreateDefaultContext()
    markers = load_marker_table()
    to_object = object_marker_map(markers, names)
    object_marker = {obj: marker for marker, obj in to_object.items()}
    poses = marker_poses_in_world(plant, context, markers)
    corners = marker_corners_in_world(plant, context, markers)
    table_corners = {i: corners[i] for i in table_marker_ids(markers) if i in corners}
    p_W_markers = np.array([poses[object_marker[n]][:3, 3] for n in names])
    normals_W = np.array([poses[object_marker[n]][:3, 2] for n in names])
    localizer = builder.AddNamedSystem("fiducials", FiducialLocalizer(
        names, to_object, table_corners, p_W_markers, K, source.width, source.height,
        "detected" if source.image is not None else "projected", period, normals_W=normals_W))
    if source.X_WC_true is not None:
        builder.Connect(source.X_WC_true, localizer.GetInputPort("X_WC_true"))
    if source.image is not None:
        builder.Connect(source.image, localizer.GetInputPort("image"))

    gripper = builder.AddNamedSystem("gripper_gaze", GripperGazeWeight(
        K, sigma_pixels(gaze.gripper_radius_deg, K)))
    builder.Connect(source.gaze_point, gripper.GetInputPort("gaze_point"))
    builder.Connect(localizer.GetOutputPort("X_WC"), gripper.GetInputPort("X_WC"))
    builder.Connect(X_WE, gripper.GetInputPort("X_WE"))
    # attention keeps its own σ, fitted on the table plane (cm), as an angle at a seated viewing
    # distance; gaze.sigma_deg is the paper's filters'.
    # fixation_bayes: a fixation elsewhere is uniform over the world image, and the goal switches
    # at the rate the robot's belief assumes (one goal process for both streams).
    fixation_bayes = gaze.filter == FilterKind.FIXATION_BAYES
    likelihood = builder.AddNamedSystem("gaze_likelihood", FixationGoalLikelihood(
        len(names), K, None if gaze.filter in VOTE_FILTERS else gaze.sigma_deg,
        gaze.min_confidence, gaze.filter,
        {"hazard_rate": scenario.belief.hazard_rate} if fixation_bayes else None, period=period,
        view_size=(source.width, source.height) if fixation_bayes else None))
    builder.Connect(source.gaze_point, likelihood.GetInputPort("gaze_point"))
    for port in ("object_centres", "object_visible"):
        builder.Connect(localizer.GetOutputPort(port), likelihood.GetInputPort(port))
    builder.Connect(gripper.GetOutputPort("robot_weight"), likelihood.GetInputPort("robot_weight"))
    builder.Connect(user_twist, likelihood.GetInputPort("V_WE_user"))  # when the user starts

    recorder = None
    if video_path is not None and gaze.video and source.image is not None:
        recorder = builder.AddNamedSystem("heatmap_video", GazeHeatmapRecorder(
            video_path, 1.0 / period, source.width, source.height, names, likelihood.sigma_px,
            # Half a frame late, so each frame shows the camera sample of its own instant.
            offset=0.5 * period, true_goal=true_goal,
            belief_name=f"gaze belief p(goal | gaze), {gaze.filter}",
            # The goal's ring and label stay on while the arm hides its marker.
            goal_marker_W=p_W_markers[true_goal], K=K))
        builder.Connect(source.image, recorder.GetInputPort("image"))
        for port in ("X_WC", "camera_pose_valid"):
            builder.Connect(localizer.GetOutputPort(port), recorder.GetInputPort(port))
        builder.Connect(source.gaze_point, recorder.GetInputPort("gaze_point"))
        for port in ("object_centres", "object_visible"):
            builder.Connect(localizer.GetOutputPort(port), recorder.GetInputPort(port))
        builder.Connect(likelihood.GetOutputPort("gaze_belief"),
                        recorder.GetInputPort("gaze_distribution"))
    eyes = source.eyes
    if meshcat is not None and eyes is not None:
        display = builder.AddNamedSystem("gaze_display", GazeDisplay(meshcat, names, p_WO,
                                                                     period))
        builder.Connect(eyes.GetOutputPort("X_WH"), display.GetInputPort("X_WH"))
        builder.Connect(eyes.GetOutputPort("p_W_fixation"), display.GetInputPort("p_W_fixation"))
        builder.Connect(likelihood.GetOutputPort("gaze_belief"),
                        display.GetInputPort("gaze_distribution"))
    return GazePorts(likelihood.GetOutputPort("log_gaze_belief"),
                     likelihood.GetOutputPort("gaze_belief"),
                     eyes.GetOutputPort("gaze_label") if eyes is not None else None,
                     likelihood.GetOutputPort("rejected_frames"),
                     localizer.GetOutputPort("unknown_marker_count"), recorder,
                     source.gaze_point, localizer.GetOutputPort("object_centres"),
                     localizer.GetOutputPort("object_visible"), likelihood.sigma_px,
                     source.live)

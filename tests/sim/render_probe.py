"""One renderer's view, for tests that compare renderers (run as a script, one renderer per
process, see drake_sa.gaze.systems.world_camera).

``python tests/sim/render_probe.py trial vtk|gl OUT.npy`` writes the default scenario's first
world-camera frame (grey) to OUT.npy and prints JSON: the markers detected in it, and the
camera pose error of the fiducial localisation (position [m], rotation [deg]) at every frame
of the first half second of a ``shared_gaze`` trial.

``python tests/sim/render_probe.py principal-point vtk|gl`` prints the pixel centroid of a
sphere on the optical axis of a 640x480 camera, and the (cx, cy) of ``render_intrinsics``."""

import json
import sys

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_sa.gaze import fiducials as F
from drake_sa.sim.diagram import build_diagram
from drake_sa.sim.scenario import load_scenario

#: The stretch of the trial whose localisation is compared [s] (15 frames at 30 Hz).
SECONDS = 0.5


def sphere_on_axis(renderer: str, width: int = 640, height: int = 480,
                   fov_y_rad: float = np.radians(60.0)) -> dict:
    """The pixel centroid of a sphere on the camera's optical axis, and the (cx, cy) of
    ``render_intrinsics`` for the same camera."""
    from pydrake.geometry import ClippingRange, ColorRenderCamera, RenderCameraCore, Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.sensors import CameraInfo

    from drake_sa.gaze.systems.world_camera import make_render_engine

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    scene_graph.AddRenderer(renderer, make_render_engine(renderer))
    plant.RegisterVisualGeometry(plant.world_body(), RigidTransform([0.0, 0.0, 1.0]),
                                 Sphere(0.1), "ball", np.array([1.0, 0.0, 0.0, 1.0]))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    info = CameraInfo(width, height, fov_y_rad)
    core = RenderCameraCore(renderer, info, ClippingRange(0.05, 5.0), RigidTransform())
    # The camera at the origin looking along world +z, at the sphere 1 m away.
    rgba = query.RenderColorImage(ColorRenderCamera(core, False), scene_graph.world_frame_id(),
                                  RigidTransform()).data
    v, u = np.nonzero((rgba[:, :, 0] > 100) & (rgba[:, :, 1] < 80))
    K = F.render_intrinsics(info.intrinsic_matrix())
    return {"pixels": int(len(u)), "centroid": [float(u.mean()), float(v.mean())],
            "principal_point": K[:2, 2].tolist()}


def trial(renderer: str, out: str) -> None:
    scenario = load_scenario()
    scenario.gaze.renderer = renderer
    scenario.gaze.video = False
    trial = build_diagram(scenario, "shared_gaze")
    simulator = Simulator(trial.diagram)
    context = simulator.get_mutable_context()
    trial.station.initialize(context)
    camera = trial.station.diagram.GetSubsystemByName("world_camera")
    gray = F.to_gray(np.array(camera.color_image_unsampled_output_port().Eval(
        camera.GetMyContextFromRoot(context)).data))
    np.save(out, gray)
    localizer = trial.diagram.GetSubsystemByName("fiducials")
    errors = []
    simulator.Initialize()
    for k in range(1, int(SECONDS * scenario.gaze.fps) + 1):
        simulator.AdvanceTo(k / scenario.gaze.fps + 1e-4)
        port_context = localizer.GetMyContextFromRoot(context)
        errors.append(localizer.GetOutputPort("camera_pose_error").Eval(port_context).tolist())
    print(json.dumps({"markers": {str(k): v.tolist()
                                  for k, v in sorted(F.detect_markers(gray).items())},
                      "camera_pose_error": errors}))


if __name__ == "__main__":
    if sys.argv[1] == "principal-point":
        print(json.dumps(sphere_on_axis(sys.argv[2])))
    else:
        trial(*sys.argv[2:])

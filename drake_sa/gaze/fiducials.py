"""Fiducial markers: detect AprilTags, localise the world camera, place objects and gaze in 3D.

The tabletop (``models/scene``) carries AprilTag tag36h11 markers: the table markers (which do
not move) localise the user's head-mounted world camera, and one marker on the top of each object
gives that object's centre in the image (the ``o_i`` of the gaze likelihood).
With the camera localised, the 2D gaze point becomes a ray in the world and, where the ray meets
the table top, a 3D fixation point.

Conventions:

- Camera frame C as Drake's ``RgbdSensor`` and OpenCV: origin at the optical centre, +z forward,
  +x right, +y down. Poses are 4x4 homogeneous numpy arrays; ``X_AB`` maps B coordinates to A.
- Pixels as OpenCV: (u, v) = (column, row), the centre of the top-left pixel at (0, 0), so an
  image spans [-0.5, W - 0.5] x [-0.5, H - 0.5]. Drake's renders sit half a pixel off their
  ``CameraInfo`` in this convention: use :func:`render_intrinsics` for their K.
- A marker frame M lies at the centre of the marker's black square, x along the printed tag's
  right, y along its up, z out of the face (``models/scene/README.md``). Corners are always in
  OpenCV's order: the printed tag's top-left, top-right, bottom-right, bottom-left.

Only :func:`marker_poses_in_world` and :func:`marker_corners_in_world` touch Drake (they read the
plant); everything else is numpy and OpenCV.
"""

from __future__ import annotations

import csv
import dataclasses
import logging
from pathlib import Path
from typing import Collection, Iterable, Mapping, NamedTuple, Sequence

import cv2
import numpy as np

from drake_sa.common.modes import Mode
from drake_sa.common.paths import MODELS_DIR

_log = logging.getLogger(__name__)


class Localization(Mode):
    """How the world camera finds the objects in its image."""

    #: The paper's pipeline: render the image and detect the AprilTags in it.
    DETECTED = "detected"
    #: The markers' known poses projected into the camera, no rendering (for large studies).
    PROJECTED = "projected"

#: The marker table written by ``models/scene/generate_scene.py``.
MARKER_TABLE_CSV = MODELS_DIR / "scene" / "markers.csv"
#: The name of the table's model in the scene (its markers localise the camera).
TABLE_MODEL = "table"

# --- detection ----------------------------------------------------------------------------------


def make_detector_parameters() -> cv2.aruco.DetectorParameters:
    """Detector settings for rendered and real world-camera frames (tuned on 640x480 renders).

    - ``CORNER_REFINE_SUBPIX``, window ``min(3 px, 0.5 cell)`` half-size
      (``cornerRefinementWinSize`` 3, ``relativeCornerRefinmentWinSize`` 0.5 instead of 0.3),
      30 iterations to 0.01 px. Seen from the wheelchair the tags are small and foreshortened
      (1.5-4 px per cell across their narrow direction); a window wider than a cell would lock
      onto the tag's inner pattern. On 16 rendered head poses: corner RMS 0.87 px, no bias,
      2.8 ms per 640x480 frame.
    - Not ``CORNER_REFINE_APRILTAG``: on the same frames it detected half as many tags (it
      drops those under about 2 px per cell), took 9 ms, and its corners are offset by about
      +0.45 px in u and v (AprilTag's pixel-centre convention, not undone by OpenCV).
    - Adaptive threshold windows 3 and 23 px (``adaptiveThreshWinSizeStep`` 20 instead of
      OpenCV's 10, which adds a 13 px window): on 16 rendered head poses at 1280x720 and
      640x480 the same tags and the identical corners, in a third to two thirds of the time.
    - Everything else at OpenCV's defaults (minimum perimeter 3% of the image's larger side,
      no ArUco3 decimation: it drops the small tags): no setting tried
      (finer bit sampling, wider polygon tolerance, more threshold windows, error-correction
      rate) decoded any additional small tag.
    """
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 3
    params.relativeCornerRefinmentWinSize = 0.5
    params.cornerRefinementMaxIterations = 30
    params.cornerRefinementMinAccuracy = 0.01
    params.adaptiveThreshWinSizeStep = 20
    return params


#: tag36h11, the family of Pupil's surface tracker and of the scene's markers.
DICTIONARY = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
#: The one shared detector. (Constructing one takes microseconds in OpenCV 5; sharing it keeps
#: every caller on the same settings.)
DETECTOR = cv2.aruco.ArucoDetector(DICTIONARY, make_detector_parameters())


def to_gray(image: np.ndarray) -> np.ndarray:
    """An 8-bit grayscale image from grayscale, RGB or RGBA (Drake's colour image is RGBA)."""
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_RGBA2GRAY)
    raise ValueError(f"expected a grayscale, RGB or RGBA image, got shape {image.shape}")


def detect_markers(gray: np.ndarray) -> dict[int, np.ndarray]:
    """Marker id -> its four corners (4, 2) in pixels, in OpenCV's order.

    ``gray`` is an 8-bit grayscale image (RGB and RGBA images are converted). The order is
    the printed tag's top-left, top-right, bottom-right, bottom-left, whatever the tag's
    orientation in the image. An id found twice (two prints of one tag, or a spurious decode)
    keeps the detection with the larger area and logs a warning.
    """
    if gray.ndim == 3:
        gray = to_gray(gray)
    corners, ids, _rejected = DETECTOR.detectMarkers(np.ascontiguousarray(gray))
    detections: dict[int, np.ndarray] = {}
    if ids is None:
        return detections
    for marker_id, quad in zip(ids.ravel().tolist(), corners):
        quad = quad.reshape(4, 2).astype(float)
        if marker_id in detections:
            _log.warning("marker %d detected twice in one frame; keeping the larger", marker_id)
            if quad_area(quad) <= quad_area(detections[marker_id]):
                continue
        detections[marker_id] = quad
    return detections


def quad_area(quad: np.ndarray) -> float:
    """The area of a simple polygon (N, 2) in pixels squared (shoelace formula)."""
    x, y = np.asarray(quad, dtype=float).T
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


# --- the marker table and the markers' 3D geometry ---------------------------------------------


@dataclasses.dataclass(frozen=True)
class MarkerSpec:
    """One row of ``models/scene/markers.csv``."""

    id: int
    #: The model instance that carries the marker (its name in the scene's directives).
    model: str
    #: The frame at the marker's centre, in that model.
    frame: str
    #: The side of the marker's black square [m].
    size_m: float


def load_marker_table(path: str | Path = MARKER_TABLE_CSV) -> dict[int, MarkerSpec]:
    """Marker id -> its spec, from a CSV with columns id, model, frame, size_m."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    table: dict[int, MarkerSpec] = {}
    for row in rows:
        spec = MarkerSpec(int(row["id"]), row["model"], row["frame"], float(row["size_m"]))
        if spec.id in table:
            raise ValueError(f"{path}: marker id {spec.id} appears twice")
        table[spec.id] = spec
    return table


def table_marker_ids(marker_table: Mapping[int, MarkerSpec],
                     table_model: str = TABLE_MODEL) -> list[int]:
    """The ids of the markers on the table (the ones that localise the camera)."""
    return sorted(i for i, spec in marker_table.items() if spec.model == table_model)


def object_marker_map(marker_table: Mapping[int, MarkerSpec],
                      objects: Collection[str]) -> dict[int, str]:
    """Marker id -> object name, for the markers carried by ``objects``."""
    return {i: spec.model for i, spec in marker_table.items() if spec.model in objects}


def marker_corners(X_WM: np.ndarray, size: float) -> np.ndarray:
    """The black square's corners (4, 3) of a marker at pose ``X_WM``, in OpenCV's order.

    In M (x = the printed tag's right, y = its up) they are (-h, h), (h, h), (h, -h), (-h, -h)
    with h = size / 2: top-left, top-right, bottom-right, bottom-left as printed.
    """
    h = 0.5 * size
    corners_M = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    X_WM = np.asarray(X_WM, dtype=float)
    return corners_M @ X_WM[:3, :3].T + X_WM[:3, 3]


def marker_poses_in_world(plant, plant_context,
                          marker_table: Mapping[int, MarkerSpec]) -> dict[int, np.ndarray]:
    """Marker id -> X_WM (4x4) for every marker of the table whose model is in the plant.

    Markers of models the scenario does not load (e.g. the bowl) are skipped silently.
    """
    poses: dict[int, np.ndarray] = {}
    for marker_id, spec in marker_table.items():
        if not plant.HasModelInstanceNamed(spec.model):
            continue
        frame = plant.GetFrameByName(spec.frame, plant.GetModelInstanceByName(spec.model))
        poses[marker_id] = frame.CalcPoseInWorld(plant_context).GetAsMatrix4()
    return poses


def marker_corners_in_world(plant, plant_context,
                            marker_table: Mapping[int, MarkerSpec]) -> dict[int, np.ndarray]:
    """Marker id -> its black square's corners (4, 3) in the world, in OpenCV's order."""
    return {i: marker_corners(X_WM, marker_table[i].size_m)
            for i, X_WM in marker_poses_in_world(plant, plant_context, marker_table).items()}


# --- camera pose ---------------------------------------------------------------------------------


class CameraPose(NamedTuple):
    """A world-camera pose estimated from the table markers."""

    #: Pose of the camera in the world (4x4; C: +z forward, +x right, +y down).
    X_WC: np.ndarray
    #: Root-mean-square reprojection error over the corners used [px].
    rms_px: float
    #: The table markers whose corners were used.
    marker_ids: tuple[int, ...]
    #: Predicted 1-sigma error of the camera's position [m] and orientation [deg], in their
    #: worst directions, for independent noise of ``corner_noise_px`` on each corner
    #: coordinate (first-order propagation through the PnP Jacobian).
    position_std_m: float = float("nan")
    rotation_std_deg: float = float("nan")


def estimate_camera_pose(detections: Mapping[int, np.ndarray],
                         corners_W: Mapping[int, np.ndarray], K: np.ndarray,
                         dist: np.ndarray | None = None, *,
                         table_ids: Iterable[int],
                         corner_noise_px: float = 1.0) -> CameraPose | None:
    """The camera's pose in the world from the detected TABLE markers, or None.

    Only markers in ``table_ids`` (fixed in the world) are used, all four corners of each.
    One tag: ``SOLVEPNP_IPPE`` (planar, both of its solutions tried, the better kept); two or
    more: ``SOLVEPNP_SQPNP`` (global). Then Levenberg-Marquardt refinement
    (``solvePnPRefineLM``). Returns None when no table marker is detected or the solver fails.

    To reject bad poses use both fields: ``rms_px`` flags a misdetected corner, but a pose from
    one small tag (or two close ones) fits its corners well and can still be centimetres and
    degrees off; ``position_std_m`` / ``rotation_std_deg`` flag that.
    """
    ids = tuple(sorted(i for i in set(table_ids) if i in detections and i in corners_W))
    if not ids:
        return None
    object_points = np.concatenate([np.asarray(corners_W[i], float) for i in ids])
    image_points = np.concatenate([np.asarray(detections[i], float) for i in ids])
    K = np.asarray(K, dtype=float)
    dist = np.zeros(5) if dist is None else np.asarray(dist, dtype=float)
    flag = cv2.SOLVEPNP_IPPE if len(ids) == 1 else cv2.SOLVEPNP_SQPNP
    try:
        count, rvecs, tvecs, _ = cv2.solvePnPGeneric(object_points, image_points, K, dist,
                                                     flags=flag)
    except cv2.error as e:
        _log.warning("solvePnP failed on markers %s: %s", ids, e)
        return None
    best = None
    for rvec, tvec in zip(rvecs[:count], tvecs[:count]):
        rvec, tvec = cv2.solvePnPRefineLM(object_points, image_points, K, dist,
                                          rvec.copy(), tvec.copy())
        rms = _reprojection_rms(object_points, image_points, K, dist, rvec, tvec)
        if best is None or rms < best[0]:
            best = (rms, rvec, tvec)
    if best is None:
        return None
    rms, rvec, tvec = best
    position_std, rotation_std = _pose_std(object_points, K, dist, rvec, tvec, corner_noise_px)
    return CameraPose(invert_pose(_pose_from_rt(rvec, tvec)), rms, ids, position_std,
                      rotation_std)


def _pose_from_rt(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """X_CW from OpenCV's (rvec, tvec)."""
    X_CW = np.eye(4)
    X_CW[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0]
    X_CW[:3, 3] = np.asarray(tvec, float).ravel()
    return X_CW


def _pose_std(object_points: np.ndarray, K: np.ndarray, dist: np.ndarray, rvec: np.ndarray,
              tvec: np.ndarray, noise_px: float) -> tuple[float, float]:
    """First-order worst-direction std of the camera's position [m] and orientation [deg]."""
    _, jacobian = cv2.projectPoints(object_points, rvec, tvec, K, dist)
    J = jacobian[:, :6]  # d(pixels) / d(rvec, tvec)
    cov_rt = noise_px ** 2 * np.linalg.pinv(J.T @ J)
    # d(p_WC, rotation of R_WC) / d(rvec, tvec), by central differences.
    params = np.concatenate([np.ravel(rvec), np.ravel(tvec)])
    X_WC = invert_pose(_pose_from_rt(params[:3], params[3:]))
    G = np.zeros((6, 6))
    h = 1e-6
    for k in range(6):
        outputs = []
        for sign in (1.0, -1.0):
            q = params.copy()
            q[k] += sign * h
            X = invert_pose(_pose_from_rt(q[:3], q[3:]))
            dR = X[:3, :3] @ X_WC[:3, :3].T  # A small rotation: its angle-axis is vee(skew).
            rotation = 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0],
                                       dR[1, 0] - dR[0, 1]])
            outputs.append(np.concatenate([X[:3, 3], rotation]))
        G[:, k] = (outputs[0] - outputs[1]) / (2 * h)
    cov = G @ cov_rt @ G.T
    worst = [float(np.sqrt(max(np.linalg.eigvalsh(block).max(), 0.0)))
             for block in (cov[:3, :3], cov[3:, 3:])]
    return worst[0], float(np.degrees(worst[1]))


def _reprojection_rms(object_points: np.ndarray, image_points: np.ndarray, K: np.ndarray,
                      dist: np.ndarray, rvec: np.ndarray, tvec: np.ndarray) -> float:
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, K, dist)
    residuals = projected.reshape(-1, 2) - image_points
    return float(np.sqrt(np.mean(np.sum(residuals ** 2, axis=1))))


def invert_pose(X_AB: np.ndarray) -> np.ndarray:
    """X_BA from X_AB (4x4 rigid transforms)."""
    X_AB = np.asarray(X_AB, dtype=float)
    X_BA = np.eye(4)
    X_BA[:3, :3] = X_AB[:3, :3].T
    X_BA[:3, 3] = -X_AB[:3, :3].T @ X_AB[:3, 3]
    return X_BA


# --- projection (pure) ---------------------------------------------------------------------------


def render_intrinsics(K: np.ndarray) -> np.ndarray:
    """The intrinsics, in OpenCV's pixel convention, of an image rendered by Drake.

    Measured with pydrake 1.51, the same for RenderEngineVtk and RenderEngineGl: the image
    content lies half a pixel up and left of where ``CameraInfo.intrinsic_matrix()`` puts it in
    OpenCV's convention (a sphere on the optical axis of a 640x480 camera renders centred at
    (319.0, 239.0), not at (cx, cy) = (319.5, 239.5); 1280x720: (639.0, 359.0)). Use this K
    with OpenCV on rendered frames; real cameras use their calibration.
    ``tests/gaze/test_fiducials.py`` re-measures the offset for VTK,
    ``tests/sim/test_render_engine_gl.py`` for GL.
    """
    K = np.array(K, dtype=float)
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    return K


def points_in_camera(X_WC: np.ndarray, p_W: np.ndarray) -> np.ndarray:
    """World points (N, 3) expressed in the camera frame (N, 3)."""
    X_WC = np.asarray(X_WC, dtype=float)
    p_W = np.atleast_2d(np.asarray(p_W, dtype=float))
    return (p_W - X_WC[:3, 3]) @ X_WC[:3, :3]


def project_points(X_WC: np.ndarray, K: np.ndarray, p_W: np.ndarray) -> np.ndarray:
    """Pinhole projection (no distortion) of world points (N, 3) to pixels (N, 2).

    Points at or behind the camera's plane (z_C <= 0) have no image: their pixels are NaN.
    """
    p_C = points_in_camera(X_WC, p_W)
    z = p_C[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (p_C @ np.asarray(K, dtype=float).T)[:, :2] / z
    uv[(z <= 0).ravel()] = np.nan
    return uv


def in_view(pixels: np.ndarray, width: int, height: int, in_front: np.ndarray | None = None,
            margin: float = 0.0) -> np.ndarray:
    """(N,) bool: the pixel lies inside the image (at least ``margin`` px from its edges).

    ``in_front`` (N,) bool, e.g. ``points_in_camera(X_WC, p_W)[:, 2] > 0``, additionally
    requires the point to be in front of the camera; NaN pixels are never in view.
    """
    pixels = np.atleast_2d(np.asarray(pixels, dtype=float))
    u, v = pixels[:, 0], pixels[:, 1]
    lo = -0.5 + margin
    inside = (u >= lo) & (u <= width - 0.5 - margin) & (v >= lo) & (v <= height - 0.5 - margin)
    if in_front is not None:
        inside &= np.asarray(in_front, dtype=bool)
    return inside


# --- object centres in the image ------------------------------------------------------------


def quad_centre(corners: np.ndarray) -> np.ndarray:
    """The intersection of a quadrilateral's diagonals (2,): the projection of a square's centre.

    (The mean of the corners is biased under perspective.) Falls back to the mean for a
    degenerate quad.
    """
    p0, p1, p2, p3 = np.asarray(corners, dtype=float).reshape(4, 2)
    d02, d13 = p2 - p0, p3 - p1
    denominator = d02[0] * d13[1] - d02[1] * d13[0]
    if abs(denominator) < 1e-12:
        return 0.25 * (p0 + p1 + p2 + p3)
    r = p1 - p0
    t = (r[0] * d13[1] - r[1] * d13[0]) / denominator
    return p0 + t * d02


class ObjectCentres(NamedTuple):
    """Where each object is in the image."""

    #: (G, 2) pixels; NaN where the object is not visible.
    centres: np.ndarray
    #: (G,) bool.
    visible: np.ndarray
    #: How many detected markers were in neither the object map nor ``known_ids``.
    num_unknown: int = 0


def object_image_centres(detections: Mapping[int, np.ndarray],
                         marker_to_object: Mapping[int, str], objects: Sequence[str],
                         known_ids: Collection[int] = ()) -> ObjectCentres:
    """Each object's marker centre in the image (diagonals' intersection), from detections.

    ``objects`` fixes the order of the rows. An object with several detected markers gets their
    mean. Detected ids that are neither in ``marker_to_object`` nor in ``known_ids`` (pass the
    table's ids there) are ignored and counted in ``num_unknown`` (and logged at DEBUG).
    Markers of objects not in ``objects`` are ignored without being counted.
    """
    index = {name: g for g, name in enumerate(objects)}
    sums = np.zeros((len(objects), 2))
    counts = np.zeros(len(objects))
    unknown = []
    for marker_id, corners in detections.items():
        name = marker_to_object.get(marker_id)
        if name is None:
            if marker_id not in known_ids:
                unknown.append(marker_id)
            continue
        if name in index:
            sums[index[name]] += quad_centre(corners)
            counts[index[name]] += 1
    if unknown:
        _log.debug("ignored %d marker(s) not in the scenario: %s", len(unknown), sorted(unknown))
    visible = counts > 0
    centres = np.full((len(objects), 2), np.nan)
    centres[visible] = sums[visible] / counts[visible, None]
    return ObjectCentres(centres, visible, len(unknown))


def projected_image_centres(X_WC: np.ndarray, K: np.ndarray, p_W_markers: np.ndarray,
                            width: int, height: int,
                            normals_W: np.ndarray | None = None) -> ObjectCentres:
    """The same as :func:`object_image_centres`, from known marker centres (G, 3) in the world.

    For studies without rendering. Visible = in front of the camera and inside the image; with
    ``normals_W`` (G, 3) (the markers' +z), also facing the camera. Occlusion is not modelled.
    """
    p_W_markers = np.atleast_2d(np.asarray(p_W_markers, dtype=float))
    pixels = project_points(X_WC, K, p_W_markers)
    in_front = points_in_camera(X_WC, p_W_markers)[:, 2] > 0
    visible = in_view(pixels, width, height, in_front)
    if normals_W is not None:
        to_camera = np.asarray(X_WC, dtype=float)[:3, 3] - p_W_markers
        visible &= np.sum(np.atleast_2d(normals_W) * to_camera, axis=1) > 0
    centres = np.where(visible[:, None], pixels, np.nan)
    return ObjectCentres(centres, visible, 0)


# --- gaze in 3D ---------------------------------------------------------------------------------


def gaze_ray(X_WC: np.ndarray, K: np.ndarray, z_px: np.ndarray,
             dist: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The world ray (origin (3,), unit direction (3,)) through gaze pixel ``z_px`` (2,).

    With ``dist`` (OpenCV distortion coefficients) the pixel is undistorted first.
    """
    X_WC = np.asarray(X_WC, dtype=float)
    K = np.asarray(K, dtype=float)
    z_px = np.asarray(z_px, dtype=float).reshape(2)
    if dist is not None:
        xy = cv2.undistortPoints(z_px.reshape(1, 1, 2), K, np.asarray(dist, float)).reshape(2)
        ray_C = np.array([xy[0], xy[1], 1.0])
    else:
        ray_C = np.linalg.solve(K, np.array([z_px[0], z_px[1], 1.0]))
    direction = X_WC[:3, :3] @ ray_C
    return X_WC[:3, 3].copy(), direction / np.linalg.norm(direction)


def intersect_plane(origin: np.ndarray, direction: np.ndarray,
                    plane_z: float = 0.0) -> np.ndarray | None:
    """Where the ray meets the horizontal plane z = ``plane_z`` (3,), or None.

    None when the ray is parallel to the plane or points away from it.
    """
    origin = np.asarray(origin, dtype=float)
    direction = np.asarray(direction, dtype=float)
    if abs(direction[2]) < 1e-12:
        return None
    t = (plane_z - origin[2]) / direction[2]
    if t <= 0:
        return None
    p_W = origin + t * direction
    p_W[2] = plane_z
    return p_W

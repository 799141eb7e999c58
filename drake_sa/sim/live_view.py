"""The Meshcat page a person watches: framed on the task, with a legend, served as long as needed.

``drake-sa simulate`` starts Meshcat here (:func:`start_meshcat`), waits for a browser when the
run is live (:func:`wait_for_browser`) and keeps the page up after the trial
(:func:`serve_until_interrupted`), so that the recording can be replayed in it.
"""

from __future__ import annotations

import logging
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np
from pydrake.geometry import Mesh, Meshcat, StartMeshcat
from pydrake.math import RigidTransform, RotationMatrix

from drake_sa.common.text import FONT
from drake_sa.humans.joystick import KEY_HELP

#: The camera, above and behind the user's left shoulder (the user sits left of the arm's base,
#: which is the world origin), and the point it looks at: the objects' region of the table.
CAMERA_POSITION = np.array([0.10, 0.46, 0.84])
CAMERA_TARGET = np.array([0.68, -0.06, 0.0])
#: Where the legend board stands: beyond the table's far edge, facing the camera [m].
LEGEND_CENTRE = np.array([1.02, 0.10, 0.20])
LEGEND_WIDTH = 0.75
LEGEND_PATH = "legend"

LEGEND_LINES = (
    ("Bars above the objects: the robot's belief that each is the goal", (40, 40, 200)),
    ("  (height and red: more likely)", (90, 90, 90)),
    ("Green arrow at the hand: your command", (40, 150, 40)),
    ("Red arrow at the hand: the assistance", (40, 40, 200)),
)


def legend_lines(with_keys: bool) -> list[tuple[str, tuple[int, int, int]]]:
    """The legend's lines and their BGR colours; with the key map for a person at the page."""
    lines = list(LEGEND_LINES)
    if with_keys:
        lines.append(("Keys (Open Controls, top right, shows the axes):", (0, 0, 0)))
        words, line = KEY_HELP.split(), ""
        for word in words:  # wrap to the board
            if len(line) + len(word) + 1 > 46:
                lines.append(("  " + line, (60, 60, 60)))
                line = word
            else:
                line = f"{line} {word}".strip()
        lines.append(("  " + line, (60, 60, 60)))
    return lines


def legend_image(lines: Sequence[tuple[str, tuple[int, int, int]]], width: int = 960,
                 line_height: int = 48) -> np.ndarray:
    """The legend as a BGR image: each line in its colour on a light board."""
    height = line_height * (len(lines) + 1)
    image = np.full((height, width, 3), 245, dtype=np.uint8)
    cv2.rectangle(image, (0, 0), (width - 1, height - 1), (120, 120, 120), 4)
    for i, (text, bgr) in enumerate(lines):
        cv2.putText(image, text, (24, line_height * (i + 1)), FONT, 1.0,
                    bgr, 2, cv2.LINE_AA)
    return image


def _write_board(folder: Path, image: np.ndarray, width_m: float) -> Path:
    """An OBJ quad in its local x–z plane (facing −y), textured with ``image``."""
    h, w = image.shape[:2]
    half_w, half_h = width_m / 2, width_m * h / w / 2
    cv2.imwrite(str(folder / "legend.png"), image)
    (folder / "legend.mtl").write_text(
        "newmtl legend\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd legend.png\n")
    (folder / "legend.obj").write_text(
        "mtllib legend.mtl\nusemtl legend\n"
        f"v {-half_w} 0 {-half_h}\nv {half_w} 0 {-half_h}\n"
        f"v {half_w} 0 {half_h}\nv {-half_w} 0 {half_h}\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 -1 0\n"
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    return folder / "legend.obj"


def add_legend(meshcat: Meshcat, with_keys: bool = False) -> None:
    """Stands the legend board beyond the table, turned toward the camera."""
    with tempfile.TemporaryDirectory() as folder:  # Meshcat reads the files when set
        obj = _write_board(Path(folder), legend_image(legend_lines(with_keys)), LEGEND_WIDTH)
        meshcat.SetObject(LEGEND_PATH, Mesh(str(obj)))
    toward_camera = CAMERA_POSITION[:2] - LEGEND_CENTRE[:2]
    # The quad faces −y; turn it about z so that −y points at the camera (in plan).
    yaw = np.arctan2(toward_camera[1], toward_camera[0]) + np.pi / 2
    meshcat.SetTransform(LEGEND_PATH, RigidTransform(RotationMatrix.MakeZRotation(yaw),
                                                     LEGEND_CENTRE))


def frame_scene(meshcat: Meshcat) -> None:
    """The camera on the table and the arm; Meshcat's grid and axes off (they cut the table)."""
    meshcat.SetCameraPose(CAMERA_POSITION, CAMERA_TARGET)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)


class _DropMeshcatAnnouncement(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "Meshcat listening for connections" not in record.getMessage()


def start_meshcat(with_keys: bool = False) -> Meshcat:
    """Drake's Meshcat, framed and with the legend; its URL is not announced (the caller says it
    once, with what to do)."""
    quiet = _DropMeshcatAnnouncement()
    logging.getLogger("drake").addFilter(quiet)
    try:
        meshcat = StartMeshcat()
    finally:
        logging.getLogger("drake").removeFilter(quiet)
    frame_scene(meshcat)
    add_legend(meshcat, with_keys)
    return meshcat


def wait_for_browser(meshcat: Meshcat, poll_s: float = 0.1,
                     sleep: Callable[[float], None] = time.sleep) -> None:
    """Returns once a browser has the page open (Ctrl-C raises KeyboardInterrupt)."""
    while meshcat.GetNumActiveConnections() == 0:
        sleep(poll_s)


def serve_until_interrupted(poll_s: float = 0.5,
                            sleep: Callable[[float], None] = time.sleep) -> None:
    """Blocks until Ctrl-C, keeping the caller's Meshcat (the page and its recording) served."""
    try:
        while True:
            sleep(poll_s)
    except KeyboardInterrupt:
        pass

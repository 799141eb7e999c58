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
from pydrake.geometry import Cylinder, Mesh, Meshcat, Rgba, StartMeshcat
from pydrake.math import RigidTransform, RotationMatrix

from drake_sa.common.text import FONT

#: The camera, above and behind the user's left shoulder (the user sits left of the arm's base,
#: which is the world origin), and the point it looks at: the objects' region of the table.
CAMERA_POSITION = np.array([0.10, 0.46, 0.84])
CAMERA_TARGET = np.array([0.68, -0.06, 0.0])
#: Where the legend board stands: beyond the table's far left corner, in the top left of the
#: picture (clear of the table), facing the camera squarely [m]. Its lines are short, so that
#: their text is large: at 800×600 a line is 19 px high on the page and its capitals 12 px
#: (the first board's 46-character lines, 0.75 m wide and turned about the vertical only,
#: were 12 px and 5 px).
LEGEND_CENTRE = np.array([1.05, 0.30, 0.45])
LEGEND_WIDTH = 0.55
LEGEND_PATH = "legend"

LEGEND_LINES = (
    ("Bars: the robot's belief in each", (40, 40, 200)),
    ("  object (taller, redder: likelier)", (90, 90, 90)),
    ("Green arrow: your command", (40, 150, 40)),
    ("Red arrow: the assistance", (40, 40, 200)),
)
#: The key map, in short: KEY_HELP (the terminal's) says each direction in words.
LEGEND_KEYS = (
    ("Keys: W/S, A/D, E/Q move;", (0, 0, 0)),
    ("  I/K, J/L, O/U turn", (60, 60, 60)),
    ("  Space zeros, Esc stops", (60, 60, 60)),
    ("Time left: Open Controls", (0, 0, 0)),
    ("  (it starts at your first key)", (60, 60, 60)),
)
#: The goal's mark on the page (its ring and sign), and its line on the legend (BGR; darker,
#: to read on the light board).
GOAL_BGR = (0, 200, 255)
GOAL_TEXT_BGR = (0, 110, 180)


def legend_lines(with_keys: bool, goal: str | None = None
                 ) -> list[tuple[str, tuple[int, int, int]]]:
    """The legend's lines and their BGR colours; with the person's goal and the key map for a
    person at the page."""
    lines = []
    if goal is not None:
        lines.append((f"Your goal: the {goal} (yellow)", GOAL_TEXT_BGR))
    lines += LEGEND_LINES
    if with_keys:
        lines += LEGEND_KEYS
    return lines


def legend_image(lines: Sequence[tuple[str, tuple[int, int, int]]], width: int | None = None,
                 line_height: int = 36) -> np.ndarray:
    """The legend as a BGR image: each line in its colour on a light board, ``line_height`` px
    apart (the text's capitals 0.6 of that), as wide as the longest line needs without
    ``width``."""
    scale = line_height / 36
    cap = cv2.getTextSize("H", FONT, scale, 2)[0][1]
    margin = line_height // 2
    if width is None:
        width = 2 * margin + max(cv2.getTextSize(t, FONT, scale, 2)[0][0] for t, _ in lines)
    height = 2 * margin + cap + line_height * (len(lines) - 1) + line_height // 4
    image = np.full((height, width, 3), 245, dtype=np.uint8)
    cv2.rectangle(image, (0, 0), (width - 1, height - 1), (120, 120, 120), 4)
    for i, (text, bgr) in enumerate(lines):
        cv2.putText(image, text, (margin, margin + cap + line_height * i), FONT, scale, bgr, 2,
                    cv2.LINE_AA)
    return image


def _write_board(folder: Path, image: np.ndarray, width_m: float, name: str = "legend") -> Path:
    """An OBJ quad in its local x–z plane (facing −y), textured with ``image``: ``name``.obj,
    .mtl and .png in ``folder``."""
    h, w = image.shape[:2]
    half_w, half_h = width_m / 2, width_m * h / w / 2
    cv2.imwrite(str(folder / f"{name}.png"), image)
    (folder / f"{name}.mtl").write_text(
        f"newmtl {name}\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd {name}.png\n")
    (folder / f"{name}.obj").write_text(
        f"mtllib {name}.mtl\nusemtl {name}\n"
        f"v {-half_w} 0 {-half_h}\nv {half_w} 0 {-half_h}\n"
        f"v {half_w} 0 {half_h}\nv {-half_w} 0 {half_h}\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 -1 0\n"
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    return folder / f"{name}.obj"


def facing(camera: np.ndarray = CAMERA_POSITION, target: np.ndarray = CAMERA_TARGET
           ) -> RotationMatrix:
    """The rotation that turns a board (its text in its local x–z plane, facing −y) parallel to
    the picture of the ``camera`` looking at ``target``, its text's up the picture's up: its
    lines then run level in the picture wherever it stands (a board turned about the vertical
    only, or toward the camera, leans when it is off to a side of the picture)."""
    forward = np.asarray(target, float) - np.asarray(camera, float)
    y = forward / np.linalg.norm(forward)
    right = np.cross(y, [0.0, 0.0, 1.0])
    z = np.cross(right, y)
    z /= np.linalg.norm(z)
    return RotationMatrix(np.column_stack([np.cross(y, z), y, z]))


def board_object(meshcat: Meshcat, path: str, image: np.ndarray, width_m: float,
                 folder: Path | None = None) -> None:
    """A board showing ``image`` (BGR), ``width_m`` wide, at ``path`` (placed by the caller).

    Its files go to ``folder`` (a temporary one of its own without): a caller setting many
    boards passes one, since making and removing a folder per board cost 4 ms each on a busy
    disk (0.4 s for the belief labels' 96).
    """
    if folder is None:
        with tempfile.TemporaryDirectory() as own:  # Meshcat reads the files when set
            board_object(meshcat, path, image, width_m, Path(own))
        return
    name = "board_" + "".join(c if c.isalnum() else "_" for c in path)
    meshcat.SetObject(path, Mesh(str(_write_board(folder, image, width_m, name))))


def set_board(meshcat: Meshcat, path: str, image: np.ndarray, width_m: float,
              position: np.ndarray) -> None:
    """A board showing ``image`` (BGR), ``width_m`` wide, at ``position``, :func:`facing` the
    camera."""
    board_object(meshcat, path, image, width_m)
    meshcat.SetTransform(path, RigidTransform(facing(), position))


def text_board(text: str, bgr: tuple[int, int, int], height: int = 48,
               width: int | None = None, background: tuple[int, int, int] = (245, 245, 245)
               ) -> np.ndarray:
    """A tight board (BGR, light by default) with ``text`` centred on it, ``height`` px tall
    (as wide as the text needs plus a margin, without ``width``)."""
    scale = height / 36  # the text's capitals fill about 0.6 of the board's height
    (w, h), _ = cv2.getTextSize(text, FONT, scale, 2)
    width = width or w + height // 3
    image = np.full((height, width, 3), background, dtype=np.uint8)
    cv2.putText(image, text, ((width - w) // 2, (height + h) // 2), FONT, scale, bgr, 2,
                cv2.LINE_AA)
    return image


def add_legend(meshcat: Meshcat, with_keys: bool = False, goal: str | None = None) -> None:
    """Stands the legend board beyond the table, facing the camera."""
    set_board(meshcat, LEGEND_PATH, legend_image(legend_lines(with_keys, goal)), LEGEND_WIDTH,
              LEGEND_CENTRE)


GOAL_PATH = "goal"
#: The ring is this much wider than the object's footprint, and this thick [m].
GOAL_RING_MARGIN = 0.025
GOAL_RING_THICKNESS = 0.004
#: The goal's sign stands on the table in front of the object (toward the camera, this far
#: past its ring), clear of the labels above the objects [m].
GOAL_SIGN_GAP = 0.05
GOAL_SIGN_WIDTH = 0.28


def goal_sign_image(goal: str) -> np.ndarray:
    """The sign at a person's goal: "your goal: <name>", dark on the goal's colour."""
    return text_board(f"your goal: {goal}", (30, 30, 30), background=GOAL_BGR)


def mark_goal(meshcat: Meshcat, goal: str, p_W_base: np.ndarray,
              footprint_radius: float) -> None:
    """Marks a person's goal on the page: a yellow disc on the table around the object (a ring
    round its base) and a sign naming it, on the table in front of it."""
    r, g, b = (c / 255 for c in GOAL_BGR[::-1])
    meshcat.SetObject(f"{GOAL_PATH}/ring", Cylinder(footprint_radius + GOAL_RING_MARGIN,
                                                    GOAL_RING_THICKNESS), Rgba(r, g, b, 1.0))
    meshcat.SetTransform(f"{GOAL_PATH}/ring", RigidTransform(
        np.asarray(p_W_base, float) + [0.0, 0.0, GOAL_RING_THICKNESS / 2]))
    image = goal_sign_image(goal)
    height = GOAL_SIGN_WIDTH * image.shape[0] / image.shape[1]
    toward = CAMERA_POSITION[:2] - np.asarray(p_W_base[:2], float)
    toward /= np.linalg.norm(toward)
    ahead = footprint_radius + GOAL_RING_MARGIN + GOAL_SIGN_GAP
    set_board(meshcat, f"{GOAL_PATH}/sign", image, GOAL_SIGN_WIDTH, np.array(
        [*(np.asarray(p_W_base[:2], float) + ahead * toward), p_W_base[2] + height / 2]))


def frame_scene(meshcat: Meshcat) -> None:
    """The camera on the table and the arm; Meshcat's grid and axes off (they cut the table)."""
    meshcat.SetCameraPose(CAMERA_POSITION, CAMERA_TARGET)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)


class _DropMeshcatAnnouncement(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "Meshcat listening for connections" not in record.getMessage()


def start_meshcat(with_keys: bool = False, goal: str | None = None) -> Meshcat:
    """Drake's Meshcat, framed and with the legend (naming the person's ``goal``, if given); its
    URL is not announced (the caller says it once, with what to do)."""
    quiet = _DropMeshcatAnnouncement()
    logging.getLogger("drake").addFilter(quiet)
    try:
        meshcat = StartMeshcat()
    finally:
        logging.getLogger("drake").removeFilter(quiet)
    frame_scene(meshcat)
    add_legend(meshcat, with_keys, goal)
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

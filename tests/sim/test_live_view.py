"""The live Meshcat page: framed on the table, grid and axes off, a legend, a readable key map,
and the waits of ``drake-sa simulate`` (for a browser before the trial, for Ctrl-C after it).

The browser test opens the page in headless Chromium (``apt-get install chromium``; skips
without it) and keeps its screenshots in pytest's ``tmp_path``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from drake_sa.humans.joystick import KEY_MAP
from drake_sa.humans.systems.meshcat_joystick import MeshcatJoystick
from drake_sa.sim.live_view import (
    LEGEND_LINES,
    LEGEND_PATH,
    legend_image,
    legend_lines,
    serve_until_interrupted,
    start_meshcat,
    wait_for_browser,
)
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.trial import run_trial
from tests.support import REPO
from tests.support.browser import Browser, find_chromium


def test_legend_explains_the_display_and_for_a_person_the_keys_and_goal():
    assert legend_lines(False) == list(LEGEND_LINES)
    with_keys = " ".join(text for text, _ in legend_lines(True))
    # Every key of the map (the terminal's KEY_HELP says the directions in words), Space, Esc,
    # and where the time left is.
    for _, _, decrement, increment in KEY_MAP:
        assert f"{increment[-1]}/{decrement[-1]}" in with_keys
    assert "Space" in with_keys and "Esc stops" in with_keys and "Time left" in with_keys
    assert legend_lines(True, "cup")[0][0] == "Your goal: the cup (yellow)"
    # Every line fits on the board: nothing is drawn in its right margin (inside the frame).
    image = legend_image(legend_lines(True, "pitcher"))
    assert (image[8:-8, -16:-8] == 245).all()


def test_legend_image_draws_each_line_in_its_colour():
    lines = [("green line", (40, 150, 40)), ("red line", (40, 40, 200))]
    image = legend_image(lines, width=400, line_height=40)
    assert image.shape[1] == 400 and 100 <= image.shape[0] <= 125   # two lines, 40 px apart
    for i, (_, bgr) in enumerate(lines):
        band = image[20 + 40 * i:20 + 40 * (i + 1), 10:390].reshape(-1, 3).astype(int)
        inked = np.abs(band - np.array(bgr)).max(axis=1) < 30
        assert inked.sum() > 100      # the text is there, in its colour
    assert (image[20:80, 200:390] == 245).all(axis=2).mean() > 0.5   # the board stays light


class _Connections:
    def __init__(self, counts):
        self._counts = iter(counts)

    def GetNumActiveConnections(self) -> int:
        return next(self._counts)


def test_wait_for_browser_returns_once_a_page_connects():
    slept = []
    wait_for_browser(_Connections([0, 0, 0, 1]), 0.25, slept.append)
    assert slept == [0.25, 0.25, 0.25]


def test_serving_ends_at_ctrl_c():
    calls = []

    def sleep(s):
        calls.append(s)
        if len(calls) == 3:
            raise KeyboardInterrupt

    serve_until_interrupted(0.5, sleep)   # returns: Ctrl-C ends the serving, not the program
    assert calls == [0.5] * 3


# --- in the browser --------------------------------------------------------------------------

_JS_NODE = """((path) => {
  let node = viewer.scene_tree;
  for (const name of path.split('/').filter(s => s)) {
    node = node.children[name];
    if (node === undefined) return null;
  }
  let meshes = 0, textured = 0;
  node.object.traverse(o => {
    if (o.isMesh) { meshes++; if (o.material && o.material.map) textured++; }
  });
  return {visible: node.object.visible, meshes, textured};
})(%r)"""

# Where a node's origin lands in the page camera's normalised device coordinates (x, y, depth).
_JS_IN_VIEW = """((path) => {
  let node = viewer.scene_tree;
  for (const name of path.split('/').filter(s => s)) node = node.children[name];
  const v = node.object.position.clone();  // a Vector3 (three.js is not a global here)
  node.object.getWorldPosition(v);
  v.project(viewer.camera);
  return [v.x, v.y, v.z];
})(%r)"""

# Each panel label: its text and whether it fits (dat.GUI cuts a long one off).
_JS_LABELS = """(() => {
  viewer.gui.open();
  return [...document.querySelectorAll('.dg .property-name')].map(e => ({
    text: e.textContent, fits: e.scrollWidth <= e.clientWidth}));
})()"""


@pytest.mark.skipif(find_chromium() is None, reason="needs chromium (apt-get install chromium)")
def test_the_page_a_person_sees(tmp_path):
    meshcat = start_meshcat(with_keys=True)
    scenario = load_scenario()
    scenario.duration = 0.5
    run_trial(scenario, "shared", meshcat)
    joystick = MeshcatJoystick(meshcat)   # the controls a Meshcat user gets
    with Browser(1280, 800) as browser:
        browser.navigate(meshcat.web_url())
        browser.wait_for("typeof viewer !== 'undefined' && !!viewer.connection && "
                         "viewer.connection.readyState === 1", what="the Meshcat page")
        browser.wait_for(f"(n => n && n.textured > 0)({_JS_NODE % ('drake/' + LEGEND_PATH)})",
                         what="the legend board")
        for hidden in ("Grid", "Axes"):
            assert browser.evaluate(_JS_NODE % hidden)["visible"] is False
        image = browser.still_screenshot(tmp_path / "live_view.png", redraw="viewer.set_dirty()")
        labels = browser.evaluate(_JS_LABELS)
        legend_in_view = browser.evaluate(_JS_IN_VIEW % ("drake/" + LEGEND_PATH))
        browser.still_screenshot(tmp_path / "live_view_controls.png", redraw="viewer.set_dirty()")
    joystick.delete_controls()
    shown = {label["text"]: label["fits"] for label in labels}
    for _, label, _, _ in KEY_MAP:
        assert shown.get(label) is True, f"{label!r} is missing or cut off: {shown}"
    # The camera is on the table: its wood fills a large part of the picture (about 10% with
    # the camera of the first release), and the legend board stands in view.
    b, g, r = (image[..., i].astype(int) for i in range(3))
    wood = (r > 180) & (r - b > 40) & (g > 150) & (r - g > 5) & (r - g < 45)
    cv2.imwrite(str(tmp_path / "wood.png"), wood.astype(np.uint8) * 255)
    assert wood.mean() > 0.15, wood.mean()
    assert all(-0.95 < v < 0.95 for v in legend_in_view[:2]) and legend_in_view[2] < 1.0


# --- drake-sa simulate -----------------------------------------------------------------------

def _simulate(tmp_path, *args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "drake_sa.cli", "simulate", "--duration", "0.3", "--out",
         str(tmp_path / "out"), *args], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, cwd=REPO)


def test_a_scripted_run_prints_one_url_line_and_returns(tmp_path):
    process = _simulate(tmp_path)   # not from a terminal: no waiting, no serving afterwards
    out, err = process.communicate(timeout=240)
    assert process.returncode == 0, err
    urls = [line for line in (out + err).splitlines() if "http://" in line]
    assert len(urls) == 1 and urls[0].startswith("Meshcat: http://"), out + err
    assert (tmp_path / "out" / "recording.html").exists()


@pytest.mark.skipif(find_chromium() is None, reason="needs chromium (apt-get install chromium)")
def test_wait_for_browser_starts_the_trial_when_a_page_connects(tmp_path):
    process = _simulate(tmp_path, "--wait-for-browser", "--no-serve")
    try:
        line = process.stdout.readline()
        assert "the trial starts when it connects" in line, line
        url = line.split()[1]
        time.sleep(2.0)
        assert process.poll() is None and not (tmp_path / "out" / "metrics.json").exists()
        with Browser() as browser:
            browser.navigate(url)
            out, err = process.communicate(timeout=240)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["sim_time_s"] > 0.0

"""The live Meshcat page: framed on the table, grid and axes off, a legend, a readable key map,
the waits of ``drake-sa simulate`` (for a browser before the trial, for Ctrl-C after it), and a
person at the keys: their goal, the labelled bars, the clock from their first key, Esc.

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
from drake_sa.viz.live_view import (
    LEGEND_LINES,
    LEGEND_PATH,
    legend_image,
    legend_lines,
    serve_until_interrupted,
    wait_for_browser,
)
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


# --- a person at the keys, in the browser ----------------------------------------------------

# Each mesh vertex of a node's subtree, in the page's pixels (x right, y down).
_JS_ON_SCREEN = """((path, width, height) => {
  let node = viewer.scene_tree;
  for (const name of path.split('/').filter(s => s)) node = node.children[name];
  viewer.scene.updateMatrixWorld(true);
  const points = [];
  node.object.traverse(o => {
    if (!o.isMesh) return;
    const a = o.geometry.attributes.position;
    for (let i = 0; i < a.count; i++) {
      const v = node.object.position.clone().fromBufferAttribute(a, i)
        .applyMatrix4(o.matrixWorld).project(viewer.camera);
      points.push([(v.x + 1) / 2 * width, (1 - v.y) / 2 * height]);
    }
  });
  return points;
})(%r, %d, %d)"""
# The digits a label shows: the visible glyph of each place.
_JS_DIGITS = """((path) => {
  let node = viewer.scene_tree;
  for (const name of path.split('/').filter(s => s)) node = node.children[name];
  return [0, 1, 2].map(place => Object.entries(node.children['digit' + place].children)
    .filter(([, child]) => child.object.visible).map(([glyph]) => glyph).join(''));
})(%r)"""
_JS_TIME_LEFT = "viewer.gui_controllers[%r].getValue()"


# Every texture in the scene decoded (Meshcat decodes them after it has the objects).
_JS_TEXTURES_DONE = """(() => {
  let pending = 0, textured = 0;
  viewer.scene.traverse(o => {
    for (const m of [].concat(o.material || []))
      if (m.map) { textured++; if (!(m.map.image && m.map.image.width > 0)) pending++; }
  });
  return textured > 0 && pending === 0;
})()"""
#: A loaded machine's SwiftShader page can fall far behind the server: generous waits (a
#: passing test returns as soon as the page shows what it waits for).
_SLOW = 180.0


@pytest.mark.skipif(find_chromium() is None, reason="needs chromium (apt-get install chromium)")
def test_a_person_at_the_keys(tmp_path):
    """``simulate --user meshcat --condition shared --realtime 1`` at 800×600, as a person
    drives it: the trial waits for the page, framed on the table; the goal named before the
    trial and ringed on the page, the legend readable, the bars labelled, the key map's labels
    whole, the clock still until the first key and then counting, Esc a stop by the user.
    Screenshots in tmp_path."""
    from drake_sa.humans.systems.trial_clock import TIME_LEFT_SLIDER
    from drake_sa.viz.live_view import GOAL_PATH, legend_lines

    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "drake_sa.cli", "simulate", "--user", "meshcat", "--condition",
         "shared", "--realtime", "1", "--duration", "30", "--wait-for-browser", "--no-serve",
         "--out", str(out)], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, cwd=REPO)
    time_left = _JS_TIME_LEFT % TIME_LEFT_SLIDER
    try:
        goal_line, url_line = process.stdout.readline(), process.stdout.readline()
        goal = goal_line.split("Your goal: the ")[1].split(" ")[0]
        assert "the trial starts when it connects" in url_line, url_line
        time.sleep(1.0)  # no page yet: the trial waits for one
        assert process.poll() is None and not (out / "metrics.json").exists()
        with Browser(800, 600, timeout=_SLOW) as browser:
            browser.navigate(url_line.split()[1])
            browser.wait_for("typeof viewer !== 'undefined' && !!viewer.connection && "
                             "viewer.connection.readyState === 1", what="the Meshcat page")
            label = f"drake/belief/labels/{goal}"
            browser.wait_for(f"(n => n && n.textured >= 24)({_JS_NODE % label}) && "
                             f"(n => n && n.textured > 0)({_JS_NODE % f'drake/{GOAL_PATH}'}) "
                             f"&& {_JS_TEXTURES_DONE} && {time_left} === 30",
                             what="the legend, the goal's sign, the labels and the clock")
            for hidden in ("Grid", "Axes"):
                assert browser.evaluate(_JS_NODE % hidden)["visible"] is False
            time.sleep(0.5)  # the trial runs: nobody has touched a key yet
            before_input = browser.evaluate(time_left)
            digits = browser.evaluate(_JS_DIGITS % label)
            legend, ring = (np.array(browser.evaluate(_JS_ON_SCREEN % (path, 800, 600)))
                            for path in (f"drake/{LEGEND_PATH}", f"drake/{GOAL_PATH}/ring"))
            labels = browser.evaluate(_JS_LABELS)
            # (The page changes while the trial runs: one screenshot each, not still ones.)
            png = browser.screenshot_png()
            (tmp_path / "before_the_first_key.png").write_bytes(png)
            browser.call("Input.dispatchKeyEvent", type="keyDown", code="KeyW", key="w")
            browser.call("Input.dispatchKeyEvent", type="keyUp", code="KeyW", key="w")
            counting = browser.wait_for(f"(v => v < 29.5 ? v : 0)({time_left})",
                                        what="the clock to start counting")
            (tmp_path / "counting.png").write_bytes(browser.screenshot_png())
            browser.call("Input.dispatchKeyEvent", type="keyDown", code="Escape", key="Escape")
            stdout, stderr = process.communicate(timeout=_SLOW)
    finally:
        process.kill()
    assert process.returncode == 0, stderr
    metrics = json.loads((out / "metrics.json").read_text())
    # The goal the terminal named before the trial is the trial's, and is ringed on the page.
    assert metrics["goal"] == goal and "ringed in yellow" in goal_line
    assert ring.size and np.all((ring >= 0) & (ring <= [800, 600]))
    # Before the first key the clock had not started: all 30 s left; after it, counting.
    assert "starts at your first input" in goal_line
    assert before_input == 30.0 and 0.0 < counting < 29.5
    # Esc: a stop by the user, in metrics.json and in the final line.
    assert metrics["stopped_by_user"] is True and not metrics["success"]
    final = [line for line in stdout.splitlines() if line.startswith("shared (seed")][-1]
    assert "stopped_by_user: you stopped the trial (Esc)" in final, stdout
    # The goal's label writes its probability, "d.dd": one glyph shown in each place.
    assert all(len(d) == 1 for d in digits) and digits[0] in "01", digits
    # The legend is on the page and readable at 800x600: a line of it at least 18 px high.
    assert np.all((legend >= 0) & (legend <= [800, 600])), (legend.min(0), legend.max(0))
    height = legend[:, 1].max() - legend[:, 1].min()
    assert height / (len(legend_lines(True, goal)) + 0.5) >= 18.0, height
    # The panel's labels are whole: each axis's key map and the time left.
    shown = {entry["text"]: entry["fits"] for entry in labels}
    for name in [label for _, label, _, _ in KEY_MAP] + [TIME_LEFT_SLIDER]:
        assert shown.get(name) is True, f"{name!r} is missing or cut off: {shown}"
    # The camera is on the table: its wood fills a large part of the picture (about 10% with
    # the camera of the first release).
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    b, g, r = (image[..., i].astype(int) for i in range(3))
    wood = (r > 180) & (r - b > 40) & (g > 150) & (r - g > 5) & (r - g < 45)
    assert wood.mean() > 0.15, wood.mean()
